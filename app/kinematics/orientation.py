"""Orientation angles and their rate map B(φ), for analytical Jacobians.

ω (world axes) = B(φ)·φ̇, so φ̇ = B(φ)⁻¹·ω (Siciliano §3.6). Conventions:
``rpy`` R = Rz(yaw)·Ry(pitch)·Rx(roll) → [roll, pitch, yaw];
``rpy_xyz`` R = Rx(r)·Ry(p)·Rz(y) → [r, p, y];
``euler_zyz`` R = Rz(φ)·Ry(ϑ)·Rz(ψ) → [φ, ϑ, ψ].
B is singular at pitch = ±π/2 (both RPY forms) and at ϑ = 0 or π (ZYZ).
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInput
from .spatial import rpy_from_rotations

REPRESENTATION_SINGULARITY_TOL = 1e-8


def angles(kind: str, R: np.ndarray) -> np.ndarray:
    """The three angles of rotation ``R`` in convention ``kind``."""
    if kind == "rpy":
        return rpy_from_rotations(R)
    if kind == "rpy_xyz":
        cy = np.hypot(R[0, 0], R[0, 1])
        return np.array([np.arctan2(-R[1, 2], R[2, 2]), np.arctan2(R[0, 2], cy), np.arctan2(-R[0, 1], R[0, 0])])
    if kind == "euler_zyz":
        s = np.hypot(R[2, 0], R[2, 1])
        return np.array([np.arctan2(R[1, 2], R[0, 2]), np.arctan2(s, R[2, 2]), np.arctan2(R[2, 1], -R[2, 0])])
    raise InvalidInput(f"orientation must be one of rpy, rpy_xyz, euler_zyz; got {kind!r}")


def rate_map(kind: str, phi: np.ndarray) -> np.ndarray:
    """B(φ), 3×3."""
    s, c = np.sin(phi), np.cos(phi)
    if kind == "rpy":
        return np.array([[c[2] * c[1], -s[2], 0.0], [s[2] * c[1], c[2], 0.0], [-s[1], 0.0, 1.0]])
    if kind == "rpy_xyz":
        return np.array([[1.0, 0.0, s[1]], [0.0, c[0], -c[1] * s[0]], [0.0, s[0], c[1] * c[0]]])
    return np.array([[0.0, -s[0], c[0] * s[1]], [0.0, c[0], s[0] * s[1]], [1.0, 0.0, c[1]]])


def rate_map_dot(kind: str, phi: np.ndarray, phi_dot: np.ndarray) -> np.ndarray:
    """dB/dt at (φ, φ̇), 3×3."""
    s, c = np.sin(phi), np.cos(phi)
    d = phi_dot
    if kind == "rpy":
        return np.array(
            [
                [-s[2] * c[1] * d[2] - c[2] * s[1] * d[1], -c[2] * d[2], 0.0],
                [c[2] * c[1] * d[2] - s[2] * s[1] * d[1], -s[2] * d[2], 0.0],
                [-c[1] * d[1], 0.0, 0.0],
            ]
        )
    if kind == "rpy_xyz":
        return np.array(
            [
                [0.0, 0.0, c[1] * d[1]],
                [0.0, -s[0] * d[0], s[1] * s[0] * d[1] - c[1] * c[0] * d[0]],
                [0.0, c[0] * d[0], -s[1] * c[0] * d[1] - c[1] * s[0] * d[0]],
            ]
        )
    return np.array(
        [
            [0.0, -c[0] * d[0], -s[0] * s[1] * d[0] + c[0] * c[1] * d[1]],
            [0.0, -s[0] * d[0], c[0] * s[1] * d[0] + s[0] * c[1] * d[1]],
            [0.0, 0.0, -s[1] * d[1]],
        ]
    )


def check_representation(kind: str, phi: np.ndarray) -> None:
    """422 at a representation singularity, where B(φ) has no inverse."""
    det = float(np.linalg.det(rate_map(kind, phi)))
    if abs(det) < REPRESENTATION_SINGULARITY_TOL:
        where = "θ = 0 or π" if kind == "euler_zyz" else "pitch = ±90°"
        raise InvalidInput(
            f"the {kind} angles {np.round(phi, 6).tolist()} are at a representation singularity ({where}): "
            "angle rates are undefined there; use kind 'geometric' or another orientation convention"
        )
