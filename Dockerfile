# kinserve: a Pinocchio-backed robot kinematics service.
#   docker build -t kinserve .
#   docker run -p 8000:8000 -v kinserve-data:/data kinserve
# With podman: podman build --format docker -t kinserve . (its default OCI format drops the HEALTHCHECK below)

# The wheel, with the compiled batch core (src/core.cpp, built by setup.py against the Pinocchio C++ library of
# the pin wheel), is built in a stage of its own: the C++ compiler and the headers stay out of the image.
FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
# python3-dev only where the interpreter came without its own headers (a Debian-packaged Python).
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends g++ \
 && if ! python -c "import pathlib, sys, sysconfig; sys.exit(not pathlib.Path(sysconfig.get_paths()['include'], 'Python.h').is_file())"; then \
      apt-get install -y --no-install-recommends python3-dev; \
    fi \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
# The build requirements first (pyproject.toml's [build-system]), so a code change does not download them again.
COPY pyproject.toml scripts/requirements.py ./
RUN python requirements.py build > build-requirements.txt \
 && pip install --no-cache-dir -r build-requirements.txt
COPY setup.py README.md ./
COPY src ./src
COPY robots ./robots
COPY app ./app
COPY kinserve ./kinserve
RUN pip wheel --no-cache-dir --no-deps --no-build-isolation --wheel-dir /wheels .

FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    KINSERVE_HOST=0.0.0.0 \
    KINSERVE_PORT=8000 \
    KINSERVE_DATA_DIR=/data \
    KINSERVE_WORKERS=1 \
    KINSERVE_LOG_LEVEL=info

# Pinocchio's wheel links OpenMP (libgomp), which the slim image does not ship.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 \
 && rm -rf /var/lib/apt/lists/*

# Dependencies first, so a code change does not reinstall Pinocchio. Of the meshes that
# example-robot-data ships (~420 MB) only the visual and collision meshes of the 16 curated URDF arms stay
# (the page draws them, GET /robots/{id}/meshes/…, and /collisions checks them: ~125 MB); the other built-in
# URDFs' meshes (329 files, ~204 MB more) are not served (404; the page draws link frames).
# The list below is the catalog's curated arms (app/registry/erd_manifest.py CURATED;
# tests/registry/test_visual.py checks they agree).
# The C++ headers of Pinocchio's wheels (~200 MB) are removed: nothing compiles against them here (the compiled
# core was built in the build stage).
# yourdfpy is installed without its dependencies, and trimesh's core and six instead (pyproject.toml's
# [tool.kinserve.slim]): its trimesh[easy] (scipy, embreex, pillow, networkx, shapely…, ~240 MB) serves meshes and
# scene graphs, which the service never asks of it; so the wheel below is installed without dependencies too.
WORKDIR /src
COPY pyproject.toml scripts/requirements.py scripts/prune_meshes.py ./
RUN python requirements.py slim > requirements.txt \
 && python requirements.py no-deps > no-deps.txt \
 && pip install --no-cache-dir -r requirements.txt \
 && pip install --no-cache-dir --no-deps -r no-deps.txt \
 && rm requirements.txt no-deps.txt requirements.py \
 && python -c "import pathlib, shutil, importlib.metadata as m; shutil.rmtree(pathlib.Path(str(m.distribution('pin').locate_file('cmeel.prefix/include'))), ignore_errors=True)" \
 && python prune_meshes.py \
    ur_description/urdf/ur3_robot.urdf ur_description/urdf/ur5_robot.urdf ur_description/urdf/ur10_robot.urdf \
    ur_description/urdf/ur5_gripper.urdf panda_description/urdf/panda.urdf z1_description/urdf/z1.urdf \
    xarm_description/urdf/xarm7.urdf so_arm_description/urdf/so100.urdf so_arm_description/urdf/so101.urdf \
    kinova_description/robots/kinova.urdf baxter_description/urdf/baxter.urdf pr2_description/urdf/pr2.urdf \
    double_pendulum_description/urdf/double_pendulum.urdf \
    double_pendulum_description/urdf/double_pendulum_continuous.urdf \
    finger_edu_description/robots/finger_edu.urdf asr_twodof_description/urdf/TwoDofs.urdf \
 && rm prune_meshes.py

COPY --from=build /wheels /wheels
RUN pip install --no-cache-dir --no-deps /wheels/kinserve-*.whl \
 && rm -rf /wheels /src \
 && python -c "from app.kinematics import core; assert core.available(), core.IMPORT_ERROR" \
 && python -c "from app.registry.catalog import catalog; from app.registry.registry import Registry; Registry.build_entry(catalog()['panda'])" \
 && groupadd --gid 10001 kinserve \
 && useradd --uid 10001 --gid 10001 --no-create-home --shell /usr/sbin/nologin kinserve \
 && mkdir -p /data && chown 10001:10001 /data

USER 10001:10001
WORKDIR /data
# Robots live in /data: mount a volume there (-v kinserve-data:/data). There is no VOLUME
# instruction, so an explicit mount is never shadowed by an anonymous volume.
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
  CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f\"http://127.0.0.1:{os.environ.get('KINSERVE_PORT', '8000')}/health\", timeout=4)"]
ENTRYPOINT ["kinserve"]
