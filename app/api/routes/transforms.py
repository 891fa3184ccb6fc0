"""Moving twists and wrenches between frames: the 6×6 velocity and force transforms."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from fastapi import APIRouter, Body, Depends, Response

from ...kinematics.spatial import matrix_from_pose
from ..answers.responses import Answer, respond
from ..requests.deps import require_compute
from ..requests.examples import TRANSFORM_TWIST, TRANSFORM_WRENCH
from ..requests.fields import known_fields
from ..requests.routing import OrjsonRoute
from ..requests.schemas import TransformAnswer, TwistTransformRequest, WrenchTransformRequest, errors
from .compute import MATRIX

router = APIRouter(route_class=OrjsonRoute, tags=["transforms"])


def _transform(kind: str, body: TwistTransformRequest | WrenchTransformRequest) -> Response:
    """Move ``body``'s twist or wrench by its pose ᴬT_B."""
    M = MATRIX[kind](matrix_from_pose(body.pose.model_dump(), "pose"), body.mode)
    moved = M @ np.asarray(getattr(body, kind))
    return respond(Answer({kind: moved[None], "matrix": M[None]}, {"mode": body.mode}), batched=False, npy=False, path="")


@router.post(
    "/transforms/twist",
    dependencies=[Depends(require_compute), Depends(known_fields(TwistTransformRequest))],
    response_model=TransformAnswer,
    responses=errors(400, 401, 413, 422),
    summary="ᴬV = M·ᴮV for a pose ᴬT_B",
)
async def transform_twist(body: Annotated[TwistTransformRequest, Body(openapi_examples=TRANSFORM_TWIST)]) -> Response:
    """The twist ᴮV = [v (m/s); ω (rad/s)], given at the origin of frame B in B's axes, as seen from frame A,
    where `pose` is ᴬT_B (B's pose in A). `rigid` (default) is the adjoint ᴬV = [[R, p×R], [0, R]]·ᴮV: the
    same rigid-body motion, its linear part now the velocity of the point at A's origin (Craig's velocity
    transform, Murray's Ad). `rotate` only re-expresses the axes: diag(R, R)·ᴮV. Pinocchio:
    `SE3.toActionMatrix()`; Robotics Toolbox: `SE3.Ad()`. The answer holds the 6×6 matrix too.
    """
    return _transform("twist", body)


@router.post(
    "/transforms/wrench",
    dependencies=[Depends(require_compute), Depends(known_fields(WrenchTransformRequest))],
    response_model=TransformAnswer,
    responses=errors(400, 401, 413, 422),
    summary="ᴬF = M·ᴮF for a pose ᴬT_B",
)
async def transform_wrench(body: Annotated[WrenchTransformRequest, Body(openapi_examples=TRANSFORM_WRENCH)]) -> Response:
    """The wrench ᴮF = [f (N); n (N·m)], given at the origin of frame B in B's axes, as a wrench about frame A's
    origin in A's axes, where `pose` is ᴬT_B. `rigid` (default) is ᴬF = [[R, 0], [p×R, R]]·ᴮF (Craig's force
    transform, the dual of the twist map: power ᴬVᵀ·ᴬF = ᴮVᵀ·ᴮF is preserved); `rotate` is diag(R, R)·ᴮF.
    Pinocchio: `SE3.toDualActionMatrix()`. The answer holds the 6×6 matrix too.
    """
    return _transform("wrench", body)
