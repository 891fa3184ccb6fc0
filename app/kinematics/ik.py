"""Inverse kinematics: damped least squares (Levenberg–Marquardt) with joint limits and random restarts.

The pose error at joint values q is the contract's e = [p_T − p(q); log3(R_T·R(q)ᵀ)], both parts in
world axes (m, rad). R(q + δq) = exp([J_ω·δq]×)·R(q) for the frame's world-aligned angular rows J_ω
(Pinocchio ``LOCAL_WORLD_ALIGNED``), so log3(R_T·R(q+δq)ᵀ) = log3(E·exp(−[J_ω·δq]×)) ≈ e_ω − Jlog3(E)·J_ω·δq
with E = R_T·R(q)ᵀ and Jlog3 the inverse right Jacobian of SO(3) (finite for every angle ≤ π). The task
Jacobian is therefore A = [J_v; Jlog3(E)·J_ω] and each step solves, on the rows ``axes`` selects,

    δq = Aᵀ·(A·Aᵀ + λ·I)⁻¹·e,    λ = 0.1·E + LAMBDA_MIN,  E = ½‖e‖²   (Chan–Lawrence adaptive damping,
                                                            the Robotics Toolbox's ik_LM default; Sugihara's is λ = E)

then projects q onto the joint limits: a bounded revolute joint outside its range is moved by whole
turns when that lands inside (TRAC-IK's wrap), else clamped. An attempt ends when both error norms are
within tolerance, after ``max_iterations`` steps, or when the error stops falling (``STALL`` steps
without a 0.1 % gain); a failed attempt is followed, up to ``restarts`` times, by one from joint values
drawn uniformly within the limits. The first ``NEAREST`` restarts of a target start at the entries of a
table of such draws (:class:`SeedTable`, TABLE_SIZE configurations from a fixed generator, one table per
robot and frame) whose poses are nearest the target — a start near the goal converges in a few steps —
all at once; every later one at joint values that :func:`uniforms` derives from (``random_seed``, the
target's number, the attempt's number), with as many running at once as the target has made (doubling,
at most ``FANOUT``): an iteration costs little more for many attempts than for one, so a hard target
takes few rounds. A target's starts and schedule depend on nothing else, so it gets the same answer in any
batch of two or more (and a batch split across processes the same answers; a target alone runs its first
attempt in scalar code, equal to rounding), and the same request the same answer, in every process. The first attempt starts at the seed, alone, so a redundant arm's answer is the
minimum-norm path from it whenever that converges (at equal iterations the earliest attempt wins); joint
values are held inside the limits at every step, a joint at a limit that the step pushes outwards dropping
out of that step so the others take up the motion.

All targets of a batch advance together: per iteration one Pinocchio call per active target (the
adapter in :mod:`.jacobians`), then numpy batched over the active targets, so the Python overhead is
paid per iteration, not per target. Where the compiled core computes (:mod:`.core`), a batch of two or more
targets runs its iterations there instead (:func:`solve_compiled`: the same method, each target on one thread);
the numpy loop stays the reference and solves the rest (see :func:`solve`).
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass, replace
from fractions import Fraction
from typing import Any

import eigenpy
import numpy as np
import pinocchio as pin

from ..errors import InvalidRobot
from . import core
from .jacobians import PointFrame, point_frame_jacobian, point_frame_jacobians
from .robot import MimicLimits, Robot

DAMPING = 0.05  # λ = DAMPING·‖e‖² + LAMBDA_MIN = 0.1·E + LAMBDA_MIN, E = ½eᵀe (Chan–Lawrence, the toolbox's k = 0.1)
LAMBDA_MIN = 1e-9  # damping floor: keeps A·Aᵀ + λI invertible on a rank-deficient task (planar, 5-DoF)
STALL = 4  # steps without a 0.1 % drop of ‖e‖² end an attempt (a local minimum, or a joint-limit corner)
PROGRESS = 1e-3
MAX_STEP = 1.0  # rad or m: a larger joint step is scaled down (keeps one linearisation from throwing the arm)
AT_LIMIT = 1e-9
STATIONARY = 1e-3  # ‖Aᵀe‖ ≤ this·‖A‖·‖e‖: the best configuration is a minimum of the error (the target is out of reach)
UNBOUNDED_PRISMATIC = 1.0  # m either side of the seed for random restarts of a prismatic joint without limits
TWO_PI = 2.0 * np.pi
MAX_TURNS = 4  # whole turns either side of 0 at most that restarts draw an unbounded leader over (its mimic joints' period)
FANOUT = 16  # most restarts of one target running at once: after its NEAREST table starts, as many as it has made
TABLE_SIZE = 1024  # joint values drawn once per robot and frame whose frame poses rank restart starts (see SeedTable)
TABLE_SEED = 0x6B696E73  # the table's generator ("kins"): the same table in every process, so every replica answers alike
TABLE_FRAMES = 2  # tables kept per robot (the most recently built: the tip and one other frame, say a tool's)
NEAREST = 3  # a target's first restarts start at the table entries nearest its pose, the later ones at random
FREE_POOL = 9  # collision-aware IK: table entries ranked per target, whose first NEAREST collision-free ones seed it
ANGLE_LENGTH = 0.3  # m per rad: the weight of the rotation angle against the distance when ranking table entries
NEAREST_CHUNK = 16  # targets ranked at once: (16, 12)·(12, TABLE_SIZE) stays under OpenBLAS's threading threshold
# (m·n·k < 262 144): a threaded product leaves its threads spinning for ~0.1 s, a core taken from the solvers
TARGETS_PER_THREAD = 8  # targets per thread before a compiled-core batch uses one more (a target costs 10–100 µs)


@dataclass(frozen=True)
class IKProblem:
    """Targets (B, 4, 4) world poses of the (point) frame, seeds (B, dof) joint values, and the options."""

    frame_id: int
    point: np.ndarray | None
    targets: np.ndarray
    seeds: np.ndarray
    axes: np.ndarray  # (6,) bool: [x, y, z, rx, ry, rz]
    position_tolerance: float
    orientation_tolerance: float
    max_iterations: int
    restarts: int
    joint_limits: bool
    random_seed: int
    first_target: int = 0  # the number of targets[0] in the whole request (a part of a batch solved elsewhere)
    accept: Callable[[np.ndarray], np.ndarray] | None = None  # (k, dof) joint values → (k,) bool: collision-free


@dataclass(frozen=True)
class IKResult:
    """Per target (batch axis first): joint values, success, error norms (m, rad), counts, reason, pose reached."""

    Q: np.ndarray
    success: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    attempts: np.ndarray
    reason: list[str | None]
    poses: np.ndarray
    collision_free: np.ndarray | None = None  # with ``accept``: whether each answered q is accepted

    @classmethod
    def joined(cls, parts: list[IKResult]) -> IKResult:
        """The results of consecutive parts of a batch as one, in order."""
        arrays = {name: np.concatenate([getattr(r, name) for r in parts]) for name in ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses")}
        free = None if any(r.collision_free is None for r in parts) else np.concatenate([r.collision_free for r in parts])  # type: ignore[misc]
        return cls(reason=[why for r in parts for why in r.reason], collision_free=free, **arrays)


# ----------------------------------------------------------------------------- SO(3)
def log3(E: np.ndarray) -> np.ndarray:
    """Rotation vectors (angle·axis, angle in [0, π]) of rotations E (..., 3, 3).

    The angle is atan2(‖v‖, (tr E − 1)/2) with v = vee(E − Eᵀ)/2 = sin θ·a, accurate at small angles;
    near π, where v vanishes, the axis comes from the symmetric part (E + Eᵀ)/2 − cos θ·I = (1 − cos θ)·a·aᵀ.
    """
    flat = E.reshape(*E.shape[:-2], 9)
    v = 0.5 * (flat[..., _VEE_PLUS] - flat[..., _VEE_MINUS])
    c = np.minimum(np.maximum(0.5 * (flat[..., 0] + flat[..., 4] + flat[..., 8] - 1.0), -1.0), 1.0)
    s = np.sqrt(np.einsum("...i,...i->...", v, v))
    theta = np.arctan2(s, c)
    w = v * np.where(s > 1e-12, theta / np.maximum(s, 1e-12), 1.0 + theta * theta / 6.0)[..., None]
    near_pi = c < -0.99
    if near_pi.any():
        S = 0.5 * (E[near_pi] + np.swapaxes(E[near_pi], -1, -2)) - c[near_pi][:, None, None] * np.eye(3)
        diag = np.diagonal(S, axis1=-2, axis2=-1)
        k = np.argmax(diag, axis=-1)
        col = S[np.arange(len(k)), :, k]
        a = col / np.linalg.norm(col, axis=-1, keepdims=True)
        a *= np.where(np.einsum("bi,bi->b", a, v[near_pi]) < 0, -1.0, 1.0)[:, None]
        w[near_pi] = a * theta[near_pi][:, None]
    return w


_VEE_PLUS, _VEE_MINUS = [7, 2, 3], [5, 6, 1]  # vee(E − Eᵀ): (E₂₁ − E₁₂, E₀₂ − E₂₀, E₁₀ − E₀₁) in row-major order
_SKEW_FROM, _SKEW_SIGN = [0, 2, 1, 2, 0, 0, 1, 0, 0], np.array([0.0, -1, 1, 1, 0, -1, -1, 1, 0])  # [w]× row-major


def jlog3(w: np.ndarray) -> np.ndarray:
    """Jr⁻¹(w) = I + ½[w]× + c·[w]×² with c = 1/θ² − (1 + cos θ)/(2θ sin θ), for rotation vectors w (..., 3),
    θ ≤ π: d log3(E·exp([δ]×)) = Jr⁻¹(log3 E)·δ (Pinocchio's ``Jlog3``); [w]×² = w·wᵀ − θ²·I."""
    theta2 = np.einsum("...i,...i->...", w, w)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    st = np.sin(t)
    c = np.where(small, 1.0 / 12.0 + theta2 / 720.0, 1.0 / (t * t) - (1.0 + np.cos(t)) / (2.0 * t * np.maximum(st, 1e-300)))
    out = c[..., None, None] * (w[..., :, None] * w[..., None, :])
    out += (0.5 * (w[..., _SKEW_FROM] * _SKEW_SIGN)).reshape(*w.shape[:-1], 3, 3)
    diagonal = out.reshape(*w.shape[:-1], 9)[..., ::4]
    diagonal += (1.0 - c * theta2)[..., None]
    return out


def pose_errors(T: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e (B, 6), E (B, 3, 3)): the contract's pose error of poses T against targets, and E = R_T·Rᵀ."""
    E = targets[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)
    e = np.empty((len(T), 6))
    e[:, :3] = targets[:, :3, 3] - T[:, :3, 3]
    e[:, 3:] = log3(E)
    return e, E


# ----------------------------------------------------------------------------- joint limits
@dataclass(frozen=True)
class Limits:
    """Per degree of freedom: bounds (±inf when unbounded), which are angles, which wrap to (−π, π].

    An unbounded angle wraps unless it drives a mimic joint that a whole turn of it does not bring back (a·q + b
    with a non-integer a, or a prismatic one): its answer stays the angle it converged at. A joint's bounds are its own limits intersected with those of the mimic joints that follow it (a mimic joint
    a·q + b within [lower, upper] holds q within [(lower − b)/a, (upper − b)/a], swapped for a < 0): so "every
    joint within its limits" includes the mimic joints, whose limits Pinocchio drops."""

    lower: np.ndarray
    upper: np.ndarray
    angular: np.ndarray  # revolute or continuous
    wrap: np.ndarray  # angular and unbounded: answered in (−π, π]
    full_turn: np.ndarray  # angular with a range of at least a turn: never held at a limit (a turn brings it back)
    lower_by: tuple[str | None, ...] = ()  # per DoF: the mimic joint whose limit its lower bound is (None: its own)
    upper_by: tuple[str | None, ...] = ()
    span: np.ndarray | None = None  # per DoF: restarts of an unbounded joint draw within ± this (rad or m; None: π or 1 m)

    @classmethod
    def of(cls, robot: Robot) -> Limits:
        """The robot's limits, built once per robot and kept while it is (read-only arrays)."""
        found = _LIMITS.get(robot)
        if found is None:
            found = _LIMITS[robot] = cls._build(robot)
        return found

    @classmethod
    def _build(cls, robot: Robot) -> Limits:
        """The joints' own limits, narrowed by their mimic joints' (:class:`InvalidRobot` when nothing is left)."""
        lower = np.array([-np.inf if j.lower is None else j.lower for j in robot.joints])
        upper = np.array([np.inf if j.upper is None else j.upper for j in robot.joints])
        lower_by: list[str | None] = [None] * robot.dof
        upper_by: list[str | None] = [None] * robot.dof
        index = {name: k for k, name in enumerate(robot.joint_names)}
        for mimic in robot.mimic_limits:
            k = index[mimic.leader]
            lo, hi = mimic_range(mimic)
            if lo > lower[k] and not _mimic_within(mimic, lower[k]):  # a bound that already keeps it in stays as it is
                lower[k], lower_by[k] = lo, mimic.name
            if hi < upper[k] and not _mimic_within(mimic, upper[k]):
                upper[k], upper_by[k] = hi, mimic.name
            if not (lower[k] <= upper[k] and lower[k] < math.inf and upper[k] > -math.inf):  # [-inf, -inf]: no float
                raise InvalidRobot(
                    f"mimic joint {mimic.name!r} = {mimic.multiplier!r}·{mimic.leader!r} + {mimic.offset!r} has limits "
                    f"[{mimic.lower!r}, {mimic.upper!r}] that no value of {mimic.leader!r} within its own limits "
                    f"{_interval(robot.joints[k].lower, robot.joints[k].upper)} (and those of the joints that mimic it) "
                    "satisfies, so no configuration is within the joint limits"
                )
        angular = np.array([j.type != "prismatic" for j in robot.joints], dtype=bool)
        periodic, turns = angular.copy(), np.ones(robot.dof, dtype=int)
        for follower in robot.mimic_joints:  # a·q + b: a turn of q is a·2π of the follower, a prismatic one a·2π m
            k = index[follower.leader]
            if angular[k] and not (follower.angular and float(follower.multiplier).is_integer()):
                periodic[k] = False
                turns[k] = min(MAX_TURNS, math.lcm(int(turns[k]), _period(follower.multiplier) if follower.angular else 1))
        wrap = periodic & ~np.isfinite(lower) & ~np.isfinite(upper)
        span = np.where(angular, np.pi * turns, UNBOUNDED_PRISMATIC)
        arrays = (lower, upper, angular, wrap, angular & (upper - lower >= TWO_PI))
        for a in (*arrays, span):
            a.flags.writeable = False
        return cls(*arrays, lower_by=tuple(lower_by), upper_by=tuple(upper_by), span=span)

    def middle(self) -> np.ndarray:
        """The default seed: the middle of each joint's limits, 0 where unbounded (clipped into one-sided ones)."""
        both = np.isfinite(self.lower) & np.isfinite(self.upper)
        mid = np.where(both, 0.5 * (np.where(both, self.lower, 0) + np.where(both, self.upper, 0)), 0.0)
        return np.clip(mid, self.lower, self.upper)

    def project(self, Q: np.ndarray) -> np.ndarray:
        """Q moved into the limits: bounded angles by whole turns when that lands inside, else clamped."""
        below, above = Q < self.lower, Q > self.upper
        if not (below.any() or above.any()):
            return Q
        turned = Q + TWO_PI * np.where(below, np.ceil((self.lower - Q) / TWO_PI), np.where(above, -np.ceil((Q - self.upper) / TWO_PI), 0))
        ok = self.angular & np.isfinite(turned) & (turned >= self.lower) & (turned <= self.upper)
        return np.where((below | above) & ok, turned, np.clip(Q, self.lower, self.upper))

    def wrapped(self, Q: np.ndarray) -> np.ndarray:
        """Unbounded angles in (−π, π] (np.mod(−4e-16, 2π) rounds to 2π: a q a rounding above π came out −π)."""
        W = np.pi - np.mod(np.pi - Q, TWO_PI)
        W = np.where(W <= -np.pi, W + TWO_PI, W)
        return np.where(self.wrap, W, Q)

    def within(self, Q: np.ndarray) -> np.ndarray:
        return np.all((Q >= self.lower) & (Q <= self.upper), axis=-1)

    def random(self, rng: np.random.Generator, seeds: np.ndarray) -> np.ndarray:
        """Joint values drawn uniformly within the limits: (−π, π] for unbounded angles (a mimic leader: ± ``span``),
        seed ± 1 m for unbounded slides."""
        return self.at(rng.random(seeds.shape), seeds)

    def at(self, u: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        """Joint values at fractions ``u`` ∈ [0, 1) of each of :meth:`ranges`."""
        lo, hi = self.ranges(seeds)
        return lo + (hi - lo) * u

    def ranges(self, seeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) like ``seeds``: where restarts draw each joint (rad or m): within its limits; unbounded, (−π, π]
        for angles, or ± ``span`` for a mimic leader that a turn does not bring back, seed ± 1 m for slides."""
        span = np.where(self.angular, np.pi, UNBOUNDED_PRISMATIC) if self.span is None else self.span
        lo = np.where(np.isfinite(self.lower), self.lower, np.where(self.angular, -span, seeds - span))
        hi = np.where(np.isfinite(self.upper), self.upper, np.where(self.angular, span, seeds + span))
        return np.minimum(lo, hi), np.maximum(lo, hi)


_LIMITS: weakref.WeakKeyDictionary[Robot, Limits] = weakref.WeakKeyDictionary()


def mimic_range(mimic: MimicLimits) -> tuple[float, float]:
    """The leader values q that keep a·q + b (rad or m) within the mimic joint's [lower, upper]:
    [(lower − b)/a, (upper − b)/a], swapped for a < 0, each end moved inwards by the ulps that rounding may need so
    that a·q + b itself is within; (−inf, inf) for a = 0 with b within the limits, empty (inf, −inf) with b outside.
    Where no float q puts a·q + b within limits a few ulps wide (lower = upper: a joint locked by its limits), the
    ends would cross: then the q nearest the real range, (lower − b)/a rounded, at both ends (G4)."""
    a, b = mimic.multiplier, mimic.offset
    if a == 0.0:
        return (-math.inf, math.inf) if _mimic_within(mimic, 0.0) else (math.inf, -math.inf)
    lo, hi = raw = sorted(((mimic.lower - b) / a, (mimic.upper - b) / a))
    for _ in range(8):  # one or two ulps at most
        if not math.isfinite(lo) or _mimic_within(mimic, lo):
            break
        lo = math.nextafter(lo, math.inf)
    for _ in range(8):
        if not math.isfinite(hi) or _mimic_within(mimic, hi):
            break
        hi = math.nextafter(hi, -math.inf)
    if lo > hi and mimic.lower <= mimic.upper:  # a real range no float reaches exactly: its nearest float
        lo = hi = raw[0] + (raw[1] - raw[0]) / 2
    return lo + 0.0, hi + 0.0  # + 0.0: no −0.0 (0/−1) as a bound, nor in an answer held at it


def _period(multiplier: float) -> int:
    """The whole turns of a leader after which its angular mimic joint a·q + b is back where it was: the
    denominator of a = p/d, or MAX_TURNS when none up to it is exact (a irrational, or a long fraction)."""
    ratio = Fraction(multiplier).limit_denominator(MAX_TURNS)
    return ratio.denominator if abs(float(ratio) - multiplier) <= 1e-12 * abs(multiplier) else MAX_TURNS


def _mimic_within(mimic: MimicLimits, q: float) -> bool:
    value = mimic.multiplier * q + mimic.offset  # as Pinocchio's JointModelMimic computes it
    return bool(mimic.lower <= value <= mimic.upper)


def _interval(lower: float | None, upper: float | None) -> str:
    return f"[{-math.inf if lower is None else lower!r}, {math.inf if upper is None else upper!r}]"


# ----------------------------------------------------------------------------- restart starts
@dataclass(frozen=True)
class SeedTable:
    """TABLE_SIZE joint values drawn uniformly within the limits by a fixed generator, and the world pose of one
    frame at each: a restart starts at the entries whose poses are nearest its target (a start near the goal
    converges in a few steps and 68–84 % of the time where a uniform random one does 27–62 %: bench/ik.py robots)."""

    Q: np.ndarray  # (K, dof) joint values
    p: np.ndarray  # (K, 3) frame origin, world (m)
    R: np.ndarray  # (K, 3, 3) frame axes, world

    @classmethod
    def of(cls, robot: Robot, frame_id: int) -> SeedTable:
        """The robot's table for ``frame_id``, built on first use and kept while the robot is (TABLE_FRAMES frames)."""
        with _TABLES_LOCK:
            found = _TABLES.setdefault(robot, {}).get(frame_id)
        if found is not None:
            return found
        limits = Limits.of(robot)  # built outside the lock (milliseconds); the same table whoever builds it
        Q = limits.random(np.random.default_rng(TABLE_SEED), np.tile(limits.middle(), (TABLE_SIZE, 1)))
        with robot.data() as data:
            _, p, R = point_frame_jacobians(robot.model, data, robot.configurations(Q), PointFrame.of(robot.model, frame_id, None))
        built = cls(Q, np.ascontiguousarray(p), np.ascontiguousarray(R))
        with _TABLES_LOCK:  # threads evicting at once picked the same oldest key: KeyError
            tables = _TABLES.setdefault(robot, {})
            found = tables.get(frame_id)
            if found is None:
                while len(tables) >= TABLE_FRAMES:
                    del tables[next(iter(tables))]
                found = tables[frame_id] = built
        return found

    def nearest(self, targets: np.ndarray, point: np.ndarray | None, axes: np.ndarray, count: int) -> np.ndarray:
        """(F, count) indices of the entries nearest each target (F, 4, 4) of the point frame, nearest first, by
        d² = ‖Δp‖² over the selected position axes + ANGLE_LENGTH²·(2·sin(θ/2))² when a rotation axis is selected
        (θ the angle between the rotations, over all three axes: a ranking, not an error). With (2·sin(θ/2))² =
        3 − tr(R_T·Rᵀ), d² = ‖p_T‖² + ‖p‖² − 2·(p_T·p + ½·ANGLE_LENGTH²·vec R_T·vec R) + 3·ANGLE_LENGTH²: one product."""
        p = self.p if point is None else self.p + self.R @ point
        b = p * axes[:3]
        weight = 0.5 * ANGLE_LENGTH**2 if axes[3:].any() else 0.0
        G = np.concatenate([b, weight * self.R.reshape(len(p), 9)], axis=1)  # (K, 12)
        c = np.einsum("ki,ki->k", b, b)
        out = np.empty((len(targets), min(count, len(p))), dtype=int)
        for start in range(0, len(targets), NEAREST_CHUNK):
            T = targets[start : start + NEAREST_CHUNK]
            F = np.concatenate([T[:, :3, 3] * axes[:3], T[:, :3, :3].reshape(len(T), 9)], axis=1)
            if len(F) == 1:  # a lone row would go through gemv, which rounds otherwise than the gemm of a chunk
                F = np.concatenate([F, F])
            d = (c[None] - 2.0 * (F @ G.T))[: len(T)]  # d² less the terms that are the same for every entry
            k = out.shape[1]
            part = np.argpartition(d, k - 1, axis=1)[:, :k]
            order = np.argsort(np.take_along_axis(d, part, axis=1), axis=1, kind="stable")
            out[start : start + len(T)] = np.take_along_axis(part, order, axis=1)
        return out


_TABLES: weakref.WeakKeyDictionary[Robot, dict[int, SeedTable]] = weakref.WeakKeyDictionary()
_TABLES_LOCK = threading.Lock()  # the tables of every robot: looked up, added and evicted under it


def table_bytes(dof: int) -> int:
    """The most memory the seed tables of a robot of ``dof`` joint values hold (TABLE_FRAMES of them: Q, p, R)."""
    return TABLE_FRAMES * TABLE_SIZE * (dof + 12) * 8


class _Starts:
    """Where restart attempts begin: attempt 2…NEAREST+1 of a target at its NEAREST nearest table entries (the
    table is built on the first restart), every later one at joint values uniform within the limits, drawn by
    :func:`uniforms` from (``random_seed``, the target's number, the attempt's number): a target's starts depend
    on nothing else, so it gets the same answer in any batch of two or more, and the same request the same answer.
    With ``accept`` (collision-aware IK) the table starts are the NEAREST collision-free entries among the
    FREE_POOL nearest (checked NEAREST at a time, nearest first, until enough are found; colliding ones make up
    the count when too few are free): a restart that starts clear of the obstacles, near the target, tends to stay
    clear, where one that starts in them ends in them."""

    def __init__(self, robot: Robot, problem: IKProblem, limits: Limits) -> None:
        self.robot, self.problem, self.limits = robot, problem, limits
        self.table: SeedTable | None = None
        self.near = np.full((len(problem.targets), NEAREST), -1)
        self.verdicts: dict[int, bool] = {}  # table entry → collision-free in the request's scene (checked once)

    def __call__(self, targets: np.ndarray, numbers: np.ndarray) -> np.ndarray:
        """Joint values (M, dof) to start attempt ``numbers[i]`` (2, 3, …) of target ``targets[i]``."""
        problem = self.problem
        Q = np.empty((len(targets), problem.seeds.shape[1]))
        ranked = numbers - 2 < NEAREST
        if ranked.any():
            if self.table is None:
                self.table = SeedTable.of(self.robot, problem.frame_id)
            t = targets[ranked]
            new = np.unique(t[self.near[t, 0] < 0])
            if new.size:
                self.near[new] = self._ranked(new)
            Q[ranked] = self.table.Q[self.near[t, numbers[ranked] - 2]]
        drawn = ~ranked
        if drawn.any():
            t = targets[drawn]
            u = uniforms(problem.random_seed, problem.first_target + t, numbers[drawn], Q.shape[1])
            Q[drawn] = self.limits.at(u, problem.seeds[t])
        return Q


    def _ranked(self, targets: np.ndarray) -> np.ndarray:
        """(T, NEAREST) table entries that start the ranked restarts of ``targets``."""
        problem, table, accept = self.problem, self.table, self.problem.accept
        assert table is not None
        if accept is None:
            return table.nearest(problem.targets[targets], problem.point, problem.axes, NEAREST)
        pool = table.nearest(problem.targets[targets], problem.point, problem.axes, FREE_POOL)
        out = np.empty((len(targets), NEAREST), dtype=int)
        verdicts = self.verdicts
        for row, ranked in zip(out, pool.tolist(), strict=True):
            free: list[int] = []
            for start in range(0, len(ranked), NEAREST):
                chunk = ranked[start : start + NEAREST]
                unknown = [k for k in chunk if k not in verdicts]
                if unknown:
                    verdicts.update(zip(unknown, accept(table.Q[unknown]).tolist(), strict=True))
                free += [k for k in chunk if verdicts[k]]
                if len(free) >= NEAREST:
                    break
            row[:] = (free + [k for k in ranked if k not in free])[:NEAREST]
        return out


_MIX = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB))


