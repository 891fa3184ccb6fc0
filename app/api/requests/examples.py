"""Named request examples of the OpenAPI document: each works unchanged in Swagger UI's "Try it out".

Compute examples are for the built-in UR5 (6 joints, tip frame ``tool0``, inertial data from its URDF), the
robot the ``robot_id`` path parameter's example names; ``tests/api/test_openapi.py`` sends every one of them
and expects 2xx. The first example of each operation is the one "Try it out" starts with.
"""

from __future__ import annotations

from typing import Any

ROBOT = "ur5"  # the example robot: a built-in, addressable without loading it
Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]  # rad, away from the UR5's singularities (σmin ≈ 0.13)
QS = [Q, [0.0, -1.2, 1.4, -0.3, 1.2, 0.5], [0.5, -0.8, 0.6, 0.0, -0.9, 1.0]]
Q_BY_NAME = {
    "shoulder_pan_joint": 0.1,
    "shoulder_lift_joint": -1.0,
    "elbow_joint": 1.0,
    "wrist_1_joint": 0.2,
    "wrist_2_joint": 0.3,
    "wrist_3_joint": 0.0,
}
QDOT = [0.1, 0.0, 0.0, 0.0, 0.0, 0.2]  # rad/s
POSE = {"translation": [0.1, 0.2, 0.3], "rpy": [0.0, 0.0, 1.5708]}  # ᴬT_B: B 10/20/30 cm off, turned 90° about z

Examples = dict[str, dict[str, Any]]


def examples(*items: tuple[str, str, Any]) -> Examples:
    """OpenAPI ``examples`` (a map of named examples) from (name, summary, value) triples."""
    return {name: {"summary": summary, "value": value} for name, summary, value in items}


ROBOT_ID = examples((ROBOT, "UR5, a built-in robot (6 joints)", ROBOT))
ROBOT_ID_DOC = "a loaded robot's id (from POST /robots) or a built-in robot's name (GET /robots/catalog)"
LIST_LIMIT = examples(("default", "100 summaries a page", 100), ("few", "a page of 10", 10))
LIST_CURSOR = examples(("next", "the page after robot dh-0123456789abcdef", "dh-0123456789abcdef"))
LIST_VIEW = examples(("full", "whole summaries", "full"), ("compact", "counts instead of joint and frame lists", "compact"))

