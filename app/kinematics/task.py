"""An arm's task space and a good opening pose, read from its tip Jacobian (world axes at the tip, Corke's jacob0).

Task space: the rows of J = [vx, vy, vz, wx, wy, wz] the joints can move at all
(a planar arm in the xy plane: vx, vy, wz). Task rows: the rows to analyse by
default, at most dof of them: taken in that order, each row is kept when it
raises the rank of the kept ones at generic configurations (planar2: vx, vy;
a 5-DoF arm: vx, vy, vz and the two rotations it controls). The conditioning
of these rows is the one that means something for the arm: with all six rows
a 2-joint arm's manipulability is 0 everywhere.

A row counts as raising the rank only by more than :data:`RANK_TOL` of the
Jacobian's largest entry: less is a rounding of the file, not a direction
(borinot's axes are tilted 3.7e-6 rad off y by an ``rpy`` of 1.5708 for π/2,
which would make vy a task row of its planar xz arm).

Opening pose: the first named pose given (an SRDF ``group_state``) that lies
within the joint limits and is not near a singularity of the task rows
(σmin/σmax ≥ :data:`GOOD_RATIO`); else the first of the default candidates
that is; else the best of them. The default candidates bend every joint away
from zero: qᵢ = ±a, the sign alternating from joint to joint (first +, then
the pattern shifted by one joint), a = 0.4, 0.8, 1.2 rad (or m for prismatic
joints, ×0.25), clamped into the limits; the zero pose (clamped) comes first;
then, for arms whose limits are one-sided, the middle of the limits plus ±0.3
and ±0.6 of the half-range, alternating likewise. Only when even the best of
them is below :data:`FLOOR_RATIO` are :data:`SEARCH_SAMPLES` seeded random
configurations within the limits tried as well, and the best of all is taken
(hextilt_flying_arm_5, a 0.3 m arm whose metre-per-radian rows are small next
to its rotation rows, reaches σmin/σmax ≈ 0.029 at best anywhere: it opens at
≈ 0.028; the candidates' best was 0.0097).
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from .jacobians import FrameQuery, frame_jacobians
from .robot import Robot

ROW_NAMES = ("vx", "vy", "vz", "wx", "wy", "wz")
GOOD_RATIO = 0.05  # σmin/σmax of the task rows at or above this: "away from singularities"
SAMPLES = 4  # generic configurations the rank tests use
AMPLITUDES = (0.4, 0.8, 1.2)  # rad; prismatic joints move a quarter of it in m
PRISMATIC_SCALE = 0.25
MID_FRACTIONS = (0.3, 0.6)  # of the half-range, about the middle of the limits
RANK_TOL = 1e-6  # of the Jacobian's largest entry: a smaller singular value is no direction
FLOOR_RATIO = 0.02  # below it even at the best candidate: search random configurations too
SEARCH_SAMPLES = 256


@dataclass(frozen=True)
class Opening:
    """The opening pose: joint values (rad or m, in the order of ``q``) and where they come from."""

    q: list[float]
    source: str  # "srdf:<group_state name>" | "default"


def _limits(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([-np.pi if j.lower is None else j.lower for j in robot.joints])
    hi = np.array([np.pi if j.upper is None else j.upper for j in robot.joints])
    return lo, hi


def tip_jacobians(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """J (B, 6, dof) of the tip frame at origin, world axes (LOCAL_WORLD_ALIGNED), at joint values Q (B, dof)."""
    query = FrameQuery(robot.frame_id(robot.tip_frame), "world")  # the API's world: LOCAL_WORLD_ALIGNED
    with robot.data() as data:
        return frame_jacobians(robot.model, data, robot.configurations(Q), query).J


def _samples(robot: Robot, n: int = SAMPLES, spread: float = 0.8) -> np.ndarray:
    """``n`` configurations spread over the limits (``spread`` of each half-range), each joint within a turn (or
    ±1 m) of its range's middle: wider ranges add no direction, and a ±1e308 range would overflow."""
    lo, hi = _limits(robot)
    mid, half = lo / 2 + hi / 2, hi / 2 - lo / 2  # no overflow, however wide
    reach = np.array([1.0 if j.type == "prismatic" else np.pi for j in robot.joints])
    half = np.minimum(half, reach)
    rng = np.random.default_rng(20250614)  # fixed: the same robot always gets the same rows and poses
    return mid + half * rng.uniform(-spread, spread, size=(n, robot.dof))


