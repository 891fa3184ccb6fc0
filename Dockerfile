# kinserve: a Pinocchio-backed robot kinematics service.
#   docker build -t kinserve .
#   docker run -p 8000:8000 -v kinserve-data:/data kinserve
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

# Dependencies first, so a code change does not reinstall Pinocchio. The meshes that
# example-robot-data ships (~400 MB) and the C++ headers of Pinocchio's wheels (~200 MB)
# are removed: kinserve never opens a mesh nor compiles against Pinocchio.
WORKDIR /src
COPY pyproject.toml README.md ./
COPY robots ./robots
RUN mkdir app && printf '__version__ = "0"\n' > app/__init__.py \
 && pip install --no-cache-dir . \
 && pip uninstall --yes kinserve \
 && rm -rf /src/app /src/build \
 && python -c "import pathlib, shutil, importlib.metadata as m; \
root = pathlib.Path(str(m.distribution('example-robot-data').locate_file('cmeel.prefix/share/example-robot-data/robots'))); \
[shutil.rmtree(p) for p in list(root.glob('*/*meshes')) + list(root.glob('*/*/meshes'))]; \
shutil.rmtree(pathlib.Path(str(m.distribution('pin').locate_file('cmeel.prefix/include'))), ignore_errors=True)"

COPY app ./app
COPY kinserve ./kinserve
RUN pip install --no-cache-dir --no-deps . \
 && rm -rf /src/build /src/*.egg-info \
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