COMPUTE: dict[str, Examples] = {
    "fk": examples(
        ("single", "Pose of the tip frame (tool0) at one q", {"q": Q}),
        ("batch", "Two frames for a batch of three configurations", {"qs": QS, "frames": ["tool0", "wrist_1_link"]}),
        ("all_frames", "Every frame of the robot", {"q": Q, "frames": "all"}),
        ("by_name", "q as {joint name: value}", {"q": Q_BY_NAME}),
    ),
    "jacobian": examples(
        ("world", "Geometric Jacobian in world axes (Corke's jacob0)", {"q": Q}),
        ("batch", "A batch of three configurations, without poses", {"qs": QS, "include_pose": False}),
        (
            "local_point",
            "In the tool frame's axes (jacobe), of a point 10 cm along its z axis",
            {"q": Q, "reference": "local", "point": [0, 0, 0.1]},
        ),
        ("spatial", "Spatial Jacobian (Featherstone, Murray)", {"q": Q, "reference": "spatial"}),
        ("expressed_in", "World result re-expressed in the axes of base_link", {"q": Q, "expressed_in": "base_link"}),
        ("analytical", "Analytical Jacobian: rows 4–6 are roll/pitch/yaw rates", {"q": Q, "kind": "analytical", "orientation": "rpy"}),
        ("time_derivative", "With joint rates: also dJ/dt", {"q": Q, "qdot": QDOT}),
    ),
    "velocity": examples(
        ("single", "Tip twist V = J·q̇ in world axes", {"q": Q, "qdot": QDOT}),
        ("batch", "The same joint rates at three configurations", {"qs": QS, "qdot": QDOT}),
        ("local_point", "Twist of a tool point, in the tool frame's axes", {"q": Q, "qdot": QDOT, "reference": "local", "point": [0, 0, 0.1]}),
    ),
    "inverse_velocity": examples(
        ("pinv", "Joint rates for 10 cm/s along world z (pseudo-inverse)", {"q": Q, "twist": [0, 0, 0.1, 0, 0, 0]}),
        (
            "dls",
            "Damped least squares, λ = 0.05",
            {"q": Q, "twist": [0, 0, 0.1, 0, 0, 0], "method": "dls", "damping": 0.05},
        ),
        (
            "position_only",
            "Only the linear velocity; a null-space rate for the free directions",
            {"q": Q, "twist": [0.05, 0, 0, 0, 0, 0], "axes": [True, True, True, False, False, False], "qdot_null": [0, 0, 0, 0.1, 0, 0]},
        ),
        ("batch", "One twist at three configurations", {"qs": QS, "twist": [0, 0, 0.1, 0, 0, 0]}),
    ),
    "torques": examples(
        ("wrench", "τ = Jᵀ·F for 20 N pushed along world y", {"q": Q, "wrench": [0, 20, 0, 0, 0, 0]}),
        ("gravity", "The same plus the torques holding the links' weight", {"q": Q, "wrench": [0, 20, 0, 0, 0, 0], "gravity": True}),
        (
            "joint_wrenches",
            "A wrench in the tool frame's axes, and what each joint transmits",
            {"q": Q, "wrench": [0, 0, 10, 0, 0, 1], "reference": "local", "joint_wrenches": True},
        ),
        ("batch", "One wrench at three configurations", {"qs": QS, "wrench": [0, 0, -10, 0, 0, 0]}),
    ),
    "conditioning": examples(
        ("single", "Singular values, manipulability, ellipsoid of the 6×6 Jacobian", {"q": Q}),
        ("translation", "Only the translational rows (position manipulability)", {"q": Q, "rows": "translation"}),
        ("wrist_singularity", "At a wrist singularity (wrist_2 = 0): is_singular", {"q": [0.1, -1.0, 1.0, 0.2, 0.0, 0.0]}),
        ("batch", "A batch without the gradient", {"qs": QS, "gradient": False}),
    ),
    "robot_transform_twist": examples(
        (
            "rigid",
            "A twist of tool0 seen at base_link's origin, in its axes",
            {"q": Q, "from_frame": "tool0", "to_frame": "base_link", "twist": [0, 0, 0.1, 0, 0, 0.5]},
        ),
        (
            "batch",
            "Only re-expressed (rotate), at three configurations",
            {"qs": QS, "from_frame": "tool0", "to_frame": "base_link", "twist": [0, 0, 0.1, 0, 0, 0.5], "mode": "rotate"},
        ),
    ),
    "robot_transform_wrench": examples(
        (
            "rigid",
            "A 10 N push along tool0's z, as a wrench at base_link's origin",
            {"q": Q, "from_frame": "tool0", "to_frame": "base_link", "wrench": [0, 0, 10, 0, 0, 0]},
        ),
        (
            "batch",
            "The same at three configurations",
            {"qs": QS, "from_frame": "tool0", "to_frame": "base_link", "wrench": [0, 0, 10, 0, 0, 0]},
        ),
    ),
    "inverse_dynamics": examples(
        ("at_rest", "The torques that hold the arm still against gravity", {"q": Q}),
        ("moving", "τ for a motion: joint rates and accelerations", {"q": Q, "qdot": QDOT, "qddot": [0, 1.0, 0, 0, 0, 0]}),
        ("payload", "Holding a 2 kg payload 5 cm along tool0's z axis", {"q": Q, "payload": {"mass": 2.0, "com": [0, 0, 0.05]}}),
        ("batch", "At rest, a batch of three configurations", {"qs": QS}),
    ),
    "mass_matrix": examples(
        ("single", "M(q), the joint-space inertia matrix", {"q": Q}),
        ("payload", "With a 2 kg point payload at the tool flange", {"q": Q, "payload": {"mass": 2.0}}),
        ("batch", "M at three configurations", {"qs": QS}),
    ),
    "dynamics_terms": examples(
        ("single", "M, C, g and C·q̇ + g at (q, q̇)", {"q": Q, "qdot": QDOT}),
        ("moon", "Gravity torques on the Moon (1.62 m/s², world −z)", {"q": Q, "gravity_vector": [0, 0, -1.62]}),
        ("batch", "The same joint rates at three configurations", {"qs": QS, "qdot": QDOT}),
    ),
    "forward_dynamics": examples(
        ("zero_torque", "Free fall: q̈ with no joint torque", {"q": Q, "tau": [0, 0, 0, 0, 0, 0]}),
        ("batch", "The same torques at three configurations", {"qs": QS, "tau": [0, -30, -10, 0, 0, 0]}),
    ),
}

