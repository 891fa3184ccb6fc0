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
and PR2); ``crba`` is wrong with them too: in its default LOCAL convention it adds
to M on every call with the same Data when a movable joint follows the mimic
joint, and in either convention, fresh Data too, M is off when the mimic
joint's body has two child joints (measured against the Newton–Euler
reference; ``rnea`` is right there). ``rnea`` and the joint Jacobians handle
mimic joints, so M comes from the per-body sum M = Σᵢ Jᵢᵀ·Yᵢ·Jᵢ (body
Jacobians and inertias in each joint's frame: :class:`MassMatrixByBodies`). So forward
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


MassMatrixAlgorithm = Callable[[pin.Model, pin.Data, np.ndarray], np.ndarray]  # (model, data, q) → M (nv, nv)


class MassMatrixByBodies:
    """M(q) = Σᵢ Jᵢᵀ·Yᵢ·Jᵢ (nv, nv) over the bodies i, Jᵢ the body Jacobian (LOCAL) of joint i and Yᵢ its spatial
    inertia in the joint's frame (constant): for models with mimic joints, where Pinocchio 4.1's ``crba`` is wrong
    (module docstring). Built once per model and request; exactly symmetric. Panda and PR2: 12 and 31 µs a
    configuration against crba's 1.3 and 6.6 µs (measured), the price of a right answer on the few robots with mimic joints."""

    def __init__(self, model: pin.Model) -> None:
        self.bodies = [j for j in range(1, model.njoints) if model.inertias[j].mass != 0.0 or model.inertias[j].inertia.any()]
        self.Y = np.array([model.inertias[j].matrix() for j in self.bodies]).reshape(len(self.bodies), 6, 6)

    def __call__(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
        n, k = model.nv, len(self.bodies)
        pin.computeJointJacobians(model, data, q)  # placements and the Jacobian of every joint at q
        J = np.array([pin.getJointJacobian(model, data, j, pin.LOCAL) for j in self.bodies]).reshape(k, 6, n)
        M = J.reshape(6 * k, n).T @ (self.Y @ J).reshape(6 * k, n)  # Σᵢ Jᵢᵀ·(Yᵢ·Jᵢ) as one product
        return (M + M.T) / 2


def crba_of(model: pin.Model) -> MassMatrixAlgorithm:
    """The mass-matrix algorithm for ``model``: ``pin.crba``, or :class:`MassMatrixByBodies` when it has a mimic
    joint (``crba`` is wrong there: module docstring)."""
    return MassMatrixByBodies(model) if has_mimic(model) else pin.crba


def mass_matrices(model: pin.Model, data: pin.Data, Q: np.ndarray) -> np.ndarray:
    """M at every configuration of ``Q`` (B, nq): (B, nv, nv), symmetric, read-only (CRBA, or the per-body sum
    with mimic joints: :func:`crba_of`).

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


def mass_matrix(
    model: pin.Model, data: pin.Data, q: np.ndarray, payload: Payload | None = None, crba: MassMatrixAlgorithm | None = None
) -> np.ndarray:
    """M(q) (nv, nv), symmetric, the payload included; ``crba``: :func:`crba_of` the model, made once per request."""
    M = (crba or crba_of(model))(model, data, q)  # full and symmetric: see mass_matrices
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
    crba: MassMatrixAlgorithm | None = None,
) -> np.ndarray:
    """q̈ with M(q)·q̈ + C(q, v)·v + g(q) = τ: ABA, or a Cholesky solve with mimic joints or a payload.

    Raises ``numpy.linalg.LinAlgError`` when M(q) is singular (massless bodies).
    """
    if payload is None and not mimic:
        return pin.aba(model, data, q, v, tau).copy()
    M = mass_matrix(model, data, q, payload, crba)
    nle = inverse_dynamics(model, data, q, v, np.zeros(model.nv), payload)
    L = np.linalg.cholesky(M)
    return np.linalg.solve(L.T, np.linalg.solve(L, tau - nle))
