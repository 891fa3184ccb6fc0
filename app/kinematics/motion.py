"""Tip velocity, joint rates from a tip twist, and statics (τ = Jᵀ·F).

Twists are [v; ω], wrenches [f; n]; both are expressed like the Jacobian they
go with (same point, same axes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidInput
from .robot import Robot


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
    rcond: float = 1e-10,
) -> InverseVelocity:
    """Solve J·q̇ ≈ V on the selected rows.

    ``pinv``: q̇ = J⁺·V (least squares, minimum norm; Corke seed 004).
    ``dls``: q̇ = Jᵀ(J·Jᵀ + λ²I)⁻¹·V with λ = ``damping`` (finite at singularities).
    ``qdot_null`` adds (I − J⁺J)·q̇₀, its projection onto the null space of the selected rows.
    """
    mask = np.ones(6, dtype=bool) if axes is None else np.asarray(axes, dtype=bool)
    Js, Vs = J[mask], twist[mask]
    if method == "pinv":
        qdot = np.linalg.pinv(Js, rcond=rcond) @ Vs
    elif method == "dls":
        m = Js.shape[0]
        qdot = Js.T @ np.linalg.solve(Js @ Js.T + damping**2 * np.eye(m), Vs)
    else:
        raise InvalidInput(f"method must be 'pinv' or 'dls'; got {method!r}")
    if qdot_null is not None:
        J_pinv = np.linalg.pinv(Js, rcond=rcond)
        qdot = qdot + (np.eye(J.shape[1]) - J_pinv @ Js) @ qdot_null
    achieved = J @ qdot
    return InverseVelocity(qdot, achieved, float(np.linalg.norm((twist - achieved)[mask])))


def generalized_gravity(robot: Robot, q: np.ndarray) -> np.ndarray:
    """g(q) (dof,), the joint torques that hold the robot still against gravity (N·m, N)."""
    return pin.computeGeneralizedGravity(robot.model, robot.data, q).copy()


def transmitted_wrenches(
    robot: Robot, q: np.ndarray, joint_id: int, X_JP: pin.SE3, wrench_P: np.ndarray, gravity: bool
) -> np.ndarray:
    """Craig's [fᵢ; nᵢ] per degree of freedom: the wrench joint i's parent exerts on its link, in joint i's frame.

    ``wrench_P`` is the wrench the end effector applies to its environment, at
    the point frame P (placement ``X_JP`` in joint ``joint_id``) in P's axes. Computed with RNEA at rest: the
    environment pushes back with −F on the frame's body; with ``gravity`` the
    links' weights are included too.
    """
    model, data = robot.model, robot.data
    f_ext = [pin.Force.Zero() for _ in range(model.njoints)]
    f_ext[joint_id] = X_JP.act(pin.Force(-wrench_P[:3], -wrench_P[3:]))
    zero = np.zeros(model.nv)
    pin.rnea(model, data, q, zero, zero, f_ext)
    loaded = np.array([data.f[j.id].vector for j in robot.joints]).reshape(robot.dof, 6)
    if gravity:
        return loaded
    pin.rnea(model, data, q, zero, zero)  # weights alone; loads at rest add linearly
    weights = np.array([data.f[j.id].vector for j in robot.joints]).reshape(robot.dof, 6)
    return loaded - weights
