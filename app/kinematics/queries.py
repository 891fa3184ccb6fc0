"""Batched queries: arrays of joint values in, typed results out (batch axis first).

``Q`` is (B, dof) joint values (the public form: angles, metres); every
function converts once to Pinocchio configurations, borrows one ``pin.Data``
from the robot's pool and loops over the adapter in :mod:`.jacobians`, whose
every output comes from the configuration it was given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidInput
from . import conditioning as cond
from .jacobians import FrameQuery, analytical, frame_jacobian_dot, frame_jacobians, jacobian_partials, to_point_frame
from .jacobians import frame_poses as frame_poses_at
from .motion import InverseVelocity, generalized_gravity, joint_rates_from_twist, transmitted_wrenches
from .robot import Robot

OVERFLOW = (
    "the result is not finite: the inputs are so large that the computation overflowed; use magnitudes in a physical range"
)


def ensure_finite(*arrays: np.ndarray | None) -> None:
    """422 when a computed array overflowed (finite but huge inputs), before anything is built on it (an SVD of
    an infinite matrix does not converge; JSON has no Infinity, and NaN helps nobody)."""
    for array in arrays:
        if array is not None and not np.isfinite(array).all():
            raise InvalidInput(OVERFLOW)


def frame_poses(robot: Robot, Q: np.ndarray, frame_ids: list[int]) -> np.ndarray:
    """World poses (B, F, 4, 4) of the given frames."""
    out = np.empty((Q.shape[0], len(frame_ids), 4, 4))
    with robot.data() as data:
        for b, q in enumerate(robot.configurations(Q)):
            out[b] = frame_poses_at(robot.model, data, q, frame_ids)
    ensure_finite(out)
    return out


@dataclass(frozen=True)
class JacobianBatch:
    J: np.ndarray  # (B, 6, dof)
    poses: np.ndarray | None  # (B, 4, 4), when asked for
    dJ: np.ndarray | None = None  # (B, 6, dof), with joint rates
    angles: np.ndarray | None = None  # (B, 3), analytical


def jacobians(
    robot: Robot,
    Q: np.ndarray,
    query: FrameQuery,
    V: np.ndarray | None = None,
    orientation: str | None = None,
    poses: bool = False,
) -> JacobianBatch:
    """J (and dJ/dt when joint rates ``V`` (B, dof) are given) for every configuration; X_WP with ``poses``.

    With ``orientation`` the analytical Jacobian for those angles replaces the
    angular rows (:func:`app.kinematics.jacobians.analytical`).
    """
    model, Q_pin = robot.model, robot.configurations(Q)
    with robot.data() as data:
        if V is None:
            res = frame_jacobians(model, data, Q_pin, query, poses=poses or orientation is not None)
            ensure_finite(res.J, res.X_WP)
            if orientation is None:
                return JacobianBatch(res.J, res.X_WP if poses else None)
            assert res.X_WP is not None
            motions: list[tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray, np.ndarray | None]]
            motions = [(res.J[b], None, res.X_WP[b], res.W[b], None) for b in range(len(Q_pin))]
        else:
            motions = []
            for q, v in zip(Q_pin, V, strict=True):
                m = frame_jacobian_dot(model, data, q, v, query)
                motions.append((m.J, m.dJ, m.X_WP, m.W, m.dW))
    J = np.array([m[0] for m in motions]).reshape(len(motions), 6, robot.dof)
    dJ = None if V is None else np.array([m[1] for m in motions]).reshape(J.shape)
    X = np.array([m[2] for m in motions]).reshape(len(motions), 4, 4)
    ensure_finite(J, dJ, X)
    angles = None
    if orientation is not None:
        angles = np.empty((len(motions), 3))
        for b, (J_b, dJ_b, X_b, W_b, dW_b) in enumerate(motions):
            J[b], angles[b], dJ_A = analytical(J_b, X_b[:3, :3], orientation, W_b, b, dJ_b, dW_b, None if V is None else V[b])
            if dJ is not None and dJ_A is not None:
                dJ[b] = dJ_A
    return JacobianBatch(J, X if poses else None, dJ, angles)


def inverse_velocities(
    robot: Robot,
    Q: np.ndarray,
    query: FrameQuery,
    twists: np.ndarray,
    method: str,
    damping: float,
    axes: np.ndarray | None,
    qdot_null: np.ndarray | None,
) -> list[InverseVelocity]:
    J = jacobians(robot, Q, query).J
    return [joint_rates_from_twist(J[b], twists[b], method, damping, axes, qdot_null) for b in range(len(J))]


@dataclass(frozen=True)
class TorqueBatch:
    tau: np.ndarray  # (B, dof)
    joint_wrenches: np.ndarray | None = None  # (B, dof, 6)


def torques(
    robot: Robot, Q: np.ndarray, query: FrameQuery, wrenches: np.ndarray, gravity: bool, joint_wrenches: bool
) -> TorqueBatch:
    """τ = Jᵀ·F (+ g(q)) for the wrench F the end effector applies to its environment."""
    if gravity and not robot.has_inertia:
        raise InvalidInput(
            f"robot {robot.name!r} has no inertial data (every link has zero mass), so gravity torques are undefined; "
            "send gravity: false"
        )
    model, Q_pin = robot.model, robot.configurations(Q)
    B = Q.shape[0]
    with robot.data() as data:
        res = frame_jacobians(model, data, Q_pin, query, poses=joint_wrenches)
        ensure_finite(res.J, res.X_WP)
        tau = np.einsum("bij,bi->bj", res.J, wrenches)
        if gravity:
            for b, q in enumerate(Q_pin):
                tau[b] += generalized_gravity(model, data, q)
        if not joint_wrenches:
            return TorqueBatch(tau)
        assert res.X_WP is not None
        frame = model.frames[query.frame_id]
        X_JP = frame.placement if query.point is None else frame.placement * pin.SE3(np.eye(3), np.asarray(query.point, dtype=float))
        out = np.empty((B, robot.dof, 6))
        for b, q in enumerate(Q_pin):
            R_WA = None if res.R_WA is None else res.R_WA[b]
            wrench_P = to_point_frame(query.reference, res.X_WP[b], R_WA) @ wrenches[b]
            out[b] = transmitted_wrenches(model, data, q, robot.joints, frame.parentJoint, X_JP, wrench_P, gravity)
    return TorqueBatch(tau, out)


def conditionings(
    robot: Robot,
    Q: np.ndarray,
    query: FrameQuery,
    rows: np.ndarray,
    tolerance: float | None,
    singular_threshold: float,
    gradient: bool,
) -> cond.Conditioning:
    """Conditioning of the selected rows of J at every configuration (batch axis first)."""
    model, Q_pin = robot.model, robot.configurations(Q)
    B, n = Q.shape[0], robot.dof
    with robot.data() as data:
        J = frame_jacobians(model, data, Q_pin, query).J
        ensure_finite(J)
        dJ = None
        if gradient:
            dJ = np.empty((B, n, rows.size, n))
            for b, q in enumerate(Q_pin):
                dJ[b] = jacobian_partials(model, data, q, query)[:, rows, :]
            ensure_finite(dJ)
    return cond.conditioning(J[:, rows], dJ, tolerance, singular_threshold)
