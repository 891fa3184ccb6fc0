"""Built-in robots: the DH tables in ``robots/`` and the arm URDFs example-robot-data ships.

example-robot-data's PyPI wheel carries data only; its URDFs live under the
installed distribution's ``cmeel.prefix/share/example-robot-data/robots``,
located through ``importlib.metadata`` (never a machine path).
"""

from __future__ import annotations

import importlib.metadata
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ..config import get_settings

SOURCE_ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"  # a source checkout or editable install
ERD_SUBDIR = "cmeel.prefix/share/example-robot-data/robots"


@dataclass(frozen=True)
class CatalogEntry:
    """A robot loadable by name: where its source is and which frame is its tool flange."""

    name: str
    source: str  # "dh" | "urdf"
    description: str
    path: Path
    tip_frame: str | None = None


# name, path under example-robot-data's robots/, tool flange frame, description
_URDF_ARMS = [
    ("ur3", "ur_description/urdf/ur3_robot.urdf", "tool0", "Universal Robots UR3, 6-axis arm"),
    ("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0", "Universal Robots UR5, 6-axis arm"),
    ("ur10", "ur_description/urdf/ur10_robot.urdf", "tool0", "Universal Robots UR10, 6-axis arm"),
    ("ur5_gripper", "ur_description/urdf/ur5_gripper.urdf", "tool0", "UR5 with a gripper"),
    ("panda", "panda_description/urdf/panda.urdf", "panda_link8", "Franka Emika Panda, 7-axis arm with a mimic-joint gripper"),
    ("z1", "z1_description/urdf/z1.urdf", "link06", "Unitree Z1, 6-axis arm with gripper"),
    ("xarm7", "xarm_description/urdf/xarm7.urdf", "link_eef", "UFactory xArm 7, 7-axis arm"),
    ("so100", "so_arm_description/urdf/so100.urdf", "gripper", "SO-100 low-cost 5-axis arm with jaw"),
    ("so101", "so_arm_description/urdf/so101.urdf", "gripper_frame_link", "SO-101 low-cost 5-axis arm with jaw"),
    ("kinova", "kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", "Kinova Jaco j2s6s200, continuous joints"),
    ("baxter", "baxter_description/urdf/baxter.urdf", "right_gripper", "Rethink Baxter, two 7-axis arms (tree)"),
    (
        "pr2",
        "pr2_description/urdf/pr2.urdf",
        "r_gripper_tool_frame",
        "Willow Garage PR2 upper body, fixed base (tree, mimic joints)",
    ),
    ("double_pendulum", "double_pendulum_description/urdf/double_pendulum.urdf", "link2", "planar double pendulum"),
    (
        "double_pendulum_continuous",
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
        "link2",
        "double pendulum with continuous joints",
    ),
    ("finger_edu", "finger_edu_description/robots/finger_edu.urdf", "finger_tip_link", "TriFinger educational finger, 3 axes"),
    ("asr_twodof", "asr_twodof_description/urdf/TwoDofs.urdf", "Tip", "two-axis planar arm"),
]


def dh_robots_dir() -> Path | None:
    """The folder of built-in DH tables: ``KINSERVE_ROBOTS_DIR``, the checkout's ``robots/``, or the
    copy a wheel installs under ``<prefix>/share/kinserve/robots``."""
    override = get_settings().robots_dir
    if override is not None:
        return override
    if SOURCE_ROBOTS_DIR.is_dir():
        return SOURCE_ROBOTS_DIR
    try:
        dist = importlib.metadata.distribution("kinserve")
    except importlib.metadata.PackageNotFoundError:
        return None
    for file in dist.files or []:
        if file.name.endswith(".json") and "share/kinserve/robots" in file.as_posix():
            return Path(str(dist.locate_file(file))).resolve().parent
    return None


def example_robot_data_dir() -> Path | None:
    """The installed example-robot-data robots folder, or None when the package is absent."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    path = Path(str(dist.locate_file(ERD_SUBDIR)))
    return path if path.is_dir() else None


@lru_cache(maxsize=1)
def catalog() -> dict[str, CatalogEntry]:
    """All built-in robots by name: DH files first, then the URDF arms that are installed."""
    entries: dict[str, CatalogEntry] = {}
    folder = dh_robots_dir()
    for path in sorted(folder.glob("*.json")) if folder else []:
        table = json.loads(path.read_text())
        entries[path.stem] = CatalogEntry(path.stem, "dh", table.get("description", ""), path, "tool")
    erd = example_robot_data_dir()
    if erd is not None:
        for name, rel, tip, description in _URDF_ARMS:
            if (erd / rel).is_file():
                entries[name] = CatalogEntry(name, "urdf", description, erd / rel, tip)
    return entries
