"""Rigid-body dynamics of a :class:`~.chain.Chain` as in the textbooks, plain numpy.

- :func:`newton_euler` — Craig's recursive Newton–Euler (Introduction to
  Robotics, 3rd ed., §6.5, eqs. 6.45–6.53): outward iteration of ω, ω̇, v̇ and
  the centre-of-mass acceleration in each joint frame, Fᵢ = m·v̇_C, Nᵢ = ᶜI·ω̇ +
  ω × ᶜI·ω; inward iteration fᵢ = Fᵢ + Σ R·f_child, nᵢ = Nᵢ + P_C × Fᵢ +
  Σ (R·n_child + P_child × R·f_child), τᵢ = nᵢ·ẑ (fᵢ·ẑ prismatic). Gravity
  enters as the base acceleration v̇₀ = −g (Craig §6.5). Trees: the inward
  sums run over every child; mimic joints add multiplier·τ to their degree of
  freedom.
- :func:`mass_matrix` — M = Σᵢ mᵢ·Jᵥᵢᵀ·Jᵥᵢ + Jωᵢᵀ·Rᵢ·Iᵢ·Rᵢᵀ·Jωᵢ (Craig eq. 6.69,
  Siciliano eq. 7.32), Jᵥᵢ the Jacobian of body i's centre of mass.
- :func:`coriolis_matrix` — C = Σᵢ mᵢ·Jᵥᵢᵀ·J̇ᵥᵢ + Jωᵢᵀ·(Iᵂ·J̇ωᵢ + Bᵢ·Jωᵢ) with
  Iᵂ = Rᵢ·Iᵢ·Rᵢᵀ, Bᵢ = ½([ω]×·Iᵂ − Iᵂ·[ω]× − [Iᵂ·ω]×): C·q̇ are the Coriolis and
  centrifugal torques and Ṁ − 2C is skew-symmetric (the Christoffel-symbol C;
  the tests compare it with Christoffel symbols of finite-difference ∂M/∂q).
- :func:`with_payload` — the chain with one more rigid body fixed to a frame.

Joint frames, bodies and inertias as in :mod:`.chain`: a body's centre of
mass and inertia are in its joint frame. Units SI.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .chain import Chain, ChainJoint, LinkInertia, joint_poses


def _rates(joint: ChainJoint, values: np.ndarray) -> float:
    """The joint's own rate (or acceleration) from the per-dof ``values``: multiplier·values[dof]."""
    return 0.0 if joint.dof is None or joint.kind == "fixed" else joint.multiplier * float(values[joint.dof])


def _body(joint: ChainJoint) -> LinkInertia:
    return joint.body if joint.body is not None else LinkInertia(0.0, np.zeros(3), np.zeros((3, 3)))


