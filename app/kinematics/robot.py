"""A loaded robot: an immutable ``pin.Model``, its joints and frames, and a bounded pool of ``pin.Data``.

Joint values in the public API are one number per degree of freedom (angles for
revolute and continuous joints, metres for prismatic ones), in model order.
Pinocchio stores a continuous joint as (cos θ, sin θ) and a mimic joint as no
coordinate at all; :meth:`Robot.configurations` does that translation. A continuous joint in a mimic pair
is built as an unbounded revolute joint instead (its angle θ itself: a mimic joint of (cos θ, sin θ) would
follow θ only modulo 2π), and still called continuous. Pinocchio also drops a mimic joint's
position limits: the Robot carries them (:class:`MimicLimits`, from the URDF) for IK's bounds.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ..errors import InvalidRobot, KinserveError, unknown

if TYPE_CHECKING:
    from .collision import CollisionModel, CollisionSource

_FRAME_PREFERENCE = {pin.FrameType.BODY: 0, pin.FrameType.OP_FRAME: 1, pin.FrameType.FIXED_JOINT: 2}

# Joint kinds by Pinocchio joint model class (the concrete type behind the JointModel variant).
_KINDS: dict[type, str] = {
    **{cls: "revolute" for cls in (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ, pin.JointModelRevoluteUnaligned)},
    **{
        cls: "continuous"
        for cls in (pin.JointModelRUBX, pin.JointModelRUBY, pin.JointModelRUBZ, pin.JointModelRevoluteUnboundedUnaligned)
    },
    **{cls: "prismatic" for cls in (pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ, pin.JointModelPrismaticUnaligned)},
}

DATA_POOL_SIZE = 4  # idle pin.Data kept per robot; more are made while more requests compute at once
MODEL_POOL_SIZE = 2  # idle one-thread pin.ModelPool kept per robot (batched RNEA); made on first use


def model_copy_bytes(model: pin.Model) -> int:
    """Estimated resident bytes of one C++ copy of ``model`` (the fit of :func:`app.registry.registry.model_bytes`)."""
    nj, nf = model.njoints, model.nframes
    return 1_800 * nj + 18 * nj * nj + 240 * nf


def data_bytes(model: pin.Model) -> int:
    """Estimated resident bytes of one ``pin.Data`` of ``model`` (the fit of :func:`app.registry.registry.model_bytes`)."""
    nj, nv, nf, ne = model.njoints, model.nv, model.nframes, model.nvExtended
    part = 32 * nv**3 + 400 * nv * nv + 16_384 * nj + 128 * nf
    return part + 16 * (ne * ne - nv * nv) + 96 * nv * (ne - nv)  # mimic joints: part of a Data is sized by nvExtended


def finite_limit(value: float) -> float | None:
    """A position limit as the API reports it: None when Pinocchio holds no bound (±inf or ±max double)."""
    return value if np.isfinite(value) and abs(value) < np.finfo(float).max else None


@dataclass(frozen=True)
class JointInfo:
    """One degree of freedom: name, kind, limits (None when unbounded), axis in the joint frame, and its velocity
    and effort limits (the URDF's ``<limit velocity effort>``)."""

    name: str
    type: str  # "revolute" | "continuous" | "prismatic"
    lower: float | None
    upper: float | None
    axis: tuple[float, float, float]
    idx_q: int
    nq: int
    idx_v: int
    id: int  # Pinocchio joint id
    velocity: float | None = None  # velocity limit (rad/s or m/s), None when the model has none
    effort: float | None = None  # effort limit (N·m or N), None when the model has none


@dataclass(frozen=True)
class MimicLimits:
    """A mimic joint's own position limits, which Pinocchio drops (the joint has no coordinate): the joint
    ``name`` takes ``multiplier``·q[leader] + ``offset`` (rad or m) and must stay within [``lower``, ``upper``]."""

    name: str
    leader: str  # the degree of freedom it follows (a name in Robot.joint_names)
    multiplier: float
    offset: float
    lower: float
    upper: float


@dataclass(frozen=True)
class MimicJoint:
    """A mimic joint: ``name`` takes ``multiplier``·q[leader] + ``offset`` (rad or m); ``angular`` unless prismatic."""

    name: str
    leader: str  # the degree of freedom it follows (a name in Robot.joint_names)
    multiplier: float
    offset: float
    angular: bool


def _joint_infos(
    model: pin.Model, continuous: frozenset[str] = frozenset(), held_at_zero: frozenset[str] = frozenset()
) -> list[JointInfo]:
    """The degrees of freedom; a revolute joint named in ``continuous`` is a continuous one built by angle; one
    named in ``held_at_zero`` has the limits [0, 0] (which are otherwise read as none)."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    infos = []
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        concrete = type(jm.extract())
        if concrete is pin.JointModelMimic:  # follows another joint and has no coordinate
            continue
        kind = _KINDS.get(concrete)
        if kind is None:
            raise InvalidRobot(
                f"joint {model.names[jid]!r} is a {jm.shortname()}; only 1-DoF revolute, continuous and prismatic joints are supported"
            )
        if kind == "revolute" and model.names[jid] in continuous:
            kind = "continuous"
        lower = upper = None
        if kind != "continuous":
            lower = finite_limit(float(model.lowerPositionLimit[jm.idx_q]))
            upper = finite_limit(float(model.upperPositionLimit[jm.idx_q]))
            if lower == upper == 0.0 and model.names[jid] not in held_at_zero:
                lower = upper = None  # a URDF <limit lower="0" upper="0">: written for "no limits" (double_pendulum)
        S = np.asarray(data.joints[jid].S).reshape(6)
        axis = S[:3] if kind == "prismatic" else S[3:]
        infos.append(
            JointInfo(
                name=model.names[jid],
                type=kind,
                lower=lower,
                upper=upper,
                axis=(float(axis[0]), float(axis[1]), float(axis[2])),
                idx_q=jm.idx_q,
                nq=jm.nq,
                idx_v=jm.idx_v,
                id=jid,
                velocity=finite_limit(float(model.velocityLimit[jm.idx_v])),
                effort=finite_limit(float(model.effortLimit[jm.idx_v])),
            )
        )
    return infos


def _frame_ids(model: pin.Model) -> dict[str, int]:
    """Frame name → id, preferring body, then operational, then fixed-joint frames on duplicate names."""
    best: dict[str, tuple[int, int]] = {}
    for fid, frame in enumerate(model.frames):
        if frame.name == "universe":
            continue
        rank = _FRAME_PREFERENCE.get(frame.type, 3)
        if frame.name not in best or rank < best[frame.name][0]:
            best[frame.name] = (rank, fid)
    return {name: fid for name, (_, fid) in best.items()}


def _frame_parents(model: pin.Model, frame_ids: dict[str, int]) -> dict[str, str | None]:
    """Each listed frame's nearest listed ancestor frame (None at the root): the kinematic tree by frames."""
    listed = {fid: name for name, fid in frame_ids.items()}
    out: dict[str, str | None] = {}
    for name, fid in frame_ids.items():
        parent = model.frames[fid].parentFrame
        while parent != 0 and parent not in listed:  # frame 0 is the universe, not listed
            parent = model.frames[parent].parentFrame
        out[name] = listed.get(parent)
    return out


def _massless_links(model: pin.Model, frame_ids: dict[str, int]) -> list[str]:
    """The bodies that carry neither mass nor rotational inertia, by the name of their first frame (link name)."""
    first: dict[int, str] = {}
    for name, fid in sorted(frame_ids.items(), key=lambda item: item[1]):
        first.setdefault(model.frames[fid].parentJoint, name)
    out = []
    for jid in range(1, model.njoints):
        Y = model.inertias[jid]
        if Y.mass == 0 and not np.asarray(Y.inertia).any():
            out.append(first.get(jid, model.names[jid]))
    return out


def _default_tip(model: pin.Model, frame_ids: dict[str, int]) -> str:
    """The non-joint frame deepest in the tree (most joints above it); the last one on ties."""
    depth = [0] * model.njoints
    for jid in range(1, model.njoints):  # parents come first in Pinocchio's joint order
        depth[jid] = depth[model.parents[jid]] + 1
    candidates = [(depth[model.frames[fid].parentJoint], fid, name) for name, fid in frame_ids.items()]
    return max(candidates)[2] if candidates else "universe"


class Robot:
    """A kinematic model ready for queries. The model is never modified after construction.

    ``pin.Data`` is not thread-safe and its size grows like n³ in the joints, so
    a computation borrows one with ``with robot.data() as data:``: at most
    :data:`DATA_POOL_SIZE` idle ones are kept, however many threads have used
    the robot; the callers bound how many compute at once.
    """

    package: Any = None  # a robot loaded as a package: the files it serves (app.registry.package.PackageFiles)

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        source: str,
        tip_frame: str | None = None,
        mimic_limits: tuple[MimicLimits, ...] = (),
        mimic_joints: tuple[MimicJoint, ...] = (),
        continuous: frozenset[str] = frozenset(),
        held_at_zero: frozenset[str] = frozenset(),
        warnings: tuple[str, ...] = (),
        locked_joints: Mapping[str, float] | None = None,
        groups: Mapping[str, list[str]] | None = None,
        named_poses: Mapping[str, dict[str, float]] | None = None,
        collision_source: CollisionSource | None = None,
        indefinite_inertias: tuple[str, ...] = (),
    ) -> None:
        """``mimic_limits``: the limits of the mimic joints that have any (from the URDF; the model has none);
        ``mimic_joints``: every mimic joint; ``continuous``: the continuous joints the model holds by angle, as
        unbounded revolute joints (nq = 1), because they take part in a mimic pair; ``held_at_zero``: the joints
        whose limits are [0, 0] (a URDF ``<limit>`` without lower or upper); ``warnings``: what the summary says
        about how the source was read; ``locked_joints``: the joints the model has fixed, at their values (rad or m);
        ``groups`` and ``named_poses``: the SRDF's groups (their joints) and group states (joint → rad or m);
        ``collision_source``: what its collision model is built from (:class:`app.kinematics.collision.CollisionSource`),
        built on first use into ``collision_cache``; ``indefinite_inertias``: why its dynamics are refused, a sentence
        per link whose inertia is not positive semi-definite beyond rounding."""
        self.model = model
        self.name = name
        self.source = source
        self.joints = _joint_infos(model, continuous, held_at_zero)
        self.continuous, self.held_at_zero, self.warnings = continuous, held_at_zero, warnings
        self.locked_joints = dict(locked_joints or {})
        self.groups = dict(groups or {})
        self.named_poses = dict(named_poses or {})
        self.collision_source = collision_source
        self.indefinite_inertias = tuple(indefinite_inertias)
        self.collision_cache: CollisionModel | KinserveError | None = None
        self.core_cache: Any = None  # its compiled core, or why it has none (app.kinematics.core), made on first use
        self.dof = model.nv
        self.work_joints = model.nvExtended  # what Pinocchio's algorithms run over: the DoF and every mimic joint
        self.frame_ids = _frame_ids(model)
        self.frames = list(self.frame_ids)
        self.frame_parents = _frame_parents(model, self.frame_ids)
        if tip_frame is not None and tip_frame not in self.frame_ids:
            raise unknown("tip_frame", tip_frame, self.frames)
        self.default_tip = _default_tip(model, self.frame_ids)  # the tip when none is named
        self.tip_frame = tip_frame or self.default_tip
        self.has_inertia = sum(inertia.mass for inertia in model.inertias) > 0
        self.massless_links = _massless_links(model, self.frame_ids)
        self.joint_names = [j.name for j in self.joints]
        self.joint_set = frozenset(self.joint_names)
        followed = [(m.name, m.leader) for m in mimic_limits] + [(m.name, m.leader) for m in mimic_joints]
        for follower, leader in followed:
            if leader not in self.joint_set:
                raise InvalidRobot(f"mimic joint {follower!r} follows {leader!r}, which is not a degree of freedom")
        self.mimic_limits = tuple(mimic_limits)
        self.mimic_joints = tuple(mimic_joints)
        self._idle: list[pin.Data] = []
        self._idle_cap = DATA_POOL_SIZE  # less what the compiled core keeps (cede_idle_data)
        self._idle_pools: list[pin.ModelPool] = []
        self._pool_lock = threading.Lock()
        self._simple = np.array([(k, j.idx_q) for k, j in enumerate(self.joints) if j.nq == 1], dtype=int).reshape(-1, 2)
        self._circular = np.array([(k, j.idx_q) for k, j in enumerate(self.joints) if j.nq == 2], dtype=int).reshape(-1, 2)

    def rebuild_args(self) -> dict[str, Any]:
        """Everything but the model that ``Robot(model, **args)`` needs to be this robot again (what a worker
        process rebuilds it from, beside the pickled model)."""
        return {
            "name": self.name,
            "source": self.source,
            "tip_frame": self.tip_frame,
            "mimic_limits": self.mimic_limits,
            "mimic_joints": self.mimic_joints,
            "continuous": self.continuous,
            "held_at_zero": self.held_at_zero,
            "warnings": self.warnings,
            "locked_joints": self.locked_joints,
            "groups": self.groups,
            "named_poses": self.named_poses,
            "collision_source": self.collision_source,
            "indefinite_inertias": self.indefinite_inertias,
        }

    @contextmanager
    def data(self) -> Iterator[pin.Data]:
        """A ``pin.Data`` for this thread's computation, returned to the pool afterwards.

        What it holds on entry is whatever an earlier computation left: every
        function that reads it must first compute what it reads, from its own q.
        """
        with self._pool_lock:
            data = self._idle.pop() if self._idle else None
        if data is None:
            data = self.model.createData()
        try:
            yield data
        finally:
            with self._pool_lock:
                if len(self._idle) < self._idle_cap:
                    self._idle.append(data)

    def cede_idle_data(self, n: int) -> None:
        """Keep at most ``n`` fewer idle ``pin.Data`` here, for another holder of this robot's Data (its compiled
        core keeps its own), so that the robot's idle Data stay :data:`DATA_POOL_SIZE` in all: what the model
        cache counts (:func:`app.registry.registry.model_bytes`)."""
        with self._pool_lock:
            self._idle_cap = max(0, self._idle_cap - n)
            del self._idle[self._idle_cap :]

    @contextmanager
    def model_pool(self) -> Iterator[pin.ModelPool]:
        """A one-thread ``pin.ModelPool`` (its own copy of the model and a data) for Pinocchio's batched
        algorithms (``rneaInParallel``), returned to a small pool afterwards (one costs ~0.1 ms to make)."""
        with self._pool_lock:
            pool = self._idle_pools.pop() if self._idle_pools else None
        if pool is None:
            pool = pin.ModelPool(self.model, 1)
        try:
            yield pool
        finally:
            with self._pool_lock:
                if len(self._idle_pools) < MODEL_POOL_SIZE:
                    self._idle_pools.append(pool)

    def frame_id(self, name: str, field: str = "frame") -> int:
        """The Pinocchio frame id of ``name``, or 404 listing close names (never Pinocchio's bogus id)."""
        fid = self.frame_ids.get(name)
        if fid is None:
            raise unknown(field, name, self.frames)
        return fid

    def configurations(self, Q: np.ndarray) -> np.ndarray:
        """Pinocchio configurations (B, nq) from joint values (B, dof)."""
        out = np.zeros((Q.shape[0], self.model.nq))
        if self._simple.size:
            out[:, self._simple[:, 1]] = Q[:, self._simple[:, 0]]
        if self._circular.size:
            theta = Q[:, self._circular[:, 0]]
            out[:, self._circular[:, 1]] = np.cos(theta)
            out[:, self._circular[:, 1] + 1] = np.sin(theta)
        return out
