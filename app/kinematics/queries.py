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

from ..errors import ConfigurationError, InvalidInput
from . import conditioning as cond
from . import core
from . import dynamics as dyn
from .jacobians import FrameQuery, analytical, frame_jacobian_dot, frame_jacobians, jacobian_partials, to_point_frame
from .jacobians import frame_poses as frame_poses_at
from .motion import InverseVelocity, joint_rates_from_twist, transmitted_wrenches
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
    """World poses (B, F, 4, 4) of the given frames (by the compiled core for a batch: :mod:`.core`)."""
    out = np.empty((Q.shape[0], len(frame_ids), 4, 4))
    kernel = core.kernel(robot, Q.shape[0])
    if kernel is not None:
        kernel.core.frame_poses(robot.configurations(Q), frame_ids, out, kernel.threads)
    else:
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
            res = frame_jacobians(model, data, Q_pin, query, poses or orientation is not None, core.kernel(robot, len(Q_pin)))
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
    separate: list[tuple[np.ndarray, float] | None] | None = None,
) -> list[InverseVelocity]:
    """q̇ per configuration (:func:`app.kinematics.motion.joint_rates_from_twist`); ``separate``: per configuration,
    a distance gradient and the least rate it must grow at, or None."""
    J = jacobians(robot, Q, query).J
    pushes = separate if separate is not None else [None] * len(J)
    return [joint_rates_from_twist(J[b], twists[b], method, damping, axes, qdot_null, pushes[b]) for b in range(len(J))]


@dataclass(frozen=True)
class TorqueBatch:
    tau: np.ndarray  # (B, dof)
    joint_wrenches: np.ndarray | None = None  # (B, dof, 6)


def torques(
    robot: Robot,
    Q: np.ndarray,
    query: FrameQuery,
    wrenches: np.ndarray,
    gravity: bool,
    joint_wrenches: bool,
    gravity_vector: np.ndarray | None = None,
    payload: PayloadIn | None = None,
) -> TorqueBatch:
    """τ = Jᵀ·F (+ g(q), with the request's gravity vector and payload) for the wrench F the end effector applies
    to its environment."""
    if gravity and not robot.has_inertia:
        raise InvalidInput(
            f"robot {robot.name!r} has no inertial data (every link has zero mass), so gravity torques are undefined; "
            "send gravity: false"
        )
    model, Q_pin = robot.model, robot.configurations(Q)
    B = Q.shape[0]
    with robot.data() as data:
        res = frame_jacobians(model, data, Q_pin, query, joint_wrenches, core.kernel(robot, B))
    ensure_finite(res.J, res.X_WP)
    tau = np.einsum("bij,bi->bj", res.J, wrenches)
    if gravity:
        tau += gravity_torques(robot, Q_pin, gravity_vector, payload)
    if not joint_wrenches:
        return TorqueBatch(tau)
    assert res.X_WP is not None
    frame = model.frames[query.frame_id]
    X_JP = frame.placement if query.point is None else frame.placement * pin.SE3(np.eye(3), np.asarray(query.point, dtype=float))
    weighed = model if gravity_vector is None else dyn.with_gravity(model, gravity_vector)
    body = None
    if gravity and payload is not None:
        body = dyn.payload_at(model, payload.frame_id, payload.mass, payload.com, payload.inertia)
    out = np.empty((B, robot.dof, 6))
    zero = np.zeros(robot.dof)
    with robot.data() as data:
        for b, q in enumerate(Q_pin):
            R_WA = None if res.R_WA is None else res.R_WA[b]
            wrench_P = to_point_frame(query.reference, res.X_WP[b], R_WA) @ wrenches[b]
            loads = None if body is None else dyn.payload_forces(weighed, data, q, zero, zero, body)  # its weight
            out[b] = transmitted_wrenches(weighed, data, q, robot.joints, frame.parentJoint, X_JP, wrench_P, gravity, loads)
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
        J = frame_jacobians(model, data, Q_pin, query, kernel=core.kernel(robot, B)).J
        ensure_finite(J)
        dJ = None
        if gradient:
            dJ = np.empty((B, n, rows.size, n))
            for b, q in enumerate(Q_pin):
                dJ[b] = jacobian_partials(model, data, q, query)[:, rows, :]
            ensure_finite(dJ)
    return cond.conditioning(J[:, rows], dJ, tolerance, singular_threshold)


