"""The Pinocchio adapter: frame Jacobians in every reference, their time derivatives, and poses.

Every function takes ``(model, data, q…)`` and runs, in the same call, the
Pinocchio algorithm that fills every entry of ``data`` it then reads: nothing
is read from "the data of the last computation" (``computeFrameJacobian`` with
``LOCAL`` updates no placement at all, with ``WORLD`` no frame placement;
``shared/NOTES.md``). ``data`` is passed in, borrowed from the robot's pool by
the caller.

Monogram names (Drake style): ``X_WP`` pose of point frame P in world W;
``J_P_W`` Jacobian of P's origin with world axes (Pinocchio
LOCAL_WORLD_ALIGNED), ``J_P_P`` with P's own axes (LOCAL), ``J_S`` the spatial
Jacobian (WORLD: linear rows are the velocity of the body point at the world
origin). Point frame P = ``frame`` displaced by ``point`` (frame coordinates),
with ``frame``'s axes. Rows are [vx, vy, vz, wx, wy, wz].

Every reference follows from the frame's own world Jacobian J_F_W (frame
origin F, world axes) and its pose: with r_W = R_WF·point,
J_P_W = [[I, −[r_W]×], [0, I]]·J_F_W; J_P_P = blkdiag(R_WFᵀ)·J_P_W;
J_S = [[I, [p_F]×], [0, I]]·J_F_W; with ``expressed_in`` A,
J_P_A = blkdiag(R_WAᵀ)·J_P_W. Time derivatives start from Pinocchio's WORLD
derivative, the exact matrix derivative, and follow by the product rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..errors import ConfigurationError, InvalidInput
from . import orientation
from .spatial import blkdiag

if TYPE_CHECKING:
    from .core import Kernel

REFERENCES = ("world", "local", "spatial")


@dataclass(frozen=True)
class FrameQuery:
    """Which Jacobian: of ``frame_id`` (+ ``point``), in ``reference``, optionally with the axes of another frame."""

    frame_id: int
    reference: str = "world"
    expressed_in_id: int | None = None
    point: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise InvalidInput(f"reference must be one of world, local, spatial; got {self.reference!r}")
        if self.expressed_in_id is not None and self.reference != "world":
            raise InvalidInput(
                f"expressed_in re-expresses the world Jacobian (same point, other axes); it cannot be combined with reference {self.reference!r}"
            )


def as_6xn(J: np.ndarray, nv: int) -> np.ndarray:
    """A Jacobian-shaped Pinocchio answer as (6, nv): Pinocchio answers (6,) for a one-joint model. The one place."""
    return J.reshape(6, nv)


def skews(w: np.ndarray) -> np.ndarray:
    """[w]× for every row of ``w`` (..., 3): (..., 3, 3)."""
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return out


def cross_columns(p: np.ndarray, W: np.ndarray) -> np.ndarray:
    """p × w for every column w of W: p (B, 3), W (B, 3, n) → (B, 3, n), i.e. [p]× @ W elementwise (no per-matrix
    product: 2× faster on a batch, and the same numbers whatever the batch size)."""
    p0, p1, p2 = p[:, 0, None], p[:, 1, None], p[:, 2, None]
    w0, w1, w2 = W[:, 0], W[:, 1], W[:, 2]
    return np.stack([p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0], axis=1)


def compose(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """X[b] @ Y for every b: X (B, 4, 4), Y (4, 4), as sums of products in a fixed order, ((x₀y₀ + x₁y₁) + x₂y₂) +
    x₃y₃, the order the compiled core's ``chain_jacobians`` sums in (a BLAS product's order and fused multiply-adds
    are its own), so both paths give the same bits."""
    out = X[:, :, 0, None] * Y[0]
    out += X[:, :, 1, None] * Y[1]
    out += X[:, :, 2, None] * Y[2]
    out += X[:, :, 3, None] * Y[3]
    return out


def _supported_by_every_joint(model: pin.Model, frame_id: int) -> bool:
    """Every joint moves the frame (a serial chain to it) and none mimics another, so the whole-model Jacobian
    ``data.J`` has exactly the frame's columns (with a mimic joint it has one per joint: ``nvExtended``)."""
    return len(model.supports[model.frames[frame_id].parentJoint]) == model.njoints and model.nvExtended == model.nv > 1


