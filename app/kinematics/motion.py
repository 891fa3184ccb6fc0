"""Joint rates from a tip twist, and statics (τ = Jᵀ·F, gravity, transmitted wrenches).

Twists are [v; ω], wrenches [f; n]; both are expressed like the Jacobian they
go with (same point, same axes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidInput
from .robot import JointInfo

RCOND = 1e-10  # singular values at or below RCOND·σmax count as zero (pinv, null space, dls at λ = 0)


@dataclass(frozen=True)
class InverseVelocity:
    """q̇ for a requested twist, the twist it really gives (J·q̇), and the miss on the selected axes."""

    qdot: np.ndarray
    achieved_twist: np.ndarray
    residual: float


def joint_rates_from_twist(
    J: np.ndarray,
    twist: np.ndarray,
    method: str = "pinv",
    damping: float = 0.0,
    axes: np.ndarray | None = None,
    qdot_null: np.ndarray | None = None,
) -> InverseVelocity:
    """Solve J·q̇ ≈ V on the selected rows, through one SVD J_s = U·Σ·Vᵀ (stable at singularities).

    ``pinv``: q̇ = J⁺·V (least squares, minimum norm; Corke seed 004), σ ≤ RCOND·σmax dropped.
    ``dls``: q̇ = Jᵀ(J·Jᵀ + λ²I)⁻¹·V = Σ σᵢ/(σᵢ² + λ²)·vᵢ·uᵢᵀ·V with λ = ``damping``: finite at
    singularities for λ > 0; λ = 0 is its limit, the pseudo-inverse. Any λ, however large, stays finite.
    Singular values at rounding level (≤ RCOND·σmax) are zeros in both methods, whose gain is 0.
    ``qdot_null`` adds (I − J⁺J)·q̇₀, its projection onto the null space of the selected rows.
    """
    mask = np.ones(6, dtype=bool) if axes is None else np.asarray(axes, dtype=bool)
    Js, Vs = J[mask], twist[mask]
    U, s, Vt = np.linalg.svd(Js, full_matrices=False)
    kept = s > RCOND * (s[0] if s.size else 0.0)
    if method == "pinv" or (method == "dls" and damping == 0.0):
        gains = np.divide(1.0, s, out=np.zeros_like(s), where=kept)
    elif method == "dls":
        with np.errstate(over="ignore"):  # λ² = inf for absurd λ: the gain is then 0, as it tends to be
            gains = np.where(kept, s / (s * s + damping * damping), 0.0)  # σ at rounding level is a true 0
    else:
        raise InvalidInput(f"method must be 'pinv' or 'dls'; got {method!r}")
    qdot = Vt.T @ (gains * (U.T @ Vs))
    if qdot_null is not None:
        V_r = Vt[kept].T  # row space of J_s
        qdot = qdot + qdot_null - V_r @ (V_r.T @ qdot_null)
    achieved = J @ qdot
    return InverseVelocity(qdot, achieved, float(np.linalg.norm((twist - achieved)[mask])))


def transmitted_wrenches(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    joints: list[JointInfo],
    joint_id: int,
    X_JP: pin.SE3,
    wrench_P: np.ndarray,
    gravity: bool,
    loads: list[pin.Force] | None = None,
) -> np.ndarray:
    """Craig's [fᵢ; nᵢ] per degree of freedom: the wrench joint i's parent exerts on its link, in joint i's frame.

    ``wrench_P`` is the wrench the end effector applies to its environment, at
    the point frame P (placement ``X_JP`` in joint ``joint_id``) in P's axes. Computed with RNEA at rest at
    ``q``: the environment pushes back with −F on the frame's body; with ``gravity`` the links' weights are
    included too, and ``loads`` (per joint, in its frame, acting on its body: a payload's weight).
    """
    f_ext = [pin.Force(f) for f in loads] if loads is not None else [pin.Force.Zero() for _ in range(model.njoints)]
    f_ext[joint_id] = f_ext[joint_id] + X_JP.act(pin.Force(-wrench_P[:3], -wrench_P[3:]))
    zero = np.zeros(model.nv)
    pin.rnea(model, data, q, zero, zero, f_ext)
    loaded = np.array([data.f[j.id].vector for j in joints]).reshape(len(joints), 6)
    if gravity:
        return loaded
    pin.rnea(model, data, q, zero, zero)  # weights alone; loads at rest add linearly
    weights = np.array([data.f[j.id].vector for j in joints]).reshape(len(joints), 6)
    return loaded - weights
