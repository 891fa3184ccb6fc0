"""What the client's methods answer, typed: the service's JSON answers as typed dicts with numpy arrays.

Each answer type here is the service's answer model (``app/api/requests/schemas.py``, the OpenAPI document's schemas) seen
from the client: the same keys, numbers as numpy arrays (``Array``: float64, its shape in the comment), names
and flags as they came. A batch answer (``"form": "batch"``) has its own type, each per-configuration field
gaining the batch axis first. :func:`read` makes an answer of its type's annotations, so what the types say is
what the client returns (``tests/client/test_typing.py`` holds them to the service's models).
"""

from __future__ import annotations

import functools
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, NotRequired, TypedDict, TypeVar, Union, cast, get_args, get_origin, get_type_hints, is_typeddict

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Reference = Literal["world", "local", "spatial"]
RowName = Literal["vx", "vy", "vz", "wx", "wy", "wz"]


class Pose(TypedDict):
    """A world pose ᵂT_F as the service answers it (the contract's pose output), m and rad."""

    matrix: Array  # (4, 4)
    translation: Array  # (3,)
    rotation: Array  # (3, 3), its columns the frame's axes in world axes
    quaternion: Array  # (4,): [x, y, z, w] (Eigen/ROS order; spatialmath's UnitQuaternion is [w, x, y, z])
    rpy: Array  # (3,): [roll, pitch, yaw], R = Rz(yaw)·Ry(pitch)·Rx(roll)


# ---------------------------------------------------------------------------------------------- robots
class Joint(TypedDict):
    name: str
    type: Literal["revolute", "continuous", "prismatic"]
    lower: float | None  # rad or m; None when unbounded
    upper: float | None
    axis: list[float]  # unit [x, y, z] in the joint's frame
    velocity: NotRequired[float | None]  # rad/s or m/s
    effort: NotRequired[float | None]  # N·m or N


class MimicJoint(TypedDict):
    name: str
    leader: str
    multiplier: float
    offset: float


class CollisionModel(TypedDict):
    geometries: int
    pairs: int
    pairs_from: Literal["srdf", "adjacent+sampled", "none"]


class RobotSummary(TypedDict):
    """``GET /robots/{id}``: the robot's joints (in the order of ``q``), frames and what it can answer."""

    id: str
    name: str
    source: Literal["dh", "urdf"]
    dof: int
    tip_frame: str
    joints: list[Joint]
    frames: list[str]
    frame_parents: dict[str, str | None]
    builtin: str | None
    has_inertia: bool
    has_meshes: bool
    mimic_joints: list[MimicJoint]
    locked_joints: dict[str, float]
    groups: dict[str, list[str]]
    named_poses: dict[str, dict[str, float]]
    warnings: list[str]
    collision: CollisionModel
    task_space: list[str]
    task_rows: list[str]
    opening_q: list[float]
    opening_source: str


class CatalogEntry(TypedDict):
    name: str
    source: Literal["dh", "urdf"]
    dof: int
    description: str
    tip_frame: str


class Health(TypedDict):
    status: Literal["ok"]
    version: str
    pinocchio_version: str
    robots: int
    store: str
    core: Literal["compiled", "numpy"]


# ---------------------------------------------------------------------------------------------- compute answers
class Ellipsoid(TypedDict):
    radii: Array  # (k,): σᵢ
    axes: Array  # (k, k): unit directions, one per row


class _Frame(TypedDict):
    frame: str
    reference: Reference
    expressed_in: str | None
    rows: list[str]


class Conditioning(_Frame):
    """``conditioning(q)``: the selected rows' singular values and what follows from them."""

    form: Literal["single"]
    singular_values: Array  # (k,), σ₁ ≥ … ≥ σₖ
    rank: int
    condition_number: float | None  # σmax/σmin; None at a singularity
    inverse_condition: float
    manipulability: float  # Yoshikawa's √det(J·Jᵀ)
    determinant: float | None  # None unless the selected J is square
    is_singular: bool
    ellipsoid: Ellipsoid
    manipulability_gradient: Array | None  # (dof,) ∂w/∂q; None with gradient=False


class ConditioningBatch(_Frame):
    """``conditioning(qs)``: :class:`Conditioning`'s fields, one row per configuration (NaN where it has None)."""

    form: Literal["batch"]
    singular_values: Array  # (B, k)
    rank: IntArray  # (B,)
    condition_number: Array  # (B,), NaN at a singularity
    inverse_condition: Array  # (B,)
    manipulability: Array  # (B,)
    determinant: Array | None  # (B,), NaN unless the selected J is square
    is_singular: BoolArray  # (B,)
    ellipsoid: list[Ellipsoid]
    manipulability_gradient: Array | None  # (B, dof)


class Pair(TypedDict):
    a: str  # a link
    b: str  # a link or an obstacle


class Closest(TypedDict):
    a: str
    b: str
    points: Array  # (2, 3): on a, on b; world, m
    normal: Array | None  # (3,) unit, from a towards b; None for meshes in contact