def _other_frame(model: pin.Model, query: FrameQuery) -> tuple[int, pin.SE3] | None:
    if query.expressed_in_id is None:
        return None
    frame = model.frames[query.expressed_in_id]
    return frame.parentJoint, frame.placement


@dataclass(frozen=True)
class FrameJacobians:
    """Jacobians of one query at B configurations, batch axis first, all from the same Pinocchio calls."""

    J: np.ndarray  # (B, 6, n) in the query's reference
    X_WP: np.ndarray | None  # (B, 4, 4) pose of the point frame P; None when neither asked for nor needed
    W: np.ndarray  # (B, 3, n) angular rows in world axes (ω = W·q̇), whatever the reference
    R_WA: np.ndarray | None  # (B, 3, 3) rotation of the expressed_in frame A


def frame_jacobians(
    model: pin.Model, data: pin.Data, Q: np.ndarray, query: FrameQuery, poses: bool = False, kernel: Kernel | None = None
) -> FrameJacobians:
    """J at every Pinocchio configuration of ``Q`` (B, nq), and X_WP when ``poses`` (or when the query needs it).

    The loop runs one Pinocchio call per configuration and reads only what
    that call filled: for a frame every joint moves (a serial chain),
    ``computeJointJacobians`` fills the whole-model spatial Jacobian ``data.J``
    (the frame's own) and places its parent joint ``oMi``; otherwise
    ``computeFrameJacobian(…, LOCAL_WORLD_ALIGNED)`` updates the frame's
    placement ``oMf[frame]`` with the Jacobian (both checked by the q₁/q₂
    regression tests); with ``expressed_in``, ``computeJointJacobians``
    places every joint, so A's pose is from the same q. Every other reference,
    the point and the axes are applied afterwards to the whole batch in numpy.

    With a ``kernel`` (:mod:`.core`) the compiled core runs the same Pinocchio calls over the whole batch and
    fills the same arrays; everything after the loop is the same numpy.
    """
    fid, B, n = query.frame_id, Q.shape[0], model.nv
    other = _other_frame(model, query)
    need_pose = poses or query.point is not None or query.reference != "world" or other is not None
    J_F = np.empty((B, 6, n))
    X_WF: np.ndarray | None = np.empty((B, 4, 4)) if need_pose else None
    R_WA = np.empty((B, 3, 3)) if other is not None else None
    J_rows = J_F[:, :, 0] if n == 1 else J_F  # Pinocchio answers (6,) for one joint: see as_6xn
    lwa = pin.LOCAL_WORLD_ALIGNED
    if other is not None:
        assert X_WF is not None and R_WA is not None
        joint_F, X_JF = model.frames[fid].parentJoint, model.frames[fid].placement
        joint_A, X_JA = other
        if kernel is not None:
            assert query.expressed_in_id is not None
            kernel.core.placed_jacobians(Q, fid, query.expressed_in_id, J_F, X_WF, R_WA, kernel.threads)
        else:
            for b, q in enumerate(Q):
                pin.computeJointJacobians(model, data, q)  # every joint placed at q, and their Jacobians
                J_rows[b] = pin.getFrameJacobian(model, data, joint_F, X_JF, lwa)
                X_WF[b] = (data.oMi[joint_F] * X_JF).homogeneous
                R_WA[b] = (data.oMi[joint_A] * X_JA).rotation
    elif _supported_by_every_joint(model, fid):
        # a serial chain to the frame: the whole-model spatial Jacobian data.J is the frame's own, and
        # computeJointJacobians (0.6 µs) places its parent joint; J at the frame origin and its pose from those
        # (1.5 µs a configuration against 2.3 µs for computeFrameJacobian and oMf; the same path with or without poses)
        joint_F, X_JF = model.frames[fid].parentJoint, model.frames[fid].placement.homogeneous
        X_chain = np.empty((B, 4, 4))
        if kernel is not None:
            kernel.core.chain_jacobians(Q, joint_F, X_JF, J_F, X_chain, kernel.threads)  # the loop and lines below, in C++
        else:
            J_all, X_WJ = data.J, data.oMi[joint_F]  # references into ``data`` (not copies), read after each call
            for b, q in enumerate(Q):
                pin.computeJointJacobians(model, data, q)
                J_F[b] = J_all
                X_chain[b] = X_WJ.homogeneous
            with np.errstate(over="ignore", invalid="ignore"):  # overflowed inputs: the caller refuses non-finite results
                X_chain = compose(X_chain, X_JF)
                J_F[:, :3] -= cross_columns(X_chain[:, :3, 3], J_F[:, 3:])  # spatial → frame origin: v_F = v_O + ω × p_F
        X_WF = X_chain if need_pose else None
    elif kernel is not None:
        kernel.core.frame_jacobians(Q, fid, "LOCAL_WORLD_ALIGNED", J_F, X_WF, kernel.threads)  # the pose as oMf below
    elif X_WF is None:
        for b, q in enumerate(Q):
            J_rows[b] = pin.computeFrameJacobian(model, data, q, fid, lwa)
    else:
        X = data.oMf[fid]  # a reference into ``data`` (not a copy): read after each call has updated it
        for b, q in enumerate(Q):
            J_rows[b] = pin.computeFrameJacobian(model, data, q, fid, lwa)
            X_WF[b] = X.homogeneous  # updated by this call (LOCAL_WORLD_ALIGNED); 0.5 µs against 2 µs for oMf[fid]
    W = J_F[:, 3:]
    with np.errstate(over="ignore", invalid="ignore"):  # overflowed inputs: the caller refuses non-finite results
        J, X_WP = _in_reference(J_F, X_WF, query, R_WA)
    return FrameJacobians(J, X_WP, W, R_WA)


