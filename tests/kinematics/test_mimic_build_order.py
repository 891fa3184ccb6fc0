"""A mimic joint whose leader Pinocchio would build after it loads, with the leader's branch built first.

Pinocchio builds joints depth first from the root link, siblings in the order of their joint names, and a mimic
joint needs its leader built before it: a gripper whose `a_left_finger` mimics `b_right_finger` (Robotiq, romeo's
hands, TALOS's grippers) was refused. The service now orders siblings so that the branch holding a leader comes
first. GRIPPER is a 2-DoF arm (`wrist`, then `z_slide`) carrying two sibling fingers: `a_left` mimics
`b_right_tip`, which sits one joint down the right finger's branch (`b_right` → `b_right_tip`), and a fixed tool on
the wrist. Answers are checked against the textbook chain built from the URDF by yourdfpy (app/reference), whose
q order is the service's, not Pinocchio's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.kinematics import queries
from app.kinematics.jacobians import FrameQuery
from app.reference import chain as rc
from app.reference import dynamics as rd
from app.reference.urdf import chain_from_urdf_joints
from app.registry.urdf import BUILD_NAME, build_urdf_robot

from ..conftest import urdf_rows

TOL = 1e-9
G = np.array([0.0, 0.0, -9.81])


def inertial(mass: float) -> str:
    return (
        f'<inertial><origin xyz="0.02 0.01 0.03" rpy="0.1 -0.2 0.3"/><mass value="{mass}"/>'
        '<inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.003" izz="0.04"/></inertial>'
    )


def joint(name: str, kind: str, parent: str, child: str, xyz: str, axis: str, extra: str = "") -> str:
    limit = '<limit lower="-2" upper="2" effort="5" velocity="2"/>' if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="0.1 0.2 -0.1"/><axis xyz="{axis}"/>{limit}{extra}</joint>'
    )


LINKS = ["base", "arm", "hand", "left", "right", "right_tip", "tool"]
GRIPPER = (
    '<robot name="gripper">'
    + "".join(f'<link name="{n}">{inertial(0.2 + 0.1 * k)}</link>' for k, n in enumerate(LINKS))
    + joint("wrist", "revolute", "base", "arm", "0 0 0.1", "0 0 1")
    + joint("z_slide", "prismatic", "arm", "hand", "0.3 0 0", "0 0 1")
    + joint("a_left", "revolute", "hand", "left", "0 0.05 0.1", "1 0 0", '<mimic joint="b_right_tip" multiplier="-0.7" offset="0.2"/>')
    + joint("b_right", "revolute", "hand", "right", "0 -0.05 0.1", "1 0 0")
    + joint("b_right_tip", "continuous", "right", "right_tip", "0 0 0.04", "0 1 0")
    + joint("c_tool", "fixed", "hand", "tool", "0 0 0.15", "1 0 0")
    + "</robot>"
)
Q = np.array([[0.3, 0.05, -0.4, 1.1], [-1.2, -0.1, 0.9, -2.5], [2.0, 0.2, 0.0, 4.0], [0.0, 0.0, 0.0, 0.0]])


def reference(text: str, dof: list[str], tmp_path: Path) -> Any:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return chain_from_urdf_joints(urdf_rows(yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)), dof)


def test_the_leaders_branch_is_built_first_and_every_name_is_the_files() -> None:
    robot = build_urdf_robot(GRIPPER)
    assert robot.joint_names == ["wrist", "z_slide", "b_right", "b_right_tip"]
    names = list(robot.model.names) + [f.name for f in robot.model.frames]
    assert not [n for n in names if BUILD_NAME in n]
    assert set(robot.model.names) == {"universe", "wrist", "z_slide", "b_right", "b_right_tip", "a_left"}
    assert {f.name for f in robot.model.frames} == {"universe", *LINKS, "wrist", "z_slide", "a_left", "b_right", "b_right_tip", "c_tool"}
    assert [(m.name, m.leader, m.multiplier, m.offset) for m in robot.mimic_joints] == [("a_left", "b_right_tip", -0.7, 0.2)]


def test_poses_jacobians_and_dynamics_match_the_reference(tmp_path: Path) -> None:
    robot = build_urdf_robot(GRIPPER)
    chain = reference(GRIPPER, robot.joint_names, tmp_path)
    frames = ["left", "right_tip", "tool", "a_left", "hand"]
    poses = queries.frame_poses(robot, Q, [robot.frame_id(f) for f in frames])
    for k, name in enumerate(frames):
        world = queries.jacobians(robot, Q, FrameQuery(robot.frame_id(name), "world")).J
        local = queries.jacobians(robot, Q, FrameQuery(robot.frame_id(name), "local")).J
        for b, q in enumerate(Q):
            np.testing.assert_allclose(poses[b, k], rc.forward_kinematics(chain, q)[name], rtol=0, atol=TOL, err_msg=f"{name} {q}")
            np.testing.assert_allclose(world[b], rc.geometric_jacobian(chain, q, name), rtol=0, atol=TOL, err_msg=f"{name} {q}")
            np.testing.assert_allclose(local[b], rc.velocity_propagation_jacobian(chain, q, name)[0], rtol=0, atol=TOL)
    rng = np.random.default_rng(5)
    V, A = rng.uniform(-1, 1, Q.shape), rng.uniform(-2, 2, Q.shape)
    tau, M = queries.inverse_dynamics(robot, Q, V, A), queries.mass_matrices(robot, Q)
    for b, q in enumerate(Q):
        np.testing.assert_allclose(tau[b], rd.newton_euler(chain, q, V[b], A[b], G), rtol=0, atol=TOL * 10)
        np.testing.assert_allclose(M[b], rd.mass_matrix(chain, q), rtol=0, atol=TOL)


def test_the_robot_loads_over_http_with_its_own_joint_names(client: TestClient) -> None:
    loaded = client.post("/robots", json={"urdf": GRIPPER, "tip_frame": "left"})
    assert loaded.status_code == 201, loaded.text
    summary = loaded.json()
    assert [j["name"] for j in summary["joints"]] == ["wrist", "z_slide", "b_right", "b_right_tip"]
    assert BUILD_NAME not in loaded.text
    fk = client.post(f"/robots/{summary['id']}/fk", json={"q": Q[0].tolist(), "frames": ["a_left"]})
    assert fk.status_code == 200, fk.text


CROSSED = (
    '<robot name="crossed">'
    + "".join(f'<link name="{n}"/>' for n in ("base", "a", "a2", "b", "b2"))
    + joint("ja", "revolute", "base", "a", "0 0.1 0", "0 0 1")
    + joint("ja2", "revolute", "a", "a2", "0.1 0 0", "0 0 1", '<mimic joint="jb"/>')
    + joint("jb", "revolute", "base", "b", "0 -0.1 0", "0 0 1")
    + joint("jb2", "revolute", "b", "b2", "0.1 0 0", "0 0 1", '<mimic joint="ja"/>')
    + "</robot>"
)
BELOW = GRIPPER.replace('<mimic joint="b_right_tip" multiplier="-0.7" offset="0.2"/>', "").replace(
    '<axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="5" velocity="2"/></joint><joint name="z_slide"',
    '<axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="5" velocity="2"/><mimic joint="b_right"/></joint><joint name="z_slide"',
)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (CROSSED, ["below link 'base'", "'ja', 'jb'", "a leader before its mimic joints"]),
        (BELOW, ["joint 'wrist' mimics 'b_right', which is below it"]),
    ],
    ids=["crossed-branches", "leader-below"],
)
def test_orders_no_build_can_have_are_refused_naming_the_joints(client: TestClient, text: str, words: list[str]) -> None:
    answer = client.post("/robots", json={"urdf": text})
    assert answer.status_code == 422, answer.text
    detail = answer.json()["detail"]
    for word in words:
        assert word in detail, detail
