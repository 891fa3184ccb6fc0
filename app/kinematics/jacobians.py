"""Frame Jacobians in every reference, their time derivatives, and poses.

Monogram names (Drake style): ``X_WP`` pose of point frame P in world W,
``J_P_W`` Jacobian of P's origin with world axes (Pinocchio
LOCAL_WORLD_ALIGNED), ``J_P_P`` with P's own axes (LOCAL), ``J_S`` the spatial
Jacobian (WORLD: linear rows are the velocity of the body point at the world
origin). Point frame P = ``frame`` displaced by ``point`` (frame coordinates),
with ``frame``'s axes. Rows are [vx, vy, vz, wx, wy, wz].

Time derivatives all start from Pinocchio's WORLD derivative, which is the
exact matrix derivative; the others follow by the product rule:
J_P_W = [[I, −[p]×], [0, I]]·J_S and J_P_A = blkdiag(R_WAᵀ)·J_P_W, so
J̇_P_A = blkdiag(R_WAᵀ)·(J̇_P_W − blkdiag([ω_A]×)·J_P_W).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidInput
from . import orientation
from .robot import Robot

PIN_REFERENCE = {"world": pin.LOCAL_WORLD_ALIGNED, "local": pin.LOCAL, "spatial": pin.WORLD}


@dataclass(frozen=True)
class FrameQuery:
    """Which Jacobian: of ``frame_id`` (+ ``point``), in ``reference``, optionally with the axes of another frame."""

    frame_id: int
    reference: str = "world"
    expressed_in_id: int | None = None
    point: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.reference not in PIN_REFERENCE:
            raise InvalidInput(f"reference must be one of world, local, spatial; got {self.reference!r}")
        if self.expressed_in_id is not None and self.reference != "world":
            raise InvalidInput(
                f"expressed_in re-expresses the world Jacobian (same point, other axes); it cannot be combined with reference {self.reference!r}"
            )


def _blkdiag(R: np.ndarray) -> np.ndarray:
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, 3:] = R
    return out


class FrameKinematics:
    """Jacobian terms of one query on one robot; each method takes one Pinocchio configuration."""

    def __init__(self, robot: Robot, query: FrameQuery) -> None:
        self.robot = robot
        self.query = query
        model = robot.model
        frame = model.frames[query.frame_id]
        self.joint_id = frame.parentJoint
        self.X_JP = frame.placement  # point frame in its joint's frame
        if query.point is not None:
            self.X_JP = self.X_JP * pin.SE3(np.eye(3), np.asarray(query.point, dtype=float))
        if query.expressed_in_id is not None:
            other = model.frames[query.expressed_in_id]
            self.joint_A, self.X_JA = other.parentJoint, other.placement
        self.rf = PIN_REFERENCE[query.reference]

    def batch(self, Q: np.ndarray, J_out: np.ndarray, T_out: np.ndarray | None) -> None:
        """J and X_WP for every Pinocchio configuration in ``Q`` (B, nq), written into (B, 6, dof) and (B, 4, 4)
        (poses skipped when ``T_out`` is None).

        A frame's own origin and axes (no point, no expressed_in) take Pinocchio's
        one-call ``computeFrameJacobian``; the loop does nothing else.
        """
        model, data = self.robot.model, self.robot.data
        if self.query.point is None and self.query.expressed_in_id is None:
            fid, rf, oMf = self.query.frame_id, self.rf, data.oMf
            J_rows = J_out[:, :, 0] if model.nv == 1 else J_out  # Pinocchio answers (6,) for one joint
            if T_out is None:
                for b, q in enumerate(Q):
                    J_rows[b] = pin.computeFrameJacobian(model, data, q, fid, rf)
                return
            for b, q in enumerate(Q):
                J_rows[b] = pin.computeFrameJacobian(model, data, q, fid, rf)
                T_out[b] = oMf[fid].homogeneous
            return
        for b, q in enumerate(Q):
            J_out[b] = self.jacobian(q)
            if T_out is not None:
                T_out[b] = self.pose()

    def pose(self) -> np.ndarray:
        """X_WP (4×4) from the data of the last computation."""
        return (self.robot.data.oMi[self.joint_id] * self.X_JP).homogeneous

    def R_WA(self) -> np.ndarray:
        """Rotation of the ``expressed_in`` frame A in the world, from the data of the last computation."""
        return (self.robot.data.oMi[self.joint_A] * self.X_JA).rotation

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J (6 × dof) at Pinocchio configuration ``q``, in the query's reference."""
        model, data = self.robot.model, self.robot.data
        pin.computeJointJacobians(model, data, q)
        return self._from_data()

    def _from_data(self) -> np.ndarray:
        model, data = self.robot.model, self.robot.data
        J = pin.getFrameJacobian(model, data, self.joint_id, self.X_JP, self.rf).reshape(6, model.nv)
        if self.query.expressed_in_id is not None:
            J = _blkdiag(self.R_WA().T) @ J
        return J

    def jacobian_and_derivative(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J, dJ/dt) at configuration ``q`` moving with joint rates ``v``."""
        model, data = self.robot.model, self.robot.data
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        J = self._from_data()
        dJ_S = pin.getJointJacobianTimeVariation(model, data, self.joint_id, pin.WORLD).reshape(1, 6, model.nv)
        return J, self._derivatives_from_spatial(dJ_S, v[None, :])[0]

    def partial_derivatives(self, q: np.ndarray) -> np.ndarray:
        """∂J/∂qₖ for every joint k, shape (dof, 6, dof), as dJ/dt at unit rate eₖ (exact; works with mimic joints)."""
        model, data = self.robot.model, self.robot.data
        n = model.nv
        E = np.eye(n)
        dJ_S = np.empty((n, 6, n))
        for k in range(n):
            pin.computeJointJacobiansTimeVariation(model, data, q, E[k])
            dJ_S[k] = pin.getJointJacobianTimeVariation(model, data, self.joint_id, pin.WORLD).reshape(6, n)
        return self._derivatives_from_spatial(dJ_S, E)

    def _derivatives_from_spatial(self, dJ_S: np.ndarray, V: np.ndarray) -> np.ndarray:
        """dJ/dt in the query's reference for K motions: Pinocchio's WORLD derivatives ``dJ_S`` (K, 6, n) at joint
        rates ``V`` (K, n), from the data of the last computation (any of the K: J and the poses do not depend on V).
        """
        if self.query.reference == "spatial":
            return dJ_S
        model, data = self.robot.model, self.robot.data
        J_S = pin.getJointJacobian(model, data, self.joint_id, pin.WORLD).reshape(6, model.nv)
        X_WP = data.oMi[self.joint_id] * self.X_JP
        p_x = pin.skew(X_WP.translation)
        J_P_W = J_S.copy()
        J_P_W[:3] -= p_x @ J_S[3:]
        p_dot = V @ J_P_W[:3].T  # (K, 3)
        dJ_P_W = dJ_S.copy()
        dJ_P_W[:, :3] -= p_x @ dJ_S[:, 3:] + _skews(p_dot) @ J_S[3:]
        if self.query.reference == "world" and self.query.expressed_in_id is None:
            return dJ_P_W
        if self.query.reference == "local":
            R, omega = X_WP.rotation, V @ J_S[3:].T
        else:
            R, omega = self.R_WA(), V @ _world_angular_rows(self.robot, self.joint_A).T
        W = _skews(omega)  # (K, 3, 3)
        out = np.empty_like(dJ_P_W)
        out[:, :3] = R.T @ (dJ_P_W[:, :3] - W @ J_P_W[:3])
        out[:, 3:] = R.T @ (dJ_P_W[:, 3:] - W @ J_P_W[3:])
        return out


def _skews(w: np.ndarray) -> np.ndarray:
    """[w]× for every row of ``w`` (K, 3): (K, 3, 3)."""
    out = np.zeros((w.shape[0], 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return out


def analytical(
    J: np.ndarray,
    R_WP: np.ndarray,
    kind: str,
    J_world_angular: np.ndarray,
    dJ: np.ndarray | None = None,
    dJ_world_angular: np.ndarray | None = None,
    v: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(J_A, φ, dJ_A/dt): angular rows replaced by φ̇ = B(φ)⁻¹·ω (ω in world axes).

    The linear rows stay those of ``J`` (its reference); the angle rates do not
    depend on the reference, since φ describes R_WP.
    """
    phi = orientation.angles(kind, R_WP)
    orientation.check_representation(kind, phi)
    B_inv = np.linalg.inv(orientation.rate_map(kind, phi))
    J_A = J.copy()
    J_A[3:] = B_inv @ J_world_angular
    dJ_A = None
    if dJ is not None and dJ_world_angular is not None and v is not None:
        phi_dot = B_inv @ (J_world_angular @ v)
        dB = orientation.rate_map_dot(kind, phi, phi_dot)
        dJ_A = dJ.copy()
        dJ_A[3:] = B_inv @ dJ_world_angular - B_inv @ dB @ B_inv @ J_world_angular
    return J_A, phi, dJ_A