def uniforms(seed: int, targets: np.ndarray, attempts: np.ndarray, n: int) -> np.ndarray:
    """(M, n) numbers uniform in [0, 1), one row per (target, attempt) pair, a pure function of (seed, target,
    attempt, joint): SplitMix64's finaliser over the four combined (a counter-based generator, vectorised)."""
    golden, m1, m2 = _MIX
    with np.errstate(over="ignore"):  # uint64 arithmetic wraps by design
        start = np.uint64(seed % 2**64) * m1
        x: np.ndarray = start + targets.astype(np.uint64)[:, None] * golden + attempts.astype(np.uint64)[:, None] * m2
        x = x + (np.arange(n, dtype=np.uint64)[None, :] + np.uint64(1)) * (golden * m1)
        for _ in range(2):  # two rounds of the finaliser: neighbouring counters decorrelate
            x = (x ^ (x >> np.uint64(30))) * m1
            x = (x ^ (x >> np.uint64(27))) * m2
            x = x ^ (x >> np.uint64(31))
    return (x >> np.uint64(11)).astype(float) * 2.0**-53


# ----------------------------------------------------------------------------- solver
class _Evaluator:
    """Pose error and task Jacobian of the (point) frame at joint values, via the Pinocchio adapter."""

    def __init__(self, robot: Robot, problem: IKProblem) -> None:
        self.robot = robot
        self.where = PointFrame.of(robot.model, problem.frame_id, problem.point)
        self.direct = robot.model.nq == robot.dof and all(j.idx_q == k for k, j in enumerate(robot.joints))  # q is Pinocchio's
        self.rows = np.flatnonzero(problem.axes)
        self.every_row = bool(problem.axes.all())
        self.linear = problem.axes[:3]
        self.angular = problem.axes[3:]
        self.p_T = np.ascontiguousarray(problem.targets[:, :3, 3])
        self.R_T = np.ascontiguousarray(problem.targets[:, :3, :3])

    def __call__(self, Q: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p (A, 3), R (A, 3, 3), e (A, 6), A_sel (A, k, dof)) at joint values Q (A, dof) for targets ``t`` (A,):
        the frame's world position and axes, the pose error, the task Jacobian's selected rows."""
        with self.robot.data() as data:
            J, p, R = point_frame_jacobians(self.robot.model, data, Q if self.direct else self.robot.configurations(Q), self.where)
        e = np.empty((len(Q), 6))
        e[:, :3] = self.p_T[t] - p
        e[:, 3:] = log3(self.R_T[t] @ np.swapaxes(R, 1, 2))
        if self.angular.any():
            J[:, 3:] = jlog3(e[:, 3:]) @ J[:, 3:]
        # np.take, not J[:, rows]: a fancy index lays the result out with a row stride of the batch size, and the
        # batched matmuls of a step round differently by layout (a target's answer would depend on its batch)
        return p, R, e, J if self.every_row else J.take(self.rows, axis=1)

    def norms(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position error, orientation error): norms of the selected linear and angular components."""
        lin, ang = e[:, :3], e[:, 3:]
        if not self.every_row:
            lin, ang = lin * self.linear, ang * self.angular
        return np.hypot.reduce(lin, axis=1), np.hypot.reduce(ang, axis=1)  # scaled: no square under- or overflows


