"""Poses and 6×6 twist/wrench maps on top of Pinocchio's SE3.

Poses come in as any one of the contract's forms and go out as
``{"matrix", "translation", "rotation", "quaternion", "rpy"}``; quaternions are
[x, y, z, w]; ``rpy`` is the URDF convention R = Rz(yaw)·Ry(pitch)·Rx(roll).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import InvalidInput

ORTHONORMAL_TOL = 1e-6
SMALL_BATCH = 16


def _array(value: Any, shape: tuple[int, ...], field: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(f"{field} must be numbers of shape {shape}; got {value!r}") from None
    if arr.shape != shape:
        raise InvalidInput(f"{field} must have shape {list(shape)}; got shape {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{field} must be finite numbers; got {arr.tolist()}")
    return arr


def check_rotation(R: np.ndarray, field: str) -> np.ndarray:
    """R itself if orthonormal with det +1 (to 1e-6), else :class:`InvalidInput`."""
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > ORTHONORMAL_TOL or np.linalg.det(R) < 0:
        raise InvalidInput(
            f"{field} is not a rotation matrix (RᵀR − I has max |entry| {err:.3g}, det {np.linalg.det(R):.3g}); "
            "a rotation is orthonormal with determinant +1"
        )
    return R


def matrix_from_pose(spec: Mapping[str, Any] | None, field: str = "pose") -> np.ndarray:
    """4×4 homogeneous matrix from any accepted pose form (None → identity)."""
    if spec is None:
        return np.eye(4)
    keys = {k for k, v in spec.items() if v is not None}
    T = np.eye(4)
    if "matrix" in keys:
        if keys - {"matrix"}:
            raise InvalidInput(f"{field}: give either 'matrix' or 'translation' with one orientation, not both")
        M = _array(spec["matrix"], (4, 4), f"{field}.matrix")
        if np.abs(M[3] - [0, 0, 0, 1]).max() > 1e-9:
            raise InvalidInput(f"{field}.matrix: the last row of a homogeneous transform is [0, 0, 0, 1]; got {M[3].tolist()}")
        check_rotation(M[:3, :3], f"{field}.matrix[:3][:3]")
        return M
    orientations = keys & {"rotation", "quaternion", "rpy"}
    if len(orientations) > 1:
        raise InvalidInput(f"{field}: give one orientation of rotation, quaternion, rpy; got {sorted(orientations)}")
    if "translation" in keys:
        T[:3, 3] = _array(spec["translation"], (3,), f"{field}.translation")
    if "rotation" in keys:
        T[:3, :3] = check_rotation(_array(spec["rotation"], (3, 3), f"{field}.rotation"), f"{field}.rotation")
    elif "quaternion" in keys:
        quat = _array(spec["quaternion"], (4,), f"{field}.quaternion")
        norm = np.linalg.norm(quat)
        if abs(norm - 1.0) > 1e-6:
            raise InvalidInput(
                f"{field}.quaternion [x, y, z, w] must have unit norm (within 1e-6); got norm {norm:.12g} "
                f"(|norm − 1| = {abs(norm - 1.0):.3g})"
            )
        T[:3, :3] = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).normalized().matrix()
    elif "rpy" in keys:
        T[:3, :3] = pin.rpy.rpyToMatrix(_array(spec["rpy"], (3,), f"{field}.rpy"))
    return T


GIMBAL_LOCK = 1e-14  # cos(pitch) below this: roll and yaw are not separable, roll is reported as 0 (rebuilds R to ~1e-14)


def rpy_from_rotations(R: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] (URDF convention, R = Rz(yaw)·Ry(pitch)·Rx(roll)) of rotations R, (..., 3, 3) → (..., 3).

    pitch ∈ [−π/2, π/2]. At gimbal lock (|cos pitch| < ``GIMBAL_LOCK``) only yaw − roll (pitch = π/2) or
    yaw + roll (pitch = −π/2) is defined: roll is 0 and yaw = atan2(−R01, R11), so the angles still
    reproduce R. The one RPY extraction of the service (poses and the analytical Jacobian's angles).
    """
    out = np.empty((*R.shape[:-2], 3))
    cos_pitch = np.hypot(R[..., 2, 1], R[..., 2, 2])
    out[..., 0] = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    out[..., 1] = np.arctan2(-R[..., 2, 0], cos_pitch)
    out[..., 2] = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    locked = cos_pitch < GIMBAL_LOCK
    if locked.any():  # rare: only then the second branch is computed
        out[locked, 0] = 0.0
        out[locked, 2] = np.arctan2(-R[..., 0, 1], R[..., 1, 1])[locked]
    return out


