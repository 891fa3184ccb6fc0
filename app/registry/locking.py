"""Locked joints: a URDF robot with some joints fixed at given values, as a reduced Pinocchio model.

``locked_joints: {joint: value}`` (rad or m; a continuous joint's angle) fixes those joints: they leave the
robot's joints, ``q`` and every Jacobian's columns, and the frames below them move as if the joint were fixed at
its value (``pinocchio.buildReducedModel``). A mimic joint is locked with its leader, at a·value + b: Pinocchio
4.1 refuses to lock a leader of a model built with mimic joints, so such a follower is built as an ordinary
joint and locked too. A mimic joint cannot be locked on its own (lock its leader).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping

import numpy as np
import pinocchio as pin
import yourdfpy
from lxml import etree

from ..errors import InvalidRobot, close_matches

MAX_LOCKED = 10_000  # entries of locked_joints at most (a URDF has at most KINSERVE_MAX_JOINTS joints)


def locks(
    joints: list[yourdfpy.Joint],
    locked: Mapping[str, float],
    held_at_zero: frozenset[str],
    unchecked: Collection[str] = (),
) -> dict[str, float]:
    """Every joint to lock, with its value: ``locked`` (checked: a movable joint that is no mimic joint, a finite
    value within its limits, except for the joints of ``unchecked``, whose values come from an SRDF group) and the
    mimic joints of those, at a·value + b. 422 naming the joint otherwise."""
    by_name = {j.name: j for j in joints}
    out: dict[str, float] = {}
    for name, value in locked.items():
        joint = by_name.get(name)
        where = f"locked_joints: joint {name[:200]!r}"
        if joint is None:
            close = close_matches(name, [j.name for j in joints if j.type != "fixed"])
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            raise InvalidRobot(f"{where} is not in the URDF{hint}")
        if joint.type == "fixed":
            raise InvalidRobot(f"{where} is fixed already; lock a revolute, continuous or prismatic joint")
        if joint.mimic is not None:
            raise InvalidRobot(
                f"{where} mimics {joint.mimic.joint!r}; lock {joint.mimic.joint!r} instead (its mimic joints are locked with it)"
            )
        if not math.isfinite(value):
            raise InvalidRobot(f"{where} needs a finite value (rad or m); got {value}")
        lower, upper = _bounds(joint, held_at_zero)
        if name not in unchecked and not lower <= value <= upper:
            raise InvalidRobot(f"{where}: {value} is outside its limits [{lower}, {upper}]")
        out[name] = float(value)
    for joint in joints:
        if joint.mimic is not None and joint.type != "fixed" and joint.mimic.joint in out:
            a = 1.0 if joint.mimic.multiplier is None else float(joint.mimic.multiplier)
            b = 0.0 if joint.mimic.offset is None else float(joint.mimic.offset)
            out[joint.name] = a * out[joint.mimic.joint] + b
    return out


def _bounds(joint: yourdfpy.Joint, held_at_zero: frozenset[str]) -> tuple[float, float]:
    """The joint's limits as the service reads them: none for a continuous one or lower = upper = 0 (unless the
    ``<limit>`` had no bounds at all: then [0, 0])."""
    if joint.type == "continuous" or joint.limit is None or joint.limit.lower is None or joint.limit.upper is None:
        return -math.inf, math.inf
    lower, upper = float(joint.limit.lower), float(joint.limit.upper)
    if lower == upper == 0.0 and joint.name not in held_at_zero:
        return -math.inf, math.inf
    return lower, upper


def unmimic(root: etree._Element, followers: set[str]) -> None:
    """Drop the ``<mimic>`` of each joint in ``followers`` (locked with its leader): built as an ordinary joint."""
    for element in root.iterchildren("joint"):
        if element.get("name") in followers:
            for mimic in element.findall("mimic"):
                element.remove(mimic)


def reduced(model: pin.Model, values: Mapping[str, float]) -> pin.Model:
    """``model`` with the joints of ``values`` fixed at them (a continuous joint's value is its angle)."""
    q = pin.neutral(model)
    ids = []
    for name, value in values.items():
        jid = model.getJointId(name)
        joint = model.joints[jid]
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            q[joint.idx_q] = value
        ids.append(jid)
    try:
        return pin.buildReducedModel(model, sorted(ids), q)
    except (RuntimeError, ValueError) as exc:
        raise InvalidRobot(f"locked_joints could not be applied: {str(exc).splitlines()[0][:200]}") from None
