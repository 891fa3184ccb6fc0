"""The compiled batch core (src/core.cpp, app/kinematics/core.py) answers exactly what the numpy path answers.

Both paths run the same Pinocchio algorithms (the library's compiled instantiations, PINOCCHIO_ENABLE_TEMPLATE_
INSTANTIATION), and everything after the per-configuration loop is the same numpy code on the same arrays, so the
answers are compared bit for bit (``np.array_equal``), not to a tolerance: FK of every frame, and Jacobians in every
reference (world, local, spatial, a tool point, expressed_in), on the UR5 (a serial chain: computeJointJacobians),
the panda (mimic fingers), the DH PUMA 560, and a hand-written URDF with a continuous joint, a prismatic one, a
branch and a mimic joint (computeFrameJacobian), at batches of 1, 7 and 1000 on 1 and 2 threads.

Where the extension is not built these tests skip, unless KINSERVE_REQUIRE_CORE=1 (as in .ci/run), which fails
them instead: a broken build cannot hide behind the numpy fallback.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from fastapi.testclient import TestClient

from app.config import Settings, kernel_threads
from app.kinematics import core, queries
from app.kinematics.jacobians import FrameQuery, frame_jacobians
from app.kinematics.jacobians import frame_poses as frame_poses_at
from app.kinematics.robot import Robot
from app.main import create_app
from app.registry.urdf import build_urdf_robot

from ..conftest import builtin
from .conftest import need_core

HAND_WRITTEN = """<robot name="branchy">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
  <link name="finger_a"/><link name="finger_b"/><link name="pad_b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.1 0 0.3" rpy="0.3 0 0"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="t" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.05 0.02 0" rpy="0.1 0.2 0.3"/></joint>
  <joint name="g" type="revolute"><parent link="l1"/><child link="finger_a"/><origin xyz="0 0.1 0.3"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="gm" type="revolute"><parent link="l1"/><child link="finger_b"/><origin xyz="0 -0.1 0.3"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="g" multiplier="-0.5" offset="0.1"/></joint>
  <joint name="p" type="fixed"><parent link="finger_b"/><child link="pad_b"/><origin xyz="0 0 0.05"/></joint>
