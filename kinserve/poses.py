"""Poses in and out of the client: 4×4 arrays, the contract's pose dicts, and spatialmath's ``SE3``.

Every method that takes a pose (IK targets, ``transform_twist``/``transform_wrench``, an obstacle's ``pose``, a
DH table's ``base`` and ``tool``) takes any of

* a 4×4 homogeneous transform: a numpy array or nested lists (m);
* a pose dict of the contract: ``{"matrix"}``, or ``{"translation"?, "rotation" | "quaternion" | "rpy"}``
  (quaternion [x, y, z, w], Eigen/ROS order);
* an object with ``.A``, the 4×4 array: spatialmath's ``SE3`` (a multi-valued ``SE3``, whose ``.A`` is a list of
  arrays, is a batch of poses where a method takes several).

``fkine(q, as_se3=True)`` answers ``SE3`` (spatialmath-python, imported then and only then: the client never
needs it otherwise).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias, cast

import numpy as np
import numpy.typing as npt

from .answers import Array

if TYPE_CHECKING:
    from spatialmath import SE3 as SE3  # Any to a type checker while spatialmath ships no type information (py.typed)
else:
    SE3 = Any  # never imported at run time but by to_se3


class HasMatrix(Protocol):
    """A pose object the client reads through ``.A``, its 4×4 matrix (a list of them for several poses):
    spatialmath's ``SE3``, or any object like it."""

    @property
    def A(self) -> object: ...


PoseDict: TypeAlias = Mapping[str, npt.ArrayLike]  # {"matrix"} | {"translation"?, "rotation" | "quaternion" | "rpy"}
PoseLike: TypeAlias = "npt.NDArray[Any] | Sequence[Sequence[float]] | PoseDict | HasMatrix"
PosesLike: TypeAlias = "Sequence[PoseLike] | npt.NDArray[Any] | HasMatrix"  # a list of poses, (B, 4, 4), a multi-valued SE3


def _matrices(pose: object) -> Array:
    """``pose`` (an array, nested lists, or an object with ``.A``) as an array of 4×4 matrices: (4, 4) or (B, 4, 4)."""
    matrix = getattr(pose, "A", pose)
    array = np.asarray(np.stack(matrix) if isinstance(matrix, list) and matrix and isinstance(matrix[0], np.ndarray) else matrix, dtype=float)
    if array.shape[-2:] != (4, 4) or array.ndim not in (2, 3):
        raise ValueError(f"a pose has shape {array.shape}; expected a 4×4 homogeneous transform (or a list of them)")
    return array


def pose_field(pose: PoseLike) -> dict[str, Any]:
    """One pose as the contract's pose input: a dict as it is (its arrays as lists), anything else as ``{"matrix"}``."""
    if isinstance(pose, Mapping):
        return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in pose.items()}
    matrix = _matrices(pose)
    if matrix.ndim != 2:
        raise ValueError(f"one pose was expected, got {len(matrix)} (a multi-valued SE3 or a (B, 4, 4) array)")
    return {"matrix": matrix.tolist()}


def is_batch(target: object) -> bool:
    """Whether ``target`` holds several poses: a list of poses, a (B, 4, 4) array or a multi-valued ``SE3``."""
    if isinstance(target, Mapping):
        return False
    if hasattr(target, "A"):
        return isinstance(target.A, list)
    if isinstance(target, np.ndarray):
        return target.ndim == 3
    # nested lists: one 4×4 has rows of numbers, a list of poses has poses
    return isinstance(target, Sequence) and not all(np.ndim(cast(npt.ArrayLike, row)) == 1 for row in target)


def pose_fields(targets: PosesLike) -> list[dict[str, Any]]:
    """Several poses as a list of the contract's pose inputs."""
    if hasattr(targets, "A") or isinstance(targets, np.ndarray):
        return [{"matrix": m.tolist()} for m in _matrices(targets)]
    return [pose_field(t) for t in targets]


def targets_field(target: PoseLike | PosesLike) -> dict[str, Any]:
    """The IK body's ``target`` (one pose) or ``targets`` (several: :func:`is_batch`)."""
    if is_batch(target):
        return {"targets": pose_fields(cast("PosesLike", target))}
    return {"target": pose_field(cast("PoseLike", target))}


def with_pose(item: Mapping[str, Any]) -> dict[str, Any]:
    """A dict with a ``pose`` (an obstacle, a DH table's ``base``/``tool``) with that pose as the contract's."""
    return {k: pose_field(v) if k in ("pose", "base", "tool") and v is not None else v for k, v in item.items()}


def to_se3(matrices: Array) -> SE3:
    """spatialmath's ``SE3`` of a (4, 4) array, or a multi-valued one of a (B, 4, 4) array (as the toolbox's
    ``fkine`` answers a trajectory)."""
    try:
        from spatialmath import SE3
    except ImportError as exc:
        raise ImportError("as_se3=True needs spatialmath-python: pip install spatialmath-python") from exc
    # check=False: the service's rotations are orthonormal to ~1e-15, which spatialmath's own check may refuse
    return SE3(list(matrices) if matrices.ndim == 3 else matrices, check=False)
