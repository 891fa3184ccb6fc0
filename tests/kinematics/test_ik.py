"""The IK solver's pieces against independent sources: Pinocchio's log3/Jlog3, finite differences, linear algebra."""

from __future__ import annotations

import sys
import threading
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from app.kinematics import ik, jacobians
from app.kinematics.queries import frame_poses
from app.kinematics.robot import Robot
from app.reference.chain import forward_kinematics
from app.registry.registry import Registry

from ..conftest import MIMIC_CHAIN, builtin, random_q, sample_frames, urdf_reference
from ..test_ik_processes import assert_same


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 0.3, 2.0, 3.0, np.pi - 1e-3, np.pi - 1e-7, np.pi])
def test_log3_and_jlog3_match_pinocchio(angle: float) -> None:
    rng = np.random.default_rng(int(angle * 1e6) % 1000)
    for _ in range(5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = pin.exp3(axis * angle)
        w = ik.log3(R[None])[0]
        np.testing.assert_allclose(pin.exp3(w), R, atol=1e-12)  # at π the axis sign is free: compare rotations
        assert np.linalg.norm(w) == pytest.approx(angle, abs=1e-9)
        if angle < np.pi - 1e-6:
            np.testing.assert_allclose(w, pin.log3(R), atol=1e-9)
            np.testing.assert_allclose(ik.jlog3(w[None])[0], pin.Jlog3(R), atol=1e-7 * (1 + angle))


def test_task_jacobian_is_the_derivative_of_the_pose_error() -> None:
    """d e/dq = −A, with e = [p_T − p; log3(R_T·Rᵀ)] and A = [J_v; Jlog3·J_ω] (central differences)."""
    robot = builtin("ur5")
    rng = np.random.default_rng(0)
    q = random_q(robot, rng)
    target = np.eye(4)
    target[:3, :3] = pin.exp3(np.array([0.4, -2.0, 1.1]))  # 2.3 rad away: Jlog3 far from I
    target[:3, 3] = [0.3, 0.2, 0.5]
    problem = ik.IKProblem(robot.frame_id(robot.tip_frame), np.array([0, 0.05, 0.1]), target[None], q[None], np.ones(6, bool), 1e-6, 1e-6, 10, 0, True, 0)
    evaluate = ik._Evaluator(robot, problem)
    _, _, _, A = evaluate(q[None], np.zeros(1, dtype=int))
    h = 1e-6
    numeric = np.empty((6, robot.dof))
    for k in range(robot.dof):
        dq = np.zeros(robot.dof)
        dq[k] = h
        numeric[:, k] = (evaluate(q[None] + dq, np.zeros(1, dtype=int))[2][0] - evaluate(q[None] - dq, np.zeros(1, dtype=int))[2][0]) / (2 * h)
    np.testing.assert_allclose(-A[0], numeric, atol=1e-7)


def test_dls_step_is_the_damped_normal_equation() -> None:
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 6, 7)) * 0.3
    e = rng.normal(size=(4, 6)) * 0.1
    dq = ik.dls_steps(A, e)
    for b in range(4):
        lam = ik.DAMPING * e[b] @ e[b] + ik.LAMBDA_MIN
        expected = np.linalg.solve(A[b].T @ A[b] + lam * np.eye(7), A[b].T @ e[b])
        scale = min(1.0, ik.MAX_STEP / np.abs(expected).max())
        np.testing.assert_allclose(dq[b], expected * scale, atol=1e-12)


def test_limits_turn_clamp_and_wrap() -> None:
    limits = ik.Limits(
        lower=np.array([-2 * np.pi, -1.0, -np.inf, -0.5]),
        upper=np.array([2 * np.pi, 1.0, np.inf, 0.5]),
        angular=np.array([True, True, True, False]),
        wrap=np.array([False, False, True, False]),
        full_turn=np.array([True, False, True, False]),
    )
    Q = np.array([[7.0, 1.5, 10.0, 0.7], [-7.0, -4.0, -10.0, -0.7]])
    P = limits.project(Q)
    np.testing.assert_allclose(P, [[7.0 - 2 * np.pi, 1.0, 10.0, 0.5], [-7.0 + 2 * np.pi, -1.0, -10.0, -0.5]])
    assert limits.within(P).all() and not limits.within(Q).any()
    W = limits.wrapped(np.array([[0.0, 0.0, np.pi, 0.0], [0.0, 0.0, -np.pi, 0.0], [0, 0, 3 * np.pi + 0.1, 0]]))
    np.testing.assert_allclose(W[:, 2], [np.pi, np.pi, -np.pi + 0.1])
    draws = limits.random(np.random.default_rng(0), np.zeros((1000, 4)))
    assert limits.within(draws).all() and np.abs(draws[:, 2]).max() <= np.pi