</robot>"""

BATCHES = (1, 7, 1000)
THREADS = (1, 2)



def hand_written() -> Robot:
    return build_urdf_robot(HAND_WRITTEN, tip_frame="tip")


ROBOTS = {
    "ur5": lambda: builtin("ur5"),
    "panda": lambda: builtin("panda"),
    "puma560": lambda: builtin("puma560"),
    "hand_written": hand_written,
}


def joint_values(robot: Robot, B: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-3.0, 3.0, (B, robot.dof))


def kernel_of(robot: Robot, threads: int) -> core.Kernel:
    built = core.core_of(robot)
    assert not isinstance(built, core.Refused), built
    return core.Kernel(built, threads)


def queries_for(robot: Robot) -> list[tuple[FrameQuery, bool]]:
    """(query, poses) pairs covering every branch of frame_jacobians and every reference, for frames that
    every joint moves and frames that only some do."""
    out = []
    names = {robot.tip_frame, robot.frames[-1], robot.frames[len(robot.frames) // 2]}
    other = robot.frame_id(robot.frames[1])
    for name in sorted(names):
        fid = robot.frame_id(name)
        out += [
            (FrameQuery(fid), False),
            (FrameQuery(fid), True),
            (FrameQuery(fid, "local"), False),
            (FrameQuery(fid, "spatial"), True),
            (FrameQuery(fid, "world", point=np.array([0.01, -0.02, 0.03])), True),
            (FrameQuery(fid, "local", point=np.array([0.0, 0.05, 0.1])), False),
            (FrameQuery(fid, "world", expressed_in_id=other), True),
        ]
    return out


def test_the_robots_cover_mimic_continuous_and_prismatic_joints() -> None:
    panda, hand = builtin("panda"), hand_written()
    assert panda.model.nvExtended > panda.model.nv  # the fingers: one mimics the other
    assert hand.model.nvExtended == hand.model.nv + 1
    assert {j.type for j in hand.joints} == {"revolute", "continuous", "prismatic"}
    assert any(j.nq == 2 for j in hand.joints)  # (cos θ, sin θ)


@pytest.mark.usefixtures("compiled")
@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("B", BATCHES)
def test_jacobians_of_the_compiled_core_are_the_numpy_paths_bit_for_bit(name: str, B: int) -> None:
    robot = ROBOTS[name]()
    Q_pin = robot.configurations(joint_values(robot, B))
    for query, poses in queries_for(robot):
        with robot.data() as data:
            expected = frame_jacobians(robot.model, data, Q_pin, query, poses)
        for threads in THREADS:
            got = frame_jacobians(robot.model, robot.model.createData(), Q_pin, query, poses, kernel_of(robot, threads))
            where = f"{name}, B={B}, {threads} thread(s), {query}"
            assert np.array_equal(got.J, expected.J), where
            assert np.array_equal(got.W, expected.W), where
            for a, b in ((got.X_WP, expected.X_WP), (got.R_WA, expected.R_WA)):
                assert (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b)), where


@pytest.mark.usefixtures("compiled")
@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("B", BATCHES)
def test_frame_poses_of_the_compiled_core_are_the_numpy_paths_bit_for_bit(name: str, B: int) -> None:
    robot = ROBOTS[name]()
    Q_pin = robot.configurations(joint_values(robot, B, seed=1))
    ids = sorted(robot.frame_ids.values())
    with robot.data() as data:
        expected = np.array([frame_poses_at(robot.model, data, q, ids) for q in Q_pin])
    for threads in THREADS:
        got = np.empty((B, len(ids), 4, 4))
        kernel_of(robot, threads).core.frame_poses(Q_pin, ids, got, threads)
        assert np.array_equal(got, expected), (name, B, threads)


@pytest.mark.usefixtures("compiled")
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_frame_jacobians_in_each_pinocchio_reference_are_pinocchios_own(name: str) -> None:
    """The core's computeFrameJacobian in LOCAL_WORLD_ALIGNED, LOCAL and WORLD, with the frame's pose, against the
    same Pinocchio calls from Python (the pose from forwardKinematics: Pinocchio places no frame for LOCAL/WORLD)."""
    robot = ROBOTS[name]()
    model, B = robot.model, 200
    Q_pin = robot.configurations(joint_values(robot, B, seed=2))
    built = kernel_of(robot, 1).core
    for fid in (robot.frame_id(robot.tip_frame), robot.frame_id(robot.frames[-1])):
        for reference in ("LOCAL_WORLD_ALIGNED", "LOCAL", "WORLD"):
            data = model.createData()
            J_ref = np.array([pin.computeFrameJacobian(model, data, q, fid, getattr(pin, reference)) for q in Q_pin])
            X_ref = np.empty((B, 4, 4))
            for b, q in enumerate(Q_pin):
                pin.forwardKinematics(model, data, q)
                X_ref[b] = pin.updateFramePlacement(model, data, fid).homogeneous
            for threads in THREADS:
                J, X = np.empty((B, 6, model.nv)), np.empty((B, 4, 4))
                built.frame_jacobians(Q_pin, fid, reference, J, X, threads)
                assert np.array_equal(J, J_ref.reshape(J.shape)), (name, reference, threads)
                assert np.array_equal(X, X_ref), (name, reference, threads)


@pytest.mark.usefixtures("compiled")
def test_a_batch_split_over_any_number_of_threads_gives_the_same_arrays() -> None:
    robot = builtin("panda")
    Q_pin = robot.configurations(joint_values(robot, 1001, seed=3))
    built, fid = kernel_of(robot, 1).core, robot.frame_id(robot.tip_frame)
    answers = []
    for threads in (1, 2, 3, 7, 64):
        J, X = np.empty((len(Q_pin), 6, robot.dof)), np.empty((len(Q_pin), 4, 4))
        built.frame_jacobians(Q_pin, fid, "LOCAL", J, X, threads)
        answers.append((J, X))
    for J, X in answers[1:]:
        assert np.array_equal(J, answers[0][0]) and np.array_equal(X, answers[0][1])


@pytest.mark.usefixtures("compiled")
def test_the_service_routes_batches_to_the_compiled_core_and_answers_as_the_numpy_path() -> None:
    """queries.jacobians / frame_poses (what /jacobian and /fk call): the core from MIN_BATCH configurations on,
    the same answers as the numpy path."""
    robot = builtin("ur5")
    Q = joint_values(robot, 64, seed=4)
    fid = robot.frame_id(robot.tip_frame)
    core.configure("auto", 2)
    assert core.kernel(robot, core.MIN_BATCH) is not None and core.kernel(robot, core.MIN_BATCH - 1) is None
    assert core.kernel(robot, 2 * core.MIN_PER_THREAD).threads == 2  # type: ignore[union-attr]
    compiled_J = queries.jacobians(robot, Q, FrameQuery(fid, "spatial"), poses=True)
    compiled_T = queries.frame_poses(robot, Q, [fid, 1])
    core.configure("numpy", 2)
    assert core.kernel(robot, 1000) is None
    numpy_J = queries.jacobians(robot, Q, FrameQuery(fid, "spatial"), poses=True)
    numpy_T = queries.frame_poses(robot, Q, [fid, 1])
    assert np.array_equal(compiled_J.J, numpy_J.J) and np.array_equal(compiled_J.poses, numpy_J.poses)  # type: ignore[arg-type]
    assert np.array_equal(compiled_T, numpy_T)


@pytest.mark.usefixtures("compiled")
def test_the_compiled_core_releases_the_gil_while_it_computes() -> None:
    """Another Python thread runs while a batch computes: some of its loop's iterations fall well inside the call."""
    robot = builtin("ur5")
    Q_pin = robot.configurations(joint_values(robot, 200_000, seed=5))
    built = kernel_of(robot, 1).core
    out = np.empty((len(Q_pin), 1, 4, 4))
    assert_releases_the_gil(lambda: built.frame_poses(Q_pin, [robot.frame_id(robot.tip_frame)], out, 1))


