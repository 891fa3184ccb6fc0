"""Shared fixtures: a client on a fresh data directory (or with other settings), built-in robots, their reference
chains, and the URDF robots that tests of several modules load."""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.config import Settings
from app.kinematics.robot import Robot
from app.main import create_app
from app.reference.chain import Chain
from app.reference.dh import chain_from_dh
from app.reference.urdf import chain_from_urdf_joints
from app.registry.catalog import catalog
from app.registry.registry import Registry

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
BUILTINS = sorted(catalog())
DH_BUILTINS = sorted(n for n, e in catalog().items() if e.source == "dh")
URDF_BUILTINS = sorted(n for n, e in catalog().items() if e.source == "urdf")
# The example-robot-data URDFs beyond the 16 curated arms (quadrupeds, humanoids, hands, mobile manipulators:
# 43, up to 48 joints): heavy tests that use the Python reference per configuration check fewer on these.
ERD_EXTRA = frozenset(n for n, e in catalog().items() if e.source == "urdf" and not e.curated)


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path / "data")


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        yield c


def client_with(tmp_path: Path, **settings: Any) -> TestClient:
    """A client of an app on a fresh data directory under ``tmp_path``, with these settings (enter it to start)."""
    return TestClient(create_app(Settings(data_dir=tmp_path / "data", **settings)))


def quiet(client: TestClient) -> TestClient:
    """The same app, answering a server error as the 500 a client sees instead of raising it into the test."""
    return TestClient(client.app, raise_server_exceptions=False)


def load_robot(client: TestClient, **body: Any) -> dict[str, Any]:
    """POST /robots with ``body``, which must load a new robot (201): its summary."""
    r = client.post("/robots", json=body)
    assert r.status_code == 201, r.text
    return dict(r.json())


@cache
def shared_registry() -> Registry:
    import tempfile

    return Registry(Path(tempfile.mkdtemp(prefix="kinserve-test-")))


def builtin(name: str) -> Robot:
    return shared_registry().builtin(name)


def dh_table(name: str) -> dict:
    return json.loads((ROBOTS_DIR / f"{name}.json").read_text())


def urdf_rows(urdf: yourdfpy.URDF) -> list[dict]:
    rows = []
    links = {link.name: link for link in urdf.robot.links}
    for j in urdf.robot.joints:
        inertial = links[j.child].inertial
        if inertial is not None:
            origin = inertial.origin if inertial.origin is not None else np.eye(4)
            inertial = (inertial.mass or 0.0, origin, inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)))
        mimic = None
        if j.mimic is not None:  # absent attributes are None (URDF defaults 1, 0); a multiplier of 0 is 0, not 1
            multiplier = 1.0 if j.mimic.multiplier is None else j.mimic.multiplier
            mimic = (j.mimic.joint, multiplier, j.mimic.offset or 0.0)
        rows.append(
            {
                "name": j.name,
                "type": j.type,
                "parent": j.parent,
                "child": j.child,
                "origin": j.origin if j.origin is not None else np.eye(4),
                "axis": j.axis,
                "mimic": mimic,
                "inertial": inertial,
            }
        )
    return rows


def urdf_reference(text: str, joint_names: list[str]) -> Chain:
    """The textbook model of a URDF document as yourdfpy (the service's validator) reads it, built without Pinocchio."""
    urdf = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False)
    return chain_from_urdf_joints(urdf_rows(urdf), joint_names)


@cache
def reference_chain(name: str) -> Chain:
    """The textbook model of a built-in robot, built without Pinocchio."""
    entry = catalog()[name]
    if entry.source == "dh":
        t = dh_table(name)
        return chain_from_dh(t["links"], t["convention"])
    urdf = yourdfpy.URDF.load(str(entry.path), build_scene_graph=False, load_meshes=False)
    return chain_from_urdf_joints(urdf_rows(urdf), builtin(name).joint_names, builtin(name).locked_joints)


HUGE_LIMIT = 1e3  # rad or m: a limit beyond it stands for "unbounded" (iris's rotors: ±1e16 rad)


