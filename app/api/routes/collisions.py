"""Collision checks of a robot at q (or a batch qs): self-collision and obstacles, distances; and the collision
geometry itself (``GET /robots/{id}/collision-geometry``), for a viewer or a planner of its own.

The same seam as :mod:`.compute`: the body is read by :func:`app.api.requests.bodies.compute_call`, the request's scene
built by :func:`app.api.requests.scene.scene_of`, the cost estimated at the door (:func:`app.api.scheduling.cost.collisions`), the
answer computed by :func:`app.kinematics.collision.check` and written by :func:`.compute.run`.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Depends, Query, Request, Response

from ...errors import InvalidInput
from ...kinematics.collision import CollisionModel, Outcome, SegmentOutcome, check, check_segment, convex_hull, segment_steps
from ...kinematics.robot import Robot
from ...kinematics.spatial import pose_outputs
from ..answers.responses import Answer, NumpyJSONResponse
from ..requests.bodies import Call, compute_call
from ..requests.deps import SettingsDep, lookup_robot, require_compute
from ..requests.examples import examples
from ..requests.scene import model_of, scene_of
from ..requests.schemas import CollisionGeometryAnswer, CollisionsAnswer, CollisionsRequest, errors
from ..scheduling import cost
from ..scheduling.offload import offload
from .compute import Work, per_configuration, run
from .compute import route as compute_route
from .visual import RobotId, mesh_url

router = APIRouter(prefix="/robots/{robot_id}", tags=["collisions"])  # access control: in compute_call
route = partial(compute_route, on=router)


def segment_field(segment: SegmentOutcome) -> dict[str, Any]:
    """One configuration's ``segment`` answer."""
    return {
        "valid": segment.valid,
        "checked": segment.checked,
        "steps": segment.steps,
        "collision_at": segment.at,
        "q_collision": segment.q,
        "pairs": [{"a": a, "b": b} for a, b in segment.pairs],
    }


def answer_fields(outcomes: list[Outcome], distance: bool) -> dict[str, Any]:
    """The per-configuration answer fields of ``outcomes``."""
    fields: dict[str, Any] = {
        "in_collision": [o.in_collision for o in outcomes],
        "pairs": [[{"a": a, "b": b} for a, b in o.pairs] for o in outcomes],
    }
    if distance:
        fields["min_distance"] = [None if o.closest is None else o.closest.distance for o in outcomes]
        fields["closest"] = [
            None
            if o.closest is None
            else {
                "a": o.closest.a,
                "b": o.closest.b,
                "points": o.closest.points,
                "normal": o.closest.normal,
            }
            for o in outcomes
        ]
    return fields


@route(
    "/collisions",
    CollisionsRequest,
    CollisionsAnswer,
    "Self-collision and obstacle checks, with the minimum distance",
    "in_collision as 0/1, shape (B,); with distance, min_distance (m), shape (B,)",
)
async def collisions(request: Request, call: Annotated[Call[CollisionsRequest], Depends(compute_call(CollisionsRequest))]) -> Response:
    """Whether the robot at `q` touches itself (its self-collision pairs: the summary's `collision`) or an
    obstacle of the request's scene, which pairs, and with `distance` how far the closest pair is apart.

    Collision geometry is the URDF's `<collision>` elements (boxes, spheres, cylinders, meshes), or a DH table's
    link capsules. `margin` (m) pads every check: a pair closer than it counts as in collision (`in_collision`,
    `pairs`); `min_distance` is the true distance whatever the margin, negative when convex shapes overlap
    (a mesh pair in contact reports 0). `obstacles` are boxes, spheres, cylinders, capsules and half-spaces,
    at world poses or attached to a robot frame; `ignore_pairs` allows contacts for this request. Nothing is stored.

    Pinocchio: `updateGeometryPlacements`, `computeCollisions`, `computeDistances` over a `GeometryModel` whose
    pairs are the SRDF's (`removeCollisionPairs`) or the adjacent-and-sampled rule; obstacles with coal's
    `collide` and `distance`. MoveIt: `/check_state_validity` with a planning scene diff.
    """
    return await run(request, call, *collisions_work(call))