# ----------------------------------------------------------------------------- the batch adapter of the inner loop
def mimic_chain(tmp_path: Path) -> Robot:
    _, robot, _ = Registry(tmp_path).load_urdf(MIMIC_CHAIN, tip_frame="tip")
    return robot


def check_against_adapter(robot: Robot, frames: list[str], serial: bool | None, monkeypatch: pytest.MonkeyPatch) -> None:
    """point_frame_jacobians = frame_jacobians (world reference, the point, poses) at 5 random configurations, and
    its linear rows = central differences of its position; ``serial`` False forces the computeFrameJacobian path."""
    if serial is False:
        monkeypatch.setattr(jacobians, "_supported_by_every_joint", lambda model, frame_id: False)
    rng = np.random.default_rng(11)
    values = np.stack([random_q(robot, rng) for _ in range(5)])
    Q = robot.configurations(values)
    for frame in frames:
        fid = robot.frame_id(frame)
        for point in (None, np.array([0.05, -0.1, 0.2])):
            with robot.data() as data:
                J, p, R = jacobians.point_frame_jacobians(robot.model, data, Q, jacobians.PointFrame.of(robot.model, fid, point))
                expected = jacobians.frame_jacobians(robot.model, data, Q, jacobians.FrameQuery(fid, "world", None, point), poses=True)
            assert expected.X_WP is not None
            np.testing.assert_allclose(J, expected.J, atol=1e-12)
            np.testing.assert_allclose(p, expected.X_WP[:, :3, 3], atol=1e-12)
            np.testing.assert_allclose(R, expected.X_WP[:, :3, :3], atol=1e-12)
            h = 1e-6
            for k in range(robot.dof):
                step = np.zeros(robot.dof)
                step[k] = h
                with robot.data() as data:
                    where = jacobians.PointFrame.of(robot.model, fid, point)
                    _, p_plus, _ = jacobians.point_frame_jacobians(robot.model, data, robot.configurations(values + step), where)
                    _, p_minus, _ = jacobians.point_frame_jacobians(robot.model, data, robot.configurations(values - step), where)
                np.testing.assert_allclose(J[:, :3, k], (p_plus - p_minus) / (2 * h), atol=1e-7)


@pytest.mark.parametrize("name", ["ur5", "panda", "puma560", "baxter", "planar2"])
@pytest.mark.parametrize("serial", [None, False], ids=["chosen", "computeFrameJacobian"])
def test_point_frame_jacobians_match_the_adapter_and_differences(name: str, serial: bool | None, monkeypatch: pytest.MonkeyPatch) -> None:
    robot = builtin(name)
    check_against_adapter(robot, sample_frames(robot, 3), serial, monkeypatch)


@pytest.mark.parametrize("serial", [None, False], ids=["chosen", "computeFrameJacobian"])
def test_point_frame_jacobians_on_a_mimic_chain(tmp_path: Path, serial: bool | None, monkeypatch: pytest.MonkeyPatch) -> None:
    robot = mimic_chain(tmp_path)
    assert robot.dof == 2
    check_against_adapter(robot, ["tip", "l2"], serial, monkeypatch)


def test_ik_on_a_mimic_chain_reaches_what_the_reference_chain_reaches(tmp_path: Path) -> None:
    """A reachable position of the coupled chain (FK of random joint values within every joint's limits: j3 =
    2·j2 + 0.1 ∈ [−3, 3] holds j2 in [−1.55, 1.45]) is found, with j3 within its limits too; the answer's tip
    position, from the textbook chain built from the URDF by yourdfpy, is the target's."""
    robot = mimic_chain(tmp_path)
    chain = urdf_reference(MIMIC_CHAIN, robot.joint_names)
    rng = np.random.default_rng(4)
    values = np.stack([random_q(robot, rng) for _ in range(20)])
    values[:, 1] = rng.uniform(-1.55, 1.45, 20)
    T = np.stack([forward_kinematics(chain, q)["tip"] for q in values])
    fid = robot.frame_id("tip")
    problem = ik.IKProblem(fid, None, T, np.zeros((20, 2)), np.array([1, 1, 1, 0, 0, 0], bool), 1e-6, 1e-6, 30, 50, True, 0)
    res = ik.solve(robot, problem)
    assert res.success.all()
    assert np.all(np.abs(res.Q[:, 0]) <= 3) and np.all(np.abs(2 * res.Q[:, 1] + 0.1) <= 3)
    reached = np.stack([forward_kinematics(chain, q)["tip"] for q in res.Q])
    np.testing.assert_allclose(reached[:, :3, 3], T[:, :3, 3], atol=1.01e-6)


