"""Red-team findings, session 8 (main at 1cd64e4): each test reproduces one defect found by probing as a hostile
client or a careful user, and asserts what shared/API.md asks for."""

from __future__ import annotations

import io
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from tests.redteam.test_findings_s6 import mimic_heavy_urdf

NPY = {"content-type": "application/x-npy", "accept": "application/x-npy"}


def client_with(tmp_path: Path, **settings: Any) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp_path / "data", **settings)))


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


@contextmanager
def longest_gil_hold() -> Iterator[Callable[[], float]]:
    """The longest a 1 ms sleeper thread waited for the GIL while the block ran (what an event loop waits, s)."""
    gaps: list[float] = []
    stop = threading.Event()

    def tick() -> None:
        last = time.perf_counter()
        while not stop.is_set():
            time.sleep(0.001)
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    thread = threading.Thread(target=tick)
    thread.start()
    try:
        yield lambda: max(gaps, default=0.0)
    finally:
        stop.set()
        thread.join()


# ----------------------------------------------------------------------------- F1: one rneaInParallel per batch
def test_f1_inverse_dynamics_of_a_big_batch_does_not_hold_the_gil_for_seconds(tmp_path: Path) -> None:
    """F1: /inverse-dynamics ran a batch of 16 or more configurations as ONE `pin.rneaInParallel` call, which
    holds the GIL from start to end. On the 999-joint chain (64 DoF, 935 mimic joints) 10 000 configurations
    (KINSERVE_MAX_BATCH; estimated at 5 s, under the 30 s limit) held it for 2.0 s: a live server's /health took
    1.9 s to answer (shared/API.md: never more than a second). Expected: the event loop gets the GIL back within
    a fraction of a second, and the answer is the same, bit for bit, as Pinocchio's rnea one configuration at a
    time."""
    with client_with(tmp_path) as c:
        r = c.post("/robots", json={"urdf": mimic_heavy_urdf()})
        assert r.status_code == 201, r.text[:300]
        rid = r.json()["id"]
        Q = np.random.default_rng(0).uniform(-1, 1, (10_000, 64))
        with longest_gil_hold() as longest:
            answer = c.post(f"/robots/{rid}/inverse-dynamics", content=npy(Q), headers=NPY)
            held = longest()
        assert answer.status_code == 200, answer.text[:300]
        tau = np.load(io.BytesIO(answer.content))
        robot = c.app.state.registry.get(rid)  # type: ignore[attr-defined]
    assert held < 0.3, f"the GIL was held for {held:.2f} s in one call"
    data = robot.model.createData()
    zero = np.zeros(64)
    for b in (0, 1, 4999, 9999):
        np.testing.assert_array_equal(tau[b], pin.rnea(robot.model, data, robot.configurations(Q[b : b + 1])[0], zero, zero))


# ----------------------------------------------------------------------------- F2: inertials Pinocchio drops
def two_link(l1_inertial: str) -> str:
    """Two revolute joints (x, then y 0.3 m along x); link l1 carries ``l1_inertial``, l2 a unit mass."""
    unit = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
    limit = '<limit lower="-2" upper="2" effort="1" velocity="1"/>'
    return (
        f'<robot name="t"><link name="base"/><link name="l1">{l1_inertial}</link><link name="l2">{unit}</link>'
        f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.5"/><axis xyz="1 0 0"/>{limit}</joint>'
        f'<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{limit}</joint></robot>'
    )


def inertial(mass: str = "1", ixx: str = "0.2", com: str = "0 0 0.1", inertia: str | None = None) -> str:
    inertia = f'<inertia ixx="{ixx}" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/>' if inertia is None else inertia
    return f'<inertial><origin xyz="{com}"/><mass value="{mass}"/>{inertia}</inertial>'


def reference_mass_matrix(text: str, q: np.ndarray) -> np.ndarray:
    """M(q) of the document as yourdfpy (the service's validator) reads it, by the textbook algorithm."""
    import yourdfpy

    from app.reference import dynamics as rd
    from app.reference.urdf import chain_from_urdf_joints
    from tests.conftest import urdf_rows

    parsed = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False)
    return rd.mass_matrix(chain_from_urdf_joints(urdf_rows(parsed), ["j1", "j2"]), q)


F2 = pytest.mark.xfail(strict=True, reason="F2: urdfdom drops an <inertial> it cannot read; the service builds the model without it")


@pytest.mark.parametrize(
    "l1",
    [
        pytest.param(inertial(mass="1 "), id="mass-space", marks=F2),  # Python's float reads 1, urdfdom's stream refuses it
        pytest.param(inertial(ixx="0.2 "), id="ixx-space", marks=F2),
        pytest.param(inertial(com="0 0 0.1 "), id="com-space"),  # a vector: urdfdom splits it at spaces
        pytest.param(inertial(mass="1_0"), id="mass-underscore", marks=F2),  # Python's float reads 10
        pytest.param(inertial(mass="\u0662"), id="mass-arabic", marks=F2),  # Arabic-Indic two: Python's float reads 2
        pytest.param(inertial(ixx="2e-1\u00a0"), id="ixx-nbsp", marks=F2),
        pytest.param(inertial(inertia='<inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0"/>'), id="no-iyz", marks=F2),
        pytest.param(
            '<inertial><origin xyz="0 0 0.1"/><inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/></inertial>',
            id="no-mass",
            marks=F2,
        ),
        pytest.param(
            '<inertial><origin xyz="0 0 0.1"/><mass/><inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/></inertial>',
            id="mass-no-value",
            marks=F2,
        ),
    ],
)
def test_f2_an_inertial_pinocchio_cannot_read_is_refused_or_read_as_written(client: TestClient, l1: str) -> None:
    """F2: the service validates a URDF with yourdfpy (Python's float) and computes with Pinocchio (urdfdom, a C++
    stream that must end at the number's end). Where urdfdom cannot read a link's <inertial> it prints an error
    and builds the model without it: with `<mass value="1 "/>` (a trailing space) link l1 had no mass and no
    inertia, and /mass-matrix answered M₁₁ = 0.1 where the document says 0.31 (l1: 0.2 + 1 kg·(0.1 m)², l2: 0.1); the
    same for `1_0` (10 to Python), Arabic digits, an <inertia> without iyz, an <inertial> without <mass>.
    Expected: a 422 naming the link, or the dynamics of the document as written."""
    text = two_link(l1)
    r = client.post("/robots", json={"urdf": text})
    if r.status_code == 422:
        assert "l1" in r.json()["detail"], r.text
        return
    assert r.status_code == 201, r.text[:300]
    q = np.array([0.3, -0.7])
    M = client.post(f"/robots/{r.json()['id']}/mass-matrix", json={"q": q.tolist()}).json()["mass_matrix"]
    np.testing.assert_allclose(M, reference_mass_matrix(text, q), rtol=0, atol=1e-12)
