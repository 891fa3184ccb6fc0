"""The mass matrix and dynamics of mid-chain mimic robots, over HTTP against an independent source (app/reference,
central differences of the service's own FK, hand-derived values), on robots built to hit the frame and joint
conventions that kinematics software gets wrong: URDF axes that are not unit length or not along z, joint origins
with rpy, fixed joints between movable ones, prismatic and continuous joints, mimic joints with a multiplier ≠ 1
(negative too) and an offset ≠ 0, followed by more movable joints."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.reference import dynamics as rd
from app.reference.chain import Chain
from app.reference.urdf import chain_from_urdf_joints
from tests.conftest import urdf_rows

G = np.array([0.0, 0.0, -9.81])
_INERTIA = '<inertia ixx="0.01" ixy="0.001" ixz="0.002" iyy="0.02" iyz="0.003" izz="0.03"/>'
# (name, type, parent, child, origin xyz, origin rpy, axis, mimic (joint, multiplier, offset))
_JOINTS = [
    ("j1", "revolute", "base", "l1", "0.1 0 0.2", "0.3 -0.2 0.5", "0 2 2", None),
    ("j2", "prismatic", "l1", "l2", "0 0.1 0.3", "0.1 0.4 -0.3", "1 1 0", None),
    ("f1", "fixed", "l2", "l3", "0.05 0 0.1", "0 1.2 0", None, None),
    ("j3", "continuous", "l3", "l4", "0.2 0 0", "0.5 0 0", "0 0 -1", None),
    ("m1", "revolute", "l4", "l5", "0 0.15 0", "0 0 0.7", "3 0 0", ("j1", -1.5, 0.3)),
    ("j4", "revolute", "l5", "l6", "0 0 0.25", "-0.4 0.2 0", "0 1 0", None),
    ("m2", "prismatic", "l6", "l7", "0.1 0 0", "0 0 0", "0 0 1", ("j2", 2.0, 0.1)),
    ("ft", "fixed", "l7", "tip", "0.1 0.2 0.3", "0.2 -0.5 1.0", None, None),
]
DOF_NAMES = ["j1", "j2", "j3", "j4"]


def _probe_urdf() -> str:
    links = ["base", *(j[3] for j in _JOINTS)]
    xml = '<robot name="probe">'
    for i, link in enumerate(links):
        inertial = (
            f'<inertial><origin xyz="0.01 0.02 0.03" rpy="0.1 0.2 0.3"/><mass value="{0.5 + 0.3 * i}"/>{_INERTIA}</inertial>'
            if i
            else ""
        )
        xml += f'<link name="{link}">{inertial}</link>'
    for name, kind, parent, child, xyz, rpy, axis, mimic in _JOINTS:
        xml += f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        xml += f'<origin xyz="{xyz}" rpy="{rpy}"/>'
        xml += f'<axis xyz="{axis}"/>' if axis else ""
        xml += '<limit lower="-3" upper="3" effort="10" velocity="1"/>' if kind in ("revolute", "prismatic") else ""
        xml += f'<mimic joint="{mimic[0]}" multiplier="{mimic[1]}" offset="{mimic[2]}"/>' if mimic else ""
        xml += "</joint>"
    return xml + "</robot>"


PROBE_URDF = _probe_urdf()


def post(client: TestClient, path: str, **body: Any) -> dict[str, Any]:
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    return r.json()


def probe_chain() -> Chain:
    urdf = yourdfpy.URDF.load(io.BytesIO(PROBE_URDF.encode()), build_scene_graph=False, load_meshes=False)
    return chain_from_urdf_joints(urdf_rows(urdf), DOF_NAMES)


@pytest.fixture
def probe(client: TestClient) -> str:
    r = client.post("/robots", json={"urdf": PROBE_URDF, "tip_frame": "tip"})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


# ----------------------------------------------------------------------------- N1: M with a mimic joint mid-chain
def test_mass_matrix_with_a_mid_chain_mimic_joint_stays_right_call_after_call(client: TestClient, probe: str) -> None:
    """N1: Pinocchio 4.1's crba (LOCAL convention, its default) with a mimic joint followed by a movable joint adds to
    M on every call with the same Data: /mass-matrix drifted call after call (34 kg·m² off by the fourth), and forward
    dynamics answered 422 "singular" for a positive definite M. Fixed by the WORLD convention for such models."""
    chain = probe_chain()
    rng = np.random.default_rng(1)
    for _ in range(4):  # the same pooled Data serves every call
        q = rng.uniform(-1.2, 1.2, 4)
        M = np.array(post(client, f"/robots/{probe}/mass-matrix", q=q.tolist())["mass_matrix"])
        np.testing.assert_allclose(M, rd.mass_matrix(chain, q), atol=1e-8)
        terms = post(client, f"/robots/{probe}/dynamics-terms", q=q.tolist())
        np.testing.assert_allclose(terms["mass_matrix"], rd.mass_matrix(chain, q), atol=1e-8)
        qdd = rng.normal(size=4)
        tau = post(client, f"/robots/{probe}/inverse-dynamics", q=q.tolist(), qddot=qdd.tolist())["tau"]
        np.testing.assert_allclose(tau, rd.mass_matrix(chain, q) @ qdd + rd.gravity_torques(chain, q, G), atol=1e-8)
        back = post(client, f"/robots/{probe}/forward-dynamics", q=q.tolist(), tau=tau)["qddot"]
        np.testing.assert_allclose(back, qdd, atol=1e-8)


@pytest.mark.parametrize("frame", ["tip", "l5", "m2"])  # the tip, and the bodies of the two mimic joints
def test_dynamics_of_a_mid_chain_mimic_robot_with_a_payload_match_the_reference(
    client: TestClient, probe: str, frame: str
) -> None:
    """The N1 robot (mimic joints with multipliers −1.5 and 2, offsets 0.3 and 0.1, joints after them) with a payload
    on a mimic joint's body: M, C (its Ṁ − 2C skew), g with a tilted gravity, τ and q̈ against Newton–Euler."""
    mass, com, inertia = 1.7, np.array([0.03, -0.02, 0.05]), np.array([[0.02, 0.001, 0], [0.001, 0.03, 0.002], [0, 0.002, 0.01]])
    chain = rd.with_payload(probe_chain(), frame, mass, com, inertia)
    payload = {"mass": mass, "com": com.tolist(), "inertia": inertia.tolist(), "frame": frame}
    gravity = np.array([1.0, -2.0, -9.0])
    rng = np.random.default_rng(4)
    for _ in range(2):
        q, qd, qdd = rng.uniform(-1.2, 1.2, 4), rng.normal(size=4), rng.normal(size=4)
        extra = {"payload": payload, "gravity_vector": gravity.tolist()}
        terms = post(client, f"/robots/{probe}/dynamics-terms", q=q.tolist(), qdot=qd.tolist(), **extra)
        np.testing.assert_allclose(terms["mass_matrix"], rd.mass_matrix(chain, q), atol=1e-10)
        np.testing.assert_allclose(terms["coriolis_matrix"], rd.coriolis_matrix(chain, q, qd), atol=1e-10)
        np.testing.assert_allclose(terms["gravity_torques"], rd.gravity_torques(chain, q, gravity), atol=1e-10)
        h = 1e-6
        M_dot = (rd.mass_matrix(chain, q + h * qd) - rd.mass_matrix(chain, q - h * qd)) / (2 * h)
        N = M_dot - 2 * np.array(terms["coriolis_matrix"])
        np.testing.assert_allclose(N, -N.T, atol=1e-7)
        tau = post(client, f"/robots/{probe}/inverse-dynamics", q=q.tolist(), qdot=qd.tolist(), qddot=qdd.tolist(), **extra)["tau"]
        np.testing.assert_allclose(tau, rd.newton_euler(chain, q, qd, qdd, gravity), atol=1e-10)
        back = post(client, f"/robots/{probe}/forward-dynamics", q=q.tolist(), qdot=qd.tolist(), tau=tau, **extra)["qddot"]
        np.testing.assert_allclose(back, qdd, atol=1e-9)


