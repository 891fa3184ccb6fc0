"""The catalog of example-robot-data's URDFs: a checked-in manifest, and the function that generates it.

The manifest (``example_robot_data.json`` beside this module) lists every URDF
file the installed example-robot-data ships: each one that builds as a built-in
robot, with its catalog name, file, degrees of freedom, tip frame and
description, and each one that does not, with the status and reason
``POST /robots`` answers for it. Serving the catalog then reads one JSON file
instead of building ~60 Pinocchio models. ``python scripts/erd_manifest.py``
rewrites it; ``tests/registry/test_erd_manifest.py`` regenerates it in memory
and asserts it equals the checked-in file, so it cannot drift from the package.

Names: the 16 curated arms keep their names, tip frames and descriptions
(:data:`CURATED`). Every other file is named by its stem, lowercased, each run
of characters other than ``a-z0-9`` made one ``_`` (``anymal-kinova`` →
``anymal_kinova``, ``alexander_v1.lowerBodyOnly`` →
``alexander_v1_lowerbodyonly``); a stem that two loadable files share, or that
a curated or DH robot's name already holds, is prefixed with its package folder
minus ``_description``/``_data`` (``anymal_b_simple_description/robots/anymal.urdf``
→ ``anymal_b_simple``: the folder alone when it already starts with the stem).
Their tip frame is the default (the deepest frame) unless :data:`TIPS` names a
flange or tool frame the file has.
"""

from __future__ import annotations

import importlib.metadata
import json
import re
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..errors import KinserveError
from .urdf import UrdfLimits, build_urdf_robot

MANIFEST = Path(__file__).with_name("example_robot_data.json")
GENERATOR = "python scripts/erd_manifest.py"
# Built-in URDFs are the package's own files: bigger documents and trees than an upload may be, the same DoF limit.
BUILTIN_LIMITS = UrdfLimits(max_bytes=10_000_000, max_links=10_000, max_joints=10_000)

