"""xacro: the service refuses it and says how to expand it; the client expands it on the caller's machine.

ARM is a two-joint xacro: a property, a macro used twice, an argument (`reach`, mapped by the caller) and an
include found with `$(find arm_parts)`, which PyPI's xacro would resolve through ROS 2's ament index; the client
resolves it from `package_dirs`. Its expansion is checked against the URDF written out by hand (FK at a q).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from kinserve import Client, InvalidInput, XacroError, expand_xacro

from ..live import LiveServer, live_server

ARM = """<?xml version="1.0"?>
<robot name="xarm_demo" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="reach" default="0.3"/>
  <xacro:property name="lift" value="0.1"/>
  <xacro:include filename="$(find arm_parts)/urdf/joint.xacro"/>
  <link name="base"/>
  <xacro:arm_joint name="j1" parent="base" child="l1" x="0" z="${lift}"/>
  <xacro:arm_joint name="j2" parent="l1" child="l2" x="$(arg reach)" z="0"/>
</robot>
"""
JOINT_MACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="arm_joint" params="name parent child x z">
    <link name="${child}"/>
    <joint name="${name}" type="revolute"><parent link="${parent}"/><child link="${child}"/>
      <origin xyz="${x} 0 ${z}"/><axis xyz="0 0 1"/><limit lower="${-pi}" upper="${pi}" effort="1" velocity="1"/></joint>
  </xacro:macro>
</robot>
"""


def by_hand(reach: float) -> str:
    joint = '<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><origin xyz="{3} 0 {4}"/>' \
        '<axis xyz="0 0 1"/><limit lower="-3.14159" upper="3.14159" effort="1" velocity="1"/></joint>'
    return (
        '<robot name="xarm_demo"><link name="base"/><link name="l1"/><link name="l2"/>'
        + joint.format("j1", "base", "l1", 0, 0.1)
        + joint.format("j2", "l1", "l2", reach, 0)
        + "</robot>"
    )


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    package = tmp_path / "src" / "arm_parts"
    (package / "urdf").mkdir(parents=True)
    (package / "urdf" / "joint.xacro").write_text(JOINT_MACRO)
    top = tmp_path / "arm.urdf.xacro"
    top.write_text(ARM)
    return top, package


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("xacro-data")) as s:
        yield s


def test_the_service_refuses_xacro_saying_what_and_how_to_expand_it(server: LiveServer, files: tuple[Path, Path]) -> None:
    with Client(server.url) as client:
        with pytest.raises(InvalidInput) as refused:
            client.load_urdf(ARM)
    detail = refused.value.detail
    assert "is a xacro file" in detail and "<xacro:arg> at line 3" in detail and "load_xacro" in detail and "pip install xacro" in detail
    substituted = by_hand(0.3).replace('upper="3.14159"', 'upper="${pi}"')
    with Client(server.url) as client, pytest.raises(InvalidInput, match=r"'\$\{pi\}' in attribute 'upper' of <limit>"):
        client.load_urdf(substituted)


def test_load_xacro_expands_with_mappings_and_package_dirs_and_loads_the_urdf(server: LiveServer, files: tuple[Path, Path]) -> None:
    top, package = files
    q = [0.4, -0.9]
    with Client(server.url) as client:
        robot = client.load_xacro(top, mappings={"reach": "0.45"}, package_dirs={"arm_parts": package}, tip_frame="l2")
        hand = client.load_urdf(by_hand(0.45), tip_frame="l2")
        assert robot.joint_names == ["j1", "j2"] and robot.summary["name"] == "xarm_demo"
        np.testing.assert_allclose(robot.fkine(q), hand.fkine(q), rtol=0, atol=1e-5)  # π written to 6 digits by hand
        c1, s1, c12, s12 = np.cos(0.4), np.sin(0.4), np.cos(-0.5), np.sin(-0.5)
        np.testing.assert_allclose(robot.fkine(q)[:3, 3], [0.45 * c1, 0.45 * s1, 0.1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(robot.fkine(q)[:2, 0], [c12, s12], rtol=0, atol=1e-12)


def test_a_package_missing_from_package_dirs_is_named(files: tuple[Path, Path]) -> None:
    top, _ = files
    with pytest.raises(XacroError, match=r"\$\(find arm_parts\).*package_dirs"):
        expand_xacro(top, package_dirs={"other": "/nowhere"})
    assert 'name="j2"' in expand_xacro(top, package_dirs={"arm_parts": files[1]})  # and the lookup is put back
