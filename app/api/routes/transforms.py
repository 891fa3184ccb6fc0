"""Moving twists and wrenches between frames: the 6×6 velocity and force transforms."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter, Depends, Response

from ...errors import InvalidInput
from ...kinematics import queries
from ...kinematics.spatial import matrix_from_pose, twist_matrix, wrench_matrix
from ..batching import configurations
from ..deps import Compute, ComputeDep, require_compute
from ..offload import PER_CONFIGURATION, offload
from ..responses import finite_json
from ..routing import OrjsonRoute
from ..schemas import RobotTransformRequest, TransformResponse, TwistTransformRequest, WrenchTransformRequest

router = APIRouter(route_class=OrjsonRoute, tags=["transforms"])


MATRIX = {"twist": twist_matrix, "wrench": wrench_matrix}  # the 6×6 map that moves each kind of 6-vector


def _transform(kind: str, body: TwistTransformRequest | WrenchTransformRequest) -> Response:
    """Move ``body``'s twist or wrench by its pose ᴬT_B."""
    M = MATRIX[kind](matrix_from_pose(body.pose.model_dump(), "pose"), body.mode)
    moved = M @ np.asarray(getattr(body, kind))
    return finite_json({kind: moved, "matrix": M, "mode": body.mode}, moved)


@router.post(
    "/transforms/twist",
    dependencies=[Depends(require_compute)],
    response_model=TransformResponse,
    summary="ᴬV = M·ᴮV for a pose ᴬT_B",
)
async def transform_twist(body: TwistTransformRequest) -> Response:
    return _transform("twist", body)


@router.post(
    "/transforms/wrench",
    dependencies=[Depends(require_compute)],
    response_model=TransformResponse,
    summary="ᴬF = M·ᴮF for a pose ᴬT_B",
)
async def transform_wrench(body: WrenchTransformRequest) -> Response:
    return _transform("wrench", body)


def _robot_transform(body: RobotTransformRequest, ctx: Compute, kind: str) -> Response:
    robot = ctx.robot
    vector = body.twist if kind == "twist" else body.wrench
    other = body.wrench if kind == "twist" else body.twist
    if vector is None or other is not None:
        raise InvalidInput(f"this endpoint moves a {kind}: give `{kind}` (6 numbers) and nothing else")
    Q, batched = configurations(robot, body, ctx.settings.max_batch)
    ids = [robot.frame_id(body.to_frame, "to_frame"), robot.frame_id(body.from_frame, "from_frame")]
    T = queries.frame_poses(robot, Q, ids)
    mats = np.array([MATRIX[kind](np.linalg.inv(T[b, 0]) @ T[b, 1], body.mode) for b in range(Q.shape[0])])
    out = mats @ np.asarray(vector)
    result = {kind: out, "matrix": mats, "from_frame": body.from_frame, "to_frame": body.to_frame, "mode": body.mode}
    if not batched:
        result[kind], result["matrix"] = out[0], mats[0]
    return finite_json(result, out, mats)


@router.post(
    "/robots/{robot_id}/transforms/twist",
    response_model=TransformResponse,
    tags=["kinematics"],
    summary="Move a twist from one robot frame to another at q",
)
async def robot_transform_twist(body: RobotTransformRequest, ctx: ComputeDep) -> Response:
    return await offload(_robot_transform, body, ctx, "twist", cost=PER_CONFIGURATION)


@router.post(
    "/robots/{robot_id}/transforms/wrench",
    response_model=TransformResponse,
    tags=["kinematics"],
    summary="Move a wrench from one robot frame to another at q",
)
async def robot_transform_wrench(body: RobotTransformRequest, ctx: ComputeDep) -> Response:
    return await offload(_robot_transform, body, ctx, "wrench", cost=PER_CONFIGURATION)
