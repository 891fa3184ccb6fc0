"""/fk and /jacobian over HTTP: every reference, points, analytical Jacobians, dJ/dt, batches, errors."""

from __future__ import annotations

import io

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.reference import chain as rc
from app.reference import rotations
from app.reference.numeric import central_difference
from app.reference.urdf import chain_from_urdf_joints

from ..conftest import MIMIC_CHAIN, builtin, load_robot, quiet, random_q, reference_chain, urdf_reference, urdf_rows
from .test_robots import MIMIC_URDF

QN = [0, np.pi / 4, np.pi, 0, np.pi / 4, 0]


def post(client: TestClient, path: str, **body: object) -> dict:
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    return r.json()


def test_fk_pose_fields_agree(client: TestClient) -> None:
    body = post(client, "/robots/puma560/fk", q=QN, frames=["tool", "link3"])
    pose = body["poses"]["tool"]
    T = np.array(pose["matrix"])
    np.testing.assert_allclose(T, rc.forward_kinematics(reference_chain("puma560"), np.array(QN))["tool"], atol=1e-12)
    np.testing.assert_allclose(pose["translation"], T[:3, 3])
    np.testing.assert_allclose(pose["rotation"], T[:3, :3])
    np.testing.assert_allclose(rotations.matrix_from_quaternion(pose["quaternion"]), T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(rotations.matrix_from_angles("rpy", pose["rpy"]), T[:3, :3], atol=1e-12)
    assert set(post(client, "/robots/puma560/fk", q=QN, frames="all")["poses"]) == set(builtin("puma560").frames)
    assert list(post(client, "/robots/puma560/fk", q=QN)["poses"]) == ["tool"]


def test_reference_conventions_pin_where_each_half_lands(client: TestClient) -> None:
    """A pure z-rotation at the base of planar2 (tip at x = 2): world vy = 2, local per tip axes, spatial v = 0."""
    q = [0.0, 0.0]
    world = np.array(post(client, "/robots/planar2/jacobian", q=q)["jacobian"])
    np.testing.assert_allclose(world[:, 0], [0, 2, 0, 0, 0, 1], atol=1e-12)
    spatial = np.array(post(client, "/robots/planar2/jacobian", q=q, reference="spatial")["jacobian"])
    np.testing.assert_allclose(spatial[:, 0], [0, 0, 0, 0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(spatial[:, 1], [0, -1, 0, 0, 0, 1], atol=1e-12)  # axis 2 at x = 1: v = −ω × r
    q = [np.pi / 2, 0.0]  # tip at y = 2, tip x axis along world y
    local = np.array(post(client, "/robots/planar2/jacobian", q=q, reference="local")["jacobian"])
    np.testing.assert_allclose(local[:, 0], [0, 2, 0, 0, 0, 1], atol=1e-12)
    world = np.array(post(client, "/robots/planar2/jacobian", q=q)["jacobian"])
    np.testing.assert_allclose(world[:, 0], [-2, 0, 0, 0, 0, 1], atol=1e-12)
    body = post(client, "/robots/planar2/jacobian", q=q, expressed_in="link1")
    np.testing.assert_allclose(np.array(body["jacobian"])[:, 0], [0, 2, 0, 0, 0, 1], atol=1e-12)
    assert body["rows"] == ["vx", "vy", "vz", "wx", "wy", "wz"] and body["joint_names"] == ["joint1", "joint2"]


@pytest.mark.parametrize("name", ["puma560", "ur5", "panda", "pr2", "kinova", "double_pendulum_continuous"])
def test_http_jacobian_every_reference_matches_reference(client: TestClient, name: str) -> None:
    robot, chain = builtin(name), reference_chain(name)
    rng = np.random.default_rng(1)
    point = [0.0, 0.05, 0.12]
    for _ in range(3):
        q = random_q(robot, rng)
        fk = rc.forward_kinematics(chain, q)
        tip = robot.tip_frame

        def by(q: np.ndarray = q, **kw: object) -> np.ndarray:
            return np.array(post(client, f"/robots/{name}/jacobian", q=q.tolist(), **kw)["jacobian"])

        np.testing.assert_allclose(by(), rc.geometric_jacobian(chain, q, tip), atol=1e-9)
        np.testing.assert_allclose(by(reference="local"), rc.velocity_propagation_jacobian(chain, q, tip)[0], atol=1e-9)
        np.testing.assert_allclose(by(reference="spatial"), rc.spatial_jacobian(chain, q, tip), atol=1e-9)
        np.testing.assert_allclose(by(point=point), rc.geometric_jacobian(chain, q, tip, np.array(point)), atol=1e-9)
        other = robot.frames[0]
        R = fk[other][:3, :3]
        blk = np.block([[R.T, np.zeros((3, 3))], [np.zeros((3, 3)), R.T]])
        np.testing.assert_allclose(by(expressed_in=other), blk @ rc.geometric_jacobian(chain, q, tip), atol=1e-9)


def test_joint_values_by_name_and_batches(client: TestClient) -> None:
    names = builtin("ur5").joint_names
    q = [0.1, -0.5, 0.7, 0.2, 1.0, -0.3]
    by_list = post(client, "/robots/ur5/jacobian", q=q)
    by_name = post(client, "/robots/ur5/jacobian", q=dict(zip(names, q, strict=True)))
    assert by_list["jacobian"] == by_name["jacobian"]
    batch = post(client, "/robots/ur5/jacobian", qs=[q, [0] * 6, dict(zip(names, q, strict=True))])
    assert len(batch["jacobian"]) == 3 and len(batch["pose"]) == 3
    assert batch["jacobian"][0] == by_list["jacobian"] == batch["jacobian"][2]
    lean = post(client, "/robots/ur5/jacobian", qs=[q, [0] * 6], include_pose=False)
    assert lean["pose"] is None and lean["jacobian"][0] == by_list["jacobian"]
    fk = post(client, "/robots/ur5/fk", qs=[q, [0] * 6])
    assert isinstance(fk["poses"], list) and len(fk["poses"]) == 2


def test_continuous_joints_take_angles(client: TestClient) -> None:
    """double_pendulum_continuous: angles in, Pinocchio's (cos, sin) stays inside; same answer as the revolute twin."""
    q = [2.5, -1.2]
    a = post(client, "/robots/double_pendulum_continuous/jacobian", q=q)
    b = post(client, "/robots/double_pendulum/jacobian", q=q)
    np.testing.assert_allclose(a["jacobian"], b["jacobian"], atol=1e-12)
    np.testing.assert_allclose(a["pose"]["matrix"], b["pose"]["matrix"], atol=1e-12)


def test_mimic_joint_robot_matches_reference(client: TestClient) -> None:
    robot_id = client.post("/robots", json={"urdf": MIMIC_URDF, "tip_frame": "c"}).json()["id"]
    urdf = yourdfpy.URDF.load(io.BytesIO(MIMIC_URDF.encode()), build_scene_graph=False, load_meshes=False)
    chain = chain_from_urdf_joints(urdf_rows(urdf), ["j1", "j2", "j4"])
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = rng.uniform(-1.5, 1.5, 3)
        body = post(client, f"/robots/{robot_id}/jacobian", q=q.tolist())
        np.testing.assert_allclose(body["jacobian"], rc.geometric_jacobian(chain, q, "c"), atol=1e-9)
        np.testing.assert_allclose(body["pose"]["matrix"], rc.forward_kinematics(chain, q)["c"], atol=1e-9)


Q_MIMIC = [0.3, 0.5]


@pytest.mark.parametrize(
    "extra",
    [{}, {"reference": "local"}, {"reference": "spatial"}, {"point": [0.05, -0.02, 0.1]}],
    ids=["world", "local", "spatial", "point"],
)
def test_jacobian_of_a_serial_chain_with_a_mimic_joint(client: TestClient, extra: dict) -> None:
    """A serial chain whose last moving joint mimics an earlier one: every joint supports the tip, and Pinocchio's
    data.J has one column per joint including the mimic one (nvExtended = 3 here, nv = 2), which a (6, nv) copy of
    it cannot take. Expected: 200 and the textbook Jacobian, whose j2 column carries the mimic's 2x contribution."""
    robot = load_robot(client, urdf=MIMIC_CHAIN, tip_frame="tip")
    chain = urdf_reference(MIMIC_CHAIN, [j["name"] for j in robot["joints"]])
    r = quiet(client).post(f"/robots/{robot['id']}/jacobian", json={"q": Q_MIMIC, **extra})
    assert r.status_code == 200, r.text[:300]
    q = np.array(Q_MIMIC)
    point = np.array(extra["point"]) if "point" in extra else None
    J_world = rc.geometric_jacobian(chain, q, "tip", point)
    if extra.get("reference") == "local":
        R = rc.forward_kinematics(chain, q)["tip"][:3, :3]
        expected = np.vstack([R.T @ J_world[:3], R.T @ J_world[3:]])
    elif extra.get("reference") == "spatial":
        expected = rc.spatial_jacobian(chain, q, "tip")
    else:
        expected = J_world
    np.testing.assert_allclose(np.array(r.json()["jacobian"]), expected, atol=1e-9)


@pytest.mark.parametrize(
    "path,body",
    [
        ("velocity", {"q": Q_MIMIC, "qdot": [1.0, 0.0]}),
        ("torques", {"q": Q_MIMIC, "wrench": [1.0, 0, 0, 0, 0, 0]}),
        ("conditioning", {"q": Q_MIMIC}),
        ("inverse-velocity", {"q": Q_MIMIC, "twist": [0.1, 0, 0, 0, 0, 0], "axes": [True, False, False, False, False, False]}),
        ("jacobian", {"qs": [Q_MIMIC, Q_MIMIC]}),
        ("ik", {"targets": [{"translation": [0.5, 0.0, 0.3]}] * 2, "axes": [True, False, True, False, False, False]}),
    ],
)
def test_every_jacobian_endpoint_answers_on_a_serial_chain_with_a_mimic_joint(client: TestClient, path: str, body: dict) -> None:
    """Every endpoint built on the frame Jacobians (velocity, torques, conditioning, inverse velocity, batches, IK
    restarts and batches) answers on that chain: 200 (the contract: never a 500 for a client's input)."""
    robot = load_robot(client, urdf=MIMIC_CHAIN, tip_frame="tip")
    r = quiet(client).post(f"/robots/{robot['id']}/{path}", json=body)
    assert r.status_code == 200, r.text[:300]


@pytest.mark.parametrize("kind", ["rpy", "rpy_xyz", "euler_zyz"])
def test_analytical_jacobian_is_the_derivative_of_the_angles(client: TestClient, kind: str) -> None:
    chain = reference_chain("puma560")
    q = np.array([0.3, 0.5, -0.4, 0.8, 0.6, -0.2])
    body = post(client, "/robots/puma560/jacobian", q=q.tolist(), kind="analytical", orientation=kind)
    phi = np.array(body["angles"])
    np.testing.assert_allclose(rotations.matrix_from_angles(kind, phi), np.array(body["pose"]["rotation"]), atol=1e-12)

    def angles(x: np.ndarray) -> np.ndarray:
        return rotations.angles_from_matrix(kind, rc.forward_kinematics(chain, x)["tool"][:3, :3])

    assert body["rows"] == ["vx", "vy", "vz", "wx", "wy", "wz"] and len(body["angle_rows"]) == 3
    J_A = np.array(body["jacobian"])
    np.testing.assert_allclose(J_A[3:], central_difference(angles, q), atol=1e-7)
    np.testing.assert_allclose(J_A[:3], rc.geometric_jacobian(chain, q, "tool")[:3], atol=1e-12)


def test_analytical_jacobian_at_representation_singularity_is_422(client: TestClient) -> None:
    # planar2 tool z stays along world z: ZYZ ϑ = 0
    r = client.post("/robots/planar2/jacobian", json={"q": [0.3, 0.2], "kind": "analytical", "orientation": "euler_zyz"})
    assert r.status_code == 422 and "representation singularity" in r.json()["detail"]
    # puma tool pointing along world z... pitch = ±90° for the URDF rpy: rotate the tool about y by 90°
    table = {"name": "pitch", "links": [{"type": "revolute", "a": 0, "alpha": np.pi / 2, "d": 0}]}
    rid = client.post("/robots", json={"dh": table}).json()["id"]
    r = client.post(f"/robots/{rid}/jacobian", json={"q": [0.0], "kind": "analytical", "orientation": "rpy_xyz"})
    assert r.status_code == 200
    r = client.post(f"/robots/{rid}/jacobian", json={"q": [0.0], "kind": "analytical", "orientation": "rpy"})
    assert r.status_code == 200
    bad = client.post(
        f"/robots/{rid}/jacobian", json={"qs": [[0.0], [np.pi / 2]], "kind": "analytical", "orientation": "rpy_xyz"}
    )
    assert bad.status_code == 422 and "qs[1]" in bad.json()["detail"]


@pytest.mark.parametrize(
    "name,extra",
    [
        ("puma560", {}),
        ("puma560", {"reference": "local"}),
        ("puma560", {"reference": "spatial"}),
        ("ur5", {"point": [0.02, 0.0, 0.1]}),
        ("ur5", {"reference": "local", "point": [0.02, 0.0, 0.1]}),
        ("pr2", {"expressed_in": "r_upper_arm_link"}),
        ("panda", {"kind": "analytical", "orientation": "rpy"}),
        ("stanford", {"kind": "analytical", "orientation": "euler_zyz", "reference": "local"}),
    ],
)
def test_jacobian_dot_matches_finite_differences(client: TestClient, name: str, extra: dict) -> None:
    robot = builtin(name)
    rng = np.random.default_rng(9)
    q = random_q(robot, rng) * 0.8
    qdot = rng.normal(size=robot.dof)
    body = post(client, f"/robots/{name}/jacobian", q=q.tolist(), qdot=qdot.tolist(), **extra)
    h = 1e-6
    plus = post(client, f"/robots/{name}/jacobian", q=(q + h * qdot).tolist(), **extra)["jacobian"]
    minus = post(client, f"/robots/{name}/jacobian", q=(q - h * qdot).tolist(), **extra)["jacobian"]
    numeric = (np.array(plus) - np.array(minus)) / (2 * h)
    np.testing.assert_allclose(body["jacobian_dot"], numeric, atol=2e-7)


def test_bad_compute_input_is_4xx_with_a_clear_message(client: TestClient) -> None:
    def detail(path: str, body: dict, code: int = 422) -> str:
        r = client.post(path, json=body)
        assert r.status_code == code, r.text
        return str(r.json()["detail"])

    msg = detail("/robots/ur5/jacobian", {"q": [0] * 5})
    assert "q has 5 values" in msg and "shoulder_pan_joint" in msg
    assert "qs[1] has 2 values" in detail("/robots/ur5/jacobian", {"qs": [[0] * 6, [0, 0]]})
    assert "missing" in detail("/robots/ur5/jacobian", {"q": {"shoulder_pan_joint": 0}})
    assert "tool0" in detail("/robots/ur5/jacobian", {"q": [0] * 6, "frame": "tool00"}, 404)
    assert "tool0" in detail("/robots/ur5/fk", {"q": [0] * 6, "frames": ["tool00"]}, 404)
    assert "expressed_in" in detail("/robots/ur5/jacobian", {"q": [0] * 6, "expressed_in": "nowhere"}, 404)
    detail("/robots/ur5/jacobian", {"q": [0] * 6, "qs": [[0] * 6]})
    detail("/robots/ur5/jacobian", {})
    detail("/robots/ur5/jacobian", {"q": [0] * 6, "reference": "body"})
    detail("/robots/ur5/jacobian", {"q": [0] * 6, "point": [0, 0]})
    detail("/robots/ur5/jacobian", {"q": [0] * 6, "reference": "local", "expressed_in": "base_link"})
    detail("/robots/ur5/jacobian", {"q": [0] * 6, "qdot": [0] * 4})
    detail("/robots/ur5/jacobian", {"q": "zero"})
    r = client.post("/robots/ur5/jacobian", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422


def test_one_dof_robot_keeps_6x1(client: TestClient) -> None:
    rid = client.post("/robots", json={"dh": {"name": "one", "links": [{"a": 0.5, "alpha": 0}]}}).json()["id"]
    J = post(client, f"/robots/{rid}/jacobian", q=[0.0])["jacobian"]
    assert np.array(J).shape == (6, 1)
    np.testing.assert_allclose(np.array(J)[:, 0], [0, 0.5, 0, 0, 0, 1], atol=1e-12)
