"""Kinematics of a robot at q (or a batch qs): fk, jacobian, velocity, inverse-velocity, torques, conditioning,
and twists/wrenches moved between its frames.

Each route reads its request through :func:`app.api.requests.bodies.compute_call`,
estimates its cost at the door (:mod:`app.api.scheduling.cost`), computes a typed
:class:`~app.api.answers.responses.Answer` from the kinematics layer and lets
:func:`run` write it (JSON or ``.npy``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import lru_cache
from typing import Annotated, Any, NamedTuple

import numpy as np
from fastapi import APIRouter, Depends, Request, Response

from ...errors import ConfigurationError, InvalidInput, NotAcceptable
from ...kinematics import queries
from ...kinematics.collision import Contact, check, distance_gradient
from ...kinematics.jacobians import FrameQuery
from ...kinematics.robot import Robot
from ...kinematics.spatial import pose_outputs, twist_matrix, wrench_matrix
from ...metrics import CONFIGURATIONS
from ...registry.sources import nearest_inertia
from ..answers.budget import AnswerBudget
from ..answers.responses import Answer, AnswerResponse, respond
from ..edge.observe import route_label
from ..requests.bodies import Call, Door, compute_call, count_message
from ..requests.examples import COMPUTE as EXAMPLES
from ..requests.scene import model_of, scene_of
from ..requests.schemas import (
    COMPUTE_ERRORS,
    ROWS,
    ConditioningAnswer,
    ConditioningRequest,
    FKAnswer,
    FKRequest,
    FrameSelection,
    InverseVelocityAnswer,
    InverseVelocityRequest,
    JacobianAnswer,
    JacobianRequest,
    Payload,
    RobotTransformAnswer,
    RobotTransformRequest,
    TorquesAnswer,
    TorquesRequest,
    VelocityAnswer,
    VelocityRequest,
    answer_model,
    compute_request_docs,
    errors,
    npy_docs,
)
from ..scheduling import cost
from ..scheduling.offload import offload

router = APIRouter(prefix="/robots/{robot_id}", tags=["kinematics"])  # access control: in compute_call

ROW_SETS = {"all": ROWS, "translation": ROWS[:3], "rotation": ROWS[3:]}
# What rows 4–6 of an analytical Jacobian hold (`rows` keeps the contract's labels).
ANGLE_ROWS = {
    "rpy": ["roll_dot", "pitch_dot", "yaw_dot"],
    "rpy_xyz": ["r_dot", "p_dot", "y_dot"],
    "euler_zyz": ["phi_dot", "theta_dot", "psi_dot"],
}
MATRIX = {"twist": twist_matrix, "wrench": wrench_matrix}  # the 6×6 map that moves each kind of 6-vector


def route(
    path: str,
    request_model: type,
    answer: type,
    summary: str,
    npy: str | None = None,
    *,
    name: str | None = None,
    description: str | None = None,
    codes: tuple[int, ...] = COMPUTE_ERRORS,
    on: APIRouter = router,
) -> Callable[[Any], Any]:
    """``on.post`` (default: this module's router) with the documented body (JSON or ``.npy``, the named examples of :mod:`app.api.requests.examples`),
    answer (single or batch) and error statuses of a compute route. Its operationId is ``name`` or the endpoint's
    name; its description ``description`` or the endpoint's docstring."""

    def decorate(endpoint: Callable[..., Any]) -> Callable[..., Any]:
        operation = name or endpoint.__name__
        return on.post(
            path,
            response_model=answer_model(answer),
            openapi_extra=compute_request_docs(request_model, EXAMPLES.get(operation)),
            responses={**errors(*codes), **(npy_docs(npy) if npy else {})},
            summary=summary,
            name=operation,
            description=description,
        )(endpoint)

    return decorate


@lru_cache(maxsize=64)  # one child per route template
def configurations(route: str) -> Any:
    """The configurations counter of route template ``route``."""
    return CONFIGURATIONS.labels(route)


class Work(NamedTuple):
    """What one compute request does once its body is read and checked: its estimated cost and the function that
    computes its answer. Each route's ``*_work`` function makes it from a :class:`~app.api.requests.bodies.Call`; the POST
    route hands it to :func:`run`, a stream message (:mod:`app.api.routes.stream`) to the stream's runner."""

    estimate: cost.Cost
    compute: Callable[[], Answer]


async def run(request: Request, call: Door, estimate: cost.Cost, compute: Callable[[], Answer]) -> Response:
    """Check the estimate against the limits, reserve its answer bytes in the process's answer budget (503 when
    the answers not yet sent would exceed it), compute (inline or in the pool), and write the answer, which
    releases the reservation once sent (or here, if the request fails)."""
    what = call.describe()
    cost.check(estimate, call.settings, what)
    budget: AnswerBudget = request.app.state.answer_budget
    reservation = budget.reserve(estimate.answer_bytes, what)

    def answer() -> AnswerResponse:  # computed and written off the event loop when big: both cost
        return respond(compute(), call.batched, call.npy, call.path)

    try:
        try:
            response = await offload(request, answer, estimate.compute_us)
        except ConfigurationError as exc:
            raise InvalidInput(f"qs[{exc.index}]: {exc.message}" if call.batched else exc.message) from None
    except BaseException:
        reservation.release()
        raise
    response.hold(reservation)
    configurations(route_label(request.scope)).inc(call.size)
    return response


def frame_query(robot: Robot, body: FrameSelection) -> tuple[FrameQuery, dict[str, Any]]:
    """The query a body names, and the fields that echo it back (frame, reference, expressed_in)."""
    frame = body.frame or robot.tip_frame
    reference = body.reference or "world"
    expressed_in = None if body.expressed_in is None else robot.frame_id(body.expressed_in, "expressed_in")
    query = FrameQuery(
        frame_id=robot.frame_id(frame),
        reference=reference,
        expressed_in_id=expressed_in,
        point=None if body.point is None else np.asarray(body.point),
    )
    return query, {"frame": frame, "reference": reference, "expressed_in": body.expressed_in}


def per_configuration(
    single: list[float] | None, many: list[list[float]] | None, call: Call[Any], size: int, name: str, what: str
) -> np.ndarray:
    """(B, size) array from one vector applied to every configuration, or one vector per configuration."""
    plural = f"{name}s"
    if single is not None and many is not None:
        raise InvalidInput(f"give {name} or {plural}, not both")
    if many is not None:
        if len(many) != call.size:
            raise InvalidInput(f"{plural} has {len(many)} entries; there are {call.size} configurations")
        for i, row in enumerate(many):
            if len(row) != size:
                raise InvalidInput(f"{plural}[{i}] has {len(row)} values; expected {size} ({what})")
        return np.asarray(many, dtype=float).reshape(call.size, size)
    if single is None:
        raise InvalidInput(f"{name} is required: {what}")
    if len(single) != size:
        raise InvalidInput(f"{name} has {len(single)} values; expected {size} ({what})")
    return np.tile(np.asarray(single, dtype=float), (call.size, 1))


JOINT_RATES = "joint rates, one per joint"


def payload_of(robot: Robot, payload: Payload | None) -> queries.PayloadIn | None:
    """The request's payload with its frame resolved (404 for an unknown frame); None without one."""
    if payload is None:
        return None
    return queries.PayloadIn(
        frame_id=robot.frame_id(payload.frame or robot.tip_frame, "payload.frame"),
        mass=payload.mass,
        com=np.zeros(3) if payload.com is None else np.asarray(payload.com, dtype=float),
        inertia=np.zeros((3, 3)) if payload.inertia is None else nearest_inertia(np.asarray(payload.inertia, dtype=float)),
    )


# ----------------------------------------------------------------------------- fk
def fk_work(call: Call[FKRequest]) -> Work:
    """What `fk` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    names = robot.frames if body.frames == "all" else (body.frames or [robot.tip_frame])
    repeated = sorted({n for n in names if names.count(n) > 1}) if len(names) != len(set(names)) else []
    if repeated:
        raise InvalidInput(f"frames names {', '.join(map(repr, repeated))} more than once; name each frame once")
    ids = [robot.frame_id(n, "frames") for n in names]

    def compute() -> Answer:
        T = queries.frame_poses(robot, call.Q, ids)
        if call.npy:
            return Answer({"poses": T}, npy="poses")
        per_frame = [pose_outputs(T[:, k]) for k in range(len(ids))]
        poses = [{name: per_frame[k][b] for k, name in enumerate(names)} for b in range(call.size)]
        return Answer({"poses": poses})

    return Work(cost.poses(call.size, robot.dof, len(ids), not call.npy, robot.work_joints), compute)


@route("/fk", FKRequest, FKAnswer, "Forward kinematics: world poses of frames", "the poses, shape (B, frames, 4, 4)")
async def fk(request: Request, call: Annotated[Call[FKRequest], Depends(compute_call(FKRequest))]) -> Response:
    """The pose ᵂT_F of each frame in `frames` (default: the tip frame) in the world frame, at `q`: a 4×4
    matrix with its translation (m), rotation, quaternion [x, y, z, w] and roll-pitch-yaw angles (rad).

    Pinocchio: `forwardKinematics` + `updateFramePlacement`; Robotics Toolbox: `fkine(q)` (a tip pose, an
    `SE3`). With `qs` every pose becomes a list in the batch's order; with `Accept: application/x-npy` the
    answer is one (B, frames, 4, 4) array.
    """
    return await run(request, call, *fk_work(call))


# ----------------------------------------------------------------------------- jacobian
def jacobian_work(call: Call[JacobianRequest]) -> Work:
    """What `jacobian` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    query, echo = frame_query(robot, body)
    V = None
    if body.qdot is not None or body.qdots is not None:
        V = per_configuration(body.qdot, body.qdots, call, robot.dof, "qdot", JOINT_RATES)
    orientation = body.orientation if body.kind == "analytical" else None
    with_pose = body.include_pose and not call.npy

    def compute() -> Answer:
        res = queries.jacobians(robot, call.Q, query, V, orientation, poses=with_pose)
        common: dict[str, Any] = {
            "rows": ROWS,
            **echo,
            "kind": body.kind,
            "orientation": orientation,
            "angle_rows": None if orientation is None else ANGLE_ROWS[orientation],
            "joint_names": robot.joint_names,
        }
        fields = {
            "jacobian": res.J,
            "pose": None if res.poses is None else pose_outputs(res.poses),
            "angles": res.angles,
            "jacobian_dot": res.dJ,
        }
        return Answer(fields, common, npy="jacobian")

    per_config = orientation is not None or V is not None
    estimate = cost.jacobian(call.size, robot.dof, not call.npy, with_pose, per_config, V is not None, robot.work_joints)
    return Work(estimate, compute)


@route(
    "/jacobian",
    JacobianRequest,
    JacobianAnswer,
    "Jacobian of a frame or tool point, geometric or analytical, optionally with dJ/dt",
    "the Jacobian, shape (B, 6, dof)",
)
async def jacobian(request: Request, call: Annotated[Call[JacobianRequest], Depends(compute_call(JacobianRequest))]) -> Response:
    """The 6×dof Jacobian J of `frame` (default: the tip frame), optionally of a tool `point` on it, such that
    the twist [v; ω] = J·q̇ (rows vx, vy, vz in m/s and wx, wy, wz in rad/s per unit joint rate).

    `reference`: `world` (default; the velocity of the frame's origin in world axes: Craig's ⁰J, Corke's
    `jacob0`, Pinocchio `LOCAL_WORLD_ALIGNED`), `local` (the same in the frame's own axes: Craig's ᴺJ,
    `jacobe`, `LOCAL`) or `spatial` (the body point at the world origin: `WORLD`). `expressed_in: A`
    gives diag(ᴬR_W, ᴬR_W)·J. `kind: analytical` maps rows 4–6 to the rates of the `orientation` angles φ,
    J_A = diag(I, B(φ)⁻¹)·J (Corke's `jacob0(q, analytical=...)`), and answers 422 at a representation
    singularity. With `qdot` it adds dJ/dt at (q, q̇) (Corke's `jacob0_dot`).

    Pinocchio: `computeJointJacobians` + `getFrameJacobian`; dJ/dt from `computeJointJacobiansTimeVariation`.
    """
    return await run(request, call, *jacobian_work(call))


# ----------------------------------------------------------------------------- velocity
def velocity_work(call: Call[VelocityRequest]) -> Work:
    """What `velocity` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    query, echo = frame_query(robot, body)
    V = per_configuration(body.qdot, body.qdots, call, robot.dof, "qdot", JOINT_RATES)

    def compute() -> Answer:
        J = queries.jacobians(robot, call.Q, query).J
        return Answer({"twist": np.einsum("bij,bj->bi", J, V)}, echo, npy="twist")

    return Work(cost.vectors(call.size, robot.dof, not call.npy, cost.ONE_CALL_US, 6, 6, robot.work_joints), compute)


@route("/velocity", VelocityRequest, VelocityAnswer, "Tip twist from joint rates: V = J·q̇", "the twist, shape (B, 6)")
async def velocity(request: Request, call: Annotated[Call[VelocityRequest], Depends(compute_call(VelocityRequest))]) -> Response:
    """The twist V = J(q)·q̇ = [v (m/s); ω (rad/s)] of `frame` (or its tool `point`) for joint rates `qdot`
    (rad/s, m/s), expressed as `reference` says (see `/jacobian`).

    Pinocchio: `getFrameJacobian` times q̇ (the same as `getFrameVelocity` after `forwardKinematics(q, q̇)`);
    Robotics Toolbox: `jacob0(q) @ qd`.
    """
    return await run(request, call, *velocity_work(call))


# ----------------------------------------------------------------------------- inverse velocity
def inverse_velocity_work(call: Call[InverseVelocityRequest]) -> Work:
    """What `inverse-velocity` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    query, echo = frame_query(robot, body)
    twists = per_configuration(body.twist, body.twists, call, 6, "twist", "[vx, vy, vz, wx, wy, wz]")
    null = None
    if body.qdot_null is not None:
        if len(body.qdot_null) != robot.dof:
            raise InvalidInput(count_message(robot, "qdot_null", len(body.qdot_null)))
        null = np.asarray(body.qdot_null)
    axes = None if body.axes is None else np.asarray(body.axes, dtype=bool)
    if axes is not None and not axes.any():
        raise InvalidInput("axes selects no twist component; mark at least one of [vx, vy, vz, wx, wy, wz] true")

    n = robot.dof
    estimate = cost.vectors(call.size, n, not call.npy, cost.NUMPY_US, n + 7, n, robot.work_joints)
    scene = None
    if body.collision_margin is not None:  # the nearest pair's distance and gradient per configuration
        cm = model_of(robot)
        scene = scene_of(robot, cm, body, call.settings.max_obstacles, True, True)
        checks = cost.collisions(call.size, n, cm, scene, False, robot.work_joints)
        estimate = replace(estimate, compute_us=estimate.compute_us + checks.compute_us + call.size * cost.ONE_CALL_US * 2 * n)

    def compute() -> Answer:
        nearest: list[tuple[Contact | None, np.ndarray | None]] = []
        separate: list[tuple[np.ndarray, float] | None] | None = None
        if scene is not None:
            margin, gain = float(body.collision_margin or 0.0), body.collision_gain
            Q_pin = robot.configurations(call.Q)
            for q, outcome in zip(Q_pin, check(robot, cm, Q_pin, scene), strict=True):
                contact = outcome.closest
                nearest.append((contact, None if contact is None else distance_gradient(robot, q, contact, scene)))
            separate = [
                (g, gain * (margin - c.distance)) if c is not None and g is not None and c.distance < margin else None for c, g in nearest
            ]
        sols = queries.inverse_velocities(robot, call.Q, query, twists, body.method, body.damping, axes, null, separate)
        fields: dict[str, Any] = {
            "qdot": np.array([s.qdot for s in sols]),
            "achieved_twist": np.array([s.achieved_twist for s in sols]),
            "residual": np.array([s.residual for s in sols]),
        }
        fields["nearest"] = None  # without collision_margin
        if scene is not None:
            fields["nearest"] = [
                None if c is None else {"a": c.a, "b": c.b, "distance": c.distance, "distance_rate": None if g is None else float(g @ s.qdot), "pushed": s.pushed}
                for (c, g), s in zip(nearest, sols, strict=True)
            ]
        return Answer(fields, {"joint_names": robot.joint_names, **echo, "method": body.method}, npy="qdot")

    return Work(estimate, compute)


@route(
    "/inverse-velocity",
    InverseVelocityRequest,
    InverseVelocityAnswer,
    "Joint rates for a tip twist: pseudo-inverse or damped least squares, selected axes, null-space motion",
    "q̇, shape (B, dof)",
)
async def inverse_velocity(
    request: Request, call: Annotated[Call[InverseVelocityRequest], Depends(compute_call(InverseVelocityRequest))]
) -> Response:
    """Joint rates q̇ (rad/s, m/s) that give `frame` the requested `twist` [v (m/s); ω (rad/s)] in `reference`.

    `pinv` (default): q̇ = J⁺·V, the least-squares, least-norm solution; `dls`: q̇ = Jᵀ(J·Jᵀ + λ²I)⁻¹·V with
    `damping` = λ, bounded near singularities (Corke's resolved-rate control with damping). `axes` keeps only
    the selected rows of J and V (an under-actuated arm, position-only control); `qdot_null` adds
    (I − J⁺J)·q̇₀, motion that does not change the twist (redundant arms). The answer gives the twist achieved,
    J·q̇, and the residual ‖V − J·q̇‖ over the selected axes. Pinocchio: `getFrameJacobian`, then numpy's SVD.
    """
    return await run(request, call, *inverse_velocity_work(call))


# ----------------------------------------------------------------------------- torques
def torques_work(call: Call[TorquesRequest]) -> Work:
    """What `torques` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    query, echo = frame_query(robot, body)
    wrenches = per_configuration(body.wrench, body.wrenches, call, 6, "wrench", "[fx, fy, fz, nx, ny, nz]")

    gravity_vector = None if body.gravity_vector is None else np.asarray(body.gravity_vector, dtype=float)
    payload = payload_of(robot, body.payload)

    def compute() -> Answer:
        res = queries.torques(robot, call.Q, query, wrenches, body.gravity, body.joint_wrenches, gravity_vector, payload)
        common = {"joint_names": robot.joint_names, **echo, "gravity": body.gravity}
        return Answer({"tau": res.tau, "joint_wrenches": res.joint_wrenches}, common, npy="tau")

    n = robot.dof
    if body.joint_wrenches:
        per_config = 3 * cost.NUMPY_US  # two RNEAs and numpy per configuration
    else:
        per_config = cost.NUMPY_US if payload else cost.ONE_CALL_US * (2 if body.gravity else 1)
    values = n * (7 if body.joint_wrenches else 1)
    return Work(cost.vectors(call.size, n, not call.npy, per_config, values, n, robot.work_joints), compute)


@route(
    "/torques",
    TorquesRequest,
    TorquesAnswer,
    "Joint torques holding a tip wrench: τ = Jᵀ·F (+ g(q)), optionally each joint's transmitted wrench",
    "τ, shape (B, dof)",
)
async def torques(request: Request, call: Annotated[Call[TorquesRequest], Depends(compute_call(TorquesRequest))]) -> Response:
    """The joint torques (N·m) and forces (N) τ = Jᵀ·F that hold the `wrench` F = [f (N); n (N·m)] the end
    effector applies to its environment, F expressed like a twist of `reference` (so a `local` wrench is in the
    frame's axes at its origin or `point`); with `gravity`, plus g(q), the torques that hold the links' weight.

    Pinocchio: `getFrameJacobian` (Jᵀ·F), `computeGeneralizedGravity` (g(q)), `rnea` with external forces for
    `joint_wrenches` (the wrench each joint transmits, Craig's fᵢ and nᵢ); Robotics Toolbox: `pay(W, q)` has
    the opposite sign (the load applied on the robot), `gravload(q)` is g(q).
    """
    return await run(request, call, *torques_work(call))


# ----------------------------------------------------------------------------- conditioning
def conditioning_work(call: Call[ConditioningRequest]) -> Work:
    """What `conditioning` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    if call.npy:
        raise NotAcceptable(f"{call.path} answers JSON only (it returns several fields); send Accept: application/json")
    query, echo = frame_query(robot, body)
    names = ROW_SETS[body.rows] if isinstance(body.rows, str) else list(dict.fromkeys(body.rows))
    if not names:
        raise InvalidInput("rows is empty; name at least one of vx, vy, vz, wx, wy, wz")
    rows = np.array([ROWS.index(n) for n in names])

    def compute() -> Answer:
        res = queries.conditionings(robot, call.Q, query, rows, body.tolerance, body.singular_threshold, body.gradient)
        nulls = [None] * call.size  # not square / not asked for: null in every entry
        fields: dict[str, Any] = {
            "singular_values": res.singular_values,
            "rank": res.rank,
            "condition_number": [c if np.isfinite(c) else None for c in res.condition_number.tolist()],  # σmin ≈ 0
            "inverse_condition": res.inverse_condition,
            "manipulability": res.manipulability,
            "determinant": nulls if res.determinant is None else res.determinant,
            "is_singular": res.is_singular,
            "ellipsoid": [
                {"radii": radii, "axes": axes}
                for radii, axes in zip(res.singular_values, np.swapaxes(res.ellipsoid_axes, 1, 2), strict=True)
            ],  # axes as rows: unit directions
            "manipulability_gradient": nulls if res.manipulability_gradient is None else res.manipulability_gradient,
        }
        return Answer(fields, {"rows": names, **echo})

    estimate = cost.conditioning(call.size, robot.dof, len(names), body.gradient, robot.work_joints)
    return Work(estimate, compute)


@route(
    "/conditioning",
    ConditioningRequest,
    ConditioningAnswer,
    "Singular values, condition number, manipulability, ellipsoid and its gradient",
    codes=(*COMPUTE_ERRORS, 406),
)
async def conditioning(
    request: Request, call: Annotated[Call[ConditioningRequest], Depends(compute_call(ConditioningRequest))]
) -> Response:
    """How well conditioned the selected `rows` of the Jacobian are at `q`: singular values σ₁ ≥ … ≥ σₖ, rank,
    condition number σmax/σmin (null at a singularity), σmin/σmax, Yoshikawa's manipulability
    w = √det(J·Jᵀ) = σ₁·…·σₖ (Corke's `manipulability(q)`, method `yoshikawa`), det J for a square J, the
    velocity manipulability ellipsoid (semi-axes σᵢ along the left singular vectors) and ∂w/∂q (for null-space
    motion away from singularities). Units follow the rows: m/s per rad/s for the translational rows, rad/s per
    rad/s for the rotational ones, so `rows: translation` or `rotation` is the meaningful choice for mixed
    units. Pinocchio: `getFrameJacobian`; numpy's SVD. JSON only (406 to `Accept: application/x-npy`).
    """
    return await run(request, call, *conditioning_work(call))


# ----------------------------------------------------------------------------- frame transforms
def _robot_transform(kind: str) -> Callable[..., Any]:
    async def transform(
        request: Request, call: Annotated[Call[RobotTransformRequest], Depends(compute_call(RobotTransformRequest))]
    ) -> Response:
        robot, body = call.robot, call.body
        vector = body.twist if kind == "twist" else body.wrench
        other = body.wrench if kind == "twist" else body.twist
        if vector is None or other is not None:
            raise InvalidInput(f"this endpoint moves a {kind}: give `{kind}` (6 numbers) and nothing else")
        ids = [robot.frame_id(body.to_frame, "to_frame"), robot.frame_id(body.from_frame, "from_frame")]

        def compute() -> Answer:
            T = queries.frame_poses(robot, call.Q, ids)
            T_AB = np.linalg.inv(T[:, 0]) @ T[:, 1]
            mats = np.array([MATRIX[kind](T_AB[b], body.mode) for b in range(call.size)])
            common = {"from_frame": body.from_frame, "to_frame": body.to_frame, "mode": body.mode}
            return Answer({kind: mats @ np.asarray(vector), "matrix": mats}, common, npy=kind)

        estimate = cost.poses(call.size, robot.dof, 2, json=False, joints=robot.work_joints)
        estimate = cost.Cost(estimate.compute_us + call.size * 5, estimate.work_bytes * 2, call.size * 42 * cost.JSON_NUMBER)
        return await run(request, call, estimate, compute)

    return transform


ROBOT_TRANSFORM_DOCS = {
    "twist": "The twist ᴮV = [v (m/s); ω (rad/s)] given at the origin of `from_frame` B in its axes, moved to "
    "`to_frame` A with the pose ᴬT_B the robot has at `q`: `rigid` (default) applies the adjoint "
    "ᴬV = [[R, p×R], [0, R]]·ᴮV (the same motion seen at A's origin), `rotate` only changes axes, diag(R, R). "
    "The answer also gives the 6×6 matrix. Pinocchio: `SE3.toActionMatrix()`; Robotics Toolbox: `SE3.Ad()`.",
    "wrench": "The wrench ᴮF = [f (N); n (N·m)] given at the origin of `from_frame` B in its axes, moved to "
    "`to_frame` A with the pose ᴬT_B the robot has at `q`: `rigid` (default) applies ᴬF = [[R, 0], [p×R, R]]·ᴮF "
    "(the same load about A's origin; the dual of the twist map), `rotate` only changes axes, diag(R, R). "
    "Pinocchio: `SE3.toDualActionMatrix()`; Robotics Toolbox: `SE3.Ad().T` of the inverse pose.",
}

for _kind in ("twist", "wrench"):
    route(
        f"/transforms/{_kind}",
        RobotTransformRequest,
        RobotTransformAnswer,
        f"Move a {_kind} from one robot frame to another at q",
        f"the moved {_kind}, shape (B, 6)",
        name=f"robot_transform_{_kind}",
        description=ROBOT_TRANSFORM_DOCS[_kind],
    )(_robot_transform(_kind))
