"""A loaded robot: an immutable ``pin.Model``, its joints and frames, and per-thread ``pin.Data``.

Joint values in the public API are one number per degree of freedom (angles for
revolute and continuous joints, metres for prismatic ones), in model order.
Pinocchio stores a continuous joint as (cos θ, sin θ) and a mimic joint as no
coordinate at all; :meth:`Robot.configurations` does that translation.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidInput, unknown

UNBOUNDED = 1e9  # |limit| at or beyond this is reported as no limit (null)
_FRAME_PREFERENCE = {pin.FrameType.BODY: 0, pin.FrameType.OP_FRAME: 1, pin.FrameType.FIXED_JOINT: 2}


@dataclass(frozen=True)
class JointInfo:
    """One degree of freedom: name, kind, limits (None when unbounded) and axis in the joint frame."""

    name: str
    type: str  # "revolute" | "continuous" | "prismatic"
    lower: float | None
    upper: float | None
    axis: tuple[float, float, float]
    idx_q: int
    nq: int
    idx_v: int
    id: int  # Pinocchio joint id


def _joint_infos(model: pin.Model) -> list[JointInfo]:
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    infos = []
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        if jm.nv == 0:  # a mimic joint: it follows another joint and has no coordinate
            continue
        if jm.nv != 1:
            raise InvalidInput(f"joint {model.names[jid]!r} ({jm.shortname()}) has {jm.nv} DoF; only 1-DoF joints are supported")
        S = np.asarray(data.joints[jid].S).reshape(6)
        short = jm.shortname()
        if "RUB" in short or "RevoluteUnbounded" in short:
            kind, lower, upper = "continuous", None, None
        else:
            kind = "prismatic" if short.startswith("JointModelP") else "revolute"
            lo, hi = float(model.lowerPositionLimit[jm.idx_q]), float(model.upperPositionLimit[jm.idx_q])
            lower = lo if abs(lo) < UNBOUNDED else None
            upper = hi if abs(hi) < UNBOUNDED else None
            if lower is not None and upper is not None and lower == upper == 0.0:
                lower = upper = None  # URDF joint without <limit>: Pinocchio leaves [0, 0]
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


def _default_tip(model: pin.Model, frame_ids: dict[str, int]) -> str:
    """The non-joint frame deepest in the tree (most joints above it); the last one on ties."""

    def depth(jid: int) -> int:
        n = 0
        while jid > 0:
            jid = model.parents[jid]
            n += 1
        return n

    candidates = [(depth(model.frames[fid].parentJoint), fid, name) for name, fid in frame_ids.items()]
    return max(candidates)[2] if candidates else "universe"


class Robot:
    """A kinematic model ready for queries. The model is never modified after construction."""

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        source: str,
        tip_frame: str | None = None,
        description: str = "",
    ) -> None:
        self.model = model
        self.name = name
        self.source = source
        self.description = description
        self.joints = _joint_infos(model)
        self.dof = model.nv
        self.frame_ids = _frame_ids(model)
        self.frames = list(self.frame_ids)
        self.frame_parents = _frame_parents(model, self.frame_ids)
        if tip_frame is not None and tip_frame not in self.frame_ids:
            raise unknown("tip_frame", tip_frame, self.frames)
        self.tip_frame = tip_frame or _default_tip(model, self.frame_ids)
        self.has_inertia = sum(inertia.mass for inertia in model.inertias) > 0
        self.joint_names = [j.name for j in self.joints]
        self._local = threading.local()
        self._simple = np.array([(k, j.idx_q) for k, j in enumerate(self.joints) if j.nq == 1], dtype=int).reshape(-1, 2)
        self._circular = np.array([(k, j.idx_q) for k, j in enumerate(self.joints) if j.nq == 2], dtype=int).reshape(-1, 2)

    @property
    def data(self) -> pin.Data:
        """This thread's ``pin.Data`` (Pinocchio's Data is not thread-safe)."""
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.model.createData()
        return data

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

    def joint_values(self, value: list[float] | dict[str, float], field: str = "q") -> np.ndarray:
        """One configuration as a (dof,) array, from a list in joint order or a {name: value} object."""
        if isinstance(value, dict):
            missing = [n for n in self.joint_names if n not in value]
            extra = [n for n in value if n not in self.joint_names]
            if missing or extra:
                parts = []
                if missing:
                    parts.append(f"missing {', '.join(missing)}")
                if extra:
                    parts.append(f"unknown {', '.join(extra)}")
                raise InvalidInput(
                    f"{field} names joints of robot {self.name!r}: {'; '.join(parts)}; "
                    f"its joints are {', '.join(self.joint_names)}"
                )
            arr = np.array([value[n] for n in self.joint_names], dtype=float)
        else:
            arr = np.asarray(value, dtype=float)
            if arr.ndim != 1 or arr.size != self.dof:
                raise InvalidInput(self.count_message(field, arr.size))
        return arr

    def count_message(self, field: str, n: int) -> str:
        names = ", ".join(self.joint_names)
        return f"{field} has {n} values; robot {self.name!r} has {self.dof} joints: {names}"
