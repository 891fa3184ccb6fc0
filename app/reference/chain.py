"""A kinematic tree of 1-DoF joints and the textbook algorithms on it.

Every joint j has a frame {j}: its placement in the parent joint's frame is
``origin`` (at zero joint value) followed by the joint's own motion — a rotation
about ``axis`` (revolute) or a slide along it (prismatic), ``axis`` being a
unit vector in {j}. The joint value is ``multiplier·q[dof] + offset`` (mimic
joints share a ``dof``). Named frames are rigidly attached to a joint frame
(or to the world, joint index -1).

Algorithms, all returning twists as [v; ω] and wrenches as [f; n]:

- :func:`forward_kinematics` — world poses ⁰T_j of joints and named frames;
- :func:`geometric_jacobian` — ⁰J from zⱼ × (pₑ − pⱼ) (Siciliano eq. 3.30);
- :func:`spatial_jacobian` — columns [−zⱼ × pⱼ; zⱼ] (Murray, Li & Sastry eq. 3.55);
- :func:`velocity_propagation_jacobian` — ᴺJ and ⁰J by Craig's link-to-link
  propagation (Craig eqs. 5.45–5.48);
- :func:`static_force_propagation` — Craig's fᵢ, nᵢ and τᵢ (eqs. 5.80–5.82).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .rotations import homogeneous, rot_axis, skew


@dataclass(frozen=True)
class LinkInertia:
    """The rigid body moving with a joint frame: ``mass`` (kg), centre of mass ``com`` (m, joint frame) and
    ``inertia`` (3×3, kg·m²) about the centre of mass in the joint frame's axes."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class ChainJoint:
    """One joint of a :class:`Chain` (see the module docstring); ``body`` is what moves with its frame."""

    name: str
    parent: int
    origin: np.ndarray
    kind: str  # "revolute" | "prismatic" | "fixed"
    axis: np.ndarray
    dof: int | None
    multiplier: float = 1.0
    offset: float = 0.0
    body: LinkInertia | None = None


@dataclass(frozen=True)
class Chain:
    """Joints in topological order (parents first) and named frames."""

    joints: tuple[ChainJoint, ...]
    frames: dict[str, tuple[int, np.ndarray]] = field(default_factory=dict)
    ndof: int = 0

    def joint_value(self, j: int, q: np.ndarray) -> float:
        joint = self.joints[j]
        if joint.dof is None:
            return joint.offset  # a joint fixed at a value (0 for a fixed joint)
        return joint.multiplier * float(q[joint.dof]) + joint.offset

    def local_transform(self, j: int, q: np.ndarray) -> np.ndarray:
        """ʲ⁻¹T_j: the joint frame in its parent joint's frame at ``q``."""
        joint = self.joints[j]
        value = self.joint_value(j, q)
        if joint.kind == "revolute":
            motion = homogeneous(R=rot_axis(joint.axis, value))
        elif joint.kind == "prismatic":
            motion = homogeneous(p=np.asarray(joint.axis) * value)
        else:
            motion = np.eye(4)
        return joint.origin @ motion

    def path(self, frame: str) -> list[int]:
        """Joint indices from the root to ``frame``'s joint."""
        j = self.frames[frame][0]
        out = []
        while j >= 0:
            out.append(j)
            j = self.joints[j].parent
        return out[::-1]


def joint_poses(chain: Chain, q: np.ndarray) -> list[np.ndarray]:
    """⁰T_j for every joint frame, shape (4, 4) each."""
    poses: list[np.ndarray] = []
    for j, joint in enumerate(chain.joints):
        parent = np.eye(4) if joint.parent < 0 else poses[joint.parent]
        poses.append(parent @ chain.local_transform(j, q))
    return poses


def forward_kinematics(chain: Chain, q: np.ndarray) -> dict[str, np.ndarray]:
    """⁰T of every named frame at ``q``."""
    poses = joint_poses(chain, q)
    out = {}
    for name, (j, placement) in chain.frames.items():
        out[name] = (np.eye(4) if j < 0 else poses[j]) @ placement
    return out


def _axis_world(chain: Chain, poses: list[np.ndarray], j: int) -> tuple[np.ndarray, np.ndarray]:
    """(zⱼ, pⱼ): the joint axis and a point on it, world coordinates."""
    T = poses[j]
    return T[:3, :3] @ chain.joints[j].axis, T[:3, 3]


def point_jacobian(chain: Chain, q: np.ndarray, frame: str, p_e: np.ndarray) -> np.ndarray:
    """Jacobian (6 × ndof) of the point of ``frame``'s body at world position ``p_e``, world axes.

    Column of joint j: [zⱼ × (pₑ − pⱼ); zⱼ] if revolute, [zⱼ; 0] if prismatic (Siciliano eq. 3.30),
    with zⱼ the joint axis and pⱼ a point on it; only joints on the path to ``frame`` contribute.
    """
    poses = joint_poses(chain, q)
    J = np.zeros((6, chain.ndof))
    for j in chain.path(frame):
        joint = chain.joints[j]
        if joint.dof is None or joint.kind == "fixed":
            continue
        z, p = _axis_world(chain, poses, j)
        if joint.kind == "revolute":
            column = np.concatenate([np.cross(z, p_e - p), z])
        else:
            column = np.concatenate([z, np.zeros(3)])
        J[:, joint.dof] += joint.multiplier * column
    return J


