"""Kinematics of a robot at q (or a batch qs): fk, jacobian, velocity, inverse-velocity, torques, conditioning."""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter, Response

from ...errors import InvalidInput
from ...kinematics import queries
from ...kinematics.jacobians import FrameQuery
from ...kinematics.robot import Robot
from ...kinematics.spatial import pose_outputs
from ..batching import configurations, optional_per_configuration, per_configuration
from ..deps import Compute, ComputeDep
from ..offload import ONE_CALL, PER_CONFIGURATION, WITH_POSES, offload
from ..responses import finite_json, npy_response, npy_unsupported
from ..routing import ComputeRoute
from ..schemas import (
    ROWS,
    ConditioningRequest,
    ConditioningResponse,
    FKRequest,
    FKResponse,
    FrameSelection,
    InverseVelocityRequest,
    InverseVelocityResponse,
    JacobianRequest,
    JacobianResponse,
    TorquesRequest,
    TorquesResponse,
    VelocityRequest,
    VelocityResponse,
    npy_docs,
)

router = APIRouter(route_class=ComputeRoute, prefix="/robots/{robot_id}", tags=["kinematics"])  # access control: in ComputeDep

ROW_SETS = {"all": ROWS, "translation": ROWS[:3], "rotation": ROWS[3:]}
# What rows 4–6 of an analytical Jacobian hold (`rows` keeps the contract's labels).
ANGLE_ROWS = {
    "rpy": ["roll_dot", "pitch_dot", "yaw_dot"],
    "rpy_xyz": ["r_dot", "p_dot", "y_dot"],
    "euler_zyz": ["phi_dot", "theta_dot", "psi_dot"],
}


def frame_query(robot: Robot, body: FrameSelection) -> tuple[FrameQuery, dict[str, Any]]:
    """The query a body names, and the fields that echo it back (frame, reference, expressed_in)."""
    frame = body.frame or robot.tip_frame
    reference = body.reference or "world"
    expressed_in = None
    if body.expressed_in is not None:
        expressed_in = robot.frame_id(body.expressed_in, "expressed_in")
    query = FrameQuery(
        frame_id=robot.frame_id(frame),
        reference=reference,
        expressed_in_id=expressed_in,
        point=None if body.point is None else np.asarray(body.point),
    )
    echo = {"frame": frame, "reference": reference}
    if body.expressed_in is not None:
        echo["expressed_in"] = body.expressed_in
    return query, echo


def prepare(body: Any, ctx: Compute) -> tuple[np.ndarray, bool, FrameQuery, dict[str, Any]]:
    """(joint values (B, dof), batched, frame query, echo fields) of a compute body."""
    Q, batched = configurations(ctx.robot, body, ctx.settings.max_batch)
    query, echo = frame_query(ctx.robot, body)
    return Q, batched, query, echo


def unbatch(result: dict[str, Any], batched: bool, fields: list[str]) -> dict[str, Any]:
    """With a single `q`, result fields hold one value instead of a one-element list."""
    if not batched:
        for key in fields:
            if result.get(key) is not None:
                result[key] = result[key][0]
    return result


@router.post(
    "/fk",
    responses=npy_docs("the poses, shape (B, frames, 4, 4)"),
    response_model=FKResponse,
    summary="Forward kinematics: world poses of frames",
)
async def fk(body: FKRequest, ctx: ComputeDep) -> Response:
    return await offload(_fk, body, ctx, cost=WITH_POSES)


def _fk(body: FKRequest, ctx: Compute) -> Response:
    robot, npy = ctx.robot, ctx.npy
    Q, batched = configurations(robot, body, ctx.settings.max_batch)
    if body.frames == "all":
        names = robot.frames
    else:
        names = body.frames or [robot.tip_frame]
    ids = [robot.frame_id(n, "frames") for n in names]
    T = queries.frame_poses(robot, Q, ids)
    if npy:
        return npy_response(T if batched else T[0])
    per_frame = [pose_outputs(T[:, k]) for k in range(len(ids))]
    poses = [{name: per_frame[k][b] for k, name in enumerate(names)} for b in range(Q.shape[0])]
    return finite_json(unbatch({"poses": poses}, batched, ["poses"]), T)


