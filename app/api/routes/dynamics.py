"""Rigid-body dynamics of a robot at q (or a batch qs): inverse dynamics, mass matrix, its terms, forward dynamics.

The same seam as :mod:`.compute`: the body is read by
:func:`app.api.requests.bodies.compute_call`, the cost estimated at the door
(:func:`app.api.scheduling.cost.dynamics`), the answer computed by
:mod:`app.kinematics.queries` and written by :func:`.compute.run`. Rates,
accelerations, torques and tip wrenches are one vector for every configuration
(`qdot`, `qddot`, `tau`, `wrench`) or one per configuration (`qdots`, …).
"""

from __future__ import annotations

from functools import partial
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Depends, Request, Response

from ...kinematics import queries
from ...kinematics.dynamics import DEFAULT_GRAVITY
from ...kinematics.jacobians import FrameQuery
from ...kinematics.robot import Robot
from ..answers.responses import Answer
from ..requests.bodies import Call, compute_call
from ..requests.schemas import (
    DynamicsTermsAnswer,
    DynamicsTermsRequest,
    ForwardDynamicsAnswer,
    ForwardDynamicsRequest,
    GravityOptions,
    InverseDynamicsAnswer,
    InverseDynamicsRequest,
    MassMatrixAnswer,
    MassMatrixRequest,
)
from ..scheduling import cost
from .compute import JOINT_RATES, Work, frame_query, payload_of, per_configuration, run
from .compute import route as compute_route

router = APIRouter(prefix="/robots/{robot_id}", tags=["dynamics"])  # access control: in compute_call
route = partial(compute_route, on=router)

ACCELERATIONS = "joint accelerations, one per joint"
TORQUES = "joint torques, one per joint"
WRENCH = "[fx, fy, fz, nx, ny, nz]"


def optional(
    single: list[float] | None, many: list[list[float]] | None, call: Call[Any], size: int, name: str, what: str
) -> np.ndarray:
    """(B, size) from `name` or `names`, zeros when neither is given."""
    if single is None and many is None:
        return np.zeros((call.size, size))
    return per_configuration(single, many, call, size, name, what)


def tip_wrenches(robot: Robot, body: Any, call: Call[Any]) -> tuple[FrameQuery | None, np.ndarray | None]:
    """The tip query and (B, 6) wrenches when the body gives `wrench`/`wrenches`; (None, None) otherwise."""
    if body.wrench is None and body.wrenches is None:
        return None, None
    query, _ = frame_query(robot, body)
    return query, per_configuration(body.wrench, body.wrenches, call, 6, "wrench", WRENCH)


def gravity_of(body: GravityOptions) -> tuple[np.ndarray | None, list[float]]:
    """The request's gravity (None: the model's own, the default) and its echo."""
    if body.gravity_vector is None:
        return None, DEFAULT_GRAVITY.tolist()
    return np.asarray(body.gravity_vector, dtype=float), list(body.gravity_vector)


def per_joint_us(payload: Any, calls: float = 1.0) -> float:
    """Estimated µs per configuration and joint: Pinocchio calls, plus the Python work of a payload."""
    return calls * cost.DYNAMICS_US + (cost.NUMPY_US if payload is not None else 0.0)


