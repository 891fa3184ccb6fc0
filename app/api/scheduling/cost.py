"""What a compute request costs, estimated at the door before any work: compute time, working memory, answer size.

Estimates are per configuration for a robot of n degrees of freedom, from
figures measured on this 2-core machine (UR5 and 64-link DH chains, batch
1000; Pinocchio's per-call cost grows about linearly in n). They are
deliberately on the high side. A request whose estimate exceeds a limit is
refused with 413 naming the limit and its ``KINSERVE_`` setting
(``shared/API.md``, "Limits"); the same compute estimate decides whether the
request runs inline on the event loop or in the bounded compute pool
(:mod:`app.api.scheduling.offload`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import orjson

from ...config import Settings
from ...errors import TooLarge
from ...kinematics.ik import FANOUT, NEAREST, NEAREST_CHUNK, TABLE_SIZE

if TYPE_CHECKING:
    from ...kinematics.collision import CollisionModel, Scene

JSON_NUMBER = 22  # bytes of one float64 in a JSON answer (orjson's shortest repr, separator)
POSE_JSON = 640  # one pose object: 16 + 3 + 9 + 4 + 3 numbers and keys
POSE_OBJECTS = 1000  # the per-pose dict and array views built while writing JSON
POSE_ARRAY = 128  # one 4×4 float64
ONE_CALL_US = 0.6  # one Pinocchio Jacobian call, per configuration and joint (0.55–0.93 measured)
POSE_US = 10.0  # one pose built and written as JSON (pose_outputs and orjson: 6–12 µs measured)
DYNAMICS_US = 0.5  # one Pinocchio RNEA / CRBA call, per configuration and joint (UR5: rnea 2.4, crba 2.0 µs a configuration)
NUMPY_US = 10.0  # numpy work per configuration and joint: analytical J, dJ/dt, inverse velocity, joint wrenches
MIMIC_CRBA_US = 0.3  # per configuration and nvExtended², M with mimic joints (0.09 measured, 0.13 at load average 6)
MIMIC_CORIOLIS_US = 0.6  # the same for /dynamics-terms: CRBA and the per-body Coriolis sum (0.2, 0.37 at load 6)


@dataclass(frozen=True)
class Cost:
    """Estimated compute time (µs), working memory and answer size (bytes) of one request."""

    compute_us: float
    work_bytes: float
    answer_bytes: float


def check(cost: Cost, settings: Settings, what: str) -> None:
    """413 when an estimate is over its limit; ``what`` describes the request (e.g. "1000 configurations of ur5")."""
    if cost.answer_bytes > settings.max_answer_bytes:
        raise TooLarge(
            f"the answer to {what} would be about {_mb(cost.answer_bytes)}; the limit (KINSERVE_MAX_ANSWER_BYTES) is "
            f"{_mb(settings.max_answer_bytes)}: send fewer configurations or frames per request, or ask for "
            "Accept: application/x-npy"
        )
    work = cost.work_bytes + cost.answer_bytes  # the response body, joined beside the fragments it is made of
    if work > settings.max_work_bytes:
        raise TooLarge(
            f"{what} would need about {_mb(work)} of working memory; the limit (KINSERVE_MAX_WORK_BYTES) "
            f"is {_mb(settings.max_work_bytes)}: split the batch"
        )
    if cost.compute_us > settings.max_compute_seconds * 1e6:
        raise TooLarge(
            f"{what} would take about {cost.compute_us / 1e6:.3g} s to compute; the limit (KINSERVE_MAX_COMPUTE_SECONDS) "
            f"is {settings.max_compute_seconds:g} s: split the batch"
        )


def mimic_us(n: int, joints: int | None) -> float:
    """µs per configuration that a model's mimic joints add to one Pinocchio pass: each is one more joint to
    visit, at ``ONE_CALL_US``, besides the n degrees of freedom that every estimate counts (a chain of 64 DoF
    and 935 mimic joints: /fk 12.6 times, /jacobian 5–6 times its 64-DoF estimate without this)."""
    return ONE_CALL_US * max((joints or n) - n, 0)


def _mb(n: float) -> str:
    return f"{n / 2**20:.1f} MiB"


def poses(B: int, n: int, frames: int, json: bool, joints: int | None = None) -> Cost:
    """/fk and the robot transforms: ``frames`` poses per configuration.

    ``joints``, here and below, counts what Pinocchio's algorithms run over, mimic joints included
    (``Robot.work_joints``; default n): see :func:`mimic_us`."""
    poses_ = B * frames
    us = B * (ONE_CALL_US * n + mimic_us(n, joints))
    if json:
        return Cost(us + poses_ * POSE_US, poses_ * (POSE_ARRAY + POSE_OBJECTS + POSE_JSON), poses_ * POSE_JSON)
    return Cost(us, 2 * poses_ * POSE_ARRAY, poses_ * POSE_ARRAY)


def jacobian(
    B: int, n: int, json: bool, with_pose: bool, per_configuration: bool, derivative: bool, joints: int | None = None
) -> Cost:
    """/jacobian: J (and dJ/dt), poses in JSON; ``per_configuration`` for the numpy paths (analytical, dJ/dt)."""
    matrices = 2 if derivative else 1
    J = B * 6 * n * 8.0
    us = B * (n * (NUMPY_US if per_configuration else ONE_CALL_US) + mimic_us(n, joints))
    if not json:
        return Cost(us, 3 * matrices * J, J)
    answer = B * (matrices * 6 * n * JSON_NUMBER + (POSE_JSON if with_pose else 0) + 3 * JSON_NUMBER)
    work = 3 * matrices * J + (B * (POSE_ARRAY + POSE_OBJECTS) if with_pose else 0) + answer
    return Cost(us + (B * POSE_US if with_pose else 0), work, answer)


def vectors(
    B: int, n: int, json: bool, per_configuration: float, values: int, npy_values: int, joints: int | None = None
) -> Cost:
    """/velocity, /inverse-velocity, /torques: a Jacobian per configuration, ``values`` numbers answered."""
    J = B * 6 * n * 8.0
    answer = B * (values * JSON_NUMBER if json else npy_values * 8)
    return Cost(B * (n * per_configuration + mimic_us(n, joints)), 4 * J + answer + B * 1000, answer)


def conditioning(B: int, n: int, rows: int, gradient: bool, joints: int | None = None) -> Cost:
    """/conditioning: the SVD of the selected rows, and ∂J/∂q (B·n·rows·n floats, three such arrays at once)."""
    k = min(rows, n)
    answer = B * (k + 6 + rows * k + k + n) * JSON_NUMBER
    work = B * 6 * n * 8 * 3 + answer
    us = B * (n * NUMPY_US + mimic_us(n, joints))
    if gradient:
        work += 3 * B * n * rows * n * 8
        us += B * n * n * 1.5  # n calls of an O(n) derivative per configuration (0.72 s for 450 × 64 DoF)
    return Cost(us, work, answer)


def dynamics(
    B: int,
    n: int,
    json: bool,
    per_configuration: float,
    values: int,
    npy_values: int,
    joints: int | None = None,
    squared: float = 0.0,
) -> Cost:
    """The dynamics endpoints: ``per_configuration`` µs per joint, ``values`` numbers answered per configuration
    (n for τ or q̈, n² per matrix), ``npy_values`` of them in an ``.npy`` answer; three arrays of them in memory.

    ``joints`` counts the model's joints, mimic ones included (Pinocchio's ``nvExtended``; default n): its
    algorithms run over every joint, and with mimic joints CRBA (M, and the Cholesky solve of forward dynamics)
    and the per-body Coriolis sum work on nvExtended² matrices: ``squared`` µs per configuration and joint² then
    (measured 90–370 ms a configuration for 64 DoF and 935 mimic joints, where n alone said 2 ms)."""
    N = joints or n
    answer = B * (values * JSON_NUMBER if json else npy_values * 8)
    us = B * N * per_configuration + (B * squared * N * N if N > n else 0.0)
    return Cost(us, 3 * B * values * 8 + answer + B * 1000, answer)


IK_STEP_US = 3.0  # numpy per attempt and step of an IK batch (pose error, Jlog3, the k×k solve, limits)
IK_LOOP_US = 300.0  # Python overhead per step of the IK batch loop, whatever the batch size
IK_REASON_JSON = 200  # bytes of a failure's reason
IK_RANK_US = 0.05  # one target against one seed-table entry (a 12-term product and its partition: 0.014 µs measured)
IK_SCALAR_STEP_US = 80.0  # one step of a single target's first attempt, in scalar code (35–60 µs measured)
IK_RESTART_STEP_US = 20.0  # numpy per attempt and step of a single target's restarts (UR5, 128 at once: 13–19 µs measured)
IK_RAMP_WAVES = 3  # waves while a single target's restarts double towards FANOUT at once (3 → 6 → 12 → 16)


def ik(B: int, n: int, iterations: int, attempts: int, path: bool = False, joints: int | None = None) -> Cost:
    """/ik: at worst every target runs ``attempts`` attempts of ``iterations`` steps, each a Jacobian and a solve.

    A batch (targets × iterations × attempts) is costed as if its loop ran that many steps one after another.
    A single target (and each target of a `seed_from_previous` path, solved one after another: B times one)
    runs its first attempt in scalar code, then its restarts in waves (its NEAREST table starts, then doubling
    to FANOUT at a time): rounds of loop steps. Restarts may build the robot's seed table and rank it."""
    call_us = ONE_CALL_US * (joints or n)  # one Pinocchio Jacobian call, per target and step
    answer = B * (POSE_JSON + (n + 6) * JSON_NUMBER + IK_REASON_JSON)
    restarts = attempts - 1
    one = B == 1 or path
    at_once = min(FANOUT, max(restarts, 1))  # attempts of one target running at once, at most
    work = (at_once if one else B * at_once) * (12 * 6 * n * 8 + 2 * POSE_ARRAY + 1000) + answer + B * POSE_OBJECTS
    table_us = 0.0
    if restarts:
        table_us = TABLE_SIZE * (call_us + IK_STEP_US) + B * TABLE_SIZE * IK_RANK_US
        work += TABLE_SIZE * (n + 12) * 8 * 3 + 4 * NEAREST_CHUNK * TABLE_SIZE * 8
    if one:
        waves = 1 + math.ceil(max(restarts - NEAREST, 0) / FANOUT) + IK_RAMP_WAVES if restarts else 0
        lane_steps = restarts * iterations * (call_us + IK_RESTART_STEP_US)
        return Cost(
            B * (ik_first_attempt(joints or n, iterations) + lane_steps + waves * iterations * IK_LOOP_US) + table_us,
            work,
            answer,
        )
    steps = iterations * attempts
    return Cost(B * steps * (call_us + IK_STEP_US) + steps * IK_LOOP_US + B * POSE_US + table_us, work, answer)


