"""IK batches in the compiled core (``Core.ik`` in src/core.cpp, :func:`app.kinematics.ik.solve_compiled`) against
the numpy path and an FK that is not Pinocchio's.

The core runs the numpy path's method target by target (the same starts, steps, limits, stopping tests and
restart schedule) with Eigen's and Pinocchio's arithmetic instead of numpy's, so the two agree to rounding: success
is compared target by target (at least 99.9 % alike over 1000 targets = FK of random joint values within the
limits), and every success of the core is checked by the textbook FK of app/reference. A target's answer depends
on nothing but the request and its own number, so any thread count or split of the batch gives it bit for bit.
Skipped where the extension is not built, unless KINSERVE_REQUIRE_CORE=1 (test_core.need_core).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yourdfpy

from app.kinematics import core, ik
from app.kinematics.queries import frame_poses
from app.kinematics.robot import Robot
from app.reference import chain as rc
from app.reference.urdf import chain_from_urdf_joints
from app.registry.urdf import build_urdf_robot

from ..api.test_ik_mimic_limits import COUPLED
from ..conftest import builtin, reference_chain, urdf_rows
from .conftest import need_core
from .test_core import HAND_WRITTEN
from .test_ik import MIMIC_CHAIN

TOL = 1e-6
SLACK = 1.05  # the textbook FK and Pinocchio's agree to ~1e-12; an answer's own error is at most TOL
URDFS = {"mimic_chain": (MIMIC_CHAIN, "tip"), "coupled": (COUPLED, "tip"), "branchy": (HAND_WRITTEN, "tip")}


@pytest.fixture(autouse=True)
def compiled() -> Iterator[None]:
    """The compiled core in use (one thread unless a test says otherwise); the process's policy put back after."""
    need_core()
    kept = core._policy
    core.configure("compiled", 1)
    yield
    core._policy = kept


def robot_and_fk(name: str, tmp_path: Path) -> tuple[Robot, Callable[[np.ndarray], np.ndarray]]:
    """A robot and the textbook FK of its tip frame (joint values (B, dof) → world poses (B, 4, 4))."""
    if name not in URDFS:
        robot, chain = builtin(name), reference_chain(name)
    else:
        text, tip = URDFS[name]
        robot = build_urdf_robot(text, tip_frame=tip)
        path = tmp_path / f"{name}.urdf"
        path.write_text(text)
        parsed = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
        chain = chain_from_urdf_joints(urdf_rows(parsed), robot.joint_names)
    return robot, lambda Q: np.stack([rc.forward_kinematics(chain, q)[robot.tip_frame] for q in Q])


def reachable(robot: Robot, n: int, seed: int, point: np.ndarray | None = None) -> np.ndarray:
    """World poses of the tip frame (moved to ``point``, its coordinates) at n joint values drawn uniformly within
    every limit (mimic joints' too)."""
    Q = ik.Limits.of(robot).random(np.random.default_rng(seed), np.zeros((n, robot.dof)))
    T = frame_poses(robot, Q, [robot.frame_id(robot.tip_frame)])[:, 0]
    if point is not None:
        T[:, :3, 3] += T[:, :3, :3] @ point
    return T


def problem_for(robot: Robot, targets: np.ndarray, **options: Any) -> ik.IKProblem:
    """The service's defaults (seed the middle of the limits, full pose, 1e-6 m and rad, 30 steps, 50 restarts)."""
    defaults: dict[str, Any] = {
        "frame_id": robot.frame_id(robot.tip_frame),
        "point": None,
        "targets": targets,
        "seeds": np.tile(ik.Limits.of(robot).middle(), (len(targets), 1)),
        "axes": np.ones(6, dtype=bool),
        "position_tolerance": TOL,
        "orientation_tolerance": TOL,
        "max_iterations": 30,
        "restarts": 50,
        "joint_limits": True,
        "random_seed": 0,
    }
    return ik.IKProblem(**{**defaults, **options})


def numpy_path(robot: Robot, problem: ik.IKProblem) -> ik.IKResult:
    core.configure("numpy", 1)
    try:
        return ik.solve(robot, problem)
    finally:
        core.configure("compiled", 1)


def compiled_path(robot: Robot, problem: ik.IKProblem, threads: int = 1) -> ik.IKResult:
    built = core.core_of(robot)
    assert not isinstance(built, core.Refused), built
    return ik.solve_compiled(robot, problem, core.Kernel(built, threads))


def assert_same(a: ik.IKResult, b: ik.IKResult, where: str) -> None:
    for name in ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{where}: {name}")
    assert a.reason == b.reason, where