def geometric_jacobian(chain: Chain, q: np.ndarray, frame: str, point: np.ndarray | None = None) -> np.ndarray:
    """⁰J (6 × ndof) of ``frame``'s origin (+ ``point`` in frame coordinates), world axes."""
    T_e = forward_kinematics(chain, q)[frame]
    p_e = T_e[:3, 3] + (T_e[:3, :3] @ point if point is not None else 0.0)
    return point_jacobian(chain, q, frame, p_e)


def spatial_jacobian(chain: Chain, q: np.ndarray, frame: str) -> np.ndarray:
    """Spatial Jacobian (6 × ndof): the point Jacobian of the body point at the world origin.

    Column of joint j: [−zⱼ × pⱼ; zⱼ] if revolute, [zⱼ; 0] if prismatic (Murray, Li & Sastry eq. 3.55).
    """
    return point_jacobian(chain, q, frame, np.zeros(3))


def velocity_propagation_jacobian(
    chain: Chain, q: np.ndarray, frame: str, point: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(ᴺJ, ⁰J) by Craig's outward velocity propagation, for unit joint rates.

    ⁱ⁺¹ω = ⁱ⁺¹Rᵢ ⁱω + θ̇ ẑ,  ⁱ⁺¹v = ⁱ⁺¹Rᵢ (ⁱv + ⁱω × ⁱPᵢ₊₁) + ḋ ẑ, with ẑ the
    joint axis; every quantity is a 3 × ndof matrix of coefficients of q̇.
    ᴺJ is expressed in ``frame`` (at the point), ⁰J = diag(⁰R_N, ⁰R_N) ᴺJ.
    """
    w = np.zeros((3, chain.ndof))
    v = np.zeros((3, chain.ndof))
    R0 = np.eye(3)
    for j in chain.path(frame):
        T = chain.local_transform(j, q)
        R, P = T[:3, :3], T[:3, 3]
        joint = chain.joints[j]
        v = R.T @ (v + np.cross(w, P, axis=0))
        w = R.T @ w
        if joint.dof is not None and joint.kind != "fixed":
            rate = np.zeros(chain.ndof)
            rate[joint.dof] = joint.multiplier
            if joint.kind == "revolute":
                w = w + np.outer(joint.axis, rate)
            else:
                v = v + np.outer(joint.axis, rate)
        R0 = R0 @ R
    placement = chain.frames[frame][1].copy()
    if point is not None:
        placement = placement @ homogeneous(p=point)
    R, P = placement[:3, :3], placement[:3, 3]
    v = R.T @ (v + np.cross(w, P, axis=0))
    w = R.T @ w
    R0 = R0 @ R
    J_N = np.vstack([v, w])
    J_0 = np.vstack([R0 @ v, R0 @ w])
    return J_N, J_0


def static_force_propagation(
    chain: Chain, q: np.ndarray, frame: str, wrench_N: np.ndarray
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Craig's inward static force propagation for a wrench ᴺF = [f; n] at ``frame``.

    ``wrench_N`` is the wrench the end effector applies to its environment,
    expressed in ``frame`` at its origin (Craig's ᴺ⁺¹f, ᴺ⁺¹n).
    fᵢ = ⁱRᵢ₊₁ fᵢ₊₁,  nᵢ = ⁱRᵢ₊₁ nᵢ₊₁ + ⁱPᵢ₊₁ × fᵢ,  τᵢ = nᵢᵀ ẑᵢ (or fᵢᵀ ẑᵢ).
    Returns τ (ndof) and, per joint index, the wrench [fᵢ; nᵢ] that the joint
    transmits to its link, in the joint's frame.
    """
    placement = chain.frames[frame][1]
    R, P = placement[:3, :3], placement[:3, 3]
    f = R @ wrench_N[:3]
    n = R @ wrench_N[3:] + np.cross(P, f)
    tau = np.zeros(chain.ndof)
    transmitted: dict[int, np.ndarray] = {}
    for j in reversed(chain.path(frame)):
        joint = chain.joints[j]
        transmitted[j] = np.concatenate([f, n])
        if joint.dof is not None and joint.kind != "fixed":
            torque = n @ joint.axis if joint.kind == "revolute" else f @ joint.axis
            tau[joint.dof] += joint.multiplier * torque
        T = chain.local_transform(j, q)
        R, P = T[:3, :3], T[:3, 3]
        f = R @ f
        n = R @ n + np.cross(P, f)
    return tau, transmitted


__all__ = [
    "Chain",
    "ChainJoint",
    "LinkInertia",
    "forward_kinematics",
    "geometric_jacobian",
    "joint_poses",
    "point_jacobian",
    "spatial_jacobian",
    "static_force_propagation",
    "velocity_propagation_jacobian",
    "skew",
]