# ----------------------------------------------------------------------------- inverse dynamics
def inverse_dynamics_work(call: Call[InverseDynamicsRequest]) -> Work:
    """What `inverse-dynamics` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    n = robot.dof
    queries.require_inertia(robot)
    V = optional(body.qdot, body.qdots, call, n, "qdot", JOINT_RATES)
    A = optional(body.qddot, body.qddots, call, n, "qddot", ACCELERATIONS)
    query, wrenches = tip_wrenches(robot, body, call)
    gravity, echo = gravity_of(body)
    payload = payload_of(robot, body.payload)

    def compute() -> Answer:
        tau = queries.inverse_dynamics(robot, call.Q, V, A, gravity, payload, query, wrenches)
        return Answer({"tau": tau}, {"joint_names": robot.joint_names, "gravity_vector": echo}, npy="tau")

    us = per_joint_us(payload, 1 + (cost.ONE_CALL_US if wrenches is not None else 0.0))
    joints = robot.work_joints
    return Work(cost.dynamics(call.size, n, not call.npy, us, n, n, joints), compute)


@route(
    "/inverse-dynamics",
    InverseDynamicsRequest,
    InverseDynamicsAnswer,
    "Joint torques for a motion: τ = M(q)·q̈ + C(q, q̇)·q̇ + g(q) + Jᵀ·F (RNEA), with payload and gravity vector",
    "τ, shape (B, dof)",
)
async def inverse_dynamics(
    request: Request, call: Annotated[Call[InverseDynamicsRequest], Depends(compute_call(InverseDynamicsRequest))]
) -> Response:
    """Joint torques and forces τ (N·m, N) that produce the accelerations q̈ at (q, q̇):
    τ = M(q)·q̈ + C(q, q̇)·q̇ + g(q) + Jᵀ·F, where F is the wrench the end effector applies to its environment
    (expressed like a twist of `reference`, as in /torques). Missing `qdot`/`qddot` are zero, so at rest this is
    /torques with `gravity: true`. Gravity is `gravity_vector` (m/s², world axes; default [0, 0, −9.81]); a
    `payload` is a rigid body fixed to a frame for this request only.

    Pinocchio: `rnea` (over a batch in the compiled core, or `rneaInParallel`); the Robotics Toolbox's `rne`.
    """
    return await run(request, call, *inverse_dynamics_work(call))


# ----------------------------------------------------------------------------- mass matrix
def mass_matrix_work(call: Call[MassMatrixRequest]) -> Work:
    """What `mass-matrix` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    n = robot.dof
    queries.require_inertia(robot)
    payload = payload_of(robot, body.payload)

    def compute() -> Answer:
        return Answer(
            {"mass_matrix": queries.mass_matrices(robot, call.Q, payload)}, {"joint_names": robot.joint_names}, npy="mass_matrix"
        )

    estimate = cost.dynamics(
        call.size, n, not call.npy, per_joint_us(payload, 1), n * n, n * n, robot.work_joints, cost.MIMIC_CRBA_US
    )
    return Work(estimate, compute)


@route(
    "/mass-matrix",
    MassMatrixRequest,
    MassMatrixAnswer,
    "Joint-space inertia matrix M(q) (CRBA), symmetric, with an optional payload",
    "M, shape (B, dof, dof)",
)
async def mass_matrix(
    request: Request, call: Annotated[Call[MassMatrixRequest], Depends(compute_call(MassMatrixRequest))]
) -> Response:
    """The joint-space inertia matrix M(q) (dof×dof, symmetric positive definite; kg·m², kg·m or kg by joint
    kinds), such that the kinetic energy is ½·q̇ᵀ·M·q̇; a `payload` adds its inertia through its frame's Jacobian.

    Pinocchio: `crba` (whose Python binding mirrors the upper triangle it computes), or with mimic joints, where
    Pinocchio 4.1's `crba` is wrong, Σᵢ Jᵢᵀ·Yᵢ·Jᵢ from its joint Jacobians; the Robotics Toolbox's `inertia`.
    """
    return await run(request, call, *mass_matrix_work(call))