def _world_angular_rows(robot: Robot, joint_id: int) -> np.ndarray:
    """ω-rows (3 × dof, world axes) of any frame on joint ``joint_id``, from the data of the last computation."""
    return pin.getJointJacobian(robot.model, robot.data, joint_id, pin.WORLD)[3:].reshape(3, robot.model.nv)


def world_angular_rows(fk: FrameKinematics) -> np.ndarray:
    """ω-rows of the query frame's Jacobian in world axes (3 × dof), from the data of the last computation."""
    return _world_angular_rows(fk.robot, fk.joint_id)


def to_point_frame(fk: FrameKinematics) -> np.ndarray:
    """6×6 map taking a wrench expressed in the query's reference to P's origin and axes.

    From the data of the last computation: identity for ``local``, blkdiag(R_WPᵀ)
    for ``world``, blkdiag(R_WPᵀ·R_WA) with ``expressed_in``, and the dual
    action of X_PW for ``spatial`` (moments about the world origin).
    """
    data = fk.robot.data
    X_WP = data.oMi[fk.joint_id] * fk.X_JP
    if fk.query.reference == "local":
        return np.eye(6)
    if fk.query.reference == "spatial":
        return X_WP.inverse().toDualActionMatrix()
    R = X_WP.rotation.T
    if fk.query.expressed_in_id is not None:
        R = R @ fk.R_WA()
    return _blkdiag(R)