def _in_reference(
    J_F_W: np.ndarray, X_WF: np.ndarray | None, query: FrameQuery, R_WA: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """(J in the query's reference, X_WP) from the frame's world Jacobians (B, 6, n) and poses (B, 4, 4)."""
    if X_WF is None:  # reference world, no point: J_F_W is the answer
        return J_F_W, None
    J = J_F_W.copy()
    X_WP = X_WF
    if query.reference == "spatial":  # v at the world origin: v_F + p_F × ω
        J[:, :3] += cross_columns(X_WF[:, :3, 3], J_F_W[:, 3:])
    if query.point is not None:
        r_W = X_WF[:, :3, :3] @ np.asarray(query.point, dtype=float)
        X_WP = X_WF.copy()
        X_WP[:, :3, 3] += r_W
        if query.reference != "spatial":  # the spatial Jacobian does not depend on the point
            J[:, :3] -= cross_columns(r_W, J_F_W[:, 3:])
    if query.reference == "local":
        R_T = np.swapaxes(X_WF[:, :3, :3], 1, 2)
        J[:, :3] = R_T @ J[:, :3]
        J[:, 3:] = R_T @ J[:, 3:]
    elif R_WA is not None:
        R_T = np.swapaxes(R_WA, 1, 2)
        J[:, :3] = R_T @ J[:, :3]
        J[:, 3:] = R_T @ J[:, 3:]
    return J, X_WP


def frame_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray, query: FrameQuery) -> tuple[np.ndarray, np.ndarray]:
    """(J (6, nv) in the query's reference, X_WP (4, 4)) at one Pinocchio configuration ``q``."""
    res = frame_jacobians(model, data, q[None, :], query, poses=True)
    assert res.X_WP is not None
    return res.J[0], res.X_WP[0]


def frame_poses(model: pin.Model, data: pin.Data, q: np.ndarray, frame_ids: list[int]) -> np.ndarray:
    """World poses (F, 4, 4) of the given frames at one Pinocchio configuration ``q``."""
    pin.forwardKinematics(model, data, q)
    return np.array([pin.updateFramePlacement(model, data, fid).homogeneous for fid in frame_ids]).reshape(len(frame_ids), 4, 4)