# ----------------------------------------------------------------------------- where restarts start
def brute_force_nearest(table: ik.SeedTable, target: np.ndarray, point: np.ndarray | None, axes: np.ndarray) -> np.ndarray:
    """The documented ranking written out: ‖Δp‖² over the selected axes + (0.3·2·sin(θ/2))², θ from log3."""
    p = table.p if point is None else table.p + table.R @ point
    d2 = (((p - target[:3, 3]) * axes[:3]) ** 2).sum(axis=1)
    if axes[3:].any():
        angle = np.linalg.norm(ik.log3(target[:3, :3][None] @ np.swapaxes(table.R, 1, 2)), axis=1)
        d2 += (ik.ANGLE_LENGTH * 2 * np.sin(angle / 2)) ** 2
    return np.argsort(d2, kind="stable")[: ik.NEAREST]


@pytest.mark.parametrize(
    "axes", [[1, 1, 1, 1, 1, 1], [1, 1, 1, 0, 0, 0], [1, 1, 0, 0, 0, 1]], ids=["pose", "position", "planar"]
)
@pytest.mark.parametrize("point", [None, [0.0, 0.05, 0.1]], ids=["frame", "point"])
def test_seed_table_ranks_entries_by_the_documented_distance(axes: list[int], point: list[float] | None) -> None:
    robot = builtin("panda")
    fid = robot.frame_id(robot.tip_frame)
    table = ik.SeedTable.of(robot, fid)
    mask, offset = np.array(axes, dtype=bool), None if point is None else np.array(point)
    rng = np.random.default_rng(8)
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(40)]), [fid])[:, 0]
    found = table.nearest(targets, offset, mask, ik.NEAREST)
    for target, row in zip(targets, found, strict=True):
        np.testing.assert_array_equal(row, brute_force_nearest(table, target, offset, mask))


def test_seed_table_is_fixed_within_the_limits_and_its_poses_are_fk() -> None:
    robot = builtin("z1")
    fid = robot.frame_id(robot.tip_frame)
    table = ik.SeedTable.of(robot, fid)
    ik._TABLES.pop(robot)
    again = ik.SeedTable.of(robot, fid)
    assert again is not table
    np.testing.assert_array_equal(again.Q, table.Q)  # the same generator in every process: replicas agree
    assert table.Q.shape == (ik.TABLE_SIZE, robot.dof) and ik.Limits.of(robot).within(table.Q).all()
    poses = frame_poses(robot, table.Q[:50], [fid])[:, 0]
    np.testing.assert_allclose(table.p[:50], poses[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(table.R[:50], poses[:, :3, :3], atol=1e-12)


def test_restarts_start_at_the_nearest_entries_then_at_seeded_draws() -> None:
    robot = builtin("ur5")
    fid = robot.frame_id(robot.tip_frame)
    limits = ik.Limits.of(robot)
    rng = np.random.default_rng(9)
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(3)]), [fid])[:, 0]

    def problem(seed: int) -> ik.IKProblem:
        return ik.IKProblem(fid, None, targets, np.tile(limits.middle(), (3, 1)), np.ones(6, bool), 1e-6, 1e-6, 30, 50, True, seed)

    table = ik.SeedTable.of(robot, fid)
    who, numbers = np.array([0, 0, 0, 0, 0, 2, 2]), np.array([2, 3, 4, 5, 6, 2, 7])
    starts = ik._Starts(robot, problem(5), limits)(who, numbers)
    for row, (b, n) in enumerate(zip(who, numbers, strict=True)):
        if n - 2 < ik.NEAREST:
            np.testing.assert_array_equal(starts[row], table.Q[brute_force_nearest(table, targets[b], None, np.ones(6, bool))[n - 2]])
    assert limits.within(starts).all()
    np.testing.assert_array_equal(starts, ik._Starts(robot, problem(5), limits)(who, numbers))  # the same request, the same starts
    other = ik._Starts(robot, problem(6), limits)(who, numbers)
    random_rows = numbers - 2 >= ik.NEAREST
    np.testing.assert_array_equal(other[~random_rows], starts[~random_rows])  # the table does not depend on random_seed
    assert not np.allclose(other[random_rows], starts[random_rows])  # the later draws do


