"""A request's planning scene: obstacles, pairs allowed to touch, a margin (``/collisions`` and ``/ik``).

Nothing of it is stored: each request brings its own scene, as MoveIt's ``/check_state_validity`` brings a
planning scene diff. An obstacle is a box (full lengths [x, y, z]), a sphere (radius), a cylinder or a capsule
([radius, length] along its z axis, centred) or a half-space (the side below its pose's xy plane), at ``pose``
in the world frame, or relative to the frame ``attach_to`` names (a grasped object: it moves with the frame,
and is not checked against the bodies rigidly fixed to that frame's joint, which hold it).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

from ...errors import InvalidInput, KinserveError, TooLarge
from ...kinematics.collision import CollisionModel, Obstacle, Scene, collision_model, geometry
from ...kinematics.robot import Robot
from ...kinematics.spatial import matrix_from_pose
from ...registry.sources import Finite, PoseIn, Strict

MAX_SIZE = 1e6  # m: the largest obstacle dimension (coal's shapes are built in double precision; a km is enough)
NameText = Annotated[str, Field(min_length=1, max_length=256)]
SIZES = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "halfspace": 0}


class ObstacleIn(Strict):
    shape: Literal["box", "sphere", "cylinder", "capsule", "halfspace"] = Field(description="the obstacle's kind")
    size: Finite | Annotated[list[Finite], Field(min_length=1, max_length=3)] | None = Field(
        None,
        description="box: [x, y, z] full lengths; sphere: its radius (a number); cylinder and capsule: [radius, length] "
        "along the obstacle's z axis, centred; halfspace: none. Metres, positive (a capsule's length may be 0)",
    )
    pose: PoseIn | None = Field(None, description="its pose in the world frame, or in `attach_to`'s frame (default identity)")
    attach_to: Annotated[str, Field(max_length=1000)] | None = Field(
        None, description="a robot frame: `pose` is relative to it and the obstacle moves with it (a grasped object)"
    )
    name: NameText | None = Field(None, description="its name in `pairs` and `closest` (default `obstacle[i]`)")

    @model_validator(mode="after")
    def _sized(self) -> ObstacleIn:
        sizes = [] if self.size is None else ([self.size] if isinstance(self.size, float | int) else list(self.size))
        wanted = SIZES[self.shape]
        if self.shape == "halfspace":
            if self.size is not None:
                raise ValueError("a halfspace has no size (it is the side below its pose's xy plane): leave size out")
            return self
        if len(sizes) != wanted:
            forms = {"box": "[x, y, z] full lengths", "sphere": "a radius", "cylinder": "[radius, length]", "capsule": "[radius, length]"}
            raise ValueError(f"a {self.shape}'s size is {forms[self.shape]} (m); got {self.size}")
        least_length = 0.0 if self.shape == "capsule" else None
        for k, value in enumerate(sizes):
            ok = value > 0 or (k == 1 and least_length is not None and value >= least_length)
            if not ok or value > MAX_SIZE:
                raise ValueError(f"a {self.shape}'s size must be positive and at most {MAX_SIZE:g} m; got {self.size}")
        return self

    def sizes(self) -> list[float]:
        return [] if self.size is None else ([float(self.size)] if isinstance(self.size, float | int) else [float(v) for v in self.size])


PairNames = Annotated[list[NameText], Field(min_length=2, max_length=2)]


class SceneObjects(BaseModel):
    """A request's scene without a margin: its obstacles and the pairs allowed to touch (/inverse-velocity's)."""

    obstacles: Annotated[list[ObstacleIn], Field(max_length=100_000)] | None = Field(
        None, description="the scene's obstacles (at most KINSERVE_MAX_OBSTACLES); nothing is stored"
    )
    ignore_pairs: Annotated[list[PairNames], Field(max_length=100_000)] | None = Field(
        None, description="[[a, b], …] link or obstacle names whose contact is allowed in this request (not checked)"
    )


class SceneFields(SceneObjects):
    margin: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)] = Field(
        0.0, description="m: a pair closer than this counts as in collision (changes in_collision and pairs, never min_distance)"
    )


def model_of(robot: Robot) -> CollisionModel:
    """The robot's collision model (the registry builds it with the robot); 422 or 413 saying why it has none."""
    built = robot.collision_cache or collision_model(robot)
    if isinstance(built, KinserveError):
        raise built
    return built


def scene_of(robot: Robot, cm: CollisionModel | None, body: SceneObjects, max_obstacles: int, self_check: bool, distance: bool) -> Scene:
    """The kinematics layer's :class:`Scene` of a request: obstacles built (422 naming a bad one, 404 for an
    unknown ``attach_to`` frame), ``ignore_pairs`` checked against the link and obstacle names, the body's
    ``margin`` if it has one (else 0)."""
    given = body.obstacles or []
    if len(given) > max_obstacles:
        raise TooLarge(f"obstacles has {len(given)} entries; the limit (KINSERVE_MAX_OBSTACLES) is {max_obstacles}")
    obstacles: list[Obstacle] = []
    names: set[str] = set()
    for i, item in enumerate(given):
        where = f"obstacles[{i}]"
        name = item.name or f"obstacle[{i}]"
        if name in names:
            raise InvalidInput(f"{where}.name {name!r} names another obstacle too; give each obstacle its own name")
        names.add(name)
        X = matrix_from_pose(None if item.pose is None else item.pose.model_dump(), f"{where}.pose")
        frame_id = holder = None
        if item.attach_to is not None:
            frame_id = robot.frame_id(item.attach_to, f"{where}.attach_to")
            holder = robot.model.frames[frame_id].parentJoint
        size = item.sizes()
        obstacles.append(Obstacle(name, geometry(item.shape, size if size else [0.0]), X, frame_id, holder))
    links = set(cm.links) if cm is not None else set()
    ignore: set[frozenset[str]] = set()
    for i, pair in enumerate(body.ignore_pairs or []):
        for k, entry in enumerate(pair):
            if entry not in links and entry not in names:
                known = sorted(links) + sorted(names)
                shown = ", ".join(map(repr, known[:12])) + (", …" if len(known) > 12 else "")
                raise InvalidInput(
                    f"ignore_pairs[{i}][{k}]: {entry[:200]!r} is neither a link with collision geometry nor an obstacle "
                    f"of this request (known: {shown or 'none'})"
                )
        ignore.add(frozenset(pair))
    margin = body.margin if isinstance(body, SceneFields) else 0.0
    if not math.isfinite(margin):
        raise InvalidInput(f"margin must be a finite number of metres; got {margin}")
    return Scene(tuple(obstacles), frozenset(ignore), self_check, float(margin), distance)