TRANSFORM_TWIST = examples(
    ("rigid", "The adjoint: ᴬV = [[R, p×R], [0, R]]·ᴮV", {"pose": POSE, "twist": [0.1, 0, 0, 0, 0, 1]}),
    ("rotate", "Only change the axes: diag(R, R)", {"pose": POSE, "twist": [0.1, 0, 0, 0, 0, 1], "mode": "rotate"}),
    (
        "matrix",
        "The pose as a 4×4 matrix",
        {"pose": {"matrix": [[0, -1, 0, 0.1], [1, 0, 0, 0.2], [0, 0, 1, 0.3], [0, 0, 0, 1]]}, "twist": [0.1, 0, 0, 0, 0, 1]},
    ),
)
TRANSFORM_WRENCH = examples(
    ("rigid", "The dual map: ᴬF = [[R, 0], [p×R, R]]·ᴮF", {"pose": POSE, "wrench": [0, 0, 10, 0, 0, 0]}),
    (
        "quaternion",
        "The pose as translation and quaternion [x, y, z, w]",
        {"pose": {"translation": [0, 0, 0.5], "quaternion": [0, 0, 0.7071068, 0.7071068]}, "wrench": [0, 0, 10, 0, 0, 0]},
    ),
)

ONE_LINK_URDF = (
    '<robot name="pendulum"><link name="base"/><link name="arm"><inertial><mass value="1"/>'
    '<origin xyz="0 0 -0.25"/><inertia ixx="0.005" iyy="0.005" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    '<link name="tip"/><joint name="swing" type="revolute"><parent link="base"/><child link="arm"/>'
    '<axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="3"/></joint>'
    '<joint name="tip_joint" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="0 0 -0.5"/></joint></robot>'
)
LOAD_ROBOT = examples(
    ("builtin", "A built-in robot by its catalog name", {"builtin": "puma560"}),
    (
        "dh",
        "A DH table (Craig's modified convention): a planar RR arm with a 0.3 m tool",
        {
            "dh": {
                "name": "rr",
                "convention": "modified",
                "links": [{"type": "revolute", "a": 0, "alpha": 0}, {"type": "revolute", "a": 0.5, "alpha": 0}],
                "tool": {"translation": [0.3, 0, 0]},
            }
        },
    ),
    ("urdf", "A URDF document: a 0.5 m pendulum", {"urdf": ONE_LINK_URDF, "tip_frame": "tip"}),
)

# POST /robots/{id}/ik (its batch axis is `targets`, not `qs`). IK_TARGET: the UR5's tool0 at Q (rounded).
IK_TARGET = {"translation": [0.605, 0.2494, 0.3492], "rpy": [1.6306, -0.191, 2.9359]}
IK: Examples = examples(
    ("pose", "Joint values putting tool0 at a pose (default seed: the middle of the limits)", {"target": IK_TARGET}),
    (
        "batch",
        "Two targets at once, tolerance 1e-5 m / 1e-5 rad, each seeded with a configuration",
        {
            "targets": [IK_TARGET, {"translation": [0.45, -0.15, 0.35], "rpy": [3.1416, 0, 0]}],
            "seed": [Q, Q],
            "tolerance": {"position": 1e-5, "orientation": 1e-5},
        },
    ),
    (
        "position_only",
        "Position only (orientation free), a tool point 10 cm along tool0's z",
        {"target": {"translation": [0.4, 0.2, 0.3]}, "axes": [True, True, True, False, False, False], "point": [0, 0, 0.1]},
    ),
    (
        "path",
        "A Cartesian path: each target seeded with the previous answer",
        {
            "targets": [{"translation": [0.4, y, 0.3], "rpy": [3.1416, 0, 0]} for y in (-0.1, 0.0, 0.1)],
            "seed_from_previous": True,
        },
    ),
)