def assert_releases_the_gil(call: Callable[[], object]) -> None:
    """``call()`` runs in a thread while this one counts its own turns: a call that holds the GIL leaves it (almost)
    none while it runs, one that releases it leaves it hundreds."""
    span: list[float] = []

    def timed() -> None:
        span.append(time.perf_counter())
        call()
        span.append(time.perf_counter())

    worker = threading.Thread(target=timed)
    ticks: list[float] = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    start, end = span
    assert end - start > 0.03, "the call was too short to tell"
    inside = [t for t in ticks if start + 0.01 < t < end - 0.01]
    assert len(inside) > 100, (len(inside), end - start)


@pytest.mark.usefixtures("compiled")
def test_the_core_refuses_wrong_inputs_with_value_or_type_errors() -> None:
    robot = builtin("ur5")
    built, nq = kernel_of(robot, 1).core, robot.model.nq
    J = np.empty((3, 6, robot.dof))
    with pytest.raises(ValueError, match="shape"):
        built.frame_jacobians(np.zeros((3, nq + 1)), 1, "LOCAL", J)
    with pytest.raises(ValueError, match="out of range"):
        built.frame_jacobians(np.zeros((3, nq)), robot.model.nframes, "LOCAL", J)
    with pytest.raises(ValueError, match="reference"):
        built.frame_jacobians(np.zeros((3, nq)), 1, "world", J)
    with pytest.raises(ValueError, match="wrong shape"):
        built.frame_jacobians(np.zeros((4, nq)), 1, "LOCAL", J)
    with pytest.raises(TypeError):  # an output it would have to convert (so write into a copy) is refused
        built.frame_jacobians(np.zeros((3, nq)), 1, "LOCAL", np.empty((3, 6, robot.dof), dtype=np.float32))
    with pytest.raises(TypeError):
        built.frame_poses(np.zeros((3, nq)), [1], np.empty((3, 1, 4, 4)).transpose(0, 1, 3, 2))


@pytest.mark.usefixtures("compiled")
def test_a_mimic_model_survives_the_archive_whole() -> None:
    """Pinocchio 4.1 restores a mimic joint from saveToString without its extended sizes (a Data of it crashes:
    app/api/scheduling/parallel.py): the core rebuilds it, and its sizes are the Python model's."""
    model = builtin("panda").model
    built = core._core.Core(model.saveToString())
    assert (built.nq, built.nv, built.nv_extended, built.njoints) == (model.nq, model.nv, model.nvExtended, model.njoints)


