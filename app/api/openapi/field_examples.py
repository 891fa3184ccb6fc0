"""An example value for every field of the OpenAPI document (shared/API.md: "describe every field … with units,
shapes and an example"), added by :func:`add_field_examples` to each property that declares none.

Values are those of the built-in UR5 at q = [0.1, −1.0, 1.0, 0.2, 0.3, 0.0] rad (rounded), the robot of the
named request examples (:mod:`app.api.requests.examples`). A field is looked up as ``"Schema.field"`` first, then by its
name; a batch answer's per-configuration field (``XBatch``) shows a list of one single example.
``tests/api/test_contract_audit.py`` checks that every property has one and that it fits the property's schema.
"""

from __future__ import annotations

import copy
from typing import Any

from ..requests.examples import POSE, QDOT, QS, Q

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
ROWS = ["vx", "vy", "vz", "wx", "wy", "wz"]
POSE_OUT = {  # /fk of tool0 at Q
    "matrix": [[-0.961119, 0.197677, 0.192808, 0.605033], [0.20057, 0.019834, 0.979478, 0.249423], [0.189796, 0.980067, -0.058711, 0.349189], [0.0, 0.0, 0.0, 1.0]],
    "translation": [0.605033, 0.249423, 0.349189],
    "rotation": [[-0.961119, 0.197677, 0.192808], [0.20057, 0.019834, 0.979478], [0.189796, 0.980067, -0.058711]],
    "quaternion": [0.139426, 0.714084, 0.686035, 0.001054],
    "rpy": [1.63063, -0.190954, 2.935861],
}
IDENTITY_POSE = {
    "matrix": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
    "translation": [0.0, 0.0, 0.0],
    "rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    "quaternion": [0.0, 0.0, 0.0, 1.0],
    "rpy": [0.0, 0.0, 0.0],
}
UR5_SHOULDER_MESH = {
    "uri": "package://example-robot-data/robots/ur_description/meshes/ur5/collision/shoulder.stl",
    "url": "/robots/ur5/meshes/example-robot-data/robots/ur_description/meshes/ur5/collision/shoulder.stl",
    "scale": [1.0, 1.0, 1.0],
}
HULL = {  # a tetrahedron's: a real hull has hundreds of vertices
    "vertices": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]],
    "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
}
JACOBIAN = [  # ⁰J of tool0 at Q
    [-0.2494, 0.2587, -0.0971, -0.0971, 0.0791, 0.0],
    [0.605, 0.026, -0.0097, -0.0097, -0.0165, 0.0],
    [0.0, -0.6269, -0.3973, -0.005, -0.0156, 0.0],
    [0.0, -0.0998, -0.0998, -0.0998, -0.1977, 0.1928],
    [0.0, 0.995, 0.995, 0.995, -0.0198, 0.9795],
    [1.0, 0.0, 0.0, 0.0, -0.9801, -0.0587],
]
JACOBIAN_DOT = [  # at Q moving with QDOT
    [-0.0605, -0.0026, 0.001, 0.001, 0.0017, 0.0],
    [-0.0249, 0.0259, -0.0097, -0.0097, 0.0079, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, -0.0995, -0.0995, -0.0995, 0.002, -0.0979],
    [0.0, -0.01, -0.01, -0.01, -0.0198, 0.0193],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
]
SIGMA = [2.0551, 1.5002, 0.5731, 0.4409, 0.2405, 0.1334]
MASS_MATRIX = [
    [2.496, -0.342, 0.002, 0.002, -0.248, -0.001],
    [-0.342, 3.324, 1.194, 0.233, 0.0, 0.016],
    [0.002, 1.194, 0.834, 0.24, 0.0, 0.016],
    [0.002, 0.233, 0.24, 0.241, 0.0, 0.016],
    [-0.248, 0.0, 0.0, 0.0, 0.253, 0.0],
    [-0.001, 0.016, 0.016, 0.016, 0.0, 0.017],
]
CORIOLIS = [  # at Q, QDOT
    [-0.001, 0.13, -0.007, -0.007, 0.0, 0.0],
    [-0.131, 0.0, 0.0, 0.0, -0.003, 0.0],
    [0.006, 0.0, 0.0, 0.0, -0.003, 0.0],
    [0.006, 0.0, 0.0, 0.0, -0.003, 0.0],
    [0.001, 0.004, 0.004, 0.004, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
]
GRAVITY_TORQUES = [0.0, -39.145, -15.649, 0.035, 0.0, 0.0]
TWIST_MATRIX = [  # /transforms/twist of POSE, rigid
    [0.0, -1.0, 0.0, -0.3, 0.0, 0.2],
    [1.0, 0.0, 0.0, 0.0, -0.3, -0.1],
    [0.0, 0.0, 1.0, 0.1, 0.2, 0.0],
    [0.0, 0.0, 0.0, 0.0, -1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
]
PAYLOAD = {"mass": 2.0, "com": [0.0, 0.0, 0.05], "inertia": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.02]], "frame": "tool0"}
DH_LINK = {"type": "revolute", "a": 0.4318, "alpha": 0.0, "d": 0.0, "theta": 0.0, "offset": 0.0, "qlim": [-0.7854, 3.927]}
URDF = '<robot name="one"><link name="base"/><link name="arm"/><joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>'