# ----------------------------------------------------------------------------- dynamics
# Batches go to the compiled core (app/kinematics/core.py: RNEA, CRBA, ABA, the Coriolis matrix and g over the
# batch, GIL released) where it is in use and no payload is given; otherwise, the numpy path below.
PARALLEL_MIN_BATCH = 16  # from this batch size τ uses pin.rneaInParallel (one thread: 1.5 vs 4.0 µs on a UR5)
# pin.rneaInParallel holds the GIL for the whole call (0.2 µs per configuration and joint, mimic joints
# included): one call over 10 000 configurations of a 1000-joint chain held it 2 s, and the event loop with it.
# So it runs over chunks of at most this many configuration-joints (≈ 2 ms each).
PARALLEL_CHUNK_JOINTS = 10_000


@dataclass(frozen=True)
class PayloadIn:
    """A payload as a request gives it: ``mass`` (kg), ``com`` (m) and ``inertia`` about it (kg·m²) in the axes of
    frame ``frame_id``, to which it is fixed."""

    frame_id: int
    mass: float
    com: np.ndarray
    inertia: np.ndarray


def require_inertia(robot: Robot) -> None:
    """422 unless the robot carries inertial data, naming the links without it, and every inertia is physical."""
    if robot.indefinite_inertias:
        raise InvalidInput(
            f"robot {robot.name!r} has inertias that are not positive semi-definite, so its mass matrix would be indefinite "
            f"and its dynamics meaningless: {'; '.join(robot.indefinite_inertias[:5])}; fix the <inertial> of "
            f"{'that link' if len(robot.indefinite_inertias) == 1 else 'those links'} (kinematics is unaffected)"
        )
    if robot.has_inertia:
        return
    links = ", ".join(robot.massless_links) or "every link"
    raise InvalidInput(
        f"robot {robot.name!r} has no inertial data ({links}: no mass), so its dynamics are undefined; "
        "give DH links m, r, I or URDF links <inertial>"
    )


def _dynamics_model(robot: Robot, gravity: np.ndarray | None, payload: PayloadIn | None) -> tuple[pin.Model, dyn.Payload | None]:
    """The model to compute with (the shared one, or a private copy with the request's gravity) and the payload."""
    require_inertia(robot)
    model = robot.model if gravity is None else dyn.with_gravity(robot.model, gravity)
    body = None if payload is None else dyn.payload_at(robot.model, payload.frame_id, payload.mass, payload.com, payload.inertia)
    return model, body


def _dynamics_kernel(
    robot: Robot, model: pin.Model, body: dyn.Payload | None, B: int, plain: bool = True
) -> tuple[core.Kernel | None, np.ndarray | None]:
    """The compiled core for a dynamics batch of ``B`` configurations, or None for the numpy path, and the gravity
    it computes with (None: the model's own).

    The core makes the numpy path's plain Pinocchio calls: for a batch without a payload, and with ``plain``
    (M, q̈, the terms: CRBA, ABA and the Coriolis matrix) only for a model without mimic joints, where the
    numpy path calls them (a mimic joint has no velocity of its own, so nvExtended > nv: dyn.has_mimic, in
    constant time); a request's own gravity is a copy of the model with it there too."""
    kernel = None if body is not None else core.kernel(robot, B)
    if kernel is None or (plain and model.nvExtended != model.nv):
        return None, None
    return kernel, None if model is robot.model else np.array(model.gravity.linear)


