"""The IK solver's pieces against independent sources: Pinocchio's log3/Jlog3, finite differences, linear algebra."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from app.kinematics import ik

from ..conftest import builtin, random_q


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
    _, _, A = evaluate(q[None], target[None])
    h = 1e-6
    numeric = np.empty((6, robot.dof))
    for k in range(robot.dof):
        dq = np.zeros(robot.dof)
        dq[k] = h
        numeric[:, k] = (evaluate(q[None] + dq, target[None])[1][0] - evaluate(q[None] - dq, target[None])[1][0]) / (2 * h)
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
