"""URDF inertias that no rigid body has: refused by the dynamics routes when indefinite, cleaned when the negative
part is rounding (in a URDF, a DH table or a request's payload), and said in the summary when they only break the
triangle inequality. Kinematics never changes.

Each inertia is written in the URDF about the link's centre of mass; its principal moments are computed here with
numpy from the same numbers.
"""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.reference import dynamics as rd

from ..conftest import builtin, load_robot, quiet, reference_chain


def two_links(ixx: float, iyy: float, izz: float, ixy: float = 0.0) -> str:
    return f"""<robot name="arm">
  <link name="base"/>
  <link name="arm"><inertial><mass value="2.0"/><origin xyz="0.2 0 0"/>
    <inertia ixx="{ixx!r}" iyy="{iyy!r}" izz="{izz!r}" ixy="{ixy!r}" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
</robot>"""


def test_an_indefinite_inertia_refuses_dynamics_naming_the_link_and_keeps_kinematics(client: TestClient) -> None:
    robot = load_robot(client, urdf=two_links(-0.1, 0.2, 0.2))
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
    robot = load_robot(client, urdf=two_links(ixx, iyy, 0.02, ixy))
    assert any("rounding-sized" in w and "'arm'" in w for w in robot["warnings"])
    M = client.post(f"/robots/{robot['id']}/mass-matrix", json={"q": [0.0]}).json()["mass_matrix"]
    # about the y axis through the joint: I_yy + m·r² (the cleaned moment changes I_yy by ~1e-15 at most)
    assert abs(M[0][0] - (iyy + 2.0 * 0.2**2)) < 1e-12


def test_moments_breaking_the_triangle_inequality_are_kept_and_said(client: TestClient) -> None:
    ixx, iyy, izz = 0.01, 0.01, 0.05  # izz > ixx + iyy
    moments = np.linalg.eigvalsh(np.diag([ixx, iyy, izz]))
    assert moments[0] + moments[1] < moments[2]
    robot = load_robot(client, urdf=two_links(ixx, iyy, izz))
    assert any("triangle inequality" in w and "'arm'" in w for w in robot["warnings"])
    M = client.post(f"/robots/{robot['id']}/mass-matrix", json={"q": [0.0]}).json()["mass_matrix"]
    assert abs(M[0][0] - (iyy + 2.0 * 0.2**2)) < 1e-12


@pytest.mark.parametrize("ixy", [0.0, 0.05])
def test_physical_inertias_say_nothing(client: TestClient, ixy: float) -> None:
    robot = load_robot(client, urdf=two_links(0.1, 0.2, 0.25, ixy))
    assert robot["warnings"] == []


ROUNDED_I = [[0.02, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, -1e-12]]  # a thin rod's inertia, its zero printed as −1e-12


@pytest.mark.parametrize("path", ["mass-matrix", "inverse-dynamics", "dynamics-terms", "forward-dynamics"])
def test_a_payload_inertia_within_the_rounding_tolerance_answers(client: TestClient, path: str) -> None:
    """The inertia check accepts eigenvalues down to −1e-9 × the matrix's scale ("rounding in a printed table"),
    while Pinocchio's Inertia refuses any negative one (RuntimeError "The 3d inertia should be positive"): a payload
    inertia diag(0.02, 0.02, −1e-12) handed on as is would be a 500. Expected: the answer for the nearest physical
    inertia, diag(0.02, 0.02, 0): the reference model's M with that payload."""
    q = np.array([0.1, -0.4, 0.7, 0.2, -0.3, 0.5])
    payload = {"mass": 1.5, "com": [0.0, 0.0, 0.1], "inertia": ROUNDED_I}
    extra = {"tau": [0.0] * 6} if path == "forward-dynamics" else {}
    r = quiet(client).post(f"/robots/ur5/{path}", json={"q": q.tolist(), "payload": payload, **extra})
    assert r.status_code == 200, r.text[:300]
    if path == "mass-matrix":
        loaded = rd.with_payload(reference_chain("ur5"), builtin("ur5").tip_frame, 1.5, np.array([0, 0, 0.1]), np.diag([0.02, 0.02, 0.0]))
        np.testing.assert_allclose(r.json()["mass_matrix"], rd.mass_matrix(loaded, q), atol=1e-9)


def test_a_dh_link_inertia_within_the_rounding_tolerance_loads(client: TestClient) -> None:
    """The same inertia in a DH link loads (POST /robots), as the nearest physical inertia."""
    table = {"name": "rod", "links": [{"a": 0.5, "alpha": 0, "m": 1.0, "r": [-0.25, 0, 0], "I": ROUNDED_I}]}
    r = quiet(client).post("/robots", json={"dh": table})
    assert r.status_code == 201, r.text[:300]
    # one revolute joint about z: M = I_zz + m·r² = 0 + 1·0.25² (the rod's own Izz rounds to 0)
    M = client.post(f"/robots/{r.json()['id']}/mass-matrix", json={"q": [0.3]}).json()["mass_matrix"]
    assert M[0][0] == pytest.approx(0.0625, abs=1e-12)
