"""A robot's summary (what ``GET /robots/{id}`` answers), and the copy of it stored with the robot's record.

A record stores its summary at load (``record["summary"]``: the version that made it and the summary), so a
listing after a restart reads it instead of building the model. A stored summary is used only when it was made
by this kinserve and Pinocchio and has the expected shape; any other (an older record has none) is ignored and
the summary computed from the built model instead.
"""

from __future__ import annotations

from typing import Any

import pinocchio as pin

from .. import __version__
from ..kinematics import collision
from ..kinematics.robot import Robot
from ..kinematics.task import presentation
from .catalog import catalog
from .package import PackageFiles
from .visual import mesh_files, named_poses

__all__ = ["MADE_BY", "describe", "stored", "with_summary"]

MADE_BY = f"kinserve {__version__}, pinocchio {pin.__version__}"  # what a stored summary must have been made by
KEYS = frozenset(
    ("id", "name", "source", "dof", "tip_frame", "joints", "frames", "frame_parents", "builtin", "has_inertia")
    + ("has_meshes", "task_space", "task_rows", "opening_q", "opening_source", "mimic_joints", "locked_joints", "groups", "named_poses", "warnings")
    + ("collision",)
)
LISTS = ("joints", "frames", "task_space", "task_rows", "opening_q", "mimic_joints", "warnings")
DICTS = ("frame_parents", "locked_joints", "groups", "named_poses", "collision")


def describe(robot_id: str, robot: Robot, builtin: str | None = None) -> dict[str, Any]:
    """The summary of ``robot`` stored as ``robot_id``: plain JSON values (the schema is the API's ``RobotSummary``)."""
    poses = named_poses(robot_id) or tuple(robot.named_poses.items())  # a built-in's shipped SRDF, or the robot's own
    shown = presentation(robot, poses)
    return {
        "id": robot_id,
        "name": robot.name,
        "source": robot.source,
        "dof": robot.dof,
        "tip_frame": robot.tip_frame,
        "joints": [
            {"name": j.name, "type": j.type, "lower": j.lower, "upper": j.upper, "axis": list(j.axis), "velocity": j.velocity, "effort": j.effort}
            for j in robot.joints
        ],
        "frames": robot.frames,
        "frame_parents": robot.frame_parents,
        "builtin": builtin if builtin is not None else (robot_id if robot_id in catalog() else None),
        "has_inertia": robot.has_inertia,
        "has_meshes": bool(mesh_files(robot_id)) or (isinstance(robot.package, PackageFiles) and robot.package.has_visual),
        "task_space": shown.task_space,
        "task_rows": shown.task_rows,
        "opening_q": shown.opening.q,
        "opening_source": shown.opening.source,
        "mimic_joints": [{"name": m.name, "leader": m.leader, "multiplier": m.multiplier, "offset": m.offset} for m in robot.mimic_joints],
        "locked_joints": robot.locked_joints,
        "groups": robot.groups,
        "named_poses": dict(poses),
        "warnings": list(robot.warnings),
        "collision": collision.summary(robot),
    }


def with_summary(record: dict[str, Any], robot: Robot) -> dict[str, Any]:
    """``record`` with the summary of its ``robot`` stored beside the source."""
    return {**record, "summary": {"made_by": MADE_BY, "robot": describe(record["id"], robot)}}


def stored(record: dict[str, Any]) -> dict[str, Any] | None:
    """The summary stored in ``record`` if this version made it and it has the summary's shape; else None."""
    kept = record.get("summary")
    if not isinstance(kept, dict) or kept.get("made_by") != MADE_BY:
        return None
    value = kept.get("robot")
    if not isinstance(value, dict) or value.keys() != KEYS or value["id"] != record["id"]:
        return None
    if not all(isinstance(value[k], list) for k in LISTS) or not all(isinstance(value[k], dict) for k in DICTS):
        return None
    return value
