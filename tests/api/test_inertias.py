"""URDF inertias that no rigid body has: refused by the dynamics routes when indefinite, cleaned when the negative
part is rounding, and said in the summary when they only break the triangle inequality. Kinematics never changes.

Each inertia is written in the URDF about the link's centre of mass; its principal moments are computed here with
numpy from the same numbers.
"""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient


def two_links(ixx: float, iyy: float, izz: float, ixy: float = 0.0) -> str:
    return f"""<robot name="arm">
  <link name="base"/>
  <link name="arm"><inertial><mass value="2.0"/><origin xyz="0.2 0 0"/>
    <inertia ixx="{ixx!r}" iyy="{iyy!r}" izz="{izz!r}" ixy="{ixy!r}" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
</robot>"""


def load(client: TestClient, urdf: str) -> dict:
    r = client.post("/robots", json={"urdf": urdf})
    assert r.status_code == 201, r.text
    return r.json()


def test_an_indefinite_inertia_refuses_dynamics_naming_the_link_and_keeps_kinematics(client: TestClient) -> None:
    robot = load(client, two_links(-0.1, 0.2, 0.2))
    for route, body in (("inverse-dynamics", {"q": [0.3]}), ("mass-matrix", {"q": [0.3]}), ("torques", {"q": [0.3], "wrench": [0] * 6, "gravity": True})):
        r = client.post(f"/robots/{robot['id']}/{route}", json=body)
        assert r.status_code == 422, (route, r.text)
        assert "link 'arm'" in r.json()["detail"] and "-0.1" in r.json()["detail"] and "not positive semi-definite" in r.json()["detail"]
    fk = client.post(f"/robots/{robot['id']}/fk", json={"q": [0.3]})
    assert fk.status_code == 200
    assert client.post(f"/robots/{robot['id']}/torques", json={"q": [0.3], "wrench": [0, 0, 1, 0, 0, 0]}).status_code == 200  # Jᵀ·F alone


def test_a_rounding_sized_negative_moment_is_set_to_zero_and_said(client: TestClient) -> None:
    ixx = iyy = 0.01
    ixy = 0.010000000000001  # moments ixx ± ixy about the xy diagonals: one is −1e-15 kg·m², rounding
    assert -1e-12 < np.linalg.eigvalsh(np.array([[ixx, ixy], [ixy, iyy]]))[0] < 0
    robot = load(client, two_links(ixx, iyy, 0.02, ixy))
    assert any("rounding-sized" in w and "'arm'" in w for w in robot["warnings"])
    M = client.post(f"/robots/{robot['id']}/mass-matrix", json={"q": [0.0]}).json()["mass_matrix"]
    # about the y axis through the joint: I_yy + m·r² (the cleaned moment changes I_yy by ~1e-15 at most)
    assert abs(M[0][0] - (iyy + 2.0 * 0.2**2)) < 1e-12


def test_moments_breaking_the_triangle_inequality_are_kept_and_said(client: TestClient) -> None:
    ixx, iyy, izz = 0.01, 0.01, 0.05  # izz > ixx + iyy
    moments = np.linalg.eigvalsh(np.diag([ixx, iyy, izz]))
    assert moments[0] + moments[1] < moments[2]
    robot = load(client, two_links(ixx, iyy, izz))
    assert any("triangle inequality" in w and "'arm'" in w for w in robot["warnings"])
    M = client.post(f"/robots/{robot['id']}/mass-matrix", json={"q": [0.0]}).json()["mass_matrix"]
    assert abs(M[0][0] - (iyy + 2.0 * 0.2**2)) < 1e-12


@pytest.mark.parametrize("ixy", [0.0, 0.05])
def test_physical_inertias_say_nothing(client: TestClient, ixy: float) -> None:
    robot = load(client, two_links(0.1, 0.2, 0.25, ixy))
    assert robot["warnings"] == []