@dataclass(frozen=True)
class FrameMotion:
    """J and dJ/dt of one query at (q, q̇), with what the analytical Jacobian needs; all from one Pinocchio call."""

    J: np.ndarray  # (6, n)
    dJ: np.ndarray  # (6, n)
    X_WP: np.ndarray  # (4, 4)
    W: np.ndarray  # (3, n) angular rows, world axes
    dW: np.ndarray  # (3, n) their time derivative


def _point_placement(model: pin.Model, query: FrameQuery) -> tuple[int, pin.SE3]:
    frame = model.frames[query.frame_id]
    X_JP = frame.placement
    if query.point is not None:
        X_JP = X_JP * pin.SE3(np.eye(3), np.asarray(query.point, dtype=float))
    return frame.parentJoint, X_JP


def frame_jacobian_dot(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, query: FrameQuery) -> FrameMotion:
    """J and dJ/dt at Pinocchio configuration ``q`` moving with joint rates ``v``."""
    pin.computeJointJacobiansTimeVariation(model, data, q, v)  # placements, J and dJ of every joint at (q, v)
    n = model.nv
    joint_id, X_JP = _point_placement(model, query)
    J_S = as_6xn(pin.getJointJacobian(model, data, joint_id, pin.WORLD), n)
    dJ_S = as_6xn(pin.getJointJacobianTimeVariation(model, data, joint_id, pin.WORLD), n)
    X_WP = data.oMi[joint_id] * X_JP
    axes = _axes_motion(model, data, query, X_WP, J_S, n)
    J = _spatial_to_reference(J_S, X_WP, query.reference, axes)
    dJ = _derivatives_from_spatial(dJ_S[None], v[None], J_S, X_WP, query.reference, axes)[0]
    return FrameMotion(J, dJ, X_WP.homogeneous, J_S[3:].copy(), dJ_S[3:].copy())


def jacobian_partials(model: pin.Model, data: pin.Data, q: np.ndarray, query: FrameQuery) -> np.ndarray:
    """∂J/∂qₖ for every joint k, shape (dof, 6, dof), as dJ/dt at unit rate eₖ (exact; works with mimic joints)."""
    n = model.nv
    joint_id, X_JP = _point_placement(model, query)
    E = np.eye(n)
    dJ_S = np.empty((n, 6, n))
    for k in range(n):
        pin.computeJointJacobiansTimeVariation(model, data, q, E[k])  # the same q each time: placements at q
        dJ_S[k] = as_6xn(pin.getJointJacobianTimeVariation(model, data, joint_id, pin.WORLD), n)
    J_S = as_6xn(pin.getJointJacobian(model, data, joint_id, pin.WORLD), n)
    X_WP = data.oMi[joint_id] * X_JP
    axes = _axes_motion(model, data, query, X_WP, J_S, n)
    return _derivatives_from_spatial(dJ_S, E, J_S, X_WP, query.reference, axes)


@dataclass(frozen=True)
class _Axes:
    """The axes a Jacobian is expressed in, when not the world's: their rotation R and angular-velocity rows."""

    R: np.ndarray  # (3, 3) world ← axes
    W: np.ndarray  # (3, n)


def _axes_motion(model: pin.Model, data: pin.Data, query: FrameQuery, X_WP: pin.SE3, J_S: np.ndarray, n: int) -> _Axes | None:
    """P's axes for ``local``, A's for ``expressed_in``, from the placements the caller's Pinocchio call filled."""
    if query.reference == "local":
        return _Axes(X_WP.rotation, J_S[3:])
    other = _other_frame(model, query)
    if other is None:
        return None
    joint_A, X_JA = other
    W_A = as_6xn(pin.getJointJacobian(model, data, joint_A, pin.WORLD), n)[3:]
    return _Axes((data.oMi[joint_A] * X_JA).rotation, W_A)