@pytest.mark.parametrize("name", ["z1", "puma560", "kinova"])
def test_a_target_gets_the_same_answer_in_any_batch(name: str) -> None:
    """A target's starts and restart schedule depend only on (random_seed, its number, its attempts): the batch
    solved whole or in parts of two or more (numbered by first_target) gives every target the same answer, bit
    for bit (a part of one target runs its first attempt in scalar code, equal to rounding)."""
    robot = builtin(name)
    fid = robot.frame_id(robot.tip_frame)
    limits = ik.Limits.of(robot)
    rng = np.random.default_rng(12)
    T = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(60)]), [fid])[:, 0]
    whole = ik.IKProblem(fid, None, T, np.tile(limits.middle(), (60, 1)), np.ones(6, bool), 1e-6, 1e-6, 30, 50, True, 7)
    res = ik.solve(robot, whole)
    assert (res.attempts > 1).sum() >= 3 and res.attempts.max() > 1 + ik.NEAREST  # restarts, table and drawn ones
    for lo, hi in [(0, 17), (17, 19), (19, 60)]:
        part = ik.solve(robot, replace(whole, targets=T[lo:hi], seeds=whole.seeds[lo:hi], first_target=lo))
        for name_ in ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses"):
            np.testing.assert_array_equal(getattr(part, name_), getattr(res, name_)[lo:hi], err_msg=name_)
        assert part.reason == res.reason[lo:hi]


def test_uniforms_are_a_function_of_seed_target_attempt_and_joint() -> None:
    u = ik.uniforms(3, np.array([0, 0, 1, 5]), np.array([5, 6, 5, 5]), 7)
    assert u.shape == (4, 7) and (u >= 0).all() and (u < 1).all()
    np.testing.assert_array_equal(u[2], ik.uniforms(3, np.array([1]), np.array([5]), 7)[0])
    assert len(np.unique(u)) == u.size  # every row and joint differs
    assert not np.array_equal(u, ik.uniforms(4, np.array([0, 0, 1, 5]), np.array([5, 6, 5, 5]), 7))
    big = ik.uniforms(2**63 - 1, np.arange(20000) % 100, np.arange(20000) // 100 + 2, 6)  # the largest random_seed
    assert abs(big.mean() - 0.5) < 0.01 and abs(big.var() - 1 / 12) < 0.005
    assert np.histogram(big, bins=10, range=(0, 1))[0].min() > 0.09 * big.size


@pytest.mark.parametrize("name", ["ur5", "panda", "baxter", "rrp", "stanford", "kinova", "planar2"])
def test_reach_bounds_every_configuration(name: str) -> None:
    """reach(): no sampled configuration puts the tool point farther than R from o, and R is not vacuous."""
    robot = builtin(name)
    fid = robot.frame_id(robot.tip_frame)
    point = np.array([0.02, -0.03, 0.05])
    origin, radius = ik.reach(robot, fid, point)
    rng = np.random.default_rng(2)
    Q = ik.Limits.of(robot).random(rng, np.zeros((2000, robot.dof)))
    with robot.data() as data:
        _, p, _ = jacobians.point_frame_jacobians(robot.model, data, robot.configurations(Q), jacobians.PointFrame.of(robot.model, fid, point))
    distance = np.linalg.norm(p - origin, axis=1)
    assert np.isfinite(radius) and distance.max() <= radius + 1e-12
    assert distance.max() >= 0.5 * radius


def test_a_target_beyond_reach_says_so_whatever_the_restarts() -> None:
    robot = builtin("ur5")
    fid = robot.frame_id(robot.tip_frame)
    origin, radius = ik.reach(robot, fid, None)
    T = np.eye(4)
    T[:3, 3] = origin + [radius + 0.5, 0, 0]
    for restarts in (0, 50):
        problem = ik.IKProblem(fid, None, T[None], ik.Limits.of(robot).middle()[None], np.array([1, 1, 1, 0, 0, 0], bool), 1e-6, 1e-6, 30, restarts, True, 0)
        res = ik.solve(robot, problem)
        assert not res.success[0] and res.position_error[0] >= 0.5
        assert res.reason[0] is not None and res.reason[0].startswith("target out of reach: it is"), res.reason[0]


# ----------------------------------------------------------------------------- a target's answer, whatever the batch
def some_axes_problem(name: str, axes: list[bool], n: int = 200) -> tuple[Robot, ik.IKProblem]:
    """``n`` targets of the tip of built-in ``name`` (a third out of reach), from random seeds, on ``axes``."""
    robot = builtin(name)
    rng = np.random.default_rng(1)
    fid = robot.frame_id(robot.tip_frame)
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(n)]), [fid])[:, 0]
    targets[::3, :3, 3] += 0.5  # a third out of reach: they take every restart
    seeds = np.stack([random_q(robot, rng) for _ in range(n)])
    return robot, ik.IKProblem(fid, None, targets, seeds, np.array(axes), 1e-6, 1e-6, 20, 4, True, 7)


