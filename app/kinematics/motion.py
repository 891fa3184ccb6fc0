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
NULL_GRADIENT = 1e-3  # m per rad (or per m): a null space that moves a pair apart by no more than this is not used


@dataclass(frozen=True)
class InverseVelocity:
    """q̇ for a requested twist, the twist it really gives (J·q̇), and the miss on the selected axes."""

    qdot: np.ndarray
    achieved_twist: np.ndarray
    residual: float
    pushed: bool = False  # a null-space term was added to keep a distance growing (``separate``)


def joint_rates_from_twist(
    J: np.ndarray,
    twist: np.ndarray,
    method: str = "pinv",
    damping: float = 0.0,
    axes: np.ndarray | None = None,
    qdot_null: np.ndarray | None = None,
    separate: tuple[np.ndarray, float] | None = None,
) -> InverseVelocity:
    """Solve J·q̇ ≈ V on the selected rows, through one SVD J_s = U·Σ·Vᵀ (stable at singularities).

    ``pinv``: q̇ = J⁺·V (least squares, minimum norm; Corke seed 004), σ ≤ RCOND·σmax dropped.
    ``dls``: q̇ = Jᵀ(J·Jᵀ + λ²I)⁻¹·V = Σ σᵢ/(σᵢ² + λ²)·vᵢ·uᵢᵀ·V with λ = ``damping``: finite at
    singularities for λ > 0; λ = 0 is its limit, the pseudo-inverse. Any λ, however large, stays finite.
    Singular values at rounding level (≤ RCOND·σmax) are zeros in both methods, whose gain is 0.
    ``qdot_null`` adds (I − J⁺J)·q̇₀, its projection onto the null space of the selected rows.
    ``separate`` = (g, r): a distance's gradient g = ∂d/∂q and the least rate r (m/s) it must grow at: where
    ḋ = g·q̇ is below r, q̇ gains α·N·gᵀ (N = I − J⁺J) with α = (r − g·q̇)/(g·N·gᵀ), the least-norm null-space
    motion that makes ḋ = r, which leaves J·q̇ on the selected rows as it was; nothing where ‖N·gᵀ‖ is at most
    NULL_GRADIENT (no null space, or one that barely moves the pair: the push's rates grow as 1/‖N·gᵀ‖).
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
    V_r = Vt[kept].T  # row space of J_s
    if qdot_null is not None:
        qdot = qdot + qdot_null - V_r @ (V_r.T @ qdot_null)
    pushed = False
    if separate is not None:
        g, rate = separate
        Ng = g - V_r @ (V_r.T @ g)
        shortfall = rate - float(g @ qdot)
        if shortfall > 0 and np.linalg.norm(Ng) > NULL_GRADIENT:
            qdot = qdot + (shortfall / float(g @ Ng)) * Ng  # g·N·gᵀ = ‖N·gᵀ‖² > 0
            pushed = True
    achieved = J @ qdot
    return InverseVelocity(qdot, achieved, float(np.linalg.norm((twist - achieved)[mask])), pushed)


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