def random_q(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    """A configuration inside the joint limits (±π, ±0.5 m where unbounded or beyond ±:data:`HUGE_LIMIT`: at
    q ≈ 1e15 a step of 1e-6 is lost to rounding, and no finite difference or tolerance means anything)."""
    q = np.empty(robot.dof)
    for k, j in enumerate(robot.joints):
        default = 0.5 if j.type == "prismatic" else np.pi
        lo = j.lower if j.lower is not None and j.lower > -HUGE_LIMIT else -default
        hi = j.upper if j.upper is not None and j.upper < HUGE_LIMIT else default
        q[k] = rng.uniform(lo, hi)
    return q


def sample_frames(robot: Robot, n: int = 8) -> list[str]:
    """The tip frame and up to ``n`` others spread over the frame list (every branch of a tree gets some)."""
    others = [f for f in robot.frames if f != robot.tip_frame]
    step = max(1, len(others) // n)
    return [robot.tip_frame, *others[::step][:n]]


LIMIT = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'
# A serial chain whose last moving joint mimics an earlier one (a parallel-jaw finger, a coupled knuckle): every
# joint supports the tip, and the tool frame is turned (rpy) so that local and world axes differ.
MIMIC_CHAIN = f"""<robot name="mimic_chain"><link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{LIMIT}</joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{LIMIT}</joint>
<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{LIMIT}
<mimic joint="j2" multiplier="2" offset="0.1"/></joint>
<joint name="t" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.2 0 0.05" rpy="0.3 -0.2 0.5"/></joint>
</robot>"""


def mimic_heavy_urdf(moving: int = 64, joints: int = 999) -> str:
    """A serial chain of ``joints`` revolute joints with mass, all but the first ``moving`` mimicking joint j0
    (inside KINSERVE_MAX_DOF = 64 and KINSERVE_MAX_JOINTS = 1000)."""
    inertial = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    links = "".join(f'<link name="l{i}">{inertial}</link>' for i in range(joints + 1))
    chain = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/><origin xyz="0.001 0 0.001"/>'
        f'<axis xyz="0 1 0"/>{LIMIT}' + ('<mimic joint="j0" multiplier="0.01"/>' if i >= moving else "") + "</joint>"
        for i in range(joints)
    )
    return f'<robot name="mimics">{links}{chain}</robot>'


# Modules that start servers, browsers or object stores, fuzz the API, or check every built-in robot: the full
# suite runs them; `python -m pytest -m "not slow"` (≈ 2 minutes) leaves them out while working on a change.
SLOW_MODULES = {
    "tests/fuzz/test_schemathesis.py",
    "tests/api/test_big_bodies.py",
    "tests/api/test_listing.py",
    "tests/api/test_metrics.py",
    "tests/api/test_answer_budget.py",
    "tests/api/test_conditioning.py",
    "tests/api/test_state.py",
    "tests/web/test_view.py",
    "tests/web/test_page.py",
    "tests/web/test_docs.py",
    "tests/web/test_http.py",
    "tests/registry/test_s3_store_faults.py",
    "tests/registry/test_s3_store.py",
    "tests/registry/test_package_shared_object_store.py",
    "tests/registry/test_store_faults.py",
    "tests/registry/test_cache.py",
    "tests/test_cross_check.py",
    "tests/test_dynamics_cross_check.py",
    "tests/test_connections.py",
    "tests/test_live_server.py",
    "tests/test_ik_processes.py",
    "tests/test_stream_live.py",
    "tests/test_docs.py",
    "tests/test_attacks_live.py",
    "tests/test_package_attacks_live.py",
    "tests/client/test_client.py",
    "tests/client/test_package_client.py",
    "tests/client/test_typescript_types.py",
    "tests/client/test_poses.py",
    "tests/client/test_from_the_toolbox.py",
    "tests/client/test_xacro.py",
    "tests/kinematics/test_mimic_continuous.py",
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    root = Path(str(config.rootpath))
    for item in items:
        if Path(str(item.path)).relative_to(root).as_posix() in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