def dls_steps(A: np.ndarray, e: np.ndarray) -> np.ndarray:
    """δq = Aᵀ(A·Aᵀ + λI)⁻¹e for each row of the batch, λ = DAMPING·‖e‖² + LAMBDA_MIN, each step scaled to at
    most MAX_STEP per joint; A (B, k, n), e (B, k)."""
    lam = DAMPING * np.einsum("bi,bi->b", e, e) + LAMBDA_MIN
    At = np.swapaxes(A, 1, 2)
    M = A @ At
    k = M.shape[1]
    M.reshape(len(M), k * k)[:, :: k + 1] += lam[:, None]
    dq = (At @ np.linalg.solve(M, e[:, :, None]))[:, :, 0]
    biggest = np.abs(dq).max(axis=1)
    return dq * np.where(biggest > MAX_STEP, MAX_STEP / np.where(biggest > 0, biggest, 1.0), 1.0)[:, None]


def _dls_step(A: np.ndarray, e: np.ndarray) -> np.ndarray:
    """:func:`dls_steps` for one target, A (k, n), e (k,): A·Aᵀ + λI is symmetric positive definite, so
    Eigen's Cholesky (eigenpy, Pinocchio's own binding: 2 µs against numpy's 8 µs for a 6×6) solves it."""
    M = A @ A.T
    M.flat[:: len(M) + 1] += DAMPING * float(e @ e) + LAMBDA_MIN
    llt = eigenpy.LLT(M)
    x = llt.solve(e) if llt.info() == eigenpy.ComputationInfo.Success else np.linalg.solve(M, e)
    dq = A.T @ x.reshape(len(e))  # eigenpy answers a (1, 1) array for a 1-vector (one selected axis)
    biggest = float(np.abs(dq).max())
    return dq * (MAX_STEP / biggest) if biggest > MAX_STEP else dq