def test_a_model_the_core_cannot_take_is_computed_by_the_numpy_path(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    class Refusing:
        class Core:
            def __init__(self, archive: str, max_idle: int) -> None:
                raise ValueError("the compiled core cannot take this model: joint 'x' disagrees with the model's tables")

    monkeypatch.setattr(core, "_core", Refusing)
    robot = hand_written()
    core.configure("auto", 1)
    with caplog.at_level(logging.WARNING, logger="kinserve"):
        assert core.kernel(robot, 1000) is None
    assert isinstance(robot.core_cache, core.Refused) and "cannot take" in robot.core_cache.reason
    assert "numpy path" in caplog.text
    Q = joint_values(robot, 50)
    fid = robot.frame_id("pad_b")
    with robot.data() as data:
        expected = frame_jacobians(robot.model, data, robot.configurations(Q), FrameQuery(fid)).J
    assert np.array_equal(queries.jacobians(robot, Q, FrameQuery(fid)).J, expected)


def test_a_core_that_disagrees_with_the_numpy_path_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    need_core()
    real = core._core.Core

    class Off:
        def __init__(self, archive: str, max_idle: int) -> None:
            self.inner = real(archive, max_idle)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

        def frame_poses(self, Q: np.ndarray, ids: list[int], out: np.ndarray, threads: int) -> None:
            self.inner.frame_poses(Q, ids, out, threads)
            out[..., 0, 3] += 1e-15  # one rounding off

    monkeypatch.setattr(core._core, "Core", Off)
    robot = hand_written()
    assert isinstance(core.core_of(robot), core.Refused)


def test_kinserve_core_numpy_selects_the_numpy_path_and_health_says_so(tmp_path: Path) -> None:
    """KINSERVE_CORE=numpy: /health reports "numpy", and no batch reaches a robot's compiled core (one that would
    fail is never called)."""

    class Exploding:
        def __getattr__(self, name: str) -> Any:
            raise AssertionError("the compiled core was used")

    with TestClient(create_app(Settings(data_dir=tmp_path / "data", core="numpy"))) as client:
        assert client.get("/health").json()["core"] == "numpy"
        client.app.state.registry.builtin("ur5").core_cache = Exploding()  # type: ignore[attr-defined]
        qs = joint_values(builtin("ur5"), 20).tolist()
        assert client.post("/robots/ur5/jacobian", json={"qs": qs}).status_code == 200
        assert client.post("/robots/ur5/fk", json={"qs": qs}).status_code == 200


@pytest.mark.usefixtures("compiled")
def test_health_reports_the_compiled_core_by_default(tmp_path: Path) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path / "data", core="auto"))) as client:
        assert client.get("/health").json()["core"] == "compiled"


def test_kernel_threads_never_oversubscribe_the_cores(monkeypatch: pytest.MonkeyPatch) -> None:
    """A worker's calls share its cores (cores // workers): a batch alone takes them all, each request computing
    beside it one fewer, at least one; KINSERVE_THREADS is taken as given."""
    monkeypatch.setattr("app.config.usable_cores", lambda: 8)
    assert kernel_threads(Settings(workers=1, compute_threads=2)) == 8
    assert kernel_threads(Settings(workers=2, compute_threads=2)) == 4
    assert kernel_threads(Settings(workers=16, compute_threads=4)) == 1  # at least one
    assert kernel_threads(Settings(workers=4, compute_threads=4, threads=3)) == 3  # KINSERVE_THREADS, as given
    robot = builtin("ur5")
    batch = 64 * core.MIN_PER_THREAD
    monkeypatch.setattr(core, "_policy", core.Policy("auto", 4, shared=True))
    seen: list[list[int]] = []

    def nested(depth: int, threads: list[int]) -> None:  # depth requests computing at once, each asking in turn
        kernel = core.kernel(robot, batch)
        assert kernel is not None
        threads.append(kernel.threads)
        if depth > 1:
            core.computing(lambda: nested(depth - 1, threads))

    for depth in (1, 2, 3, 4, 6):
        threads: list[int] = []
        core.computing(lambda: nested(depth, threads))  # noqa: B023
        seen.append(threads)
    assert seen == [[4], [4, 3], [4, 3, 2], [4, 3, 2, 1], [4, 3, 2, 1, 1, 1]]
    assert core.kernel(robot, core.MIN_PER_THREAD) is not None and core.kernel(robot, core.MIN_PER_THREAD).threads == 1  # type: ignore[union-attr]
    monkeypatch.setattr(core, "_policy", core.Policy("auto", 3, shared=False))  # KINSERVE_THREADS=3
    assert core.computing(lambda: core.computing(lambda: core.kernel(robot, batch))).threads == 3  # type: ignore[union-attr]
