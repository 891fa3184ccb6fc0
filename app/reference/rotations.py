"""Rotations, homogeneous transforms and orientation angles, written out plainly.

Conventions: R maps vectors from the rotated frame into the reference frame
(R = ᴬR_B); T = [[R, p], [0, 1]] is ᴬT_B. Quaternions are [x, y, z, w].
Orientation angles (all in radians):

- ``rpy``      [roll, pitch, yaw], R = Rz(yaw)·Ry(pitch)·Rx(roll)   (URDF/ROS)
- ``rpy_xyz``  [r, p, y],          R = Rx(r)·Ry(p)·Rz(y)            (Corke's seed)
- ``euler_zyz`` [φ, ϑ, ψ],         R = Rz(φ)·Ry(ϑ)·Rz(ψ)            (Siciliano)

``angular_velocity_map(kind, angles)`` is B(φ) with ω_world = B(φ)·φ̇.
"""

from __future__ import annotations

import numpy as np

ANGLE_KINDS = ("rpy", "rpy_xyz", "euler_zyz")


def rotx(a: float) -> np.ndarray:
    """Rotation about x by ``a`` rad, shape (3, 3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def roty(a: float) -> np.ndarray:
    """Rotation about y by ``a`` rad, shape (3, 3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotz(a: float) -> np.ndarray:
    """Rotation about z by ``a`` rad, shape (3, 3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_axis(axis: np.ndarray, a: float) -> np.ndarray:
    """Rodrigues' formula: rotation by ``a`` rad about the unit vector ``axis``."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    K = skew(k)
    return np.eye(3) + np.sin(a) * K + (1.0 - np.cos(a)) * (K @ K)


def skew(v: np.ndarray) -> np.ndarray:
    """S(v), the matrix with S(v)·u = v × u."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def homogeneous(R: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    """T = [[R, p], [0, 1]], shape (4, 4)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Pure translation, shape (4, 4)."""
    return homogeneous(p=np.array([x, y, z], dtype=float))


def trotx(a: float) -> np.ndarray:
    return homogeneous(rotx(a))


def troty(a: float) -> np.ndarray:
    return homogeneous(roty(a))


def trotz(a: float) -> np.ndarray:
    return homogeneous(rotz(a))


def matrix_from_angles(kind: str, angles: np.ndarray) -> np.ndarray:
    """R from orientation angles of the given ``kind`` (see module docstring)."""
    a, b, c = angles
    if kind == "rpy":
        return rotz(c) @ roty(b) @ rotx(a)
    if kind == "rpy_xyz":
        return rotx(a) @ roty(b) @ rotz(c)
    if kind == "euler_zyz":
        return rotz(a) @ roty(b) @ rotz(c)
    raise ValueError(f"unknown angle kind {kind!r}")


def angles_from_matrix(kind: str, R: np.ndarray) -> np.ndarray:
    """Orientation angles of ``R`` (the principal solution: pitch in [-π/2, π/2], ϑ in [0, π])."""
    if kind == "rpy":  # R = Rz(y) Ry(p) Rx(r): R[2,0] = -sin p
        return np.array(
            [
                np.arctan2(R[2, 1], R[2, 2]),
                np.arctan2(-R[2, 0], np.hypot(R[2, 1], R[2, 2])),
                np.arctan2(R[1, 0], R[0, 0]),
            ]
        )
    if kind == "rpy_xyz":  # R = Rx(r) Ry(p) Rz(y): R[0,2] = sin p
        return np.array(
            [
                np.arctan2(-R[1, 2], R[2, 2]),
                np.arctan2(R[0, 2], np.hypot(R[1, 2], R[2, 2])),
                np.arctan2(-R[0, 1], R[0, 0]),
            ]
        )
    if kind == "euler_zyz":  # R = Rz(φ) Ry(ϑ) Rz(ψ): R[2,2] = cos ϑ
        return np.array(
            [
                np.arctan2(R[1, 2], R[0, 2]),
                np.arctan2(np.hypot(R[0, 2], R[1, 2]), R[2, 2]),
                np.arctan2(R[2, 1], -R[2, 0]),
            ]
        )
    raise ValueError(f"unknown angle kind {kind!r}")


def angular_velocity_map(kind: str, angles: np.ndarray) -> np.ndarray:
    """B(φ), shape (3, 3), with ω (world axes) = B(φ)·φ̇ (Siciliano eq. 3.64; Corke's seed)."""
    a, b, c = angles
    if kind == "rpy":  # ω = ẏ z + ṗ Rz(y) y + ṙ Rz(y)Ry(p) x
        return np.array(
            [
                [np.cos(c) * np.cos(b), -np.sin(c), 0.0],
                [np.sin(c) * np.cos(b), np.cos(c), 0.0],
                [-np.sin(b), 0.0, 1.0],
            ]
        )
    if kind == "rpy_xyz":  # the seed's B(Γ)
        return np.array(
            [
                [1.0, 0.0, np.sin(b)],
                [0.0, np.cos(a), -np.cos(b) * np.sin(a)],
                [0.0, np.sin(a), np.cos(b) * np.cos(a)],
            ]
        )
    if kind == "euler_zyz":
        return np.array(
            [
                [0.0, -np.sin(a), np.cos(a) * np.sin(b)],
                [0.0, np.cos(a), np.sin(a) * np.sin(b)],
                [1.0, 0.0, np.cos(b)],
            ]
        )
    raise ValueError(f"unknown angle kind {kind!r}")


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [x, y, z, w] of R with w ≥ 0 (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    quat = np.array(q)
    return quat if quat[3] >= 0 else -quat


def matrix_from_quaternion(quat: np.ndarray) -> np.ndarray:
    """R of a unit quaternion [x, y, z, w]."""
    x, y, z, w = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