@pytest.mark.parametrize("name", ["ur5", "panda", "puma560", "mimic_chain", "coupled", "branchy"])
def test_success_agrees_with_the_numpy_path_and_every_success_is_on_target(name: str, tmp_path: Path) -> None:
    """1000 reachable targets: the same success on ≥ 99.9 % of them (rounding may send a rare one elsewhere),
    mostly the same answers and counts, and every success of the core within the tolerance by the textbook FK,
    with every joint (mimic joints too) within its limits."""
    robot, fk = robot_and_fk(name, tmp_path)
    targets = reachable(robot, 1000, seed=sum(map(ord, name)))
    problem = problem_for(robot, targets)
    ours, reference = compiled_path(robot, problem), numpy_path(robot, problem)
    assert np.mean(ours.success == reference.success) >= 0.999, (name, np.flatnonzero(ours.success != reference.success))
    assert ours.success.mean() >= 0.99 and reference.success.mean() >= 0.99, name
    alike = np.all(np.abs(ours.Q - reference.Q) <= 1e-6, axis=1) & (ours.attempts == reference.attempts)
    assert alike.mean() >= 0.99, name  # the same attempt converged, to the same answer
    ok = ours.success
    reached = fk(ours.Q[ok])
    position = np.linalg.norm(reached[:, :3, 3] - targets[ok, :3, 3], axis=1)
    angle = np.linalg.norm(ik.log3(targets[ok, :3, :3] @ np.swapaxes(reached[:, :3, :3], 1, 2)), axis=1)
    assert position.max() <= TOL * SLACK and angle.max() <= TOL * SLACK, (name, position.max(), angle.max())
    assert ik.Limits.of(robot).within(ours.Q[ok]).all(), name
    assert (ours.position_error[ok] <= TOL).all() and (ours.orientation_error[ok] <= TOL).all()
    np.testing.assert_allclose(ours.poses[ok], reached, atol=1e-9)


OPTIONS = {
    "position only": {"axes": np.array([1, 1, 1, 0, 0, 0], dtype=bool)},
    "x, y, yaw": {"axes": np.array([1, 1, 0, 0, 0, 1], dtype=bool)},
    "tool point": {"point": np.array([0.0, 0.02, 0.15])},
    "no joint limits": {"joint_limits": False},
    "few steps": {"max_iterations": 4, "restarts": 20, "random_seed": 2**64 - 1},
    "no restarts": {"restarts": 0},
    "loose": {"position_tolerance": 1e-3, "orientation_tolerance": 1e-2},
}


@pytest.mark.parametrize("name", ["kinova", "planar3", "branchy"])
@pytest.mark.parametrize("option", list(OPTIONS))
def test_every_option_agrees_with_the_numpy_path(name: str, option: str, tmp_path: Path) -> None:
    """Axes, a tool point, no limits, restarts from seeded draws, tolerances; continuous and unbounded joints
    (kinova, planar3, branchy) answered in (−π, π]: the same success target by target, answers alike."""
    robot, _ = robot_and_fk(name, tmp_path)
    targets = reachable(robot, 200, seed=3, point=OPTIONS[option].get("point"))
    problem = problem_for(robot, targets, **OPTIONS[option])
    ours, reference = compiled_path(robot, problem), numpy_path(robot, problem)
    assert np.mean(ours.success == reference.success) >= 0.99, (name, option, np.flatnonzero(ours.success != reference.success))
    both = ours.success & reference.success
    alike = np.all(np.abs(ours.Q[both] - reference.Q[both]) <= 1e-5, axis=1)
    assert alike.mean() >= 0.95, (name, option, alike.mean())  # the same solution (a failure's best may differ)
    assert all((why is None) == ok for why, ok in zip(ours.reason, ours.success, strict=True))  # a failure says why
    assert np.all(np.abs(ours.Q[:, ik.Limits.of(robot).wrap]) <= np.pi)


@pytest.mark.parametrize(("name", "steps"), [("z1", 3), ("puma560", 3), ("kinova", 3), ("branchy", 1)])
def test_the_answer_is_the_same_whatever_the_threads_and_the_split(name: str, steps: int, tmp_path: Path) -> None:
    """1, 2 and 7 threads, the batch whole and cut into parts of two or more (each numbered as in the whole), and
    through solve() with KINSERVE_THREADS = 7: every array and reason bit for bit. Few steps per attempt, so the
    restarts from the table and the seeded draws decide many answers."""
    robot, _ = robot_and_fk(name, tmp_path)
    targets = reachable(robot, 120, seed=12)
    whole = problem_for(robot, targets, max_iterations=steps, restarts=30, random_seed=7)
    one = compiled_path(robot, whole, threads=1)
    assert one.attempts.max() > 1 + ik.NEAREST and (one.attempts > 1).sum() >= 10  # table starts and drawn ones
    for threads in (2, 7):
        assert_same(compiled_path(robot, whole, threads), one, f"{name}, {threads} threads")
    for cuts in ([0, 37, 39, 120], [0, 2, 60, 62, 120]):
        parts = [compiled_path(robot, ik.part(whole, lo, hi), threads=3) for lo, hi in zip(cuts, cuts[1:], strict=False)]
        assert_same(ik.IKResult.joined(parts), one, f"{name}, parts {cuts}")
    core.configure("compiled", 7)
    assert core.kernel(robot, len(targets), ik.TARGETS_PER_THREAD).threads == 7  # type: ignore[union-attr]
    assert_same(ik.solve(robot, whole), one, f"{name}, solve() on 7 threads")


