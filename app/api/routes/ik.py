"""Inverse kinematics: ``POST /robots/{id}/ik`` (``shared/API.md``, "Inverse kinematics").

The body is read like every compute body (:mod:`app.api.requests.bodies`: token, robot, a `targets` list over
``KINSERVE_MAX_BATCH`` refused with 413 before validation, the same 422 format) but its batch axis is
`targets`, poses rather than configurations, so it has its own small dependency and no ``.npy`` form.
The cost (targets × iterations × attempts) is estimated and checked from the raw body's counts, before
any target is validated or converted (:func:`door_estimate`); :func:`.compute.run` offloads it. The
solver is :mod:`app.kinematics.ik`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Any, cast

import annotated_types
import numpy as np
from fastapi import APIRouter, Depends, Path, Request, Response

from ...config import Settings
from ...errors import InvalidInput, NotAcceptable
from ...kinematics import ik
from ...kinematics.collision import check
from ...kinematics.robot import Robot
from ...kinematics.spatial import matrix_from_pose, pose_outputs, valid_transforms
from ..answers.responses import Answer
from ..requests.bodies import accepts_npy, compute_robot, is_npy_body, joint_values, parse_json, read_data
from ..requests.examples import IK as IK_EXAMPLES
from ..requests.examples import ROBOT_ID, ROBOT_ID_DOC
from ..requests.scene import model_of, scene_of
from ..requests.schemas import COMPUTE_ERRORS, IKAnswer, IKRequest, PoseIn, answer_model, compute_request_docs, errors
from ..scheduling import cost
from ..scheduling.offload import INLINE_BUDGET_US, read_body
from ..scheduling.parallel import IKProcesses
from .compute import Work, run

MAX_TARGET_DISTANCE = 1e100  # m: ‖e‖² of a farther target overflows float64 (at ~1.3e154 m), and with it the damping

router = APIRouter(prefix="/robots/{robot_id}", tags=["kinematics"])


@dataclass(frozen=True)
class IKCall:
    """An IK request after the door: the robot, the validated body, the target poses (B, 4, 4), the first guesses
    (B, dof) and the cost estimated at the door."""

    robot: Robot
    settings: Settings
    body: IKRequest
    targets: np.ndarray
    seeds: np.ndarray
    estimate: cost.Cost
    path: str
    npy: bool = False  # JSON answers only

    @property
    def batched(self) -> bool:
        return self.body.targets is not None

    @property
    def size(self) -> int:
        return len(self.targets)

    def describe(self) -> str:
        return describe(self.robot, len(self.targets))


def describe(robot: Robot, B: int) -> str:
    return f"{B} IK target{'s' if B != 1 else ''} of robot {robot.name!r}"


async def ik_call(
    request: Request, robot_id: Annotated[str, Path(description=ROBOT_ID_DOC, openapi_examples=ROBOT_ID)]
) -> IKCall:
    settings, robot = await compute_robot(request, robot_id)
    if is_npy_body(request):
        raise InvalidInput(f"{request.url.path} takes a JSON body (target poses); application/x-npy bodies are joint values")
    if accepts_npy(request):
        raise NotAcceptable(f"{request.url.path} answers JSON only (it returns several fields); send Accept: application/json")
    raw = await request.body()
    return await read_body(request, len(raw), lambda: read_ik(raw, robot, settings, request.url.path))


def read_ik(raw: bytes, robot: Robot, settings: Settings, path: str) -> IKCall:
    """An IK body: parsed, its cost checked from the raw counts (413 before any per-target work), validated, and
    its targets and seeds made arrays."""
    return ik_call_of(parse_json(raw), robot, settings, path)


def ik_call_of(data: Any, robot: Robot, settings: Settings, path: str) -> IKCall:
    """:func:`read_ik` of a body already parsed (a stream message's fields)."""
    estimates: list[cost.Cost] = []

    def check_cost(data: dict[str, Any]) -> None:
        B, estimate = door_estimate(robot, data)
        cost.check(estimate, settings, describe(robot, B))
        estimates.append(estimate)

    body = read_data(data, IKRequest, settings, check_cost)
    if body.targets is not None:
        targets = target_matrices(body.targets)
    else:
        assert body.target is not None
        targets = matrix_from_pose(vars(body.target), "target")[None]
    far = np.flatnonzero(np.abs(targets[:, :3, 3]).max(axis=1) > MAX_TARGET_DISTANCE)
    if far.size:
        where = "target" if body.targets is None else f"targets[{far[0]}]"
        raise InvalidInput(
            f"{where}: translation {targets[far[0], :3, 3].tolist()} m is beyond ±{MAX_TARGET_DISTANCE:g} m, where the squared "
            "pose error would overflow; give the target in metres"
        )
    first = seeds(robot, body.seed, len(targets), body.seed_from_previous)
    return IKCall(robot, settings, body, targets, first, estimates[0], path)


def door_estimate(robot: Robot, data: dict[str, Any]) -> tuple[int, cost.Cost]:
    """(targets, estimated cost) of an IK body from its raw counts: len(targets), max_iterations, restarts and
    seed_from_previous, read before any per-target validation. For a body that validates these are its fields'
    values, so this is the estimate the request runs with; an invalid count is taken at its default (422 follows)."""
    targets = data.get("targets")
    B = len(targets) if isinstance(targets, list) else 1
    path = data.get("seed_from_previous") is True and B > 1
    iterations, restarts = raw_count(data, "max_iterations"), raw_count(data, "restarts")
    return B, cost.ik(B, robot.dof, iterations, restarts + 1, path, robot.work_joints)


def raw_count(data: dict[str, Any], name: str) -> int:
    """``data[name]`` when IKRequest takes it (an int within the field's bounds), else the field's default."""
    field = IKRequest.model_fields[name]
    value = data.get(name, field.default)
    low = cast(int, next(m.ge for m in field.metadata if isinstance(m, annotated_types.Ge)))
    high = cast(int, next(m.le for m in field.metadata if isinstance(m, annotated_types.Le)))
    return value if type(value) is int and low <= value <= high else int(field.default)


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
    """(B, dof) first guesses: the default, one configuration for every target, or one per target; continuous
    joints' angles in (−π, π] (the answer's are: from a seed of 1e15 rad the answered q, wrapped, and the pose,
    computed at the unwrapped q, would differ by float64's error of the turns in between)."""
    limits = ik.Limits.of(robot)
    if seed is None:
        return np.tile(limits.middle(), (B, 1))
    if isinstance(seed, Sequence) and seed and isinstance(seed[0], Sequence | Mapping):
        if from_previous:
            raise InvalidInput(
                "seed_from_previous starts each target from the previous answer; give one seed configuration, not a list"
            )
        if len(seed) != B:
            raise InvalidInput(
                f"seed has {len(seed)} configurations; there {'is' if B == 1 else 'are'} {B} target{'s' if B != 1 else ''}"
            )
        return limits.wrapped(np.stack([joint_values(robot, s, f"seed[{i}]") for i, s in enumerate(seed)]))
    return np.tile(limits.wrapped(joint_values(robot, seed, "seed")), (B, 1))


def ik_work(call: IKCall, processes: IKProcesses, builtin: str | None) -> Work:
    """What `ik` computes and costs, from its checked body (the POST route and the stream); ``processes`` share a
    big batch, and ``builtin`` is the robot's id as the client gave it (a catalog name lets a worker build it)."""
    robot, body = call.robot, call.body
    frame = body.frame or robot.tip_frame
    B = len(call.targets)
    problem = ik.IKProblem(
        frame_id=robot.frame_id(frame),
        point=None if body.point is None else np.asarray(body.point, dtype=float),
        targets=call.targets,
        seeds=call.seeds,
        axes=np.ones(6, dtype=bool) if body.axes is None else np.asarray(body.axes, dtype=bool),
        position_tolerance=body.tolerance.position,
        orientation_tolerance=body.tolerance.orientation,
        max_iterations=body.max_iterations,
        restarts=body.restarts,
        joint_limits=body.joint_limits,
        random_seed=body.random_seed % 2**64,  # numpy's generators take non-negative seeds: int64 → uint64, one to one
    )

    path = body.seed_from_previous and B > 1
    estimate = call.estimate  # from the raw counts, checked at the door (run checks it again: the same answer)
    if body.avoid_collisions:
        problem, estimate = collision_aware(call, problem, estimate)
    first: ik.Attempt | None = None
    if B == 1 and problem.accept is None and cost.ik_first_attempt(robot.work_joints, body.max_iterations) <= INLINE_BUDGET_US:
        # the first attempt from the seed usually answers: run it inline (its few steps cost less than the
        # hop to the compute pool, 0.3–1 ms) and leave only the restarts, when needed, to the pool
        cost.check(estimate, call.settings, call.describe())
        first = ik.first_attempt(robot, problem)
        if first.success or problem.restarts == 0:
            estimate = replace(estimate, compute_us=cost.POSE_US)

    def compute() -> Answer:
        if path:
            res = ik.solve_path(robot, problem)
        elif B == 1 or problem.accept is not None:  # a collision check does not cross to the worker processes
            res = ik.solve(robot, problem, first)
        else:
            res = processes.solve(robot, problem, builtin)  # shared with the worker processes when the batch is large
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
        if res.collision_free is not None:
            fields["collision_free"] = res.collision_free.tolist()
        return Answer(fields, {"joint_names": robot.joint_names})

    return Work(estimate, compute)


@router.post(
    "/ik",
    response_model=answer_model(IKAnswer),
    openapi_extra=compute_request_docs(IKRequest, IK_EXAMPLES, npy=False),
    responses=errors(*COMPUTE_ERRORS, 406),
    summary="Inverse kinematics: joint values that put a frame (or tool point) at a target pose",
    name="ik",
)
async def inverse_kinematics(request: Request, call: Annotated[IKCall, Depends(ik_call)]) -> Response:
    """Joint values q that put `frame` (+ `point`) at `target` (or each of `targets`), in the world frame.

    Damped least squares (Levenberg–Marquardt with Chan–Lawrence damping λ = 0.1·E + 1e-9, E = ½‖e‖²) on the
    pose error e = [p_target − p(q); log(R_target·R(q)ᵀ)], both in world axes, with Pinocchio's
    `computeFrameJacobian(LOCAL_WORLD_ALIGNED)` and `log3`/`Jlog3` (the Jacobian of the angular error); `axes`
    selects the rows. With `joint_limits` every step stays inside the limits (a joint at a limit drops out of
    a step that pushes it outwards; a revolute joint is turned by 2π when that lands inside, as TRAC-IK does),
    a URDF mimic joint's too (its leader's bounds narrowed to keep it within its own `<limit>`).
    A failed attempt (iteration limit, or no progress) is followed by up to `restarts` attempts from random
    joint values within the limits: the first 3 from the entries nearest the target's pose in a table of 1024
    configurations drawn uniformly within the limits once per robot and frame (a fixed generator: the same
    table in every replica), the later ones drawn from `random_seed`: the same request gives the same answer.
    The first attempt starts at the seed (default the middle of the limits), so a redundant arm answers near it.

    Targets of a batch are solved together, each from its own seed (the same configuration for all, one per
    target, or the default), never from another target's answer, unless `seed_from_previous` is true (a
    Cartesian path: each target then starts at the previous answer, solved one after another). A target's
    restarts depend only on `random_seed`, its position in `targets` and its own attempts, so it gets the same
    answer whatever else a batch of two or more holds (alone, its first attempt runs in scalar code: the same to
    rounding); a batch of 128 targets or more is shared between the request's thread
    and `KINSERVE_IK_PROCESSES` worker processes (default 1 on two or more cores), with the same answers.

    `position_error` (m) and `orientation_error` (rad) are the norms of the selected components; `success` needs
    both within `tolerance` (default 1e-6 m, 1e-6 rad, on the error itself, not on ½eᵀe like the toolbox's `tol`)
    and the joints within their limits. A target nobody can reach is an answer: status 200, `success` false, the
    best q found and a `reason` (joint limits, target out of reach, iteration limit). Continuous joints answer
    angles in (−π, π]. A target translation beyond ±1e100 m answers 422 (its squared error would overflow). JSON only (no `.npy` body or answer). 413 before any work when targets × max_iterations ×
    (restarts + 1) would exceed KINSERVE_MAX_COMPUTE_SECONDS, or `targets` exceeds KINSERVE_MAX_BATCH.
    """
    processes: IKProcesses = request.app.state.ik_processes
    builtin = request.path_params.get("robot_id")  # a catalog name, when it is one (a worker builds it by name)
    return await run(request, call, *ik_work(call, processes, builtin))


def collision_aware(call: IKCall, problem: ik.IKProblem, estimate: cost.Cost) -> tuple[ik.IKProblem, cost.Cost]:
    """``problem`` whose solutions must be collision-free in the request's scene, and the estimate with one
    collision check per attempt (every attempt ends at most once, converged or not) and, with restarts, the
    checks of the table entries that may seed them (``ik.FREE_POOL`` a target)."""
    robot, body = call.robot, call.body
    cm = model_of(robot)
    scene = scene_of(robot, cm, body, call.settings.max_obstacles, True, False)

    def accept(Q: np.ndarray) -> np.ndarray:
        return ~np.array([o.in_collision for o in check(robot, cm, robot.configurations(Q), scene, first=True)], dtype=bool)

    checks = len(call.targets) * (body.restarts + 1 + (ik.FREE_POOL if body.restarts else 0))
    per_check = cost.collisions(1, robot.dof, cm, scene, False, robot.work_joints).compute_us
    return replace(problem, accept=accept), replace(estimate, compute_us=estimate.compute_us + checks * per_check)