# ----------------------------------------------------------------------------- dynamics terms
def dynamics_terms_work(call: Call[DynamicsTermsRequest]) -> Work:
    """What `dynamics-terms` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    n = robot.dof
    queries.require_inertia(robot)
    V = optional(body.qdot, body.qdots, call, n, "qdot", JOINT_RATES)
    gravity, echo = gravity_of(body)
    payload = payload_of(robot, body.payload)

    def compute() -> Answer:
        t = queries.dynamics_terms(robot, call.Q, V, gravity, payload)
        fields = {"mass_matrix": t.M, "coriolis_matrix": t.C, "gravity_torques": t.g, "nonlinear_effects": t.nle}
        return Answer(fields, {"joint_names": robot.joint_names, "gravity_vector": echo}, npy="mass_matrix")

    # Coriolis: Pinocchio's, or (mimic joints, payload) a numpy sum over the bodies
    us = 6 * cost.DYNAMICS_US + 3 * cost.NUMPY_US
    estimate = cost.dynamics(call.size, n, not call.npy, us, 2 * n * n + 2 * n, n * n, robot.work_joints, cost.MIMIC_CORIOLIS_US)
    return Work(estimate, compute)


@route(
    "/dynamics-terms",
    DynamicsTermsRequest,
    DynamicsTermsAnswer,
    "M(q), C(q, q̇) with Ṁ − 2C skew-symmetric, g(q) and C·q̇ + g, with payload and gravity vector",
    "M, shape (B, dof, dof)",
)
async def dynamics_terms(
    request: Request, call: Annotated[Call[DynamicsTermsRequest], Depends(compute_call(DynamicsTermsRequest))]
) -> Response:
    """The terms of the equations of motion at (q, q̇): M(q), the Coriolis and centrifugal matrix C(q, q̇) (with
    Ṁ − 2C skew-symmetric, so C·q̇ is the Coriolis and centrifugal torque), the gravity torques g(q) and the
    nonlinear effects C·q̇ + g, with the request's `gravity_vector` and `payload`.

    Pinocchio: `crba`, `computeCoriolisMatrix`, `computeGeneralizedGravity`, `nonLinearEffects`; the Robotics
    Toolbox's `inertia`, `coriolis`, `gravload`.
    """
    return await run(request, call, *dynamics_terms_work(call))


# ----------------------------------------------------------------------------- forward dynamics
def forward_dynamics_work(call: Call[ForwardDynamicsRequest]) -> Work:
    """What `forward-dynamics` computes and costs, from its checked body (the POST route and the stream)."""
    robot, body = call.robot, call.body
    n = robot.dof
    queries.require_inertia(robot)
    V = optional(body.qdot, body.qdots, call, n, "qdot", JOINT_RATES)
    tau = per_configuration(body.tau, body.taus, call, n, "tau", TORQUES)
    query, wrenches = tip_wrenches(robot, body, call)
    gravity, echo = gravity_of(body)
    payload = payload_of(robot, body.payload)

    def compute() -> Answer:
        qddot = queries.forward_dynamics(robot, call.Q, V, tau, gravity, payload, query, wrenches)
        return Answer({"qddot": qddot}, {"joint_names": robot.joint_names, "gravity_vector": echo}, npy="qddot")

    us = per_joint_us(payload, 6) + cost.NUMPY_US  # ABA, or CRBA + RNEA + Cholesky
    estimate = cost.dynamics(call.size, n, not call.npy, us, n, n, robot.work_joints, cost.MIMIC_CRBA_US)
    return Work(estimate, compute)


@route(
    "/forward-dynamics",
    ForwardDynamicsRequest,
    ForwardDynamicsAnswer,
    "Joint accelerations for torques: q̈ = M⁻¹·(τ − C·q̇ − g − Jᵀ·F) (ABA), with payload and gravity vector",
    "q̈, shape (B, dof)",
)
async def forward_dynamics(
    request: Request, call: Annotated[Call[ForwardDynamicsRequest], Depends(compute_call(ForwardDynamicsRequest))]
) -> Response:
    """Joint accelerations q̈ (rad/s², m/s²) for torques `tau` at (q, q̇): the inverse of /inverse-dynamics,
    q̈ = M⁻¹·(τ − C·q̇ − g − Jᵀ·F), with the request's `gravity_vector`, `payload` and tip `wrench`.

    Pinocchio: `aba` (a Cholesky solve of M where mimic joints or a payload are present); the Robotics
    Toolbox's `accel`.
    """
    return await run(request, call, *forward_dynamics_work(call))