# name, path under example-robot-data's robots/, tool flange frame, description (clients use these: keep them)
CURATED = [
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

# Built-in variants: (name, the curated arm it is a variant of, the SRDF group kept free, tip frame, description).
# Every joint outside the group is locked at its value in the SRDF's `default` state (app/registry/urdf.py).
VARIANTS = [
    ("panda_arm", "panda", "arm", "panda_link8", "Franka Emika Panda arm, 7 axes, the fingers locked at the SRDF's default (1 mm)"),
]

# What each other file is (its description, with ", from example-robot-data"; every loadable file has one, and
# the drift test fails on a new one until it is described here). Legged robots and mobile
# bases are fixed-base here (the service has no floating joint): their trunk, pelvis or base is the root link.
WHAT = {
    "a1_description/urdf/a1.urdf": "Unitree A1 quadruped, trunk fixed",
    "alex_description/urdf/alex_nub_hands.urdf": "Alex humanoid upper body with nub hands",
    "alex_description/urdf/alex_psyonic_hands.urdf": "Alex humanoid upper body with Psyonic hands",
    "alex_description/urdf/alex_sake_hands.urdf": "Alex humanoid upper body with SAKE grippers",
    "alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf": "Alexander humanoid, lower body only, pelvis fixed",
    "allegro_hand_description/urdf/allegro_left_hand.urdf": "Wonik Allegro left hand, four fingers",
    "allegro_hand_description/urdf/allegro_right_hand.urdf": "Wonik Allegro right hand, four fingers",
    "anymal_b_simple_description/robots/anymal-kinova.urdf": "ANYbotics ANYmal B quadruped with a Kinova arm, trunk fixed",
    "anymal_b_simple_description/robots/anymal.urdf": "ANYbotics ANYmal B quadruped, trunk fixed",
    "anymal_c_simple_description/urdf/anymal.urdf": "ANYbotics ANYmal C quadruped, trunk fixed",
    "b1_description/urdf/b1-z1.urdf": "Unitree B1 quadruped with a Z1 arm, trunk fixed",
    "b1_description/urdf/b1.urdf": "Unitree B1 quadruped, trunk fixed",
    "bolt_description/robots/bolt.urdf": "ODRI Bolt biped, trunk fixed",
    "borinot_description/urdf/borinot_flying_arm_2.urdf": "Borinot aerial robot's 2-joint arm, body fixed",
    "centauro_description/urdf/centauro.urdf": "IIT Centauro quadruped-humanoid",
    "double_pendulum_description/urdf/double_pendulum_simple.urdf": "double pendulum, simple model",
    "g1_description/urdf/g1_29dof_rev_1_0.urdf": "Unitree G1 humanoid, 29 joints, pelvis fixed",
    "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf": "Unitree G1 humanoid with three-finger hands, pelvis fixed",
    "go1_description/urdf/go1.urdf": "Unitree Go1 quadruped, trunk fixed",
    "go2_description/urdf/go2.urdf": "Unitree Go2 quadruped, trunk fixed",
    "hector_description/robots/quadrotor_base.urdf": "Hector quadrotor body",
    "hextilt_description/urdf/hextilt_flying_arm_5.urdf": "Hextilt aerial robot's 5-joint arm, body fixed",
    "human_description/robots/human.urdf": "human body model (ISB joint conventions), pelvis fixed",
    "hyq_description/robots/hyq_no_sensors.urdf": "IIT HyQ hydraulic quadruped, trunk fixed",
    "icub_description/robots/icub.urdf": "IIT iCub humanoid, root link fixed",
    "icub_description/robots/icub_reduced.urdf": "IIT iCub humanoid, reduced model, root link fixed",
    "iris_description/robots/iris.urdf": "3DR Iris quadrotor, four continuous rotor joints",
    "iris_description/robots/iris_simple.urdf": "3DR Iris quadrotor, simple model",
    "laikago_description/urdf/laikago.urdf": "Unitree Laikago quadruped, trunk fixed",
    "panda_description/urdf/panda_collision.urdf": "Franka Emika Panda with collision geometry, fingers as two joints",
    "quadruped_description/urdf/quadruped.urdf": "generic quadruped",
    "romeo_description/urdf/romeo.urdf": "Aldebaran Romeo humanoid",
    "romeo_description/urdf/romeo_laas_small.urdf": "Aldebaran Romeo humanoid, LAAS small model, root link fixed",
    "romeo_description/urdf/romeo_small.urdf": "Aldebaran Romeo humanoid, small model, root link fixed",
    "simple_humanoid_description/urdf/simple_humanoid.urdf": "simple humanoid, waist fixed",
    "simple_humanoid_description/urdf/simple_humanoid_classical.urdf": "simple humanoid, classical variant, waist fixed",
    "solo_description/robots/solo.urdf": "ODRI Solo 8 quadruped, trunk fixed",
    "solo_description/robots/solo12.urdf": "ODRI Solo 12 quadruped, trunk fixed",
    "talos_data/robots/talos_full_v2.urdf": "PAL Robotics TALOS humanoid, full model",
    "talos_data/robots/talos_full_v2_box.urdf": "PAL Robotics TALOS humanoid, full model, box collisions",
    "talos_data/robots/talos_left_arm.urdf": "PAL Robotics TALOS left arm with gripper",
    "talos_data/robots/talos_reduced.urdf": "PAL Robotics TALOS humanoid, reduced model, base fixed",
    "talos_data/robots/talos_reduced_box.urdf": "PAL Robotics TALOS humanoid, reduced model, box collisions, base fixed",
    "talos_data/robots/talos_reduced_corrected.urdf": "PAL Robotics TALOS humanoid, reduced model, corrected variant, base fixed",
    "tiago_description/robots/tiago.urdf": "PAL Robotics TIAGo mobile manipulator with a hand, base fixed",
    "tiago_description/robots/tiago_dual.urdf": "PAL Robotics TIAGo dual-arm mobile manipulator",
    "tiago_description/robots/tiago_no_hand.urdf": "PAL Robotics TIAGo mobile manipulator without a hand, base fixed",
    "tiago_pro_description/robots/tiago_pro.urdf": "PAL Robotics TIAGo Pro dual-arm mobile manipulator, base fixed",
    "ur_description/urdf/ur10_joint_limited_robot.urdf": "Universal Robots UR10, joint-limited variant",
    "ur_description/urdf/ur3.urdf": "Universal Robots UR3 (a stub file)",
    "ur_description/urdf/ur3_gripper.urdf": "Universal Robots UR3 with a gripper",
    "ur_description/urdf/ur3_joint_limited_robot.urdf": "Universal Robots UR3, joint-limited variant",
    "ur_description/urdf/ur5_joint_limited_robot.urdf": "Universal Robots UR5, joint-limited variant",
}

# Flange or tool frames, where a file has a clear one (else the deepest frame: a foot, a fingertip, a rotor).
TIPS = {
    "anymal_b_simple_description/robots/anymal-kinova.urdf": "j2s6s200_end_effector",  # as the curated kinova
    "b1_description/urdf/b1-z1.urdf": "link06",  # as the curated z1
    "panda_description/urdf/panda_collision.urdf": "panda_link8",  # as the curated panda
    "talos_data/robots/talos_left_arm.urdf": "wrist_left_ft_tool_link",
    "talos_data/robots/talos_reduced.urdf": "wrist_right_ft_tool_link",
    "talos_data/robots/talos_reduced_box.urdf": "wrist_right_ft_tool_link",
    "talos_data/robots/talos_reduced_corrected.urdf": "wrist_right_ft_tool_link",
    "tiago_description/robots/tiago.urdf": "wrist_ft_tool_link",  # as tiago_no_hand's deepest frame
    "tiago_pro_description/robots/tiago_pro.urdf": "arm_right_tool_link",
}


def srdf_path(urdf: Path) -> Path | None:
    """The SRDF beside a built-in URDF (``<description>/srdf/<urdf stem>.srdf``), if it ships one."""
    folder = urdf.parent.parent / "srdf"
    for stem in (urdf.stem, urdf.stem.removesuffix("_robot")):
        if (folder / f"{stem}.srdf").is_file():
            return folder / f"{stem}.srdf"
    return None


def slug(text: str) -> str:
    """Lowercase, each run of characters other than a-z and 0-9 one ``_``, none at the ends."""
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def package_name(rel: str) -> str:
    """The package folder of a file under ``robots/``, minus ``_description`` or ``_data``."""
    folder = rel.split("/", 1)[0]
    return slug(re.sub(r"_(description|data)$", "", folder))


def catalog_names(files: list[str], taken: set[str]) -> dict[str, str]:
    """file → catalog name by the module's rule: the stem's slug, made unique with the package folder when two
    of ``files`` share it or ``taken`` (curated and DH names) holds it."""
    stems = {rel: slug(Path(rel).stem) for rel in files}
    shared = {s for s in stems.values() if list(stems.values()).count(s) > 1 or s in taken}
    names = {}
    for rel, stem in stems.items():
        if stem in shared:
            package = package_name(rel)
            stem = package if package == stem or package.startswith(stem + "_") else f"{package}_{stem}"
        names[rel] = stem
    if len(set(names.values())) != len(names) or set(names.values()) & taken:
        raise ValueError(f"the naming rule gives clashing names: {sorted(names.values())}")
    return names


def installed_version() -> str | None:
    try:
        return importlib.metadata.version("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None


def generate(robots: Path, taken: set[str]) -> dict[str, Any]:
    """The manifest of every URDF under ``robots`` (example-robot-data's robots folder): each one built as a
    built-in (:data:`BUILTIN_LIMITS`) for its DoF and tip frame, or refused with the status and reason it
    raises; ``taken`` holds the DH robots' names, which no URDF name may clash with."""
    files = sorted(p.relative_to(robots).as_posix() for p in robots.rglob("*.urdf"))
    curated = {rel: (name, tip, description) for name, rel, tip, description in CURATED}
    built: dict[str, Any] = {}
    refused = []
    for rel in files:
        tip = curated[rel][1] if rel in curated else TIPS.get(rel)
        try:
            robot = build_urdf_robot((robots / rel).read_bytes(), tip_frame=tip, limits=BUILTIN_LIMITS)
        except KinserveError as exc:
            what = WHAT.get(rel, Path(rel).stem)
            refused.append({"file": rel, "description": what, "status": exc.status_code, "reason": exc.message})
            continue
        built[rel] = robot
    names = catalog_names([rel for rel in built if rel not in curated], taken | {n for n, *_ in CURATED})
    entries = []
    for rel, robot in built.items():
        if rel in curated:
            name, tip, description = curated[rel]
        else:
            name, tip = names[rel], robot.tip_frame
            description = f"{WHAT[rel]}, from example-robot-data"
        entries.append({"name": name, "file": rel, "dof": robot.dof, "tip_frame": tip, "description": description, "curated": rel in curated})
    for name, base, group, tip, description in VARIANTS:
        rel = next(r for n, r, *_ in CURATED if n == base)
        srdf = srdf_path(robots / rel)
        assert srdf is not None, f"{rel} ships no SRDF"
        robot = build_urdf_robot((robots / rel).read_bytes(), tip_frame=tip, limits=BUILTIN_LIMITS, srdf=srdf.read_bytes(), group=group)
        entries.append(
            {"name": name, "file": rel, "dof": robot.dof, "tip_frame": tip, "description": description, "curated": True, "group": group}
        )
    order = {name: k for k, (name, *_) in enumerate(CURATED)}
    entries.sort(key=lambda e: (order.get(e["name"], len(order)), e["name"]))
    return {
        "example_robot_data": installed_version(),
        "generated_by": GENERATOR,
        "robots": entries,
        "refused": refused,
    }


@lru_cache(maxsize=1)
def manifest() -> dict[str, Any]:
    """The checked-in manifest."""
    data: dict[str, Any] = json.loads(MANIFEST.read_text())
    return data


def write(data: dict[str, Any], path: Path = MANIFEST) -> None:
    path.write_text(dumps(data))


def dumps(data: dict[str, Any]) -> str:
    """The manifest's text: two-space JSON, one key order, a final newline (what the drift test compares)."""
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"