ELLIPSOID = {  # /conditioning at Q: the 6×6 Jacobian's singular values and left singular vectors (columns)
    "radii": SIGMA,
    "axes": [
        [-0.0253, 0.0025, 0.27, 0.0328, -0.9616, 0.025],
        [0.1668, -0.3193, -0.0034, -0.0797, -0.033, -0.9289],
        [-0.3482, -0.1062, 0.8524, 0.2679, 0.2557, -0.0612],
        [0.3479, -0.7783, -0.0658, 0.4272, -0.0074, 0.2939],
        [0.5612, 0.5299, 0.084, 0.6149, 0.0276, -0.1354],
        [0.6437, -0.016, 0.4349, -0.6002, 0.089, 0.1678],
    ],
}
TRANSLATION_ELLIPSOID = {  # /conditioning at Q with rows "translation"
    "radii": [0.7689, 0.6535, 0.2331],
    "axes": [[-0.3166, 0.1524, 0.9362], [-0.3518, 0.8978, -0.2651], [-0.8809, -0.4133, -0.2306]],
}
TOOL_TO_BASE = [  # /robots/ur5/transforms/twist at Q, tool0 → base_link, rigid
    [-0.9611, 0.1977, 0.1928, -0.0227, 0.2375, -0.3567],
    [0.2006, 0.0198, 0.9795, -0.4504, -0.5239, 0.1028],
    [0.1898, 0.9801, -0.0587, 0.3611, -0.0373, 0.5445],
    [0.0, 0.0, 0.0, -0.9611, 0.1977, 0.1928],
    [0.0, 0.0, 0.0, 0.2006, 0.0198, 0.9795],
    [0.0, 0.0, 0.0, 0.1898, 0.9801, -0.0587],
]

