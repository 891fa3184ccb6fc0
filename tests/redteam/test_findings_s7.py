"""Red-team findings, session 7 (main at 450e580): each test reproduces one defect found by probing the
session's changes (IK worker processes, the 66-robot catalog, the contract audit) as a hostile or careful client,
and asserts what shared/API.md asks for."""

from __future__ import annotations

import numpy as np
import pytest

from app.kinematics import ik
from app.kinematics.queries import frame_poses
from tests.conftest import builtin, random_q

RESULT_FIELDS = ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses")


def _problem(name: str, axes: list[bool], n: int = 200) -> tuple[object, ik.IKProblem]:
    robot = builtin(name)
    rng = np.random.default_rng(1)
    fid = robot.frame_id(robot.tip_frame)
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(n)]), [fid])[:, 0]
    targets[::3, :3, 3] += 0.5  # a third out of reach: they take every restart
    seeds = np.stack([random_q(robot, rng) for _ in range(n)])
    return robot, ik.IKProblem(fid, None, targets, seeds, np.array(axes), 1e-6, 1e-6, 20, 4, True, 7)


@pytest.mark.parametrize("name", ["ur5", "solo12", "rrp"])
@pytest.mark.parametrize("axes", [[True, True, True, False, False, True], [True, True, True, False, False, False], [False, True, True, True, True, True]])
def test_f1_ik_with_some_axes_answers_a_target_the_same_in_any_batch(name: str, axes: list[bool]) -> None:
    """F1: with `axes` selecting some rows, a target's answer depended on the batch it was solved in (up to 7e-15
    in q on UR5 for 4 of 200 targets): `J[:, rows]` and `e[:, rows]` are laid out with a row stride of the batch
    size, and the batched matmuls of the damped least-squares step round differently by layout. So the same
    request answered differently with KINSERVE_IK_PROCESSES=0 and 1, and on one server by load (a batch is
    shared only while a core is idle). The contract: a target's answer depends on nothing but random_seed, its
    number and its attempts (bit for bit)."""
    robot, problem = _problem(name, axes)
    whole = ik.solve(robot, problem)  # type: ignore[arg-type]
    split = ik.IKResult.joined([ik.solve(robot, ik.part(problem, lo, hi)) for lo, hi in ((0, 67), (67, 131), (131, 200))])  # type: ignore[arg-type]
    for field in RESULT_FIELDS:
        np.testing.assert_array_equal(getattr(split, field), getattr(whole, field), err_msg=field)
    assert split.reason == whole.reason