def ik_first_attempt(n: int, iterations: int) -> float:
    """µs of a single target's first attempt (:func:`app.kinematics.ik.first_attempt`): ``iterations`` steps."""
    return iterations * (IK_SCALAR_STEP_US + ONE_CALL_US * n) + POSE_US


# One collision check, by the triangles of the meshes it involves (0 for two primitives); measured with coal 3.0.3:
# panda's 44 mesh pairs 3 µs a pair, kinova's (~10⁴ triangles a mesh) 315 µs; distances 112 and 1116 µs a pair,
# ur5's 382 µs; a robot shape against an obstacle 5–11 µs in Python, its distance 10–1716 µs.
# The self-collision pairs of a batch go to the compiled checker (src/collide.cpp) where the compiled core computes:
# the same coal calls without Python's per-call cost, so these stay upper bounds for both paths, most of them far
# above (a quiet machine, one thread, self pairs alone: panda estimated 365 µs a configuration, measured 48; ur5
# 451 and 49; p8's DH capsules 41 and 2.8 (Python 7.8); baxter 7.1 ms and 0.22; so101 81 ms and 1.3; kinova 17.5 ms
# and 10.4, the closest, which a machine loaded ~2× would reach), and a batch split over threads ends sooner still.
# They are left as they are: an estimate must never under-count.
COLLIDE_US, COLLIDE_TRIANGLE_US = 1.5, 0.02
DISTANCE_US, DISTANCE_TRIANGLE_US = 4.0, 0.3
OBSTACLE_US = 12.0  # one coal.collide call from Python, besides its triangles
PAIR_JSON = 80  # one {"a": …, "b": …} of a pairs list, besides the names
CLOSEST_JSON = 400  # min_distance and closest with its points and normal
SEGMENT_JSON = 2_000  # a segment answer: its flags, the colliding configuration and a few pairs


