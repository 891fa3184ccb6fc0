"""Patterns of real URDF files that Pinocchio builds and the service now reads the same way.

- Gazebo extensions with namespace prefixes the file never declares (`<sensor:camera>` in the Fetch robot's
  URDF): urdfdom reads past them, and so does the service (they are not kinematics).
- xacro documents, which the service refuses (422 naming what makes them xacro) rather than evaluate.
- What urdfdom requires of a joint, refused in the service's words with the joint's name, line and attribute.
- A `<limit>` without `lower`/`upper` (the URDF spec allows it; centauro's wheels, quadruped's knees): read as 0,
  as urdfdom does, said in the summary's `warnings`; IK with `joint_limits` holds the joint at 0.
- Numbers that Python's float reads and urdfdom's stream does not (a trailing space, `1_0`, Arabic digits) and
  `<inertial>`s urdfdom drops: each read as the document says or refused naming the link or joint, so that the
  validator (yourdfpy) and the model (Pinocchio) never disagree; the same for an `<axis/>` without `xyz`. The
  tests' reference reads them as URDF says too (a mimic multiplier of 0 is 0, not the default 1).
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.kinematics import queries
from app.reference import dynamics as rd
from app.reference.chain import forward_kinematics
from app.registry.urdf import build_urdf_robot

from ..conftest import urdf_reference, urdf_rows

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


# ----------------------------------------------------------------------------- numbers and inertials as urdfdom reads them
def two_link(l1_inertial: str) -> str:
    """Two revolute joints (x, then y 0.3 m along x); link l1 carries ``l1_inertial``, l2 a unit mass."""
    unit = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
    limit = '<limit lower="-2" upper="2" effort="1" velocity="1"/>'
    return (
        f'<robot name="t"><link name="base"/><link name="l1">{l1_inertial}</link><link name="l2">{unit}</link>'
        f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.5"/><axis xyz="1 0 0"/>{limit}</joint>'
        f'<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{limit}</joint></robot>'
    )


def inertial(mass: str = "1", ixx: str = "0.2", com: str = "0 0 0.1", inertia: str | None = None) -> str:
    inertia = f'<inertia ixx="{ixx}" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/>' if inertia is None else inertia
    return f'<inertial><origin xyz="{com}"/><mass value="{mass}"/>{inertia}</inertial>'


@pytest.mark.parametrize(
    "l1",
    [
        pytest.param(inertial(mass="1 "), id="mass-space"),  # Python's float reads 1, urdfdom's stream refuses it
        pytest.param(inertial(ixx="0.2 "), id="ixx-space"),
        pytest.param(inertial(com="0 0 0.1 "), id="com-space"),  # a vector: urdfdom splits it at spaces
        pytest.param(inertial(mass="1_0"), id="mass-underscore"),  # Python's float reads 10
        pytest.param(inertial(mass="\u0662"), id="mass-arabic"),  # Arabic-Indic two: Python's float reads 2
        pytest.param(inertial(ixx="2e-1\u00a0"), id="ixx-nbsp"),
        pytest.param(inertial(inertia='<inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0"/>'), id="no-iyz"),
        pytest.param('<inertial><origin xyz="0 0 0.1"/><mass value="1"/></inertial>', id="no-inertia"),  # a point mass
        pytest.param(
            '<inertial><origin xyz="0 0 0.1"/><inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/></inertial>',
            id="no-mass",
        ),
        pytest.param(
            '<inertial><origin xyz="0 0 0.1"/><mass/><inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/></inertial>',
            id="mass-no-value",
        ),
    ],
)
def test_an_inertial_pinocchio_cannot_read_is_refused_or_read_as_written(client: TestClient, l1: str) -> None:
    """The service validates a URDF with yourdfpy (Python's float) and computes with Pinocchio (urdfdom, a C++
    stream that must end at the number's end). Where urdfdom cannot read a link's <inertial> it prints an error
    and builds the model without it: with `<mass value="1 "/>` (a trailing space) link l1 would have no mass and
    no inertia, and /mass-matrix answer M₁₁ = 0.1 where the document says 0.31 (l1: 0.2 + 1 kg·(0.1 m)², l2: 0.1);
    the same for `1_0` (10 to Python), Arabic digits, an <inertia> without iyz, an <inertial> without <mass>.
    Expected: a 422 naming the link, or the dynamics of the document as written."""
    text = two_link(l1)
    r = client.post("/robots", json={"urdf": text})
    if r.status_code == 422:
        assert "l1" in r.json()["detail"], r.text
        return
    assert r.status_code == 201, r.text[:300]
    q = np.array([0.3, -0.7])
    M = client.post(f"/robots/{r.json()['id']}/mass-matrix", json={"q": q.tolist()}).json()["mass_matrix"]
    np.testing.assert_allclose(M, rd.mass_matrix(urdf_reference(text, ["j1", "j2"]), q), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("attr", "value", "words"),
    [
        ("lower", "-1_0", ["joint 'j1'", "lower", "'-1_0'"]),
        ("upper", "\u0661", ["joint 'j1'", "upper", "number"]),
        ("effort", "1e999", ["joint 'j1'", "effort", "finite"]),
        ("velocity", "", ["joint 'j1'", "velocity", "number"]),
    ],
)
def test_a_joint_number_urdfdom_cannot_read_names_the_joint_and_attribute(client: TestClient, attr: str, value: str, words: list[str]) -> None:
    """Where urdfdom refuses a number of a joint's <limit> (or <mimic>, <dynamics>…), its reason goes to the
    server's stderr and its answer is only "The XML stream does not contain a valid URDF model.". Expected: the
    422 names the joint and the attribute, with the value."""
    text = two_link(inertial()).replace('<limit lower="-2" upper="2" effort="1" velocity="1"/>', "LIMIT", 1)
    limit = {"lower": "-2", "upper": "2", "effort": "1", "velocity": "1", attr: value}
    text = text.replace("LIMIT", "<limit " + " ".join(f'{k}="{v}"' for k, v in limit.items()) + "/>")
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 422, r.text[:300]
    assert all(w in r.json()["detail"] for w in words), r.json()["detail"]


def test_joint_numbers_with_surrounding_spaces_are_read_as_written(client: TestClient) -> None:
    """A space around a limit or mimic number (which urdfdom's stream refuses) is read as the number it follows, by
    both parsers."""
    text = two_link(inertial()).replace('lower="-2" upper="2"', 'lower=" -1.5 " upper="1.25 "', 1)
    text = text.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1" multiplier="2 " offset=" 0.5"/>')
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 201, r.text[:300]
    assert [(j["name"], j["lower"], j["upper"]) for j in r.json()["joints"]] == [("j1", -1.5, 1.25)]
    pose = client.post(f"/robots/{r.json()['id']}/fk", json={"q": [0.25], "frames": ["l2"]}).json()["poses"]["l2"]
    # j1 turns 0.25 rad about x at (0, 0, 0.5); l2 sits 0.3 m along x (unmoved by Rx), turned 2·0.25 + 0.5 about y
    np.testing.assert_allclose(pose["translation"], [0.3, 0.0, 0.5], atol=1e-15)
    Rx = np.array([[1, 0, 0], [0, np.cos(0.25), -np.sin(0.25)], [0, np.sin(0.25), np.cos(0.25)]])
    c, s = np.cos(1.0), np.sin(1.0)
    np.testing.assert_allclose(pose["rotation"], Rx @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), atol=1e-15)


def test_an_axis_element_without_xyz_is_refused_or_read_as_the_reference_reads_it(client: TestClient) -> None:
    """For `<axis/>` (the element, no `xyz`) yourdfpy and the tests' reference read URDF's default (1, 0, 0), but
    urdfdom applies that default only when the element is absent and otherwise leaves (0, 0, 0): Pinocchio would
    build a joint that moves nothing, the summary list its axis as [0, 0, 0], and /fk answer poses 0.27 m and
    0.27 rad from the reference's (j2 at −0.3 rad). The service refuses a zero axis written out (`xyz="0 0 0"`)
    with a 422; this is the same joint. Expected: a 422 naming the joint and its axis, or the reference's pose."""
    text = two_link(inertial()).replace('<axis xyz="0 1 0"/>', "<axis/>", 1)
    r = client.post("/robots", json={"urdf": text})
    if r.status_code == 422:
        assert "j2" in r.json()["detail"] and "axis" in r.json()["detail"], r.text
        return
    assert r.status_code == 201, r.text[:300]
    q = np.array([0.4, -0.3])
    got = client.post(f"/robots/{r.json()['id']}/fk", json={"q": q.tolist(), "frames": ["l2"]}).json()["poses"]["l2"]["matrix"]
    np.testing.assert_allclose(got, forward_kinematics(urdf_reference(text, ["j1", "j2"]), q)["l2"], atol=1e-12)


def test_the_reference_reads_a_mimic_multiplier_of_zero_as_zero() -> None:
    """``tests.conftest.urdf_rows`` reads `<mimic multiplier="0">` as 0, not as the default 1 (``multiplier or 1.0``
    would): otherwise the textbook reference would disagree with the service by 0.32 m on such a joint, and a test
    of it blame the right answer. Expected: the mimic joint held at its offset."""
    text = two_link(inertial()).replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1" multiplier="0" offset="0.5"/>')
    rows = urdf_rows(yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False))
    assert [r["mimic"] for r in rows] == [None, ("j1", 0.0, 0.5)]