@router.post(
    "/jacobian",
    responses=npy_docs("the Jacobian, shape (B, 6, dof)"),
    response_model=JacobianResponse,
    summary="Jacobian of a frame or tool point, geometric or analytical, optionally with dJ/dt",
)
async def jacobian(body: JacobianRequest, ctx: ComputeDep) -> Response:
    return await offload(_jacobian, body, ctx, cost=jacobian_cost(body, ctx))


def jacobian_cost(body: JacobianRequest, ctx: Compute) -> float:
    if body.kind == "analytical" or body.qdot is not None or body.qdots is not None:
        return PER_CONFIGURATION
    return WITH_POSES if body.include_pose and not ctx.npy else ONE_CALL


def _jacobian(body: JacobianRequest, ctx: Compute) -> Response:
    robot, npy = ctx.robot, ctx.npy
    Q, batched, query, echo = prepare(body, ctx)
    V = optional_per_configuration(body.qdot, body.qdots, Q.shape[0], robot.dof, "qdot", "joint rates, one per joint")
    orientation = body.orientation if body.kind == "analytical" else None
    res = queries.jacobians(robot, Q, query, V, orientation, poses=body.include_pose and not npy)
    if npy:
        return npy_response(res.J if batched else res.J[0])
    result = {
        "jacobian": res.J,
        "rows": ROWS,
        **echo,
        "kind": body.kind,
        "joint_names": robot.joint_names,
        "pose": None if res.poses is None else pose_outputs(res.poses),
        "angles": res.angles,
        "jacobian_dot": res.dJ,
    }
    if orientation is not None:
        result["orientation"] = orientation
        result["angle_rows"] = ANGLE_ROWS[orientation]
    return finite_json(unbatch(result, batched, ["jacobian", "pose", "angles", "jacobian_dot"]), res.J, res.dJ)


@router.post(
    "/velocity",
    responses=npy_docs("the twist, shape (B, 6)"),
    response_model=VelocityResponse,
    summary="Tip twist from joint rates: V = J·q̇",
)
async def velocity(body: VelocityRequest, ctx: ComputeDep) -> Response:
    return await offload(_velocity, body, ctx, cost=ONE_CALL)


def _velocity(body: VelocityRequest, ctx: Compute) -> Response:
    robot, npy = ctx.robot, ctx.npy
    Q, batched, query, echo = prepare(body, ctx)
    V = per_configuration(body.qdot, body.qdots, Q.shape[0], robot.dof, "qdot", "joint rates, one per joint")
    J = queries.jacobians(robot, Q, query).J
    twist = np.einsum("bij,bj->bi", J, V)
    if npy:
        return npy_response(twist if batched else twist[0])
    return finite_json(unbatch({"twist": twist, **echo}, batched, ["twist"]), twist)


@router.post(
    "/inverse-velocity",
    responses=npy_docs("q̇, shape (B, dof)"),
    response_model=InverseVelocityResponse,
    summary="Joint rates for a tip twist: pseudo-inverse or damped least squares, selected axes, null-space motion",
)
async def inverse_velocity(body: InverseVelocityRequest, ctx: ComputeDep) -> Response:
    return await offload(_inverse_velocity, body, ctx, cost=PER_CONFIGURATION)