def collisions(B: int, n: int, cm: CollisionModel, scene: Scene, json: bool, joints: int | None = None) -> Cost:
    """/collisions: the self pairs (``cm``'s, those not ignored) and each robot shape against each obstacle,
    at their triangles' cost; every pair may be in the answer."""
    pairs = [t for (a, b), t in zip(cm.pair_links, cm.pair_triangles, strict=True) if frozenset((a, b)) not in scene.ignore]
    pairs = pairs if scene.self_check else []
    shapes = len(cm.links) * len(scene.obstacles)
    shape_triangles = sum(cm.triangles) * len(scene.obstacles)
    us = ONE_CALL_US * n + mimic_us(n, joints) + len(pairs) * COLLIDE_US + COLLIDE_TRIANGLE_US * sum(pairs)
    us += shapes * OBSTACLE_US + COLLIDE_TRIANGLE_US * shape_triangles
    if scene.distance:
        us += len(pairs) * DISTANCE_US + DISTANCE_TRIANGLE_US * sum(pairs) + shapes * OBSTACLE_US + DISTANCE_TRIANGLE_US * shape_triangles
    links = max((len(orjson.dumps(name)) for name in set(cm.links)), default=0)
    names = 2 * links + max((len(orjson.dumps(o.name)) for o in scene.obstacles), default=0)
    per_config = (len(pairs) + shapes) * (PAIR_JSON + names) + CLOSEST_JSON if json else 8
    return Cost(B * us, B * (3 * per_config + 200), B * per_config)


HULL_VERTEX_US = 5.0  # a mesh's convex hull, per vertex of the mesh: its copy, qhull and the triangles read (1.5–3 measured)
SHAPE_JSON = 1_200  # one shape of GET /collision-geometry besides a hull: its placement (a pose), size, mesh URI and URL
HULL_VERTEX_JSON = 3 * JSON_NUMBER + 2 * 3 * 8  # a hull vertex, and the two triangles per vertex a hull has at most


def collision_geometry(cm: CollisionModel, hulls: bool) -> Cost:
    """GET /collision-geometry: a description per shape and, with ``hulls``, each mesh's convex hull, whose vertices
    are at most the mesh's."""
    vertices = sum(int(getattr(obj.geometry, "num_vertices", 0)) for obj in cm.geometry.geometryObjects) if hulls else 0
    answer = len(cm.links) * SHAPE_JSON + vertices * HULL_VERTEX_JSON
    return Cost(vertices * HULL_VERTEX_US + len(cm.links) * POSE_US, 2 * answer, answer)