# ----------------------------------------------------------------------------- N2: M when a mimic joint's body branches
_LINK = '<inertial><origin xyz="0.1 0.05 0.02"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.015"/></inertial>'


def _branching_mimic_urdf() -> str:
    """a → m (mimics a: multiplier −1.5, offset 0.2) → two children c and d: the mimic joint's body branches."""
    joints = [("a", "b", "l1", ""), ("m", "l1", "l2", '<mimic joint="a" multiplier="-1.5" offset="0.2"/>'), ("c", "l2", "l3", ""), ("d", "l2", "l4", "")]
    xml = '<robot name="branching_mimic"><link name="b"/>' + "".join(f'<link name="l{i}">{_LINK}</link>' for i in range(1, 5))
    for name, parent, child, mimic in joints:
        xml += (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            '<origin xyz="0.2 0.1 0" rpy="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-5" upper="5" effort="1" velocity="1"/>'
            f"{mimic}</joint>"
        )
    return xml + "</robot>"


def test_mass_matrix_when_a_mimic_joints_body_branches(client: TestClient) -> None:
    """N2: Pinocchio 4.1's crba (either convention, fresh Data too) is wrong when a mimic joint's body has two child
    joints: M was off by 0.06 kg·m², so /mass-matrix, /dynamics-terms and forward dynamics were wrong, while rnea, the
    Jacobians and C were right (found by fuzzing random trees with mimic joints against the Newton–Euler reference).
    Fixed: M = Σ Jᵢᵀ·Yᵢ·Jᵢ from the joint Jacobians for models with mimic joints."""
    xml = _branching_mimic_urdf()
    rid = client.post("/robots", json={"urdf": xml}).json()["id"]
    urdf = yourdfpy.URDF.load(io.BytesIO(xml.encode()), build_scene_graph=False, load_meshes=False)
    chain = chain_from_urdf_joints(urdf_rows(urdf), ["a", "c", "d"])
    rng = np.random.default_rng(2)
    for _ in range(3):
        q, qd = rng.uniform(-1.5, 1.5, 3), rng.normal(size=3)
        M = post(client, f"/robots/{rid}/mass-matrix", q=q.tolist())["mass_matrix"]
        np.testing.assert_allclose(M, rd.mass_matrix(chain, q), atol=1e-10)
        terms = post(client, f"/robots/{rid}/dynamics-terms", q=q.tolist(), qdot=qd.tolist())
        np.testing.assert_allclose(terms["mass_matrix"], rd.mass_matrix(chain, q), atol=1e-10)
        tau = rd.newton_euler(chain, q, qd, np.zeros(3), G)
        qdd = post(client, f"/robots/{rid}/forward-dynamics", q=q.tolist(), qdot=qd.tolist(), tau=(tau + [1.0, -2.0, 0.5]).tolist())
        np.testing.assert_allclose(qdd["qddot"], np.linalg.solve(rd.mass_matrix(chain, q), [1.0, -2.0, 0.5]), atol=1e-9)
