"""Batched queries: arrays of joint values in, preallocated arrays out.

``Q`` is (B, dof) joint values (the public form: angles, metres); every
function converts once to Pinocchio configurations and loops in C++-backed
calls only. Results keep the batch axis first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidInput
from . import conditioning as cond
from .jacobians import FrameKinematics, FrameQuery, analytical, to_point_frame, world_angular_rows
from .motion import InverseVelocity, generalized_gravity, joint_rates_from_twist, transmitted_wrenches
from .robot import Robot


def frame_poses(robot: Robot, Q: np.ndarray, frame_ids: list[int]) -> np.ndarray:
    """World poses (B, F, 4, 4) of the given frames."""
    model, data = robot.model, robot.data
    out = np.empty((Q.shape[0], len(frame_ids), 4, 4))
    for b, q in enumerate(robot.configurations(Q)):
        pin.forwardKinematics(model, data, q)
        for k, fid in enumerate(frame_ids):
            out[b, k] = pin.updateFramePlacement(model, data, fid).homogeneous
    return out


@dataclass
class JacobianBatch:
    J: np.ndarray  # (B, 6, dof)
    poses: np.ndarray | None  # (B, 4, 4), when asked for
    dJ: np.ndarray | None = None
    angles: np.ndarray | None = None


def jacobians(
    robot: Robot,
    Q: np.ndarray,
    query: FrameQuery,
    V: np.ndarray | None = None,
    orientation: str | None = None,
    poses: bool = False,
) -> JacobianBatch:
    """J (and dJ/dt when joint rates ``V`` are given) for every configuration; the poses X_WP with ``poses``.

    With ``orientation`` the analytical Jacobian for those angles replaces the
    angular rows (see :func:`app.kinematics.jacobians.analytical`).
    """
    fk = FrameKinematics(robot, query)
    B, n = Q.shape[0], robot.dof
    out = JacobianBatch(J=np.empty((B, 6, n)), poses=np.empty((B, 4, 4)) if poses else None)
    if V is not None:
        out.dJ = np.empty((B, 6, n))
    if V is None and orientation is None:
        fk.batch(robot.configurations(Q), out.J, out.poses)
        return out
    if orientation is not None:
        out.angles = np.empty((B, 3))
    for b, q in enumerate(robot.configurations(Q)):
        if V is None:
            J, dJ = fk.jacobian(q), None
        else:
            J, dJ = fk.jacobian_and_derivative(q, V[b])
        pose = fk.pose()
        if orientation is not None:
            w_rows = world_angular_rows(fk)
            dw_rows = None
            if V is not None:
                dw_rows = pin.getJointJacobianTimeVariation(robot.model, robot.data, fk.joint_id, pin.WORLD)[3:]
            try:
                J, phi, dJ = analytical(J, pose[:3, :3], orientation, w_rows, dJ, dw_rows, None if V is None else V[b])
            except InvalidInput as exc:
                prefix = f"qs[{b}]: " if B > 1 else ""
                raise InvalidInput(prefix + exc.message) from None
            out.angles[b] = phi  # type: ignore[index]
        out.J[b] = J
        if out.poses is not None:
            out.poses[b] = pose
        if out.dJ is not None and dJ is not None:
            out.dJ[b] = dJ
    return out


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
    fk = FrameKinematics(robot, query)
    return [
        joint_rates_from_twist(fk.jacobian(q), twists[b], method, damping, axes, qdot_null)
        for b, q in enumerate(robot.configurations(Q))
    ]


@dataclass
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
    fk = FrameKinematics(robot, query)
    B = Q.shape[0]
    out = TorqueBatch(tau=np.empty((B, robot.dof)))
    if joint_wrenches:
        out.joint_wrenches = np.empty((B, robot.dof, 6))
    for b, q in enumerate(robot.configurations(Q)):
        J = fk.jacobian(q)
        tau = J.T @ wrenches[b]
        if out.joint_wrenches is not None:
            wrench_P = to_point_frame(fk) @ wrenches[b]
            out.joint_wrenches[b] = transmitted_wrenches(robot, q, fk.joint_id, fk.X_JP, wrench_P, gravity)
        if gravity:
            tau = tau + generalized_gravity(robot, q)
        out.tau[b] = tau
    return out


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
    fk = FrameKinematics(robot, query)
    B, n = Q.shape[0], robot.dof
    Q_pin = robot.configurations(Q)
    J = np.empty((B, 6, n))
    fk.batch(Q_pin, J, None)
    dJ = None
    if gradient:
        dJ = np.empty((B, n, rows.size, n))
        for b, q in enumerate(Q_pin):
            dJ[b] = fk.partial_derivatives(q)[:, rows, :]
    return cond.conditioning(J[:, rows], dJ, tolerance, singular_threshold)