def task_space(robot: Robot) -> tuple[list[str], list[str]]:
    """(task space rows, default task rows), each a sublist of :data:`ROW_NAMES` in that order."""
    if robot.dof == 0:
        return [], []
    J = tip_jacobians(robot, _samples(robot))
    scale = max(float(np.abs(J).max()), 1e-12)
    moving = [i for i in range(6) if np.abs(J[:, i]).max() > 1e-9 * scale]
    kept: list[int] = []
    rank = 0
    for i in moving:
        trial = kept + [i]
        r = max(int(np.linalg.matrix_rank(Jb[trial], tol=RANK_TOL * scale)) for Jb in J)
        if r > rank:
            kept, rank = trial, r
        if rank == robot.dof:
            break
    return [ROW_NAMES[i] for i in moving], [ROW_NAMES[i] for i in kept]


def ratios(robot: Robot, Q: np.ndarray, rows: list[str]) -> np.ndarray:
    """σmin/σmax of the task rows of J at each configuration of Q (B, dof)."""
    idx = [ROW_NAMES.index(r) for r in rows]
    s = np.linalg.svd(tip_jacobians(robot, Q)[:, idx], compute_uv=False)
    return np.where(s[:, 0] > 0, s[:, -1] / np.maximum(s[:, 0], 1e-300), 0.0)


def default_candidates(robot: Robot) -> np.ndarray:
    """The default opening candidates (see the module docstring), clamped into the joint limits."""
    lo, hi = _limits(robot)
    n = robot.dof
    scale = np.array([PRISMATIC_SCALE if j.type == "prismatic" else 1.0 for j in robot.joints])
    signs = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    rows = [np.zeros(n)]
    for a in AMPLITUDES:
        rows += [a * scale * signs, -a * scale * signs]
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    for f in MID_FRACTIONS:
        rows += [mid + f * half * signs, mid - f * half * signs]
    return np.clip(np.array(rows), lo, hi)


def opening_pose(robot: Robot, named: Iterable[tuple[str, Mapping[str, float]]] = ()) -> Opening:
    """The opening pose of ``robot``: a named pose if one is good, else the documented default."""
    rows = task_space(robot)[1]
    if not rows:
        return Opening([0.0] * robot.dof, "default")
    lo, hi = _limits(robot)
    fallback = np.clip(np.zeros(robot.dof), lo, hi)
    for name, values in named:
        if not set(values) & robot.joint_set:
            continue
        q = np.array([values.get(j.name, fallback[k]) for k, j in enumerate(robot.joints)])
        if np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9) and ratios(robot, q[None], rows)[0] >= GOOD_RATIO:
            return Opening([float(x) for x in q], f"srdf:{name}")
    candidates = default_candidates(robot)
    r = ratios(robot, candidates, rows)
    good = np.flatnonzero(r >= GOOD_RATIO)
    if not good.size and r.max() < FLOOR_RATIO:
        candidates = np.vstack([candidates, np.clip(_samples(robot, SEARCH_SAMPLES, 1.0), lo, hi)])
        r = ratios(robot, candidates, rows)
    best = int(good[0]) if good.size else int(np.argmax(r))
    return Opening([float(x) for x in candidates[best]], "default")


@dataclass(frozen=True)
class Presentation:
    """What a client needs to show an arm well: its task space, default task rows and opening pose."""

    task_space: list[str]
    task_rows: list[str]
    opening: Opening


_PRESENTATIONS: weakref.WeakKeyDictionary[Robot, Presentation] = weakref.WeakKeyDictionary()


def presentation(robot: Robot, named: Iterable[tuple[str, Mapping[str, float]]] = ()) -> Presentation:
    """:func:`task_space` and :func:`opening_pose` of ``robot``, computed once per robot (2–15 ms) and kept while
    the robot is."""
    found = _PRESENTATIONS.get(robot)
    if found is None:
        space, rows = task_space(robot)
        found = _PRESENTATIONS[robot] = Presentation(space, rows, opening_pose(robot, named))
    return found