BY_NAME: dict[str, Any] = {
    # configurations, rates, torques (rad, m; per second; N·m, N)
    "q": Q,
    "qs": QS[:2],
    "qdot": QDOT,
    "qdots": [QDOT, QDOT],
    "qddot": [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
    "qddots": [[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]] * 2,
    "qdot_null": [0.0, 0.0, 0.0, 0.0, 0.0, 0.1],
    "tau": [12.1007, 0.5192, -0.1949, -0.1949, -0.3301, 0.0],
    "taus": [[0.0] * 6, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
    # frames and references
    "frame": "tool0",
    "frames": ["tool0", "wrist_1_link"],
    "from_frame": "tool0",
    "to_frame": "base_link",
    "reference": "world",
    "expressed_in": "base_link",
    "point": [0.0, 0.0, 0.1],
    "joint_names": JOINTS,
    "rows": ROWS,
    # 6-vectors [linear; angular]
    "twist": [0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
    "twists": [[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]] * 2,
    "wrench": [0.0, 20.0, 0.0, 0.0, 0.0, 0.0],
    "wrenches": [[0.0, 20.0, 0.0, 0.0, 0.0, 0.0]] * 2,
    "achieved_twist": [0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
    "joint_wrenches": [[1.9967, 19.9001, 0.0, -5.1746, 0.5192, 12.1007]] * 6,
    # poses
    "pose": POSE_OUT,
    "poses": {"tool0": POSE_OUT},
    "target": {"translation": [0.4, 0.1, 0.4], "rpy": [3.1416, 0.0, 0.0]},
    "targets": [{"translation": [0.4, 0.1, 0.4], "rpy": [3.1416, 0.0, 0.0]}, {"translation": [0.4, 0.2, 0.4], "rpy": [3.1416, 0.0, 0.0]}],
    "base": {"translation": [0.0, 0.0, 0.6718]},
    "tool": {"translation": [0.0, 0.0, 0.1]},
    "matrix": POSE_OUT["matrix"],
    "translation": POSE_OUT["translation"],
    "rotation": POSE_OUT["rotation"],
    "quaternion": POSE_OUT["quaternion"],
    "rpy": POSE_OUT["rpy"],
    # jacobian
    "jacobian": JACOBIAN,
    "jacobian_dot": JACOBIAN_DOT,
    "kind": "geometric",
    "orientation": "rpy",
    # collisions
    "collision": {"geometries": 8, "pairs": 17, "pairs_from": "srdf"},
    "obstacles": [{"shape": "box", "size": [1.0, 1.0, 0.02], "pose": {"translation": [0.5, 0.0, -0.011]}, "name": "table"}],
    "ignore_pairs": [["base_link", "table"]],
    "margin": 0.01,

    "angles": [1.6306, -0.191, 2.9359],
    "angle_rows": ["roll_dot", "pitch_dot", "yaw_dot"],
    "include_pose": True,
    # inverse velocity
    "method": "pinv",
    "damping": 0.05,
    "axes": [True, True, True, False, False, False],
    "residual": 0.0,
    # torques and conditioning
    "gravity": False,
    "gravity_vector": [0.0, 0.0, -9.81],
    "payload": PAYLOAD,
    "singular_values": SIGMA,
    "rank": 6,
    "condition_number": 15.4018,
    "inverse_condition": 0.0649,
    "manipulability": 0.025,
    "determinant": -0.025,
    "is_singular": False,
    "ellipsoid": TRANSLATION_ELLIPSOID,
    "radii": SIGMA,
    "manipulability_gradient": [0.0, 0.011, 0.0122, -0.0038, 0.0808, 0.0],
    "singular_threshold": 1e-6,
    "gradient": True,
    # dynamics
    "mass_matrix": MASS_MATRIX,
    "coriolis_matrix": CORIOLIS,
    "gravity_torques": GRAVITY_TORQUES,
    "nonlinear_effects": [0.0, -39.158, -15.649, 0.035, 0.0, 0.0],
    "mass": 2.0,
    "com": [0.0, 0.0, 0.05],
    "inertia": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.02]],
    # transforms
    "mode": "rigid",
    # inverse kinematics
    "seed": Q,
    "seed_from_previous": False,
    "max_iterations": 30,
    "restarts": 50,
    "joint_limits": True,
    "random_seed": 0,
    "success": True,
    "position_error": 4.1e-10,
    "orientation_error": 2.7e-10,
    "iterations": 6,
    "attempts": 1,
    "reason": "iteration limit: no attempt converged within max_iterations = 30 (best position error 0.012 m, orientation error 0.003 rad after 51 attempts)",
    # robots
    "builtin": "ur5",
    "urdf": URDF,
    "dh": {"name": "planar2", "convention": "standard", "links": [{"a": 1.0, "alpha": 0.0}, {"a": 1.0, "alpha": 0.0}]},
    "id": "ur5",
    "name": "ur5",
    "source": "urdf",
    "dof": 6,
    "tip_frame": "tool0",
    "description": "Universal Robots UR5, 6-axis arm",
    "joints": [{"name": "shoulder_pan_joint", "type": "revolute", "lower": -6.2832, "upper": 6.2832, "axis": [0.0, 0.0, 1.0]}],
    "frame_parents": {"world": None, "world_joint": "world", "base_link": "world_joint"},
    "has_inertia": True,
    "has_meshes": True,
    "task_space": ROWS,
    "task_rows": ROWS,
    "opening_q": [0.8, -0.8, 0.8, -0.8, 0.8, -0.8],
    "opening_source": "default",
    "axis": [0.0, 0.0, 1.0],
    "lower": -6.2832,
    "upper": 6.2832,
    "file": "ur5_robot.urdf",
    # DH rows
    "convention": "standard",
    "links": [DH_LINK],
    "type": "revolute",
    "a": 0.4318,
    "alpha": 0.0,
    "d": 0.15005,
    "theta": 0.0,
    "offset": 0.0,
    "qlim": [-0.7854, 3.927],
    "m": 17.4,
    "r": [-0.3638, 0.006, 0.2275],
    "I": [0.13, 0.524, 0.539, 0.0, 0.0, 0.0],
    # service
    "status": "ok",
    "version": "0.1.0",
    "pinocchio_version": "4.1.0",
    "robots": 3,
    "store": "ok",
    "core": "compiled",
    # errors
    "detail": "q has 5 values; robot 'ur5' has 6 joints: shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint",
    "loc": ["body", "q", 3],
    "field": "q.3",
    "msg": "Input should be a valid number",
    "input": "'x'",
}

BY_FIELD: dict[str, Any] = {  # where one name means another thing (an answer's field named like a request's)
    "InverseDynamicsAnswer.tau": [0.0, -39.1453, -15.6492, 0.0347, 0.0, 0.0],  # at rest at Q
    "InverseVelocityAnswer.qdot": [0.0, 0.0, -0.2549, 0.2549, 0.0, 0.0],  # for 10 cm/s along world z at Q
    "VelocityAnswer.twist": [-0.0249, 0.0605, 0.0, 0.0386, 0.1959, 0.0883],  # J·QDOT at Q
    "TorquesAnswer.joint_wrenches": [  # 20 N along world y at tool0, at Q
        [1.9967, 19.9001, 0.0, -5.1746, 0.5192, 12.1007],
        [1.6801, 19.9001, 1.0788, -11.0389, 0.5192, 7.6147],
        [0.0, 19.9001, 1.9967, -7.5633, -0.1949, 1.9422],
        [-1.9569, 19.9001, -0.3967, -1.9516, -0.1949, -0.1482],
        [4.0114, 19.5896, -0.3967, -1.8868, 0.3797, -0.3301],
        [4.0114, 19.5896, -0.3967, -0.0326, 0.0, -0.3301],
    ],
    "ConditioningAnswer.ellipsoid": ELLIPSOID,
    "RobotTransformAnswer.twist": [0.0193, 0.0979, -0.0059, 0.0, 0.0, 0.0],  # tool0's [0, 0, 0.1, 0, 0, 0] at base_link
    "RobotTransformAnswer.wrench": [3.9535, 0.3967, 19.6013, 4.7505, -10.4789, -0.7461],  # tool0's [0, 20, 0, 0, 0, 0]
    "RobotTransformAnswer.matrix": TOOL_TO_BASE,
    "TransformAnswer.wrench": [0.0, 0.0, -9.81, -1.962, 0.981, 0.0],  # [0, 0, −9.81, 0, 0, 0] through POSE
    "ForwardDynamicsAnswer.qddot": [1.415, 9.274, 11.341, -20.371, 1.387, -0.151],
    "IKAnswer.q": [-0.022944, -0.047559, -1.838353, 0.315116, -1.570789, -1.59374],
    "IKTolerance.position": 1e-6,
    "IKTolerance.orientation": 1e-6,
    "IKRequest.tolerance": {"position": 1e-4, "orientation": 1e-3},
    "IKRequest.point": [0.0, 0.0, 0.1],
    "ConditioningRequest.tolerance": 1e-9,
    "ConditioningRequest.rows": "translation",
    "InverseVelocityRequest.axes": [True, True, True, False, False, False],
    "IKRequest.axes": [True, True, True, False, False, False],
    "Ellipsoid.axes": TRANSLATION_ELLIPSOID["axes"],
    "Ellipsoid.radii": TRANSLATION_ELLIPSOID["radii"],
    "TwistTransformRequest.pose": POSE,
    "WrenchTransformRequest.pose": POSE,
    "TwistTransformRequest.twist": [0.1, 0.0, 0.0, 0.0, 0.0, 1.0],
    "WrenchTransformRequest.wrench": [0.0, 0.0, -9.81, 0.0, 0.0, 0.0],
    "TransformAnswer.twist": [0.2, 0.0, 0.0, 0.0, 0.0, 1.0],
    "TransformAnswer.matrix": TWIST_MATRIX,
    "PoseIn.matrix": [[1.0, 0.0, 0.0, 0.4], [0.0, -1.0, 0.0, 0.1], [0.0, 0.0, -1.0, 0.4], [0.0, 0.0, 0.0, 1.0]],
    "PoseIn.rotation": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    "PoseIn.translation": [0.4, 0.1, 0.4],
    "PoseIn.quaternion": [1.0, 0.0, 0.0, 0.0],
    "PoseIn.rpy": [3.141592653589793, 0.0, 0.0],
    "DHTable.name": "puma560",
    "DHTable.description": "Unimation PUMA 560, standard DH as in Corke's toolbox",
    "JointOut.name": "shoulder_pan_joint",
    "ValidationItem.type": "float_type",
    "Payload.frame": "tool0",
    "FKRequest.frames": ["tool0", "wrist_1_link"],
    "Body_upload_robot.name": "my_arm",
    "LoadRobot.name": "my_arm",
    "LoadRobot.tip_frame": "arm",
    "Body_upload_robot.tip_frame": "tool0",
    "Body_upload_robot.locked_joints": '{"panda_finger_joint1": 0.02}',
    "Body_upload_robot.srdf": '<robot name="panda"><group name="arm"><chain base_link="panda_link0" tip_link="panda_link8"/></group></robot>',
    "Body_upload_robot.group": "arm",
    "Body_upload_package.urdf": "panda_description/urdf/panda.urdf",
    "Body_upload_package.srdf": "panda_description/srdf/panda.srdf",
    "Body_upload_package.name": "my_panda",
    "Body_upload_package.tip_frame": "panda_hand_tcp",
    "Body_upload_package.locked_joints": '{"panda_finger_joint1": 0.02}',
    "Body_upload_package.group": "arm",
    "LoadRobot.srdf": '<robot name="panda"><group name="arm"><chain base_link="panda_link0" tip_link="panda_link8"/></group></robot>',
    "TorquesRequest.joint_wrenches": False,
    # collisions (UR5 at Q against a table top)
    "ClosestOut.a": "forearm_link",
    "ClosestOut.b": "table",
    "ClosestOut.points": [[0.31, 0.12, 0.05], [0.31, 0.12, 0.0]],
    "ClosestOut.normal": [0.0, 0.0, -1.0],
    "PairOut.a": "upper_arm_link",
    "PairOut.b": "table",
    "CollisionSummary.geometries": 8,
    "CollisionSummary.pairs": 17,
    "CollisionSummary.pairs_from": "srdf",
    "CollisionsAnswer.in_collision": False,
    "CollisionsAnswer.pairs": [],
    "CollisionsAnswer.min_distance": 0.05,
    "CollisionsAnswer.closest": {"a": "forearm_link", "b": "table", "points": [[0.31, 0.12, 0.05], [0.31, 0.12, 0.0]], "normal": [0.0, 0.0, -1.0]},
    "DHLink.radius": 0.05,
    "CollisionsRequest.self": True,
    "IKAnswer.collision_free": True,
    "IKRequest.avoid_collisions": False,
    "CollisionsRequest.distance": True,
    "ObstacleIn.shape": "box",
    "ObstacleIn.size": [1.0, 1.0, 0.02],
    "ObstacleIn.attach_to": "tool0",
    "ObstacleIn.name": "table",
    "ObstacleIn.pose": {"translation": [0.5, 0.0, -0.011]},
    # /collisions with q_end (a segment)
    "CollisionsRequest.q_ends": [[0.5, -1.2, 1.4, 0.0, 0.3, 0.0]],
    "CollisionsRequest.resolution": 0.01,
    "CollisionsAnswer.segment": {"valid": True, "checked": 121, "steps": 120, "collision_at": None, "q_collision": None, "pairs": []},
    # /inverse-velocity with collision_margin (planar3 near a ball)
    "InverseVelocityRequest.collision_gain": 1.0,
    "InverseVelocityRequest.obstacles": [{"shape": "sphere", "size": 0.2, "pose": {"translation": [1.2, 1.2, 0.0]}}],
    "InverseVelocityRequest.ignore_pairs": [["link1", "link3"]],
    "InverseVelocityAnswer.nearest": {"a": "forearm_link", "b": "obstacle[0]", "distance": 0.0186, "distance_rate": -0.0009, "pushed": False},
    # GET /robots/ur5/collision-geometry
    "CollisionShapeOut.placement": IDENTITY_POSE,
    "CollisionShapeOut.mesh": UR5_SHOULDER_MESH,
    "CollisionShapeOut.hull": HULL,
    "CollisionGeometryAnswer.collision": {"geometries": 8, "pairs": 17, "pairs_from": "srdf"},
    "CollisionGeometryAnswer.shapes": [
        {"link": "shoulder_link", "kind": "mesh", "placement": IDENTITY_POSE, "size": None, "mesh": UR5_SHOULDER_MESH},
        {"link": "ee_link", "kind": "box", "placement": IDENTITY_POSE, "size": [0.01, 0.01, 0.01], "mesh": None},
    ],
}


def _without_examples(prop: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in prop.items() if k != "examples"}


def example_for(schema_name: str, field: str) -> tuple[bool, Any]:
    """(found, value) for a property of a component schema."""
    if f"{schema_name}.{field}" in BY_FIELD:
        return True, BY_FIELD[f"{schema_name}.{field}"]
    if field in BY_NAME:
        return True, BY_NAME[field]
    return False, None


def add_field_examples(schemas: dict[str, Any]) -> None:
    """Give every property of ``schemas`` (OpenAPI components) that has none an ``examples`` list of one value."""
    for name, schema in schemas.items():
        base = name.removesuffix("Batch") if name.endswith("Batch") else None
        for field, prop in schema.get("properties", {}).items():
            if "examples" in prop or "example" in prop:
                continue
            single = schemas.get(base or "", {}).get("properties", {}).get(field)
            if single is not None and _without_examples(single) != prop:  # per configuration in a batch: a list of them
                found, value = (True, single["examples"][0]) if "examples" in single else example_for(base or "", field)
                value = [value]
            else:
                found, value = example_for(name, field)
            if found:
                prop["examples"] = [copy.deepcopy(value)]