def inverse_dynamics(
    robot: Robot,
    Q: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    gravity: np.ndarray | None = None,
    payload: PayloadIn | None = None,
    query: FrameQuery | None = None,
    wrenches: np.ndarray | None = None,
) -> np.ndarray:
    """τ (B, dof) = M·q̈ + C·q̇ + g (+ Jᵀ·F for the wrench F the end effector applies to its environment)."""
    model, body = _dynamics_model(robot, gravity, payload)
    Q_pin = robot.configurations(Q)
    kernel, weight = _dynamics_kernel(robot, model, body, len(Q), plain=False)
    if kernel is not None:
        tau = np.empty((len(Q), robot.dof))
        kernel.core.inverse_dynamics(Q_pin, V, A, tau, weight, kernel.threads)
    elif body is None and model is robot.model and len(Q) >= PARALLEL_MIN_BATCH:
        tau = np.empty((len(Q), robot.dof))
        step = max(PARALLEL_MIN_BATCH, PARALLEL_CHUNK_JOINTS // model.njoints)
        with robot.model_pool() as pool:  # the pool holds its own copy of the shared model, same gravity
            for lo in range(0, len(Q), step):
                hi = min(lo + step, len(Q))
                tau[lo:hi] = np.array(pin.rneaInParallel(1, pool, Q_pin[lo:hi].T, V[lo:hi].T, A[lo:hi].T)).reshape(robot.dof, hi - lo).T
    else:
        tau = np.empty((len(Q), robot.dof))
        with robot.data() as data:
            for b, q in enumerate(Q_pin):
                tau[b] = dyn.inverse_dynamics(model, data, q, V[b], A[b], body)
    if wrenches is not None and query is not None:
        tau += _wrench_torques(robot, Q_pin, query, wrenches)
    return tau


def _wrench_torques(robot: Robot, Q_pin: np.ndarray, query: FrameQuery, wrenches: np.ndarray) -> np.ndarray:
    with robot.data() as data:
        J = frame_jacobians(robot.model, data, Q_pin, query, kernel=core.kernel(robot, len(Q_pin))).J
    return np.einsum("bij,bi->bj", J, wrenches)


def gravity_torques(robot: Robot, Q_pin: np.ndarray, gravity: np.ndarray | None, payload: PayloadIn | None) -> np.ndarray:
    """g(q) (B, dof) at Pinocchio configurations, with the request's gravity and payload."""
    model, body = _dynamics_model(robot, gravity, payload)
    out = np.empty((len(Q_pin), robot.dof))
    kernel, weight = _dynamics_kernel(robot, model, body, len(Q_pin), plain=False)
    if kernel is not None:
        kernel.core.gravity_torques(Q_pin, out, weight, kernel.threads)
        return out
    with robot.data() as data:
        for b, q in enumerate(Q_pin):
            out[b] = dyn.gravity_torques(model, data, q, body)
    return out


def mass_matrices(robot: Robot, Q: np.ndarray, payload: PayloadIn | None = None) -> np.ndarray:
    """M(q) (B, dof, dof), symmetric, the payload included."""
    model, body = _dynamics_model(robot, None, payload)
    Q_pin = robot.configurations(Q)
    kernel, _ = _dynamics_kernel(robot, model, body, len(Q))
    if kernel is not None:
        M = np.empty((len(Q), robot.dof, robot.dof))
        kernel.core.mass_matrices(Q_pin, M, kernel.threads)
        return M
    with robot.data() as data:
        M = dyn.mass_matrices(model, data, Q_pin)
        if body is not None:
            M = M + np.array([dyn.payload_mass_matrix(model, data, q, body) for q in Q_pin]).reshape(M.shape)
    return M


@dataclass(frozen=True)
class DynamicsTerms:
    M: np.ndarray  # (B, dof, dof)
    C: np.ndarray  # (B, dof, dof)
    g: np.ndarray  # (B, dof)
    nle: np.ndarray  # (B, dof) = C·q̇ + g


def dynamics_terms(
    robot: Robot, Q: np.ndarray, V: np.ndarray, gravity: np.ndarray | None = None, payload: PayloadIn | None = None
) -> DynamicsTerms:
    """M, C (Ṁ − 2C skew), g and C·q̇ + g at every configuration."""
    model, body = _dynamics_model(robot, gravity, payload)
    B, n = Q.shape
    M, C, g, nle = np.empty((B, n, n)), np.empty((B, n, n)), np.empty((B, n)), np.empty((B, n))
    kernel, weight = _dynamics_kernel(robot, model, body, B)
    if kernel is not None:
        kernel.core.dynamics_terms(robot.configurations(Q), V, M, C, g, nle, weight, kernel.threads)
        return DynamicsTerms(M, C, g, nle)
    mimic, crba = dyn.has_mimic(model), dyn.crba_of(model)
    zero = np.zeros(n)
    with robot.data() as data:
        for b, q in enumerate(robot.configurations(Q)):
            M[b] = dyn.mass_matrix(model, data, q, body, crba)
            C[b] = dyn.coriolis_matrix(model, data, q, V[b], body, mimic)
            g[b] = dyn.gravity_torques(model, data, q, body)
            nle[b] = dyn.inverse_dynamics(model, data, q, V[b], zero, body)
    return DynamicsTerms(M, C, g, nle)


def forward_dynamics(
    robot: Robot,
    Q: np.ndarray,
    V: np.ndarray,
    tau: np.ndarray,
    gravity: np.ndarray | None = None,
    payload: PayloadIn | None = None,
    query: FrameQuery | None = None,
    wrenches: np.ndarray | None = None,
) -> np.ndarray:
    """q̈ (B, dof) with M·q̈ + C·q̇ + g + Jᵀ·F = τ (the inverse of :func:`inverse_dynamics`)."""
    model, body = _dynamics_model(robot, gravity, payload)
    Q_pin = robot.configurations(Q)
    tau = tau if wrenches is None or query is None else tau - _wrench_torques(robot, Q_pin, query, wrenches)
    out = np.empty((len(Q), robot.dof))
    kernel, weight = _dynamics_kernel(robot, model, body, len(Q))
    if kernel is not None:
        kernel.core.forward_dynamics(Q_pin, V, tau, out, weight, kernel.threads)
        bad = ~np.isfinite(out).all(axis=1)
        if bad.any():  # the first, where the numpy path's loop stops
            b = int(np.argmax(bad))
            with robot.data() as data:
                raise ConfigurationError(_singular_message(robot) if _singular(model, data, Q_pin[b], body) else OVERFLOW, b)
        return out
    mimic, crba = dyn.has_mimic(model), dyn.crba_of(model)
    with robot.data() as data:
        for b, q in enumerate(Q_pin):
            try:
                out[b] = dyn.forward_dynamics(model, data, q, V[b], tau[b], body, mimic, crba)
            except np.linalg.LinAlgError:
                out[b] = np.nan
            if not np.isfinite(out[b]).all():
                raise ConfigurationError(_singular_message(robot) if _singular(model, data, q, body) else OVERFLOW, b)
    return out


def _singular(model: pin.Model, data: pin.Data, q: np.ndarray, payload: dyn.Payload | None) -> bool:
    """Whether M(q) (the payload's share included) is finite and not positive definite, so q̈ is undefined; a
    non-finite q̈ from a positive definite (or overflowed) M comes from inputs too large for float64."""
    M = dyn.mass_matrix(model, data, q, payload)
    if not np.isfinite(M).all():
        return False
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        return True
    return False


def _singular_message(robot: Robot) -> str:
    links = f" ({', '.join(robot.massless_links)} carry no mass)" if robot.massless_links else ""
    return (
        f"the mass matrix of robot {robot.name!r} is singular here{links}: some joint moves no inertia, "
        "so its acceleration is undefined"
    )