def quaternions_from_rotations(R: np.ndarray) -> np.ndarray:
    """Unit quaternions [x, y, z, w] (w ≥ 0) of rotations R, shape (..., 3, 3) → (..., 4).

    Shepperd's method, vectorised without branches: all four candidates are
    formed and each rotation keeps the one built on the largest of
    (trace, R00, R11, R22), so no component comes from √(tiny). Below
    ``SMALL_BATCH`` rotations the same method in scalar code is faster than
    the fixed cost of the vectorised form. (``pin.Quaternion(R)`` is not used:
    in Pinocchio 4.1 it leaks about 80 bytes per call.)
    """
    m = R.reshape(-1, 3, 3)
    if len(m) < SMALL_BATCH:
        return np.array([_quaternion(r) for r in m.tolist()]).reshape(*R.shape[:-2], 4)
    r00, r11, r22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    d = np.stack([1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22], axis=1)
    pick = np.argmax(d, axis=1)
    s = 2.0 * np.sqrt(np.maximum(d[np.arange(len(m)), pick], 1e-300))
    a = m[:, 2, 1] - m[:, 1, 2]  # 4wx
    b = m[:, 0, 2] - m[:, 2, 0]  # 4wy
    c = m[:, 1, 0] - m[:, 0, 1]  # 4wz
    xy = m[:, 0, 1] + m[:, 1, 0]  # 4xy
    xz = m[:, 0, 2] + m[:, 2, 0]  # 4xz
    yz = m[:, 1, 2] + m[:, 2, 1]  # 4yz
    # rows: candidate built on w, x, y, z; columns x, y, z, w (all times s)
    cand = np.stack(
        [
            np.stack([a, b, c, 0.25 * s * s], axis=1),
            np.stack([0.25 * s * s, xy, xz, a], axis=1),
            np.stack([xy, 0.25 * s * s, yz, b], axis=1),
            np.stack([xz, yz, 0.25 * s * s, c], axis=1),
        ],
        axis=1,
    )
    quat = cand[np.arange(len(m)), pick] / s[:, None]
    quat *= np.where(quat[:, 3:4] < 0, -1.0, 1.0)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return quat.reshape(*R.shape[:-2], 4)


def _quaternion(r: list[list[float]]) -> list[float]:
    """Shepperd's method for one rotation (row lists), [x, y, z, w] with w ≥ 0."""
    t = r[0][0] + r[1][1] + r[2][2]
    if t >= max(r[0][0], r[1][1], r[2][2]):
        s = 2.0 * math.sqrt(1.0 + t)
        x, y, z, w = (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s, s / 4
    elif r[0][0] >= r[1][1] and r[0][0] >= r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[0][0] - r[1][1] - r[2][2])
        x, y, z, w = s / 4, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s, (r[2][1] - r[1][2]) / s
    elif r[1][1] >= r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[1][1] - r[0][0] - r[2][2])
        x, y, z, w = (r[0][1] + r[1][0]) / s, s / 4, (r[1][2] + r[2][1]) / s, (r[0][2] - r[2][0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2][2] - r[0][0] - r[1][1])
        x, y, z, w = (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, s / 4, (r[1][0] - r[0][1]) / s
    n = math.sqrt(x * x + y * y + z * z + w * w) * (1.0 if w >= 0 else -1.0)
    return [x / n, y / n, z / n, w / n]


def pose_outputs(T: np.ndarray) -> list[dict[str, np.ndarray]]:
    """Contract pose objects for homogeneous matrices T, shape (B, 4, 4)."""
    # One contiguous array per field, so every entry is a contiguous view the JSON encoder writes directly.
    T = np.ascontiguousarray(T)
    R = np.ascontiguousarray(T[:, :3, :3])
    fields = zip(T, np.ascontiguousarray(T[:, :3, 3]), R, quaternions_from_rotations(R), rpy_from_rotations(R), strict=True)
    return [{"matrix": m, "translation": p, "rotation": r, "quaternion": q, "rpy": e} for m, p, r, q, e in fields]


def blkdiag(R: np.ndarray) -> np.ndarray:
    """blkdiag(R, R): 6×6 for a 3×3 R, or (B, 6, 6) for (B, 3, 3). Changes the axes of a twist or a wrench."""
    out = np.zeros((*R.shape[:-2], 6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    return out


def twist_matrix(T_AB: np.ndarray, mode: str) -> np.ndarray:
    """6×6 map of twists [v; ω] from {B} to {A}: the adjoint [[R, [p]×R], [0, R]] (rigid) or diag(R, R) (rotate)."""
    if mode == "rigid":
        return pin.SE3(T_AB[:3, :3], T_AB[:3, 3]).toActionMatrix()
    return blkdiag(T_AB[:3, :3])


def wrench_matrix(T_AB: np.ndarray, mode: str) -> np.ndarray:
    """6×6 map of wrenches [f; n] from {B} to {A}: the dual adjoint [[R, 0], [[p]×R, R]] (rigid) or diag(R, R)."""
    if mode == "rigid":
        return pin.SE3(T_AB[:3, :3], T_AB[:3, 3]).toDualActionMatrix()
    return blkdiag(T_AB[:3, :3])


def valid_transforms(M: np.ndarray) -> bool:
    """Whether every one of the homogeneous matrices M (B, 4, 4) passes :func:`matrix_from_pose`'s checks
    (finite, last row [0, 0, 0, 1], rotation orthonormal with det +1 to 1e-6), all at once: a batch's fast path
    (a False sends it through the per-pose checks, whose messages name the offending pose)."""
    if M.ndim != 3 or M.shape[1:] != (4, 4) or not np.isfinite(M).all():
        return False
    if np.abs(M[:, 3] - [0, 0, 0, 1]).max() > 1e-9:
        return False
    R = M[:, :3, :3]
    err = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max()
    return bool(err <= ORTHONORMAL_TOL and (np.linalg.det(R) >= 0).all())
