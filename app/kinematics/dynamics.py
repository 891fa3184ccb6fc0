"""The Pinocchio adapter for rigid-body dynamics: τ (RNEA), M (CRBA), C with Ṁ − 2C skew, g, q̈ (ABA).

Every function takes ``(model, data, q, …)`` and runs, in the same call, the
Pinocchio algorithm that fills what it then reads from ``data``, as in
:mod:`.jacobians`. Joint torques are N·m (N for prismatic joints); rates
rad/s, m/s; accelerations rad/s², m/s².

Gravity is the model's (``model.gravity``, world frame). A request with its
own gravity vector gets :func:`with_gravity`, a private copy of the model: the
shared model is read by several threads at once and is never modified (a copy
costs 9 µs for a UR5, 25 µs for a Panda, 67 µs for a PR2, measured; once per
request, not per configuration).

A payload is a rigid body fixed to a joint's body for one request, added
explicitly, never by changing the model: its spatial inertia Y_p (in the joint
frame) adds Jᵀ·Y_p·J to M (J the joint's body Jacobian, LOCAL) and, as an
external force −(Y_p·(a − g) + v ×* Y_p·v) on the joint's body, its inertial
and gravity wrench to τ; in C it is one more body of the per-body
factorisation below. The tests check each against a model copy whose joint
inertia includes the payload.

Pinocchio 4.1 with mimic joints: ``aba`` refuses them and
``computeCoriolisMatrix`` answers a C with C·q̇ + g ≠ nle (measured on Panda
and PR2); ``crba`` in its default LOCAL convention adds to M on every call
with the same Data when a movable joint follows the mimic joint (measured: the
mimicked joint's row drifts by the same amount each call), so such models run
``crba`` in the WORLD convention, which is right and as fast (:func:`crba_of`);
``rnea`` and the joint Jacobians handle them. So forward
dynamics solves M·q̈ = τ − nle there, and C comes from the per-body sum
C = Σᵢ Jᵢᵀ·(Yᵢ·J̇ᵢ + Bᵢ·Jᵢ) with world-frame spatial quantities (Jᵢ the
WORLD Jacobian of body i, vᵢ = Jᵢ·q̇, Ẏᵢ = vᵢ×*·Yᵢ − Yᵢ·vᵢ×, hᵢ = Yᵢ·vᵢ and
Bᵢ = ½(Ẏᵢ + F(hᵢ)), F(h)·v = v ×* h; Echeandia & Wensing 2021), which makes
Ṁ − 2C skew-symmetric; it equals Pinocchio's C where Pinocchio's is right.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .jacobians import as_6xn, skews

DEFAULT_GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s², world frame (the contract's default; Pinocchio's too)


@dataclass(frozen=True)
class Payload:
    """A rigid body fixed to joint ``joint_id``'s body: its spatial inertia ``inertia`` in that joint's frame."""

    joint_id: int
    inertia: pin.Inertia


def payload_at(model: pin.Model, frame_id: int, mass: float, com: np.ndarray, inertia: np.ndarray) -> Payload | None:
    """The payload of ``mass`` (kg) with centre of mass ``com`` (m) and inertia about it (kg·m²), both in the
    frame's axes, fixed to frame ``frame_id``; None when that frame is fixed to the world (it then moves nothing)."""
    frame = model.frames[frame_id]
    if frame.parentJoint == 0:
        return None
    return Payload(
        frame.parentJoint, frame.placement.act(pin.Inertia(float(mass), np.asarray(com, float), np.asarray(inertia, float)))
    )


def has_mimic(model: pin.Model) -> bool:
    return any(type(joint.extract()) is pin.JointModelMimic for joint in model.joints)


def with_gravity(model: pin.Model, gravity: np.ndarray) -> pin.Model:
    """``model`` itself when its gravity is ``gravity`` (m/s², world frame), else a private copy with it.

    The copy is made and modified by the calling thread only, before any
    algorithm reads it; the shared model is never written.
    """
    current = model.gravity
    if np.array_equal(current.linear, gravity) and not current.angular.any():
        return model
    copy = pin.Model(model)
    copy.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    return copy


def payload_forces(
    model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray, payload: Payload
) -> list[pin.Force]:
    """External forces (per joint, local frames) that stand for the payload: −(Y·(a − g) + v ×* Y·v) on its body."""
    pin.forwardKinematics(model, data, q, v, a)  # oMi, v and a of every joint at (q, v, a)
    j, Y = payload.joint_id, payload.inertia
    g_local = pin.Motion(data.oMi[j].rotation.T @ model.gravity.linear, np.zeros(3))
    v_j = data.v[j]
    f = Y * (data.a[j] - g_local) + v_j.cross(Y * v_j)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[j] = -f
    return fext


def inverse_dynamics(
    model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray, payload: Payload | None = None
) -> np.ndarray:
    """τ = M(q)·a + C(q, v)·v + g(q) (nv,), the payload's body included."""
    if payload is None:
        return pin.rnea(model, data, q, v, a).copy()
    fext = payload_forces(model, data, q, v, a, payload)
    return pin.rnea(model, data, q, v, a, fext).copy()


def gravity_torques(model: pin.Model, data: pin.Data, q: np.ndarray, payload: Payload | None = None) -> np.ndarray:
    """g(q) (nv,): the torques holding the robot (and payload) still against the model's gravity."""
    if payload is None:
        return pin.computeGeneralizedGravity(model, data, q).copy()
    zero = np.zeros(model.nv)
    return inverse_dynamics(model, data, q, zero, zero, payload)