def _spatial_to_reference(J_S: np.ndarray, X_WP: pin.SE3, reference: str, axes: _Axes | None) -> np.ndarray:
    if reference == "spatial":
        return J_S.copy()
    J = J_S.copy()
    J[:3] -= pin.skew(X_WP.translation) @ J_S[3:]
    if axes is not None:
        J = blkdiag(axes.R.T) @ J
    return J


def _derivatives_from_spatial(
    dJ_S: np.ndarray, V: np.ndarray, J_S: np.ndarray, X_WP: pin.SE3, reference: str, axes: _Axes | None
) -> np.ndarray:
    """dJ/dt in ``reference`` for K motions: WORLD derivatives ``dJ_S`` (K, 6, n) at joint rates ``V`` (K, n).

    J_P_W = [[I, −[p]×], [0, I]]·J_S, so dJ_P_W = dJ_S − [[ [p]×·dJ_S,ω + [ṗ]×·J_S,ω ]]; with other axes R,
    J_P_A = blkdiag(Rᵀ)·J_P_W and dJ_P_A = blkdiag(Rᵀ)·(dJ_P_W − blkdiag([ω_A]×)·J_P_W).
    """
    if reference == "spatial":
        return dJ_S
    p_x = pin.skew(X_WP.translation)
    J_P_W = J_S.copy()
    J_P_W[:3] -= p_x @ J_S[3:]
    p_dot = V @ J_P_W[:3].T  # (K, 3)
    dJ_P_W = dJ_S.copy()
    dJ_P_W[:, :3] -= p_x @ dJ_S[:, 3:] + skews(p_dot) @ J_S[3:]
    if axes is None:
        return dJ_P_W
    Wx = skews(V @ axes.W.T)  # (K, 3, 3)
    out = np.empty_like(dJ_P_W)
    out[:, :3] = axes.R.T @ (dJ_P_W[:, :3] - Wx @ J_P_W[:3])
    out[:, 3:] = axes.R.T @ (dJ_P_W[:, 3:] - Wx @ J_P_W[3:])
    return out