def test_the_same_request_gets_the_same_answer_and_another_seed_another(tmp_path: Path) -> None:
    robot = builtin("panda")
    problem = problem_for(robot, reachable(robot, 40, seed=13), max_iterations=4, restarts=20, random_seed=42)
    first = compiled_path(robot, problem)
    assert first.attempts.max() > 1 + ik.NEAREST
    assert_same(compiled_path(robot, problem), first, "again")
    other = compiled_path(robot, replace(problem, random_seed=43))
    assert not np.array_equal(other.Q, first.Q)


def test_restart_draws_of_the_core_are_the_numpy_ones() -> None:
    """The core draws restarts itself: its uniforms are ik.uniforms bit for bit, up to the largest seed."""
    rng = np.random.default_rng(0)
    targets, attempts = rng.integers(0, 10**6, 500), rng.integers(2, 10**4, 500)
    for seed in (0, 3, 2**63 - 1, 2**64 - 1):
        np.testing.assert_array_equal(core._core.uniforms(seed, targets, attempts, 9), ik.uniforms(seed, targets, attempts, 9))


def test_what_the_compiled_core_does_not_solve_stays_on_the_numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """A single target, collision-aware IK (``accept``) and KINSERVE_CORE=numpy are solved by the numpy loop;
    a batch of two or more without ``accept`` by the core."""
    calls: list[int] = []
    real = ik.solve_compiled

    def counted(robot: Robot, problem: ik.IKProblem, kernel: core.Kernel) -> ik.IKResult:
        calls.append(len(problem.targets))
        return real(robot, problem, kernel)

    monkeypatch.setattr(ik, "solve_compiled", counted)
    robot = builtin("ur5")
    targets = reachable(robot, 3, seed=1)
    ik.solve(robot, problem_for(robot, targets[:1]))
    ik.solve(robot, problem_for(robot, targets, accept=lambda Q: np.ones(len(Q), dtype=bool)))
    core.configure("numpy", 1)
    ik.solve(robot, problem_for(robot, targets))
    assert calls == []
    core.configure("auto", 1)
    assert ik.solve(robot, problem_for(robot, targets)).success.all()
    assert calls == [3]


def test_the_core_refuses_wrong_ik_inputs_with_value_errors() -> None:
    robot = builtin("ur5")
    built = core.core_of(robot)
    B, n = 2, robot.dof
    problem = problem_for(robot, reachable(robot, B, seed=2))
    options = ik._core_options(robot, problem, ik.Limits.of(robot))

    def call(**changed: Any) -> None:
        arrays: dict[str, Any] = {
            "targets": problem.targets,
            "starts": np.zeros((B, 1 + ik.NEAREST, n)),
            "ranges": np.zeros((B, 2, n)),
            "numbers": np.arange(B),
            "which": np.arange(B),
            "restarts": 0,
            "q": np.zeros((B, n)),
            "p": np.zeros((B, 3)),
            "R": np.zeros((B, 3, 3)),
            "e": np.zeros((B, 6)),
            "score": np.zeros(B),
            "success": np.zeros(B, dtype=bool),
            "counts": np.zeros((B, 3), dtype=np.int64),
        }
        built.ik(changed.pop("options", options), **{**arrays, **changed})

    call()
    with pytest.raises(ValueError, match="which"):
        call(which=np.array([0, 0]))
    with pytest.raises(ValueError, match="starts"):
        call(starts=np.zeros((B, 1, n)))
    with pytest.raises(ValueError, match="counts"):
        call(counts=np.zeros((B, 2), dtype=np.int64))
    with pytest.raises(TypeError):  # an output it would have to convert (so write into a copy) is refused
        call(success=np.zeros(B))
    bad = ik._core_options(robot, problem, ik.Limits.of(robot))
    bad.lower = np.zeros(n + 1)
    with pytest.raises(ValueError, match="IK options"):
        call(options=bad)
    bad = ik._core_options(robot, problem, ik.Limits.of(robot))
    bad.axes = [False] * 6
    with pytest.raises(ValueError, match="axes"):
        call(options=bad)