def _inverse_velocity(body: InverseVelocityRequest, ctx: Compute) -> Response:
    robot, npy = ctx.robot, ctx.npy
    Q, batched, query, echo = prepare(body, ctx)
    twists = per_configuration(body.twist, body.twists, Q.shape[0], 6, "twist", "[vx, vy, vz, wx, wy, wz]")
    null = None
    if body.qdot_null is not None:
        if len(body.qdot_null) != robot.dof:
            raise InvalidInput(robot.count_message("qdot_null", len(body.qdot_null)))
        null = np.asarray(body.qdot_null)
    axes = None if body.axes is None else np.asarray(body.axes, dtype=bool)
    if axes is not None and not axes.any():
        raise InvalidInput("axes selects no twist component; mark at least one of [vx, vy, vz, wx, wy, wz] true")
    sols = queries.inverse_velocities(robot, Q, query, twists, body.method, body.damping, axes, null)
    qdot = np.array([s.qdot for s in sols])
    if npy:
        return npy_response(qdot if batched else qdot[0])
    result = {
        "qdot": qdot,
        "achieved_twist": np.array([s.achieved_twist for s in sols]),
        "residual": [s.residual for s in sols],
        "joint_names": robot.joint_names,
        **echo,
        "method": body.method,
    }
    return finite_json(unbatch(result, batched, ["qdot", "achieved_twist", "residual"]), result["qdot"], result["achieved_twist"])


@router.post(
    "/torques",
    responses=npy_docs("τ, shape (B, dof)"),
    response_model=TorquesResponse,
    summary="Joint torques holding a tip wrench: τ = Jᵀ·F (+ g(q)), optionally each joint's transmitted wrench",
)
async def torques(body: TorquesRequest, ctx: ComputeDep) -> Response:
    return await offload(_torques, body, ctx, cost=PER_CONFIGURATION if body.joint_wrenches else ONE_CALL)


def _torques(body: TorquesRequest, ctx: Compute) -> Response:
    robot, npy = ctx.robot, ctx.npy
    Q, batched, query, echo = prepare(body, ctx)
    wrenches = per_configuration(body.wrench, body.wrenches, Q.shape[0], 6, "wrench", "[fx, fy, fz, nx, ny, nz]")
    res = queries.torques(robot, Q, query, wrenches, body.gravity, body.joint_wrenches)
    if npy:
        return npy_response(res.tau if batched else res.tau[0])
    result = {
        "tau": res.tau,
        "joint_names": robot.joint_names,
        "joint_wrenches": res.joint_wrenches,
        **echo,
        "gravity": body.gravity,
    }
    return finite_json(unbatch(result, batched, ["tau", "joint_wrenches"]), res.tau, res.joint_wrenches)


@router.post(
    "/conditioning",
    response_model=ConditioningResponse,
    summary="Singular values, condition number, manipulability, ellipsoid and its gradient",
)
async def conditioning(body: ConditioningRequest, ctx: ComputeDep) -> Response:
    return await offload(_conditioning, body, ctx, cost=PER_CONFIGURATION)


def _conditioning(body: ConditioningRequest, ctx: Compute) -> Response:
    robot, npy = ctx.robot, ctx.npy
    if npy:
        raise npy_unsupported("/conditioning")
    Q, batched, query, echo = prepare(body, ctx)
    names = ROW_SETS[body.rows] if isinstance(body.rows, str) else list(dict.fromkeys(body.rows))
    if not names:
        raise InvalidInput("rows is empty; name at least one of vx, vy, vz, wx, wy, wz")
    rows = np.array([ROWS.index(n) for n in names])
    res = queries.conditionings(robot, Q, query, rows, body.tolerance, body.singular_threshold, body.gradient)
    keys = [
        "singular_values",
        "rank",
        "condition_number",
        "inverse_condition",
        "manipulability",
        "determinant",
        "is_singular",
        "manipulability_gradient",
    ]
    result: dict[str, Any] = {k: getattr(res, k) for k in keys}
    result["condition_number"] = [None if np.isnan(c) else c for c in res.condition_number.tolist()]
    for key in ("determinant", "manipulability_gradient"):  # not square / not asked for: null in every entry
        if result[key] is None:
            result[key] = [None] * Q.shape[0]
    axes = np.swapaxes(res.ellipsoid_axes, 1, 2)  # rows: unit directions
    result["ellipsoid"] = [{"radii": radii, "axes": a} for radii, a in zip(res.singular_values, axes, strict=True)]
    result.update(rows=names, **echo)
    return finite_json(unbatch(result, batched, [*keys, "ellipsoid"]), res.singular_values, res.manipulability_gradient)