def first_per_group(groups: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Indices of the entry with the smallest key in each group (the first such on ties)."""
    order = np.lexsort((keys, groups))
    sorted_groups = groups[order]
    return order[_starts_of_runs(sorted_groups)]


def rank_in_group(groups: np.ndarray) -> np.ndarray:
    """0, 1, 2… counting the earlier entries of the same group."""
    order = np.argsort(groups, kind="stable")
    starts = _starts_of_runs(groups[order])
    ranks = np.arange(len(groups)) - np.repeat(starts, np.diff(np.append(starts, len(groups))))
    out = np.empty(len(groups), dtype=int)
    out[order] = ranks
    return out


def _starts_of_runs(sorted_values: np.ndarray) -> np.ndarray:
    """Where each run of equal values starts in a sorted array."""
    if sorted_values.size == 0:
        return np.zeros(0, dtype=int)
    return np.flatnonzero(np.concatenate(([True], sorted_values[1:] != sorted_values[:-1])))


class _Lanes:
    """Attempts in progress, one per row: its target, joint values, attempt number and progress counters."""

    def __init__(self, target: np.ndarray, Q: np.ndarray, attempt: np.ndarray) -> None:
        self.target, self.Q, self.attempt = target, Q, attempt
        self.steps = np.zeros(len(target), dtype=int)
        self.since = np.zeros(len(target), dtype=int)
        self.best = np.full(len(target), np.inf)

    def keep(self, rows: np.ndarray) -> None:
        for name in ("target", "Q", "attempt", "steps", "since", "best"):
            setattr(self, name, getattr(self, name)[rows])

    def add(self, target: np.ndarray, Q: np.ndarray, attempt: np.ndarray) -> None:
        new = _Lanes(target, Q, attempt)
        for name in ("target", "Q", "attempt", "steps", "since", "best"):
            setattr(self, name, np.concatenate([getattr(self, name), getattr(new, name)]))


def first_attempt(robot: Robot, problem: IKProblem) -> Attempt:
    """The first attempt for the single target of ``problem``, from its seed (at most ``max_iterations`` steps):
    the part of :func:`solve` that usually answers, run on its own so the caller can decide where the rest runs."""
    assert len(problem.targets) == 1
    limits = Limits.of(robot)
    seed = limits.project(problem.seeds) if problem.joint_limits else problem.seeds.copy()
    return _scalar_attempt(robot, problem, _Evaluator(robot, problem), limits, seed[0])


def solve(robot: Robot, problem: IKProblem, first: Attempt | None = None) -> IKResult:
    """Solve every target of ``problem`` (see the module docstring); for a single target, ``first`` is its
    :func:`first_attempt` when the caller has already run it.

    Where the compiled core computes, a batch of two or more targets is solved there (:func:`solve_compiled`);
    the numpy loop here solves a single target (its first attempt in scalar code), collision-aware IK (``accept``
    is a Python callback, called on every attempt's end) and everything when the core is not in use. A path
    (:func:`solve_path`, ``seed_from_previous``) solves its targets one at a time, so here."""
    B, n = problem.seeds.shape
    if first is None and problem.accept is None and B >= 2:
        kernel = core.kernel(robot, B, TARGETS_PER_THREAD)
        if kernel is not None:
            return solve_compiled(robot, problem, kernel)
    limits = Limits.of(robot)
    evaluate = _Evaluator(robot, problem)
    starts = _Starts(robot, problem, limits)
    tol_p, tol_o = problem.position_tolerance, problem.orientation_tolerance
    rows = evaluate.rows

    seeds = limits.project(problem.seeds) if problem.joint_limits else problem.seeds.copy()
    best_score = np.full(B, np.inf)
    best_Q, best_p, best_R, best_e = seeds.copy(), np.zeros((B, 3)), np.tile(np.eye(3), (B, 1, 1)), np.zeros((B, 6))
    iterations = np.zeros(B, dtype=int)
    attempts = np.ones(B, dtype=int)
    stalls = np.zeros(B, dtype=int)  # attempts that ended by stalling (the others hit max_iterations)
    success = np.zeros(B, dtype=bool)
    lanes = _Lanes(np.arange(B), seeds.copy(), np.ones(B, dtype=int))
    free = _FreeBest(B, problem.accept)
    if B == 1:  # one target: its first attempt in scalar code (no batch to amortise numpy's per-call cost over)
        first = first or _scalar_attempt(robot, problem, evaluate, limits, seeds[0])
        best_Q[0], best_p[0], best_R[0], best_e[0] = first.q, first.T[:3, 3], first.T[:3, :3], first.e
        success[0], iterations[0], stalls[0] = first.success, first.steps, first.stalled
        if free.checking:
            score = float(first.e[rows] @ first.e[rows])
            success[0] &= free.ended(np.zeros(1, dtype=int), first.q[None], np.array([score]), np.array([first.success]))[0]
        lanes.keep(np.zeros(0, dtype=int))
        if not success[0]:
            _spawn(lanes, np.zeros(1, dtype=int), np.array([min(NEAREST, problem.restarts)]), attempts, starts)
        best_score[0] = float(first.e[rows] @ first.e[rows])

    while lanes.target.size:
        t = lanes.target
        p, R, e, A = evaluate(lanes.Q, t)
        pe, oe = evaluate.norms(e)
        e_sel = e if evaluate.every_row else e.take(rows, axis=1)  # C order whatever the batch (see _Evaluator)
        score = np.einsum("bi,bi->b", e_sel, e_sel)
        done = (pe <= tol_p) & (oe <= tol_o)
        if problem.joint_limits:
            done &= limits.within(lanes.Q)
        rejected = free.reject(t, lanes.Q, done & ~success[t])  # a solution in collision ends its attempt
        done &= ~rejected
        # the best of this iteration per target: a converged lane first (the earliest attempt), else the lowest error
        pick = first_per_group(t, np.where(done, lanes.attempt - 1e9, score))
        tp = t[pick]
        better = done[pick] | (score[pick] < best_score[tp]) | (iterations[tp] == 0)  # a first evaluation always counts
        better &= ~success[tp]
        ids, sel = tp[better], pick[better]
        best_score[ids], best_Q[ids], best_p[ids], best_R[ids], best_e[ids] = score[sel], lanes.Q[sel], p[sel], R[sel], e[sel]
        success[tp[done[pick]]] = True

        gained = score < lanes.best * (1.0 - PROGRESS)
        lanes.best = np.where(gained, score, lanes.best)
        lanes.since = np.where(gained, 0, lanes.since + 1)
        stalled = lanes.since >= STALL
        alive = ~success[t]
        over = alive & ((lanes.steps >= problem.max_iterations) | stalled | rejected)
        stalls += np.bincount(t[over & stalled & ~rejected], minlength=B)
        if free.checking and over.any():
            ended = np.flatnonzero(over & ~rejected)
            free.ended(t[ended], lanes.Q[ended], score[ended], np.zeros(ended.size, dtype=bool))
        go = alive & ~over
        every = bool(go.all())
        if every or go.any():
            g = slice(None) if every else np.flatnonzero(go)  # every lane steps (early rounds): no copies
            Q = lanes.Q[g] + _limited_steps(A[g], e_sel[g], lanes.Q[g], limits, problem.joint_limits)
            lanes.Q[g] = limits.project(Q) if problem.joint_limits else Q
            lanes.steps[g] += 1
            iterations += np.bincount(t[g], minlength=B)
        if not every:
            lanes.keep(np.flatnonzero(go))
        # a failed attempt is followed by others while its target has restarts left: its NEAREST table starts at
        # once, then as many running as it has made (doubling, at most FANOUT): a hard target takes few rounds,
        # and the schedule depends on the target's own attempts only (no batch changes its answer)
        if over.any():
            restarting = np.unique(t[over])
            restarting = restarting[~success[restarting]]
            room = problem.restarts + 1 - attempts[restarting]
            running = np.bincount(lanes.target, minlength=B)[restarting]
            wanted = np.where(attempts[restarting] <= NEAREST, NEAREST, np.minimum(attempts[restarting], FANOUT))
            _spawn(lanes, restarting, np.maximum(np.minimum(wanted - running, room), 0), attempts, starts)

    collision_free = None
    if free.checking:  # a failed target answers its best collision-free configuration, when one was found
        collision_free = free.answer(best_Q, success)
        swap = np.flatnonzero(~success & free.found)
        if swap.size:
            p, R, e, _ = evaluate(free.Q[swap], swap)
            best_Q[swap], best_p[swap], best_R[swap], best_e[swap] = free.Q[swap], p, R, e
    res = _answer(robot, problem, limits, evaluate, best_Q, best_p, best_R, best_e, success, iterations, attempts, stalls, collision_free)
    pe, oe = res.position_error, res.orientation_error
    for b in np.flatnonzero(~success & (free.collided > 0)):
        res.reason[b] = (
            f"every solution found is in collision: {free.collided[b]} attempt{'s' if free.collided[b] != 1 else ''} reached the "
            f"target in collision; q is {'the collision-free configuration with the smallest pose error' if free.found[b] else 'the best configuration found, in collision'} "
            f"(position error {pe[b]:.3g} m, orientation error {oe[b]:.3g} rad after {attempts[b]} attempts)"
        )
    return res


def solve_compiled(robot: Robot, problem: IKProblem, kernel: core.Kernel) -> IKResult:
    """:func:`solve` (without ``accept``) with its iterations in the compiled core (``Core.ik``, src/core.cpp): every
    target's first attempt from its seed, then the restarts of those that failed, from the seed-table entries
    nearest their targets (ranked here as :class:`_Starts` ranks them) and then from the draws of :func:`uniforms`
    (made in the core, bit for bit). A target's attempts run on one thread, in its own order, on its own numbers:
    its answer depends on neither the thread count nor the batch it is in."""
    B, n = problem.seeds.shape
    limits = Limits.of(robot)
    seeds = limits.project(problem.seeds) if problem.joint_limits else problem.seeds.copy()
    starts = np.zeros((B, 1 + NEAREST, n))  # attempt 1 at the seed, attempts 2 … NEAREST + 1 at table entries
    starts[:, 0] = seeds
    ranges = np.stack(limits.ranges(problem.seeds), axis=1)  # (B, 2, n): where the later attempts draw from
    numbers = problem.first_target + np.arange(B, dtype=np.int64)
    options = _core_options(robot, problem, limits)
    # each target's best so far (joint values, point frame position and axes, pose error, its score) and counts
    # (iterations, attempts, attempts that stalled): read and written in place, so a second call goes on from the first
    Q, p, R, e = seeds.copy(), np.zeros((B, 3)), np.tile(np.eye(3), (B, 1, 1)), np.zeros((B, 6))
    score, success, counts = np.full(B, np.inf), np.zeros(B, dtype=bool), np.zeros((B, 3), dtype=np.int64)

    def run(which: np.ndarray, restarts: int) -> None:
        threads = core.split(kernel.threads, len(which), TARGETS_PER_THREAD)
        kernel.core.ik(options, problem.targets, starts, ranges, numbers, which, restarts, Q, p, R, e, score, success, counts, threads)

    run(np.arange(B), 0)  # every first attempt
    again = np.flatnonzero(~success)
    if again.size and problem.restarts:
        table = SeedTable.of(robot, problem.frame_id)
        starts[again, 1:] = table.Q[table.nearest(problem.targets[again], problem.point, problem.axes, NEAREST)]
        run(again, problem.restarts)
    iterations, attempts, stalls = (counts[:, k].copy() for k in range(3))
    return _answer(robot, problem, limits, _Evaluator(robot, problem), Q, p, R, e, success, iterations, attempts, stalls)


def _core_options(robot: Robot, problem: IKProblem, limits: Limits) -> Any:
    """The compiled core's ``IKOptions`` for ``problem``: the point frame, where each joint value goes in
    Pinocchio's q (a continuous joint as cos, sin), the limits, the request's options and this module's constants."""
    return core.ik_options(
        frame_id=problem.frame_id,
        point=np.zeros(3) if problem.point is None else np.asarray(problem.point, dtype=float),
        coordinate=[j.idx_q for j in robot.joints],
        circular=[j.nq == 2 for j in robot.joints],
        lower=limits.lower,
        upper=limits.upper,
        angular=limits.angular.tolist(),
        full_turn=limits.full_turn.tolist(),
        axes=problem.axes.tolist(),
        position_tolerance=problem.position_tolerance,
        orientation_tolerance=problem.orientation_tolerance,
        max_iterations=problem.max_iterations,
        joint_limits=problem.joint_limits,
        random_seed=problem.random_seed % 2**64,
        damping=DAMPING,
        lambda_min=LAMBDA_MIN,
        progress=PROGRESS,
        max_step=MAX_STEP,
        at_limit=AT_LIMIT,
        stall=STALL,
        nearest=NEAREST,
        fanout=FANOUT,
    )


def _answer(
    robot: Robot,
    problem: IKProblem,
    limits: Limits,
    evaluate: _Evaluator,
    Q: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    e: np.ndarray,
    success: np.ndarray,
    iterations: np.ndarray,
    attempts: np.ndarray,
    stalls: np.ndarray,
    collision_free: np.ndarray | None = None,
) -> IKResult:
    """The result from each target's best joint values Q, the point frame's world position p (m) and axes R there,
    its pose error e, and the counts; failures get their reasons."""
    pe, oe = evaluate.norms(e)
    reasons = _reasons(problem, limits, robot, evaluate, Q, success, pe, oe, attempts, stalls)
    poses = np.zeros((len(Q), 4, 4))
    poses[:, :3, :3], poses[:, :3, 3], poses[:, 3, 3] = R, p, 1.0
    return IKResult(limits.wrapped(Q), success, pe, oe, iterations, attempts, reasons, poses, collision_free)


class _FreeBest:
    """With ``accept`` (collision-aware IK): the solutions rejected per target, and per target the collision-free
    configuration with the smallest pose error among the ends of its attempts."""

    def __init__(self, B: int, accept: Callable[[np.ndarray], np.ndarray] | None) -> None:
        self.accept, self.checking = accept, accept is not None
        self.collided = np.zeros(B, dtype=int)
        self.found = np.zeros(B, dtype=bool)
        self.score = np.full(B, np.inf)
        self.Q: np.ndarray = np.zeros((B, 0))

    def reject(self, t: np.ndarray, Q: np.ndarray, converged: np.ndarray) -> np.ndarray:
        """The converged lanes whose joint values collide (their attempts end)."""
        rejected = np.zeros(len(t), dtype=bool)
        idx = np.flatnonzero(converged)
        if self.accept is not None and idx.size:
            bad = idx[~self.accept(Q[idx])]
            rejected[bad] = True
            self.collided += np.bincount(t[bad], minlength=len(self.collided))
        return rejected

    def ended(self, t: np.ndarray, Q: np.ndarray, score: np.ndarray, converged: np.ndarray) -> np.ndarray:
        """Record attempts that ended at ``Q`` (a converged one is a solution): whether each is collision-free."""
        assert self.accept is not None
        ok = self.accept(Q)
        self.collided += np.bincount(t[converged & ~ok], minlength=len(self.collided))
        if self.Q.shape[1] != Q.shape[1]:
            self.Q = np.zeros((len(self.collided), Q.shape[1]))
        for k in np.flatnonzero(ok):
            b = t[k]
            if score[k] < self.score[b]:
                self.score[b], self.Q[b], self.found[b] = score[k], Q[k], True
        return ok

    def answer(self, best_Q: np.ndarray, success: np.ndarray) -> np.ndarray:
        """Whether each answered q is collision-free: a success is; a failure is when a free one was found, else
        its best configuration is checked."""
        assert self.accept is not None
        free = success | self.found
        rest = np.flatnonzero(~free)
        if rest.size:
            free[rest] = self.accept(best_Q[rest])
        return free


@dataclass(frozen=True)
class Attempt:
    """One attempt's outcome: its best joint values (the solution on success), their pose and error, steps taken."""

    success: bool
    q: np.ndarray  # the best joint values of the attempt (the solution on success)
    T: np.ndarray  # their pose
    e: np.ndarray  # their pose error (6,)
    steps: int
    stalled: bool


def _scalar_attempt(robot: Robot, problem: IKProblem, evaluate: _Evaluator, limits: Limits, q: np.ndarray) -> Attempt:
    """One attempt for the single target of ``problem`` from ``q``: the same steps as the batch loop, in scalar code."""
    model, fid, point = robot.model, problem.frame_id, problem.point
    target = problem.targets[0]
    p_T, R_T = target[:3, 3], target[:3, :3]
    rows = evaluate.rows
    lin = np.flatnonzero(evaluate.linear)
    ang = np.flatnonzero(evaluate.angular) + 3
    tol_p, tol_o = problem.position_tolerance, problem.orientation_tolerance
    # joint values are Pinocchio's q unless a joint is continuous (cos, sin) or a coordinate is elsewhere
    direct = model.nq == robot.dof and all(j.idx_q == k for k, j in enumerate(robot.joints))
    bounded = limits.lower + AT_LIMIT, limits.upper - AT_LIMIT
    best_score, reference, since, steps = np.inf, np.inf, 0, 0
    best = (q, np.eye(3), np.zeros(3), np.zeros(6))
    e = np.empty(6)
    with robot.data() as data:
        while True:
            J, p, R = point_frame_jacobian(model, data, q if direct else robot.configurations(q[None])[0], fid, point)
            E = R_T @ R.T
            e[:3] = p_T - p
            e[3:] = pin.log3(E)
            e_sel = e[rows]
            score = float(e_sel @ e_sel)
            # the norms the answer reports (_Evaluator.norms: libm's hypot, nested; math.hypot differs in the last bit)
            done = _norm(e[lin]) <= tol_p and _norm(e[ang]) <= tol_o  # hypot: no square underflows (1e-200 m)
            if done or score < best_score or steps == 0:  # the first evaluation is the best so far, even at inf
                best = (q.copy(), R, p, e.copy())
            if not done:  # progress as the batch loop counts it: against the last score that gained, not the lowest
                reference, since = (score, 0) if score < reference * (1.0 - PROGRESS) else (reference, since + 1)
            if done or steps >= problem.max_iterations or since >= STALL:
                q_best, R_best, p_best, e_best = best
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = R_best, p_best
                return Attempt(done, q_best, T, e_best, steps, not done and since >= STALL)
            best_score = min(best_score, score)
            A = J
            if ang.size:
                A = J.copy()
                A[3:] = pin.Jlog3(E) @ J[3:]
            A = A[rows]
            dq = _dls_step(A, e_sel)
            if problem.joint_limits:
                blocked = ((q <= bounded[0]) & (dq < 0)) | ((q >= bounded[1]) & (dq > 0))
                if blocked.any():
                    blocked &= ~limits.full_turn
                    if blocked.any():
                        dq = _dls_step(A * ~blocked, e_sel)
                q = limits.project(q + dq)
            else:
                q = q + dq
            steps += 1


def _norm(v: np.ndarray) -> float:
    """‖v‖ as :meth:`_Evaluator.norms` computes it (np.hypot.reduce; 0 for no components)."""
    return float(np.hypot.reduce(v)) if v.size else 0.0


def solve_path(robot: Robot, problem: IKProblem) -> IKResult:
    """Targets one after another, each seeded with the previous answer (the first with its own seed): a path."""
    results: list[IKResult] = []
    seed = problem.seeds[0]
    for b in range(len(problem.targets)):
        one = replace(problem, targets=problem.targets[b : b + 1], seeds=seed[None], first_target=problem.first_target + b)
        results.append(solve(robot, one))
        seed = results[-1].Q[0]
    return IKResult.joined(results)


def part(problem: IKProblem, lo: int, hi: int) -> IKProblem:
    """Targets lo…hi − 1 of ``problem`` as a problem of their own, numbered as in the whole (the same answers)."""
    return replace(problem, targets=problem.targets[lo:hi], seeds=problem.seeds[lo:hi], first_target=problem.first_target + lo)


def _limited_steps(A: np.ndarray, e: np.ndarray, Q: np.ndarray, limits: Limits, joint_limits: bool) -> np.ndarray:
    """DLS steps; with joint limits, a joint at a limit that the step pushes outwards is held (its column
    zeroed and the step solved again), so the other joints take up the motion."""
    dq = dls_steps(A, e)
    if not joint_limits:
        return dq
    blocked = ((Q <= limits.lower + AT_LIMIT) & (dq < 0)) | ((Q >= limits.upper - AT_LIMIT) & (dq > 0))
    blocked &= ~limits.full_turn
    hit = np.flatnonzero(blocked.any(axis=1))
    if hit.size:
        dq[hit] = dls_steps(A[hit] * ~blocked[hit][:, None, :], e[hit])
    return dq


def _spawn(lanes: _Lanes, targets: np.ndarray, counts: np.ndarray, attempts: np.ndarray, starts: _Starts) -> None:
    """Start ``counts[i]`` attempts for ``targets[i]`` (numbered after the earlier ones), where ``starts`` says."""
    chosen = np.repeat(targets, counts)
    if chosen.size:
        numbers = attempts[chosen] + rank_in_group(chosen) + 1
        lanes.add(chosen, starts(chosen, numbers), numbers)
        attempts += np.bincount(chosen, minlength=len(attempts))


def reach(robot: Robot, frame_id: int, point: np.ndarray | None) -> tuple[np.ndarray, float]:
    """(o, R): the point frame is never farther than R (m) from o, the world position of the origin of the first
    joint that moves it. Each joint turns about an axis through its origin or slides along one, so the distance
    from a joint's origin to the next one's is fixed (a slide adds its travel): R is the sum along the chain
    (infinite with an unbounded slide or a mimic joint, whose travel follows another joint's)."""
    model = robot.model
    frame = model.frames[frame_id]
    X_JP = frame.placement if point is None else frame.placement * pin.SE3(np.eye(3), np.asarray(point, dtype=float))
    chain = [j for j in model.supports[frame.parentJoint] if j > 0]
    if not chain:  # nothing moves the frame: it stays at its placement
        return np.asarray(X_JP.translation, dtype=float).copy(), 0.0
    joints = {info.id: info for info in robot.joints}
    radius = float(np.linalg.norm(X_JP.translation)) + sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain[1:])
    for j in chain:
        info = joints.get(j)
        if info is None:  # a mimic joint
            return np.zeros(3), np.inf
        if info.type == "prismatic":
            lower, upper = info.lower, info.upper
            radius += np.inf if lower is None or upper is None else max(abs(lower), abs(upper))
    return np.asarray(model.jointPlacements[chain[0]].translation, dtype=float).copy(), radius


def _reasons(
    problem: IKProblem,
    limits: Limits,
    robot: Robot,
    evaluate: _Evaluator,
    Q: np.ndarray,
    success: np.ndarray,
    pe: np.ndarray,
    oe: np.ndarray,
    attempts: np.ndarray,
    stalls: np.ndarray,
) -> list[str | None]:
    """Why each failed target failed: joint limits blocking its best configuration, a target out of reach
    (every attempt stopped at a minimum of the error), or the iteration limit; None for a success."""
    reasons: list[str | None] = [None] * len(success)
    failed = np.flatnonzero(~success)
    if failed.size == 0:
        return reasons
    _, _, e, A = evaluate(Q[failed], failed)
    e = e.take(evaluate.rows, axis=1)
    g = (np.swapaxes(A, 1, 2) @ e[:, :, None])[:, :, 0]  # the unconstrained descent direction Aᵀe
    q = Q[failed]
    blocked = np.zeros((len(success), Q.shape[1]), dtype=bool)
    if problem.joint_limits:
        tiny = 1e-6 * np.abs(g).max(axis=1, keepdims=True)
        outwards = ((q <= limits.lower + AT_LIMIT) & (g < -tiny)) | ((q >= limits.upper - AT_LIMIT) & (g > tiny))
        blocked[failed] = outwards & ~limits.full_turn
    # a minimum of ‖e‖: Aᵀe (over the joints free to move) vanishes although e does not
    free_g = np.where(blocked[failed], 0.0, g)
    scale = np.linalg.norm(A, axis=(1, 2)) * np.linalg.norm(e, axis=1)
    stationary = np.zeros(len(success), dtype=bool)
    stationary[failed] = np.linalg.norm(free_g, axis=1) <= STATIONARY * np.maximum(scale, 1e-300)
    origin, radius = reach(robot, problem.frame_id, problem.point)
    beyond = np.linalg.norm(problem.targets[:, :3, 3] - origin, axis=1) - radius if evaluate.linear.all() else np.full(len(success), -np.inf)
    for b in failed:
        best = f"best position error {pe[b]:.3g} m, orientation error {oe[b]:.3g} rad after {attempts[b]} attempt{'s' if attempts[b] != 1 else ''}"
        if beyond[b] > problem.position_tolerance:
            reasons[b] = (
                f"target out of reach: it is {beyond[b] + radius:.4g} m from the origin of the first joint that moves the frame, "
                f"which the frame is never farther from than {radius:.4g} m ({best})"
            )
        elif blocked[b].any():
            names = ", ".join(_at_limit(robot, limits, int(k), float(Q[b, k])) for k in np.flatnonzero(blocked[b]))
            reasons[b] = f"joint limits: in the best configuration found, {names} at a limit would have to move outwards ({best})"
        elif stationary[b] or stalls[b] == attempts[b]:
            reasons[b] = f"target out of reach: every attempt stopped at a minimum of the pose error ({best})"
        else:
            reasons[b] = f"iteration limit: no attempt converged within max_iterations = {problem.max_iterations} ({best})"
    return reasons


def _at_limit(robot: Robot, limits: Limits, k: int, q: float) -> str:
    """Joint k's name, and the mimic joint whose limit holds it there if one does."""
    near_lower = abs(q - limits.lower[k]) <= abs(q - limits.upper[k])
    by = (limits.lower_by if near_lower else limits.upper_by)[k] if limits.lower_by else None
    return robot.joint_names[k] if by is None else f"{robot.joint_names[k]} (bounded there by mimic joint {by}'s limits)"
