"""Inverse kinematics: ``POST /robots/{id}/ik`` (``shared/API.md``, "Inverse kinematics").

The body is read like every compute body (:mod:`app.api.bodies`: token, robot, a `targets` list over
``KINSERVE_MAX_BATCH`` refused with 413 before validation, the same 422 format) but its batch axis is
`targets`, poses rather than configurations, so it has its own small dependency and no ``.npy`` form.
The cost (targets × iterations × attempts) is checked and offloaded by :func:`.compute.run`; the
solver is :mod:`app.kinematics.ik`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Depends, Path, Request, Response

from ...config import Settings
from ...errors import InvalidInput, NotAcceptable, TooLarge
from ...kinematics import ik
from ...kinematics.robot import Robot
from ...kinematics.spatial import matrix_from_pose, pose_outputs, valid_transforms
from .. import cost
from ..bodies import accepts_npy, compute_robot, is_npy_body, joint_values, read_json
from ..responses import Answer
from ..schemas import IKAnswer, IKRequest, PoseIn, answer_model, compute_request_docs
from .compute import run

router = APIRouter(prefix="/robots/{robot_id}", tags=["kinematics"])


@dataclass(frozen=True)
class IKCall:
    """An IK request after the door: the robot, the validated body, the target poses (B, 4, 4)."""

    robot: Robot
    settings: Settings
    body: IKRequest
    targets: np.ndarray
    path: str
    npy: bool = False  # JSON answers only

    @property
    def batched(self) -> bool:
        return self.body.targets is not None

    def describe(self) -> str:
        B = len(self.targets)
        return f"{B} IK target{'s' if B != 1 else ''} of robot {self.robot.name!r}"


async def ik_call(request: Request, robot_id: Annotated[str, Path(description="robot id or built-in name")]) -> IKCall:
    settings, robot = await compute_robot(request, robot_id)
    if is_npy_body(request):
        raise InvalidInput(f"{request.url.path} takes a JSON body (target poses); application/x-npy bodies are joint values")
    if accepts_npy(request):
        raise NotAcceptable(f"{request.url.path} answers JSON only (it returns several fields); send Accept: application/json")
    raw = await request.body()
    body = read_json(raw, IKRequest, settings)
    seed = body.seed
    if isinstance(seed, list) and seed and isinstance(seed[0], list | dict) and len(seed) > settings.max_batch:
        raise TooLarge(f"seed has {len(seed)} entries; the limit (KINSERVE_MAX_BATCH) is {settings.max_batch}")
    if body.targets is not None:
        targets = target_matrices(body.targets)
    else:
        assert body.target is not None
        targets = matrix_from_pose(vars(body.target), "target")[None]
    return IKCall(robot, settings, body, targets, request.url.path)


def target_matrices(targets: list[PoseIn]) -> np.ndarray:
    """(B, 4, 4) from the target poses: checked all at once when every one is a `matrix`, else one by one."""
    if all(t.matrix is not None and t.translation is t.rotation is t.quaternion is t.rpy is None for t in targets):
        try:
            M = np.array([t.matrix for t in targets], dtype=float)
        except ValueError:  # ragged: the per-pose checks say which
            M = np.zeros(0)
        if valid_transforms(M):
            return M
    return np.array([matrix_from_pose(vars(t), f"targets[{i}]") for i, t in enumerate(targets)])


def seeds(robot: Robot, seed: Any, B: int, from_previous: bool) -> np.ndarray:
    """(B, dof) first guesses: the default, one configuration for every target, or one per target."""
    if seed is None:
        return np.tile(ik.Limits.of(robot).middle(), (B, 1))
    if isinstance(seed, Sequence) and seed and isinstance(seed[0], Sequence | Mapping):
        if from_previous:
            raise InvalidInput("seed_from_previous starts each target from the previous answer; give one seed configuration, not a list")
        if len(seed) != B:
            raise InvalidInput(f"seed has {len(seed)} configurations; there {'is' if B == 1 else 'are'} {B} target{'s' if B != 1 else ''}")
        return np.stack([joint_values(robot, s, f"seed[{i}]") for i, s in enumerate(seed)])
    return np.tile(joint_values(robot, seed, "seed"), (B, 1))


@router.post(
    "/ik",
    response_model=answer_model(IKAnswer),
    openapi_extra=compute_request_docs(IKRequest, npy=False),
    summary="Inverse kinematics: joint values that put a frame (or tool point) at a target pose",
)
async def inverse_kinematics(request: Request, call: Annotated[IKCall, Depends(ik_call)]) -> Response:
    robot, body = call.robot, call.body
    frame = body.frame or robot.tip_frame
    B = len(call.targets)
    problem = ik.IKProblem(
        frame_id=robot.frame_id(frame),
        point=None if body.point is None else np.asarray(body.point, dtype=float),
        targets=call.targets,
        seeds=seeds(robot, body.seed, B, body.seed_from_previous),
        axes=np.ones(6, dtype=bool) if body.axes is None else np.asarray(body.axes, dtype=bool),
        position_tolerance=body.tolerance.position,
        orientation_tolerance=body.tolerance.orientation,
        max_iterations=body.max_iterations,
        restarts=body.restarts,
        joint_limits=body.joint_limits,
        random_seed=body.random_seed,
    )

    def compute() -> Answer:
        res = ik.solve_path(robot, problem) if body.seed_from_previous and B > 1 else ik.solve(robot, problem)
        fields = {
            "q": res.Q,
            "success": res.success.tolist(),
            "position_error": res.position_error,
            "orientation_error": res.orientation_error,
            "iterations": res.iterations.tolist(),
            "attempts": res.attempts.tolist(),
            "reason": res.reason,
            "pose": pose_outputs(res.poses),
        }
        return Answer(fields, {"joint_names": robot.joint_names})

    return await run(request, call, cost.ik(B, robot.dof, body.max_iterations, body.restarts + 1), compute)