def collisions_work(call: Call[CollisionsRequest]) -> Work:
    """What `collisions` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    cm = model_of(robot)
    scene = scene_of(robot, cm, body, call.settings.max_obstacles, body.self_, body.distance)
    if not scene.self_check and not scene.obstacles:
        raise InvalidInput("self is false and there are no obstacles: nothing to check")
    if call.npy and body.distance and not scene.obstacles and all(frozenset(p) in scene.ignore for p in cm.pair_links):
        raise InvalidInput("every pair is in ignore_pairs: there is no distance to answer")
    estimate = cost.collisions(call.size, robot.dof, cm, scene, not call.npy, robot.work_joints)
    npy = "min_distance" if body.distance else "in_collision"
    ends = None
    if body.q_end is not None or body.q_ends is not None:  # a segment per configuration: each of its steps a check
        if call.npy:
            raise InvalidInput("q_end and q_ends answer a segment object: ask for JSON (Accept: application/json)")
        ends = per_configuration(body.q_end, body.q_ends, call, robot.dof, "q_end", "the segment's other end, one value per joint")
        steps = int((segment_steps(call.Q, ends, body.resolution) + 1).sum())
        along = cost.collisions(steps, robot.dof, cm, replace(scene, distance=False), False, robot.work_joints)
        more = cost.SEGMENT_JSON * call.size + estimate.answer_bytes  # a segment's pairs as many as q's at most
        estimate = cost.Cost(estimate.compute_us + along.compute_us, estimate.work_bytes + 3 * more, estimate.answer_bytes + more)

    def compute() -> Answer:
        outcomes = check(robot, cm, robot.configurations(call.Q), scene)
        if call.npy:  # in_collision as 0/1, or min_distance
            values = [o.closest.distance if o.closest is not None else np.nan for o in outcomes] if body.distance else [o.in_collision for o in outcomes]
            return Answer({npy: np.asarray(values, dtype=float)}, npy=npy)
        fields = answer_fields(outcomes, body.distance)
        if ends is not None:
            flags = replace(scene, distance=False, fixed={})  # its own fixed-shape checks: made without distances
            fields["segment"] = [segment_field(check_segment(robot, cm, q, end, body.resolution, flags)) for q, end in zip(call.Q, ends, strict=True)]
        return Answer(fields, npy=npy)

    return Work(estimate, compute)


HULLS = examples(("no", "placements, sizes and mesh files only", False), ("yes", "each mesh's convex hull too", True))


@router.get(
    "/collision-geometry",
    response_model=CollisionGeometryAnswer,
    summary="The robot's collision shapes: link, placement, kind, size, mesh file and convex hull",
    operation_id="collision_geometry",
    dependencies=[Depends(require_compute)],
    responses=errors(401, 404, 413, 422, 503),
)
async def collision_geometry(
    request: Request,
    robot_id: RobotId,
    settings: SettingsDep,
    hulls: Annotated[bool, Query(description="also each mesh's convex hull (vertices and triangles)", openapi_examples=HULLS)] = False,
) -> Response:
    """The shapes `/collisions` checks, in the order of the robot's source: per shape the link it is fixed to (a
    frame name: the shape moves with /fk's pose of that frame), its `placement` in that frame (a URDF
    `<collision>`'s `<origin>`, a DH link capsule's segment), its `kind` (box, sphere, cylinder, capsule, mesh) and
    `size` in metres, as an obstacle of `/collisions` takes it; for a mesh the file as the URDF names it, its scale
    and the path `GET /robots/{id}/meshes/{path}` serves it at (the curated built-in arms' and uploaded packages'
    collision meshes), and with `hulls=true` its convex hull (qhull: vertices in the shape's frame, outward
    triangles), a few hundred vertices for the built-in arms. The world pose of a shape is ᵂT_link(q)·placement.

    Read-only, nothing computed at q. 422 for a robot without collision geometry (as `/collisions`); 413 before
    any work when the hulls' answer would exceed KINSERVE_MAX_ANSWER_BYTES. Pinocchio: the `GeometryModel`'s
    `GeometryObject`s (`buildGeomFromUrdf(…, COLLISION)`), their `placement` relative to the link frame.
    """
    robot = await lookup_robot(request, robot_id)
    cm = model_of(robot)
    estimate = cost.collision_geometry(cm, hulls)
    cost.check(estimate, settings, f"the collision geometry of {robot.name!r}{' with hulls' if hulls else ''}")
    answer = await offload(request, lambda: geometry_answer(robot_id, robot, cm, hulls), estimate.compute_us)
    return NumpyJSONResponse(answer)


def geometry_answer(robot_id: str, robot: Robot, cm: CollisionModel, hulls: bool) -> dict[str, Any]:
    """The answer of `collision_geometry`: each shape of the robot's collision source (the objects of ``cm``'s
    geometry model, in the same order)."""
    assert robot.collision_source is not None
    source = robot.collision_source.shapes
    placements = pose_outputs(np.array([shape.X_LS for shape in source]).reshape(-1, 4, 4))
    shapes: list[dict[str, Any]] = []
    for k, (shape, placement) in enumerate(zip(source, placements, strict=True)):
        mesh = None
        if shape.kind == "mesh" and shape.uri is not None:
            mesh = {"uri": shape.uri, "url": mesh_url(robot_id, robot, shape.uri), "scale": list(shape.scale)}
        entry: dict[str, Any] = {
            "link": shape.link,
            "kind": shape.kind,
            "placement": placement,
            "size": None if shape.kind == "mesh" else list(shape.size),
            "mesh": mesh,
        }
        if hulls:
            hull = convex_hull(cm.geometry.geometryObjects[k].geometry) if shape.kind == "mesh" else None
            entry["hull"] = None if hull is None else {"vertices": hull[0], "faces": hull[1]}
        shapes.append(entry)
    return {"robot": robot_id, "collision": cm.summary(), "shapes": shapes}
