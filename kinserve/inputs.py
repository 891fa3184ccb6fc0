"""What the client's methods take, typed: joint values, the contract's option objects (obstacles, payloads, IK
tolerances) and the keyword options of ``ik`` and the dynamics methods. Units are SI (m, rad, kg, N, s)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal, Required, TypeAlias, TypedDict

import numpy.typing as npt

from .answers import Reference
from .poses import PoseLike

OneQ: TypeAlias = Sequence[float] | Mapping[str, float]  # one configuration: a list in `joints` order, or {joint: value}
ManyQ: TypeAlias = Sequence[Sequence[float]]  # a batch of configurations as nested lists
# Any of those, or a numpy array: (dof,) for one configuration, (B, dof) for a batch (told apart at run time only)
QLike: TypeAlias = npt.ArrayLike | Mapping[str, float]
Rows: TypeAlias = "Literal['all', 'translation', 'rotation'] | Sequence[Literal['vx', 'vy', 'vz', 'wx', 'wy', 'wz']]"
Mode: TypeAlias = Literal["rigid", "rotate"]


class Obstacle(TypedDict, total=False):
    """An obstacle of ``collisions`` and ``ik(avoid_collisions=True)``: ``size`` of a box [x, y, z] (full lengths),
    of a sphere its radius, of a cylinder or capsule [radius, length] along its z axis (a halfspace has none: the
    side below its pose's xy plane); ``pose`` in the world or in ``attach_to``'s frame."""

    shape: Required[Literal["box", "sphere", "cylinder", "capsule", "halfspace"]]
    size: float | Sequence[float]
    pose: PoseLike
    attach_to: str
    name: str


class Payload(TypedDict, total=False):
    """A rigid body fixed to ``frame`` (default the tip) for one request: kg, ``com`` [x, y, z] in the frame's axes
    (m), ``inertia`` 3×3 about the com in the frame's axes (kg·m²; default zero: a point mass)."""

    mass: Required[float]
    com: Sequence[float]
    inertia: npt.ArrayLike
    frame: str


class IKTolerance(TypedDict, total=False):
    position: float  # m (default 1e-6)
    orientation: float  # rad (default 1e-6)


class IKOptions(TypedDict, total=False):
    """The keyword options of ``ik`` (the contract's ``/ik`` fields)."""

    frame: str | None  # default the tip
    point: Sequence[float]  # [x, y, z] on the frame, in its axes, m
    axes: Sequence[bool]  # [x, y, z, rx, ry, rz]: which pose error components must vanish
    tolerance: IKTolerance
    max_iterations: int  # per attempt
    restarts: int
    joint_limits: bool
    random_seed: int
    seed_from_previous: bool  # with several targets: a path
    avoid_collisions: bool
    obstacles: Sequence[Obstacle]
    ignore_pairs: Sequence[Sequence[str]]
    margin: float  # m


class GravityOptions(TypedDict, total=False):
    gravity_vector: Sequence[float]  # [gx, gy, gz], m/s², world axes (default [0, 0, -9.81])
    payload: Payload


class DynamicsOptions(GravityOptions, total=False):
    """The keyword options of ``inverse_dynamics`` and ``forward_dynamics``: a ``wrench`` [f; n] the end effector
    applies to its environment, expressed as ``reference`` says, at ``point`` of ``frame``."""

    wrench: Sequence[float]
    frame: str | None
    reference: Reference
    point: Sequence[float]


class ConditioningOptions(TypedDict, total=False):
    expressed_in: str  # with reference world: another frame's axes
    tolerance: float  # of the rank
    singular_threshold: float  # σmin/σmax below it is singular
    gradient: bool  # ∂w/∂q (default True)
