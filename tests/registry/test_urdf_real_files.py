"""Patterns of real URDF files that Pinocchio builds and the service now reads the same way.

- Gazebo extensions with namespace prefixes the file never declares (`<sensor:camera>` in the Fetch robot's
  URDF): urdfdom reads past them, and so does the service (they are not kinematics).
- xacro documents, which the service refuses (422 naming what makes them xacro) rather than evaluate.
- What urdfdom requires of a joint, refused in the service's words with the joint's name, line and attribute.
- A `<limit>` without `lower`/`upper` (the URDF spec allows it; centauro's wheels, quadruped's knees): read as 0,
  as urdfdom does, said in the summary's `warnings`; IK with `joint_limits` holds the joint at 0.
"""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.kinematics import queries
from app.registry.urdf import build_urdf_robot

TWO_JOINTS = """<?xml version="1.0"?>
<!-- a comment that mentions <robot before the root -->
<robot name="fetchlike"{declarations}>
  <link name="base"/><link name="upper"/><link name="head"/>
  <joint name="pan" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.5"/>
    <axis xyz="0 0 1"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="tilt" type="revolute"><parent link="upper"/><child link="head"/><origin xyz="0.1 0 0.05"/>
    <axis xyz="0 1 0"/><limit lower="-0.7" upper="1.2" effort="1" velocity="1"/></joint>
  {extensions}
</robot>"""
GAZEBO = """<gazebo reference="head"><sensor:camera name="head_camera" gz:update_rate="15">
    <sensor:image format="R8G8B8"/></sensor:camera><controller:gazebo_ros_camera/></gazebo>"""


def head_pose(q: np.ndarray) -> np.ndarray:
    """The head link in the world, by hand: Rz(pan) at 0.5 m up, then Ry(tilt) 0.1 m out and 0.05 m up."""
    pan, tilt = q
    Rz = np.array([[np.cos(pan), -np.sin(pan), 0], [np.sin(pan), np.cos(pan), 0], [0, 0, 1]])
    Ry = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])
    T = np.eye(4)
    T[:3, :3] = Rz @ Ry
    T[:3, 3] = Rz @ np.array([0.1, 0, 0.05]) + np.array([0, 0, 0.5])
    return T


@pytest.mark.parametrize(
    "declarations",
    ["", ' xmlns:gz="urn:example:gz"', ' xmlns:xacro="http://www.ros.org/wiki/xacro"'],
    ids=["none-declared", "one-declared", "xacro-output"],
)
def test_undeclared_namespace_prefixes_in_extensions_are_read_past(declarations: str) -> None:
    """Also in xacro's output, which keeps the xmlns:xacro declaration (and is URDF, not xacro)."""
    robot = build_urdf_robot(TWO_JOINTS.format(declarations=declarations, extensions=GAZEBO))
    assert robot.joint_names == ["pan", "tilt"]
    q = np.array([0.7, -0.4])
    np.testing.assert_allclose(queries.frame_poses(robot, q[None], [robot.frame_id("head")])[0, 0], head_pose(q), rtol=0, atol=1e-12)


def test_a_document_that_is_not_well_formed_is_still_refused(client: TestClient) -> None:
    broken = TWO_JOINTS.format(declarations="", extensions=GAZEBO + "<sensor:open>")
    answer = client.post("/robots", json={"urdf": broken})
    assert answer.status_code == 422 and "not well-formed XML" in answer.json()["detail"], answer.text


@pytest.mark.parametrize(
    ("extensions", "words"),
    [
        ('<xacro:property name="r" value="0.1"/>', "<xacro:property> at line 9"),
        ('<link name="tool"><visual><geometry><sphere radius="${r}"/></geometry></visual></link>', "'${r}' in attribute 'radius' of <sphere>"),
        ('<link name="tool"><visual><geometry><mesh filename="$(find arm)/m.stl"/></geometry></visual></link>', "'$(find arm)/m.stl'"),
    ],
    ids=["element", "expression", "substitution"],
)
def test_xacro_is_refused_naming_what_makes_it_xacro(client: TestClient, extensions: str, words: str) -> None:
    answer = client.post("/robots", json={"urdf": TWO_JOINTS.format(declarations="", extensions=extensions)})
    assert answer.status_code == 422, answer.text
    detail = answer.json()["detail"]
    assert "is a xacro file" in detail and words in detail and "load_xacro" in detail, detail
    assert client.get("/robots").json() == []