class Segment(TypedDict):
    """``collisions(q, q_end=…)``: the straight joint-space segment q → q_end, checked in order."""

    valid: bool
    checked: int  # configurations checked, q included
    steps: int
    collision_at: float | None  # t ∈ [0, 1] of the first configuration in collision
    q_collision: Array | None  # (dof,)
    pairs: list[Pair]


class Collisions(TypedDict):
    """``collisions(q)``; ``min_distance`` and ``closest`` with ``distance=True``."""

    form: Literal["single"]
    in_collision: bool
    pairs: list[Pair]
    min_distance: NotRequired[float | None]  # m; negative: penetration depth
    closest: NotRequired[Closest | None]
    segment: NotRequired[Segment | None]


class CollisionsBatch(TypedDict):
    form: Literal["batch"]
    in_collision: BoolArray  # (B,)
    pairs: list[list[Pair]]
    min_distance: NotRequired[Array | None]  # (B,), NaN where nothing is checked
    closest: NotRequired[list[Closest | None] | None]
    segment: NotRequired[list[Segment] | None]


class IKAnswer(TypedDict):
    """``ik(target)``: the service's answer (the toolbox's names are :class:`IKSolution`'s)."""

    form: Literal["single"]
    q: Array  # (dof,): a solution, or on failure the best configuration found
    success: bool
    position_error: float  # m
    orientation_error: float  # rad
    iterations: int
    attempts: int
    reason: str | None  # None on success
    pose: Pose  # reached
    joint_names: list[str]
    collision_free: NotRequired[bool | None]  # with avoid_collisions


class IKBatch(TypedDict):
    """``ik([target, …])``: :class:`IKAnswer`'s fields, one per target."""

    form: Literal["batch"]
    q: Array  # (B, dof)
    success: BoolArray  # (B,)
    position_error: Array  # (B,)
    orientation_error: Array  # (B,)
    iterations: IntArray  # (B,)
    attempts: IntArray  # (B,)
    reason: list[str | None]
    pose: list[Pose]
    joint_names: list[str]
    collision_free: NotRequired[list[bool | None] | None]


class DynamicsTerms(TypedDict):
    """``dynamics_terms(q, qdot)``: M, C, g and C·q̇ + g (one configuration, or the batch axis first)."""

    form: Literal["single", "batch"]
    mass_matrix: Array  # (dof, dof) or (B, dof, dof)
    coriolis_matrix: Array  # (dof, dof) or (B, dof, dof): C·q̇ the Coriolis and centrifugal torques
    gravity_torques: Array  # (dof,) or (B, dof): g(q), N·m / N
    nonlinear_effects: Array  # (dof,) or (B, dof): C·q̇ + g
    gravity_vector: Array  # (3,), m/s², world axes
    joint_names: list[str]


@dataclass(frozen=True)
class IKSolution:
    """An IK answer with the Robotics Toolbox's field names (``IKSolution``): joint values (rad, m), whether they
    reach the target, the steps and searches (attempts) taken, the residual E = ½·eᵀe of the pose error
    (m², rad²) and why it failed ("" on success)."""

    q: Array
    success: bool
    iterations: int
    searches: int
    residual: float
    reason: str


# ---------------------------------------------------------------------------------------------- reading answers
A = TypeVar("A")
B = TypeVar("B")


def read(kind: type[A], value: Any) -> A:
    """``value`` (decoded JSON) as the type ``kind`` says: arrays where it has arrays (JSON null → NaN inside
    a float array), typed dicts key by key (keys it does not name kept as they came), lists item by item."""
    return cast(A, _read(kind, value))


def read_answer(single: type[A], batch: type[B], value: Any) -> A | B:
    """A compute answer as ``single`` or ``batch``, as its ``form`` says."""
    return read(batch, value) if value.get("form") == "batch" else read(single, value)


def _read(kind: Any, value: Any) -> Any:
    if value is None:
        return None
    origin = get_origin(kind)
    if origin is np.ndarray:
        return np.asarray(value, dtype=get_args(get_args(kind)[1])[0])
    if origin in (Union, types.UnionType):
        options = [k for k in get_args(kind) if k is not type(None)]
        assert len(options) == 1, f"{kind}: an answer's union is one type or None"
        return _read(options[0], value)
    if origin is list:
        (item,) = get_args(kind)
        return [_read(item, v) for v in value]
    if origin is dict:
        _, item = get_args(kind)
        return {k: _read(item, v) for k, v in value.items()}
    if is_typeddict(kind) and isinstance(value, Mapping):
        hints = _hints(kind)
        return {k: _read(hints[k], v) if k in hints else v for k, v in value.items()}
    if kind in (float, int, bool, str):
        return kind(value)
    return value  # Literal, Any


@functools.cache
def _hints(kind: type) -> dict[str, Any]:
    return get_type_hints(kind)