def newton_euler(chain: Chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """τ (ndof) for the motion (q, q̇, q̈) under ``gravity`` (m/s², world frame), Craig's recursion."""
    n = len(chain.joints)
    w, dw, dv = [np.zeros(3)] * n, [np.zeros(3)] * n, [np.zeros(3)] * n
    F, N = [np.zeros(3)] * n, [np.zeros(3)] * n
    T = [chain.local_transform(j, q) for j in range(n)]
    for j, joint in enumerate(chain.joints):  # outward: parents first
        if joint.parent < 0:
            w_p, dw_p, dv_p = np.zeros(3), np.zeros(3), -np.asarray(gravity, dtype=float)
        else:
            w_p, dw_p, dv_p = w[joint.parent], dw[joint.parent], dv[joint.parent]
        R, P = T[j][:3, :3], T[j][:3, 3]
        rate, acc, z = _rates(joint, qd), _rates(joint, qdd), joint.axis
        dv[j] = R.T @ (np.cross(dw_p, P) + np.cross(w_p, np.cross(w_p, P)) + dv_p)
        if joint.kind == "revolute":
            w[j] = R.T @ w_p + rate * z
            dw[j] = R.T @ dw_p + np.cross(R.T @ w_p, rate * z) + acc * z
        else:
            w[j], dw[j] = R.T @ w_p, R.T @ dw_p
            if joint.kind == "prismatic":
                dv[j] = dv[j] + 2.0 * np.cross(w[j], rate * z) + acc * z
        body = _body(joint)
        dv_c = np.cross(dw[j], body.com) + np.cross(w[j], np.cross(w[j], body.com)) + dv[j]
        F[j] = body.mass * dv_c
        N[j] = body.inertia @ dw[j] + np.cross(w[j], body.inertia @ w[j])
    f = [F[j].copy() for j in range(n)]
    m = [N[j] + np.cross(_body(chain.joints[j]).com, F[j]) for j in range(n)]
    tau = np.zeros(chain.ndof)
    for j in reversed(range(n)):  # inward: children first
        joint = chain.joints[j]
        if joint.dof is not None and joint.kind != "fixed":
            tau[joint.dof] += joint.multiplier * float((m[j] if joint.kind == "revolute" else f[j]) @ joint.axis)
        if joint.parent >= 0:
            R, P = T[j][:3, :3], T[j][:3, 3]
            f[joint.parent] = f[joint.parent] + R @ f[j]
            m[joint.parent] = m[joint.parent] + R @ m[j] + np.cross(P, R @ f[j])
    return tau


def _ancestors(chain: Chain, j: int) -> list[int]:
    out = []
    while j >= 0:
        out.append(j)
        j = chain.joints[j].parent
    return out


def _com_jacobians(chain: Chain, poses: list[np.ndarray], j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Jᵥ, Jω, p_C): the Jacobians of body j's centre of mass (world axes, 3 × ndof each) and its position."""
    p_c = poses[j][:3, :3] @ _body(chain.joints[j]).com + poses[j][:3, 3]
    Jv, Jw = np.zeros((3, chain.ndof)), np.zeros((3, chain.ndof))
    for k in _ancestors(chain, j):
        joint = chain.joints[k]
        if joint.dof is None or joint.kind == "fixed":
            continue
        z = poses[k][:3, :3] @ joint.axis
        if joint.kind == "revolute":
            Jv[:, joint.dof] += joint.multiplier * np.cross(z, p_c - poses[k][:3, 3])
            Jw[:, joint.dof] += joint.multiplier * z
        else:
            Jv[:, joint.dof] += joint.multiplier * z
    return Jv, Jw, p_c


def mass_matrix(chain: Chain, q: np.ndarray) -> np.ndarray:
    """M(q) (ndof × ndof) = Σ m·Jᵥᵀ·Jᵥ + Jωᵀ·R·I·Rᵀ·Jω over the bodies."""
    poses = joint_poses(chain, q)
    M = np.zeros((chain.ndof, chain.ndof))
    for j, joint in enumerate(chain.joints):
        body = _body(joint)
        Jv, Jw, _ = _com_jacobians(chain, poses, j)
        R = poses[j][:3, :3]
        M += body.mass * Jv.T @ Jv + Jw.T @ (R @ body.inertia @ R.T) @ Jw
    return M


def _velocities(chain: Chain, poses: list[np.ndarray], qd: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """World angular velocity ωⱼ and origin velocity vⱼ of every joint frame."""
    w: list[np.ndarray] = []
    v: list[np.ndarray] = []
    for j, joint in enumerate(chain.joints):
        w_p = np.zeros(3) if joint.parent < 0 else w[joint.parent]
        v_p = np.zeros(3) if joint.parent < 0 else v[joint.parent]
        p_p = np.zeros(3) if joint.parent < 0 else poses[joint.parent][:3, 3]
        z, rate = poses[j][:3, :3] @ joint.axis, _rates(joint, qd)
        v.append(v_p + np.cross(w_p, poses[j][:3, 3] - p_p) + (rate * z if joint.kind == "prismatic" else 0.0))
        w.append(w_p + (rate * z if joint.kind == "revolute" else 0.0))
    return w, v


def _com_jacobian_rates(
    chain: Chain, poses: list[np.ndarray], w: list[np.ndarray], v: list[np.ndarray], j: int, p_c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(J̇ᵥ, J̇ω) of body j's centre of mass: d/dt of zₖ × (p_C − pₖ) and zₖ, with żₖ = ωₖ × zₖ."""
    v_c = v[j] + np.cross(w[j], p_c - poses[j][:3, 3])
    dJv, dJw = np.zeros((3, chain.ndof)), np.zeros((3, chain.ndof))
    for k in _ancestors(chain, j):
        joint = chain.joints[k]
        if joint.dof is None or joint.kind == "fixed":
            continue
        z = poses[k][:3, :3] @ joint.axis
        dz = np.cross(w[k], z)
        if joint.kind == "revolute":
            p_k = poses[k][:3, 3]
            dJv[:, joint.dof] += joint.multiplier * (np.cross(dz, p_c - p_k) + np.cross(z, v_c - v[k]))
            dJw[:, joint.dof] += joint.multiplier * dz
        else:
            dJv[:, joint.dof] += joint.multiplier * dz
    return dJv, dJw


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def coriolis_matrix(chain: Chain, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """C(q, q̇) (ndof × ndof), the Christoffel-symbol factorisation (module docstring)."""
    poses = joint_poses(chain, q)
    w, v = _velocities(chain, poses, qd)
    C = np.zeros((chain.ndof, chain.ndof))
    for j, joint in enumerate(chain.joints):
        body = _body(joint)
        Jv, Jw, p_c = _com_jacobians(chain, poses, j)
        dJv, dJw = _com_jacobian_rates(chain, poses, w, v, j, p_c)
        R = poses[j][:3, :3]
        I_w = R @ body.inertia @ R.T
        Wx = _skew(w[j])
        B = 0.5 * (Wx @ I_w - I_w @ Wx - _skew(I_w @ w[j]))
        C += body.mass * Jv.T @ dJv + Jw.T @ (I_w @ dJw + B @ Jw)
    return C


def gravity_torques(chain: Chain, q: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """g(q) = −Σ mᵢ·Jᵥᵢᵀ·g: the torques that hold the bodies still (the gradient of the potential energy)."""
    poses = joint_poses(chain, q)
    tau = np.zeros(chain.ndof)
    for j, joint in enumerate(chain.joints):
        Jv, _, _ = _com_jacobians(chain, poses, j)
        tau -= _body(joint).mass * Jv.T @ np.asarray(gravity, dtype=float)
    return tau


def potential_energy(chain: Chain, q: np.ndarray, gravity: np.ndarray) -> float:
    """U(q) = −Σ mᵢ·gᵀ·p_Cᵢ (J)."""
    poses = joint_poses(chain, q)
    return -sum(
        _body(joint).mass * float(np.asarray(gravity) @ (poses[j][:3, :3] @ _body(joint).com + poses[j][:3, 3]))
        for j, joint in enumerate(chain.joints)
    )


def with_payload(chain: Chain, frame: str, mass: float, com: np.ndarray, inertia: np.ndarray) -> Chain:
    """The chain with a rigid body fixed to ``frame`` (``com`` and ``inertia`` about it in the frame's axes)."""
    j, placement = chain.frames[frame]
    payload = ChainJoint(
        name="payload",
        parent=j,
        origin=np.asarray(placement, dtype=float),
        kind="fixed",
        axis=np.array([1.0, 0.0, 0.0]),
        dof=None,
        body=LinkInertia(float(mass), np.asarray(com, dtype=float), np.asarray(inertia, dtype=float)),
    )
    return replace(chain, joints=(*chain.joints, payload))