def crba_of(model: pin.Model) -> Callable[[pin.Model, pin.Data, np.ndarray], np.ndarray]:
    """``pin.crba`` for ``model``: the WORLD convention when it has a mimic joint (LOCAL accumulates there: module
    docstring), else the default (LOCAL; both agree to 1e-14 on the built-ins, within 20 % in time)."""
    if not has_mimic(model):
        return pin.crba
    return lambda model, data, q: pin.crba(model, data, q, pin.Convention.WORLD)


def mass_matrices(model: pin.Model, data: pin.Data, Q: np.ndarray) -> np.ndarray:
    """CRBA's M at every configuration of ``Q`` (B, nq): (B, nv, nv), symmetric, read-only.

    Pinocchio's Python ``crba`` answers the full symmetric matrix (its binding mirrors the upper triangle that
    the C++ algorithm fills, ``make_symmetric``, and returns a copy), so nothing is mirrored here; the tests
    check M symmetric on every built-in robot. One ``crba`` per configuration, each answer copied out as bytes
    and joined: 1.13 ms for 1000 UR5 configurations against 1.03 ms for the bare loop and 1.35 ms assigning
    into a preallocated (B, nv, nv) array (measured).
    """
    crba, n = crba_of(model), model.nv
    raw = b"".join([crba(model, data, q).tobytes() for q in Q])
    return np.frombuffer(raw, dtype=np.float64).reshape(len(Q), n, n)


def payload_mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray, payload: Payload) -> np.ndarray:
    """The payload's share of M(q): Jᵀ·Y_p·J, J the body Jacobian (LOCAL) of its joint."""
    pin.computeJointJacobians(model, data, q)
    J = as_6xn(pin.getJointJacobian(model, data, payload.joint_id, pin.LOCAL), model.nv)
    return J.T @ payload.inertia.matrix() @ J


def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray, payload: Payload | None = None) -> np.ndarray:
    """M(q) (nv, nv), symmetric, the payload included."""
    M = crba_of(model)(model, data, q)  # full and symmetric: see mass_matrices
    if payload is not None:
        M += payload_mass_matrix(model, data, q, payload)
    return M


def _motion_cross(v: np.ndarray) -> np.ndarray:
    """6×6 v× for a spatial motion [v; ω]: (v×)·m = [ω×m_v + v×m_ω; ω×m_ω]."""
    X = np.zeros((6, 6))
    X[:3, :3] = X[3:, 3:] = skews(v[3:])
    X[:3, 3:] = skews(v[:3])
    return X


def _force_cross(h: np.ndarray) -> np.ndarray:
    """6×6 F(h) with F(h)·v = v ×* h for a spatial force h = [f; n] (skew-symmetric)."""
    F = np.zeros((6, 6))
    F[:3, 3:] = F[3:, :3] = -skews(h[:3])
    F[3:, 3:] = -skews(h[3:])
    return F


def coriolis_matrix(
    model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, payload: Payload | None = None, mimic: bool = False
) -> np.ndarray:
    """C(q, v) (nv, nv) with C·v the Coriolis and centrifugal torques and Ṁ − 2C skew-symmetric.

    Pinocchio's ``computeCoriolisMatrix`` for models without mimic joints, plus
    the payload's share; the per-body sum (module docstring) otherwise.
    """
    n = model.nv
    if not mimic:
        C = np.array(pin.computeCoriolisMatrix(model, data, q, v)).reshape(n, n)
        bodies = [] if payload is None else [(payload.joint_id, payload.inertia)]
    else:
        C = np.zeros((n, n))
        bodies = [(j, model.inertias[j]) for j in range(1, model.njoints)]
        bodies += [] if payload is None else [(payload.joint_id, payload.inertia)]
    if not bodies:
        return C
    pin.computeJointJacobiansTimeVariation(model, data, q, v)  # oMi, J and dJ/dt of every joint at (q, v)
    for j, Y in bodies:
        J = as_6xn(pin.getJointJacobian(model, data, j, pin.WORLD), n)
        dJ = as_6xn(pin.getJointJacobianTimeVariation(model, data, j, pin.WORLD), n)
        Y_W = data.oMi[j].act(Y).matrix()
        w = J @ v
        X = _motion_cross(w)
        dY = -X.T @ Y_W - Y_W @ X  # v×*·Y − Y·v×, with v×* = −(v×)ᵀ
        B = 0.5 * (dY + _force_cross(Y_W @ w))
        C += J.T @ (Y_W @ dJ + B @ J)
    return C


def forward_dynamics(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    payload: Payload | None = None,
    mimic: bool = False,
) -> np.ndarray:
    """q̈ with M(q)·q̈ + C(q, v)·v + g(q) = τ: ABA, or a Cholesky solve with mimic joints or a payload.

    Raises ``numpy.linalg.LinAlgError`` when M(q) is singular (massless bodies).
    """
    if payload is None and not mimic:
        return pin.aba(model, data, q, v, tau).copy()
    M = mass_matrix(model, data, q, payload)
    nle = inverse_dynamics(model, data, q, v, np.zeros(model.nv), payload)
    L = np.linalg.cholesky(M)
    return np.linalg.solve(L.T, np.linalg.solve(L, tau - nle))