@pytest.mark.parametrize("name", ["ur5", "solo12", "rrp"])
@pytest.mark.parametrize("axes", [[True, True, True, False, False, True], [True, True, True, False, False, False], [False, True, True, True, True, True]])
def test_ik_with_some_axes_answers_a_target_the_same_in_any_batch(name: str, axes: list[bool]) -> None:
    """With `axes` selecting some rows, `J[:, rows]` and `e[:, rows]` laid out with a row stride of the batch size
    would make the batched matmuls of the damped least-squares step round differently by layout (up to 7e-15 in q
    on UR5 for 4 of 200 targets), so the same request would answer differently with KINSERVE_IK_PROCESSES=0 and 1,
    and on one server by load (a batch is shared only while a core is idle). The contract: a target's answer
    depends on nothing but random_seed, its number and its attempts (bit for bit)."""
    robot, problem = some_axes_problem(name, axes)
    whole = ik.solve(robot, problem)
    split = ik.IKResult.joined([ik.solve(robot, ik.part(problem, lo, hi)) for lo, hi in ((0, 67), (67, 131), (131, 200))])
    assert_same(split, whole)


def test_a_single_targets_first_attempt_stops_where_the_batch_loop_stops() -> None:
    """A single target's first attempt runs in scalar code (`_scalar_attempt`), documented as "the same steps as
    the batch loop": it measures stalling against the last score that gained PROGRESS, as the batch loop does (not
    against the lowest score so far, which on z1 stopped first attempts after 8/11/13/9 steps alone and 10/14/29/11
    in a batch, q up to 0.93 rad apart). Otherwise `targets: [T]` and `targets: [T, U]` answer T with different
    iterations, errors and reasons, against the IK docs ("it gets the same answer whatever else the batch holds").
    The steps must be the batch loop's (q equal up to rounding)."""
    robot = builtin("z1")
    fid = robot.frame_id(robot.tip_frame)
    rng = np.random.default_rng(3)
    n = 120
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(n)]), [fid])[:, 0]
    targets[::4, :3, 3] += 0.3  # a quarter out of reach: their first attempts stall
    seeds = np.tile(ik.Limits.of(robot).middle(), (n, 1))
    ones = np.ones(6, dtype=bool)
    pairs = ik.solve(robot, ik.IKProblem(fid, None, np.repeat(targets, 2, axis=0), np.repeat(seeds, 2, axis=0), ones, 1e-6, 1e-6, 30, 0, True, 9))
    for k in range(n):
        alone = ik.first_attempt(robot, ik.IKProblem(fid, None, targets[k : k + 1], seeds[k : k + 1], ones, 1e-6, 1e-6, 30, 0, True, 9))
        assert (k, alone.steps, alone.success) == (k, pairs.iterations[2 * k], pairs.success[2 * k])
        np.testing.assert_allclose(alone.q, pairs.Q[2 * k], atol=1e-9, err_msg=f"target {k}")


# ----------------------------------------------------------------------------- seed tables under threads
@pytest.mark.slow  # 36 000 table lookups with the GIL switched every microsecond
def test_seed_tables_built_for_several_frames_at_once_never_raise(monkeypatch: pytest.MonkeyPatch) -> None:
    """`SeedTable.of` keeps TABLE_FRAMES tables per robot and evicts the oldest: two threads evicting at once from
    an unguarded dict would pick the same key, and the second raise KeyError (or RuntimeError: the dict changed
    while another thread iterated it), a 500 to an IK request with restarts while another solves the same robot for
    another frame (the compute pool runs two at once). Here 6 threads build tables of 12 frames (4 entries each, so
    the bookkeeping is most of the time; the GIL switched every microsecond), 36 000 calls, where an unguarded dict
    gives 1–7 errors in 18 000. Expected: none, and each table the same."""
    monkeypatch.setattr(ik, "TABLE_SIZE", 4)
    robot = builtin("ur5")
    frames = [robot.frame_id(f) for f in robot.frames[:12]]
    errors: Counter[str] = Counter()
    tables: dict[int, np.ndarray] = {}

    def work(k: int) -> None:
        for i in range(6000):
            frame = frames[(i * 7 + k) % len(frames)]
            try:
                table = ik.SeedTable.of(robot, frame)
            except Exception as exc:  # noqa: BLE001  what a request would have answered 500 for
                errors[type(exc).__name__] += 1
                continue
            first = tables.setdefault(frame, table.p)
            if not np.array_equal(first, table.p):
                errors["different table"] += 1

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors, dict(errors)
