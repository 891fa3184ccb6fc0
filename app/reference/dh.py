"""Denavit–Hartenberg forward kinematics, both conventions, as in the textbooks.

A DH row is a mapping with ``type`` ("revolute" | "prismatic"), ``a``, ``alpha``,
``d``, ``theta`` and optional ``offset`` (metres, radians). For a revolute row
θ = theta + offset + qᵢ; for a prismatic row d = d + offset + qᵢ.

- standard (Denavit–Hartenberg, Corke's ``SerialLink``):
  ⁱ⁻¹Aᵢ = Rz(θᵢ)·Tz(dᵢ)·Tx(aᵢ)·Rx(αᵢ)
- modified (Craig eq. 3.6): ⁱ⁻¹Tᵢ = Rx(αᵢ₋₁)·Tx(aᵢ₋₁)·Rz(θᵢ)·Tz(dᵢ),
  where row i holds αᵢ₋₁ and aᵢ₋₁ in its ``alpha`` and ``a``.

Frame i is the textbook's link frame {i}; the tip is base·⁰Tₙ·tool.

Optional inertial data per row, Corke's ``Link``: ``m`` (kg), ``r`` (centre of
mass in link frame {i}, m), ``I`` (about the centre of mass in {i}'s axes,
kg·m²: 3×3 or [Ixx, Iyy, Izz, Ixy, Iyz, Ixz]).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .chain import Chain, ChainJoint, LinkInertia
from .rotations import trans, trotx, trotz

DHRow = Mapping[str, Any]


def link_transform(row: DHRow, qi: float, convention: str) -> np.ndarray:
    """ⁱ⁻¹Tᵢ of one row at joint value ``qi``, shape (4, 4)."""
    theta, d = row_theta_d(row, qi)
    a, alpha = float(row["a"]), float(row["alpha"])
    if convention == "standard":
        return trotz(theta) @ trans(z=d) @ trans(x=a) @ trotx(alpha)
    if convention == "modified":
        return trotx(alpha) @ trans(x=a) @ trotz(theta) @ trans(z=d)
    raise ValueError(f"unknown DH convention {convention!r}")


def row_theta_d(row: DHRow, qi: float) -> tuple[float, float]:
    """(θ, d) of a row at joint value ``qi``: the joint variable adds to θ or d, as does ``offset``."""
    offset = float(row.get("offset") or 0.0)
    if row["type"] == "revolute":
        return float(row["theta"]) + offset + qi, float(row["d"])
    return float(row["theta"]), float(row["d"]) + offset + qi


def link_inertia(row: DHRow, link_to_joint: np.ndarray) -> LinkInertia | None:
    """The row's body in its joint frame, given link frame {i}'s placement there (None without ``m``)."""
    if row.get("m") is None:
        return None
    R, p = link_to_joint[:3, :3], link_to_joint[:3, 3]
    r = np.asarray(row.get("r") or [0.0, 0.0, 0.0], dtype=float)
    raw = row.get("I")
    if raw is None:
        inertia = np.zeros((3, 3))
    elif np.ndim(raw) == 2:
        inertia = np.asarray(raw, dtype=float)
    else:
        xx, yy, zz, xy, yz, xz = (float(x) for x in raw)
        inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return LinkInertia(float(row["m"]), R @ r + p, R @ inertia @ R.T)


def dh_forward_kinematics(
    links: Sequence[DHRow],
    q: np.ndarray,
    convention: str,
    base: np.ndarray | None = None,
    tool: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """World poses of frames ``base``, ``link1``…``linkN`` and ``tool`` (4×4 each)."""
    T = np.eye(4) if base is None else np.asarray(base, dtype=float)
    poses = {"base": T.copy()}
    for i, (row, qi) in enumerate(zip(links, q, strict=True), start=1):
        T = T @ link_transform(row, float(qi), convention)
        poses[f"link{i}"] = T.copy()
    poses["tool"] = T @ (np.eye(4) if tool is None else np.asarray(tool, dtype=float))
    return poses


def chain_from_dh(
    links: Sequence[DHRow],
    convention: str,
    base: np.ndarray | None = None,
    tool: np.ndarray | None = None,
) -> Chain:
    """The DH table as a :class:`Chain` whose joints move about their own z axis.

    The joint frame of row i sits where its variable acts: for the modified
    convention it is Craig's frame {i}; for the standard convention it is frame
    {i-1} turned by θᵢ and slid by dᵢ, and {i} = joint frame · Tx(aᵢ)·Rx(αᵢ).
    """
    base_T = np.eye(4) if base is None else np.asarray(base, dtype=float)
    joints: list[ChainJoint] = []
    frames: dict[str, tuple[int, np.ndarray]] = {"base": (-1, base_T)}
    carry = base_T  # placement of the next joint's fixed part, in the previous joint frame
    z = np.array([0.0, 0.0, 1.0])
    for i, row in enumerate(links):
        revolute = row["type"] == "revolute"
        theta0, d0 = row_theta_d(row, 0.0)
        a, alpha = float(row["a"]), float(row["alpha"])
        screw = trotz(theta0) @ trans(z=d0)  # Rz and Tz commute: one constant screw about z
        if convention == "modified":
            fixed, after = trotx(alpha) @ trans(x=a) @ screw, np.eye(4)
        elif convention == "standard":
            fixed, after = screw, trans(x=a) @ trotx(alpha)
        else:
            raise ValueError(f"unknown DH convention {convention!r}")
        joints.append(
            ChainJoint(
                name=f"joint{i + 1}",
                parent=i - 1,
                origin=carry @ fixed,
                kind="revolute" if revolute else "prismatic",
                axis=z,
                dof=i,
                body=link_inertia(row, after),
            )
        )
        frames[f"link{i + 1}"] = (i, after)
        carry = after
    tool_T = np.eye(4) if tool is None else np.asarray(tool, dtype=float)
    frames["tool"] = (len(links) - 1, carry @ tool_T)
    return Chain(joints=tuple(joints), frames=frames, ndof=len(links))