ONE_JOINT = """<robot name="one">
  <link name="base"/><link name="arm"/>
  <joint {joint}><parent link="base"/><child link="arm"/>{limit}</joint>
</robot>"""


@pytest.mark.parametrize(
    ("joint", "limit", "words"),
    [
        ('name="j" type="prismatic"', '<limit lower="0" upper="1" velocity="1"/>', "joint 'j' (line 3) <limit> has no effort"),
        ('name="j" type="revolute"', "", "joint 'j' (line 3) is revolute and has no <limit>"),
        ('name="j" type="continuous"', '<limit effort="1"/>', "joint 'j' (line 3) <limit> has no velocity"),
        ('name="j" type="screw"', "", "joint 'j' (line 3) has unknown type 'screw'"),
        ('type="revolute"', '<limit lower="0" upper="1" effort="1" velocity="1"/>', "the <joint> at line 3 has no name"),
    ],
    ids=["no-effort", "no-limit", "continuous-no-velocity", "unknown-type", "no-name"],
)
def test_refusals_name_the_joint_its_line_and_the_attribute(client: TestClient, joint: str, limit: str, words: str) -> None:
    """In the service's words: never a library's name or exception class."""
    answer = client.post("/robots", json={"urdf": ONE_JOINT.format(joint=joint, limit=limit)})
    assert answer.status_code == 422, answer.text
    detail = answer.json()["detail"]
    assert words in detail and "yourdfpy" not in detail and "Error" not in detail, detail


NO_BOUNDS = TWO_JOINTS.format(declarations="", extensions="").replace(
    '<limit lower="-0.7" upper="1.2" effort="1" velocity="1"/>', '<limit effort="1" velocity="1"/>'
)


def test_a_limit_without_bounds_is_read_as_zero_and_said(client: TestClient) -> None:
    loaded = client.post("/robots", json={"urdf": NO_BOUNDS, "tip_frame": "head"})
    assert loaded.status_code == 201, loaded.text
    summary = loaded.json()
    joints = {j["name"]: j for j in summary["joints"]}
    assert (joints["tilt"]["lower"], joints["tilt"]["upper"]) == (0.0, 0.0) and (joints["pan"]["lower"], joints["pan"]["upper"]) == (-1.5, 1.5)
    assert len(summary["warnings"]) == 1 and summary["warnings"][0].startswith("joint 'tilt': its <limit> has no lower and upper")
    assert "joint_limits: false" in summary["warnings"][0]
    robot_id = summary["id"]
    q = [0.7, -0.4]
    fk = client.post(f"/robots/{robot_id}/fk", json={"q": q, "frames": ["head"]})  # FK takes any value
    np.testing.assert_allclose(fk.json()["poses"]["head"]["matrix"], head_pose(np.array(q)), rtol=0, atol=1e-12)
    target = {"target": {"matrix": head_pose(np.array(q)).tolist()}}
    held = client.post(f"/robots/{robot_id}/ik", json=target).json()  # within limits: tilt stays 0, the target is missed
    assert held["q"][1] == 0.0 and not held["success"], held
    free = client.post(f"/robots/{robot_id}/ik", json={**target, "joint_limits": False, "seed": [0.5, -0.2]}).json()
    assert free["success"], free
    np.testing.assert_allclose(head_pose(np.array(free["q"])), head_pose(np.array(q)), rtol=0, atol=1e-6)
    assert client.get(f"/robots/{robot_id}").json()["warnings"] == summary["warnings"]


def test_a_robot_without_a_movable_joint_is_refused_saying_why(client: TestClient) -> None:
    """A sensor head or a vacuum gripper (example-robot-data's quadrotor_base, iris_simple): every joint fixed.
    Refused rather than loaded with dof 0, since every route but /fk would have nothing to answer."""
    rigid = TWO_JOINTS.format(declarations="", extensions="").replace('type="revolute"', 'type="fixed"')
    answer = client.post("/robots", json={"urdf": rigid})
    assert answer.status_code == 422, answer.text
    assert "no movable joint (revolute, continuous or prismatic)" in answer.json()["detail"]
    assert client.get("/robots").json() == []