def analytical(
    J: np.ndarray,
    R_WP: np.ndarray,
    kind: str,
    W: np.ndarray,
    index: int,
    dJ: np.ndarray | None = None,
    dW: np.ndarray | None = None,
    v: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(J_A, φ, dJ_A/dt): angular rows replaced by φ̇ = B(φ)⁻¹·ω (ω = W·q̇ in world axes).

    The linear rows stay those of ``J`` (its reference); the angle rates do not
    depend on the reference, since φ describes R_WP. ``index``: which
    configuration of the batch this is (named in the error at a representation singularity).
    """
    phi = orientation.angles(kind, R_WP)
    try:
        orientation.check_representation(kind, phi)
    except InvalidInput as exc:
        raise ConfigurationError(exc.message, index) from None
    B_inv = np.linalg.inv(orientation.rate_map(kind, phi))
    J_A = J.copy()
    J_A[3:] = B_inv @ W
    dJ_A = None
    if dJ is not None and dW is not None and v is not None:
        phi_dot = B_inv @ (W @ v)
        dB = orientation.rate_map_dot(kind, phi, phi_dot)
        dJ_A = dJ.copy()
        dJ_A[3:] = B_inv @ dW - B_inv @ dB @ B_inv @ W
    return J_A, phi, dJ_A


def to_point_frame(reference: str, X_WP: np.ndarray, R_WA: np.ndarray | None) -> np.ndarray:
    """6×6 map taking a wrench expressed in ``reference`` to P's origin and axes (P at pose ``X_WP``).

    Identity for ``local``, blkdiag(R_WPᵀ) for ``world``, blkdiag(R_WPᵀ·R_WA)
    with ``expressed_in``, and the dual action of X_PW for ``spatial`` (moments about the world origin).
    """
    if reference == "local":
        return np.eye(6)
    R_WP = X_WP[:3, :3]
    if reference == "spatial":
        return pin.SE3(R_WP, X_WP[:3, 3]).inverse().toDualActionMatrix()
    R = R_WP.T if R_WA is None else R_WP.T @ R_WA
    return blkdiag(R)


@dataclass(frozen=True)
class PointFrame:
    """A point frame (``frame_id`` + ``point`` in its coordinates) as :func:`point_frame_jacobians` reads it, looked
    up once: whether every joint moves it (the serial-chain path), its parent joint and its placement there."""

    frame_id: int
    point: np.ndarray | None
    serial: bool
    joint: int
    R_JP: np.ndarray | None  # rotation of P in the parent joint's frame; None when the identity
    p_JP: np.ndarray  # origin of P in the parent joint's frame (m)

    @classmethod
    def of(cls, model: pin.Model, frame_id: int, point: np.ndarray | None) -> PointFrame:
        frame = model.frames[frame_id]
        point = None if point is None else np.asarray(point, dtype=float)
        X_JP = frame.placement if point is None else frame.placement * pin.SE3(np.eye(3), point)
        R = X_JP.rotation
        return cls(frame_id, point, _supported_by_every_joint(model, frame_id), frame.parentJoint, None if (R == np.eye(3)).all() else R, X_JP.translation)


def point_frame_jacobians(model: pin.Model, data: pin.Data, Q: np.ndarray, where: PointFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J (B, 6, nv) with world axes, p (B, 3), R (B, 3, 3)) of the point frame at every Pinocchio configuration
    of ``Q`` (B, nq): the batch form of :func:`point_frame_jacobian` with the fewest numpy calls per configuration
    (the inner loop of IK). A serial chain to the frame reads the whole-model spatial Jacobian ``data.J`` and the
    parent joint's ``oMi`` that ``computeJointJacobians`` fills; any other frame ``computeFrameJacobian
    (LOCAL_WORLD_ALIGNED)`` and the ``oMf`` it places. Inputs are finite."""
    B, n = len(Q), model.nv
    J = np.empty((B, 6, n))
    H = np.empty((B, 4, 4))
    if where.serial:
        J_all, X_WJ = data.J, data.oMi[where.joint]  # references into ``data``, read after each call
        for b, q in enumerate(Q):
            pin.computeJointJacobians(model, data, q)
            J[b] = J_all
            H[b] = X_WJ.homogeneous
        R_J = H[:, :3, :3]
        R = R_J if where.R_JP is None else R_J @ where.R_JP
        p = H[:, :3, 3] + R_J @ where.p_JP
        J[:, :3] -= cross_columns(p, J[:, 3:])  # the spatial Jacobian's velocity at the world origin → at P: v_P = v_O + ω × p
        return J, p, R
    X = data.oMf[where.frame_id]  # a reference into ``data``: updated by each call (LOCAL_WORLD_ALIGNED)
    rows = J[:, :, 0] if n == 1 else J  # Pinocchio answers (6,) for one joint: see as_6xn
    for b, q in enumerate(Q):
        rows[b] = pin.computeFrameJacobian(model, data, q, where.frame_id, pin.LOCAL_WORLD_ALIGNED)
        H[b] = X.homogeneous
    R, p = H[:, :3, :3], H[:, :3, 3]
    if where.point is not None:
        r = R @ where.point
        p = p + r
        J[:, :3] -= cross_columns(r, J[:, 3:])  # v_P = v_F + ω × r
    return J, p, R


def point_frame_jacobian(
    model: pin.Model, data: pin.Data, q: np.ndarray, frame_id: int, point: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J (6, nv) with world axes, p (3,), R (3, 3)) of the point frame (``frame_id`` + ``point`` in its
    coordinates) at one Pinocchio configuration ``q``: the lean single-configuration form of
    :func:`frame_jacobians` (world reference), from one ``computeFrameJacobian`` call, which places ``oMf[frame_id]``."""
    J = as_6xn(pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED), model.nv)
    X = data.oMf[frame_id].homogeneous  # a fresh array: ``.rotation``/``.translation`` are views into ``data``,
    R, p = X[:3, :3], X[:3, 3]  # which the next call would overwrite under a caller holding them
    if point is not None:
        r = R @ point
        p = p + r
        J = J.copy()
        J[:3] -= pin.skew(r) @ J[3:]
    return J, p, R
