"""Moving twists and wrenches between frames: the 6×6 velocity and force transforms."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter, Depends, Response

from ...kinematics.spatial import matrix_from_pose
from ..deps import require_compute
from ..responses import Answer, respond
from ..routing import OrjsonRoute
from ..schemas import TransformAnswer, TwistTransformRequest, WrenchTransformRequest
from .compute import MATRIX

router = APIRouter(route_class=OrjsonRoute, tags=["transforms"])


def _transform(kind: str, body: TwistTransformRequest | WrenchTransformRequest) -> Response:
    """Move ``body``'s twist or wrench by its pose ᴬT_B."""
    M = MATRIX[kind](matrix_from_pose(body.pose.model_dump(), "pose"), body.mode)
    moved = M @ np.asarray(getattr(body, kind))
    return respond(Answer({kind: moved[None], "matrix": M[None]}, {"mode": body.mode}), batched=False, npy=False, path="")


@router.post(
    "/transforms/twist",
    dependencies=[Depends(require_compute)],
    response_model=TransformAnswer,
    summary="ᴬV = M·ᴮV for a pose ᴬT_B",
)
async def transform_twist(body: TwistTransformRequest) -> Response:
    return _transform("twist", body)


@router.post(
    "/transforms/wrench",
    dependencies=[Depends(require_compute)],
    response_model=TransformAnswer,
    summary="ᴬF = M·ᴮF for a pose ᴬT_B",
)
async def transform_wrench(body: WrenchTransformRequest) -> Response:
    return _transform("wrench", body)
