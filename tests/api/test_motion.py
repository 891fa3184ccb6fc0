"""/velocity, /inverse-velocity, /transforms/*, /torques against the reference and the seeds' numbers.

Craig's force propagation is checked on every built-in, the 48 example-robot-data robots beyond the curated arms
included (~6 s more for the file); the potential-energy gradient stays on five arms (yourdfpy's inertials)."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.reference import chain as rc
from app.reference import rotations, transforms
from app.reference.numeric import central_difference
from app.registry.catalog import catalog

from ..conftest import BUILTINS, MIMIC_CHAIN, URDF_BUILTINS, builtin, load_robot, random_q, reference_chain, urdf_reference

QN = np.array([0, np.pi / 4, np.pi, 0, np.pi / 4, 0])
QR = np.array([0, np.pi / 2, -np.pi / 2, 0, 0, 0])


def post(client: TestClient, path: str, code: int = 200, **body: object) -> dict:
    r = client.post(path, json=body)
    assert r.status_code == code, r.text
    return r.json()


def blkdiag(R: np.ndarray) -> np.ndarray:
    return np.block([[R, np.zeros((3, 3))], [np.zeros((3, 3)), R]])


# ----------------------------------------------------------------------------- velocity
@pytest.mark.parametrize("name", ["puma560", "stanford", "ur5", "baxter"])
def test_velocity_is_j_times_qdot(client: TestClient, name: str) -> None:
    robot, chain = builtin(name), reference_chain(name)
    rng = np.random.default_rng(2)
    for _ in range(3):
        q, qdot = random_q(robot, rng), rng.normal(size=robot.dof)
        for ref, expected in (
            ("world", rc.geometric_jacobian(chain, q, robot.tip_frame) @ qdot),
            ("local", rc.velocity_propagation_jacobian(chain, q, robot.tip_frame)[0] @ qdot),
            ("spatial", rc.spatial_jacobian(chain, q, robot.tip_frame) @ qdot),
        ):
            body = post(client, f"/robots/{name}/velocity", q=q.tolist(), qdot=qdot.tolist(), reference=ref)
            np.testing.assert_allclose(body["twist"], expected, atol=1e-9)
    batch = post(client, f"/robots/{name}/velocity", qs=[q.tolist()] * 2, qdots=[qdot.tolist(), (2 * qdot).tolist()])
    np.testing.assert_allclose(batch["twist"][1], 2 * np.array(batch["twist"][0]), atol=1e-12)


def test_velocity_on_a_serial_chain_with_a_mimic_joint_is_the_textbook_one(client: TestClient) -> None:
    """/velocity = J·q̇ with the mimic's contribution (at q̇ = [0, 1] the mimic joint j3 turns at 2 rad/s)."""
    robot = load_robot(client, urdf=MIMIC_CHAIN, tip_frame="tip")
    chain = urdf_reference(MIMIC_CHAIN, [j["name"] for j in robot["joints"]])
    body = post(client, f"/robots/{robot['id']}/velocity", q=[0.3, 0.5], qdot=[0.0, 1.0])
    expected = rc.geometric_jacobian(chain, np.array([0.3, 0.5]), "tip") @ np.array([0.0, 1.0])
    np.testing.assert_allclose(body["twist"], expected, atol=1e-9)


# ----------------------------------------------------------------------------- inverse velocity
def test_inverse_velocity_near_puma_wrist_singularity_seed004(client: TestClient) -> None:
    q = QR.copy()
    q[4] = np.radians(5)
    body = post(client, "/robots/puma560/inverse-velocity", q=q.tolist(), twist=[0, 0, 0.1, 0, 0, 0])
    np.testing.assert_allclose(body["qdot"], [0, -4.9261, 9.8522, 0, -4.9261, 0], atol=5e-5)
    np.testing.assert_allclose(body["achieved_twist"], [0, 0, 0.1, 0, 0, 0], atol=1e-12)
    assert body["residual"] < 1e-12


def test_selected_axes_for_the_underactuated_two_link_seed004(client: TestClient) -> None:
    full = post(client, "/robots/planar2/inverse-velocity", q=[1, 1], twist=[0.1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(full["qdot"], [-0.0698, 0.0431], atol=5e-5)
    assert full["residual"] > 0.01  # J⁺ cannot meet vx alone: it reports the miss
    xy = post(client, "/robots/planar2/inverse-velocity", q=[1, 1], twist=[0.1, 0, 0, 0, 0, 0], axes=[True, True] + [False] * 4)
    np.testing.assert_allclose(xy["achieved_twist"][:2], [0.1, 0], atol=1e-12)
    np.testing.assert_allclose(xy["achieved_twist"][5], -0.0642, atol=5e-5)
    assert xy["residual"] < 1e-12


@pytest.mark.parametrize("name,q", [("p8", np.concatenate([[0, 0], QN])), ("panda", None)])
def test_null_space_motion_keeps_the_tip_still(client: TestClient, name: str, q: np.ndarray | None) -> None:
    robot = builtin(name)
    if q is None:
        q = random_q(robot, np.random.default_rng(0)) * 0.5
    null = np.zeros(robot.dof)
    null[4] = -0.1
    body = post(client, f"/robots/{name}/inverse-velocity", q=q.tolist(), twist=[0] * 6, qdot_null=null.tolist())
    qdot = np.array(body["qdot"])
    J = rc.geometric_jacobian(reference_chain(name), q, robot.tip_frame)
    assert np.linalg.norm(J @ qdot) < 1e-10
    assert np.linalg.norm(qdot) > 1e-3
    moving = post(
        client, f"/robots/{name}/inverse-velocity", q=q.tolist(), twist=[0.2, 0.2, 0.2, 0, 0, 0], qdot_null=null.tolist()
    )
    np.testing.assert_allclose(moving["achieved_twist"], [0.2, 0.2, 0.2, 0, 0, 0], atol=1e-10)


def test_damped_least_squares_at_an_exact_singularity(client: TestClient) -> None:
    q = QR.tolist()  # q5 = 0: joints 4 and 6 aligned
    body = post(client, "/robots/puma560/inverse-velocity", q=q, twist=[0, 0, 0.1, 0, 0.1, 0], method="dls", damping=0.05)
    qdot = np.array(body["qdot"])
    assert np.all(np.isfinite(qdot)) and np.linalg.norm(qdot) < 100
    J = rc.geometric_jacobian(reference_chain("puma560"), QR, "tool")
    V = np.array([0, 0, 0.1, 0, 0.1, 0])
    np.testing.assert_allclose(qdot, J.T @ np.linalg.solve(J @ J.T + 0.05**2 * np.eye(6), V), atol=1e-10)
    np.testing.assert_allclose(body["achieved_twist"], J @ qdot, atol=1e-12)
    assert body["residual"] == pytest.approx(np.linalg.norm(V - J @ qdot), abs=1e-12)


# ----------------------------------------------------------------------------- frame transforms
def random_pose(rng: np.random.Generator) -> np.ndarray:
    return rotations.homogeneous(rotations.rot_axis(rng.normal(size=3), rng.uniform(-3, 3)), rng.normal(size=3))


def test_twist_and_wrench_transforms_match_craig_and_are_dual(client: TestClient) -> None:
    rng = np.random.default_rng(8)
    for _ in range(10):
        T = random_pose(rng)
        V, F = rng.normal(size=6), rng.normal(size=6)
        tw = post(client, "/transforms/twist", pose={"matrix": T.tolist()}, twist=V.tolist())
        wr = post(client, "/transforms/wrench", pose={"matrix": T.tolist()}, wrench=F.tolist())
        Mv, Mf = np.array(tw["matrix"]), np.array(wr["matrix"])
        np.testing.assert_allclose(Mv, transforms.velocity_transform(T), atol=1e-12)
        np.testing.assert_allclose(Mf, transforms.force_transform(T), atol=1e-12)
        np.testing.assert_allclose(Mf, np.linalg.inv(Mv).T, atol=1e-10)
        assert np.dot(wr["wrench"], tw["twist"]) == pytest.approx(F @ V, abs=1e-10)  # power is invariant
        rot = post(client, "/transforms/twist", pose={"matrix": T.tolist()}, twist=V.tolist(), mode="rotate")
        np.testing.assert_allclose(rot["twist"], blkdiag(T[:3, :3]) @ V, atol=1e-12)


def test_transform_halves_land_where_the_contract_says(client: TestClient) -> None:
    """[1,2,3 | 4,5,6] through a pure translation: v picks up p × ω, ω stays; f stays, n picks up p × f."""
    pose = {"translation": [1, 0, 0]}
    tw = post(client, "/transforms/twist", pose=pose, twist=[1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(tw["twist"], [1 + 0, 2 - 6, 3 + 5, 4, 5, 6], atol=1e-12)
    wr = post(client, "/transforms/wrench", pose=pose, wrench=[1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(wr["wrench"], [1, 2, 3, 4 + 0, 5 - 3, 6 + 2], atol=1e-12)


def test_wrench_displaced_two_metres_seed004(client: TestClient) -> None:
    body = post(client, "/transforms/wrench", pose={"translation": [2, 0, 0]}, wrench=[0, 3, 0, 0, 0, 0])
    np.testing.assert_allclose(body["wrench"], [0, 3, 0, 0, 0, 6], atol=1e-12)


def test_bad_transform_poses_are_422(client: TestClient) -> None:
    for pose in ({"rotation": [[1, 0, 0], [0, 2, 0], [0, 0, 1]]}, {"quaternion": [1, 1, 0, 0]}, {"matrix": [[1, 0], [0, 1]]}):
        post(client, "/transforms/twist", code=422, pose=pose, twist=[0] * 6)
    post(client, "/transforms/wrench", code=422, pose={}, wrench=[0] * 5)
    r = client.post(
        "/transforms/wrench",
        content=b'{"pose": {}, "wrench": [0, 0, 0, 0, 0, NaN]}',
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422


def test_robot_frame_transforms(client: TestClient) -> None:
    robot, chain = builtin("ur5"), reference_chain("ur5")
    q = random_q(robot, np.random.default_rng(3))
    fk = rc.forward_kinematics(chain, q)
    T_AB = np.linalg.inv(fk["base_link"]) @ fk["tool0"]
    V = np.array([1, 2, 3, 4, 5, 6.0])
    tw = post(client, "/robots/ur5/transforms/twist", q=q.tolist(), from_frame="tool0", to_frame="base_link", twist=V.tolist())
    np.testing.assert_allclose(tw["twist"], transforms.velocity_transform(T_AB) @ V, atol=1e-10)
    wr = post(client, "/robots/ur5/transforms/wrench", q=q.tolist(), from_frame="tool0", to_frame="base_link", wrench=V.tolist())
    np.testing.assert_allclose(wr["wrench"], transforms.force_transform(T_AB) @ V, atol=1e-10)
    # the local tip twist moved to the world-aligned frame at the base equals the spatial twist
    J_local = rc.velocity_propagation_jacobian(chain, q, "tool0")[0]
    qdot = np.random.default_rng(4).normal(size=6)
    T_W = fk["tool0"]
    spatial = post(client, "/transforms/twist", pose={"matrix": T_W.tolist()}, twist=(J_local @ qdot).tolist())["twist"]
    np.testing.assert_allclose(spatial, rc.spatial_jacobian(chain, q, "tool0") @ qdot, atol=1e-10)
    post(
        client, "/robots/ur5/transforms/twist", code=404, q=q.tolist(), from_frame="tool9", to_frame="base_link", twist=V.tolist()
    )
    post(
        client,
        "/robots/ur5/transforms/twist",
        code=422,
        q=q.tolist(),
        from_frame="tool0",
        to_frame="base_link",
        wrench=V.tolist(),
    )


# ----------------------------------------------------------------------------- torques
def test_puma_torque_seed004(client: TestClient) -> None:
    body = post(client, "/robots/puma560/torques", q=QN.tolist(), wrench=[0, 20, 0, 0, 0, 0])
    np.testing.assert_allclose(body["tau"], [11.9261, 0, 0, 0, 0, 0], atol=5e-5)


@pytest.mark.parametrize("name", BUILTINS)
def test_torques_equal_craig_force_propagation(client: TestClient, name: str) -> None:
    """τ from Craig's inward propagation = the service's Jᵀ·F, in world and local references, and per-joint wrenches."""
    robot, chain = builtin(name), reference_chain(name)
    rng = np.random.default_rng(21)
    tip = robot.tip_frame
    index = {j.name: i for i, j in enumerate(chain.joints)}
    Q = [random_q(robot, rng) for _ in range(20)]
    F = rng.normal(size=(20, 6))
    world = post(client, f"/robots/{name}/torques", qs=[q.tolist() for q in Q], wrenches=F.tolist(), joint_wrenches=True)
    local = post(client, f"/robots/{name}/torques", qs=[q.tolist() for q in Q], wrenches=F.tolist(), reference="local")
    for b, q in enumerate(Q):
        R = rc.forward_kinematics(chain, q)[tip][:3, :3]
        tau_w, transmitted = rc.static_force_propagation(chain, q, tip, blkdiag(R.T) @ F[b])
        tau_l, _ = rc.static_force_propagation(chain, q, tip, F[b])
        np.testing.assert_allclose(world["tau"][b], tau_w, atol=1e-9)
        np.testing.assert_allclose(local["tau"][b], tau_l, atol=1e-9)
        for k, joint in enumerate(robot.joints):
            expected = transmitted.get(index[joint.name], np.zeros(6))
            np.testing.assert_allclose(world["joint_wrenches"][b][k], expected, atol=1e-9, err_msg=joint.name)


def test_torques_at_a_tool_point_and_spatial(client: TestClient) -> None:
    chain = reference_chain("ur5")
    q = random_q(builtin("ur5"), np.random.default_rng(5))
    F = np.array([3.0, -1, 2, 0.5, 0.1, -0.2])
    point = [0, 0, 0.15]
    body = post(client, "/robots/ur5/torques", q=q.tolist(), wrench=F.tolist(), point=point)
    np.testing.assert_allclose(body["tau"], rc.geometric_jacobian(chain, q, "tool0", np.array(point)).T @ F, atol=1e-9)
    body = post(client, "/robots/ur5/torques", q=q.tolist(), wrench=F.tolist(), reference="spatial")
    np.testing.assert_allclose(body["tau"], rc.spatial_jacobian(chain, q, "tool0").T @ F, atol=1e-9)


def potential_energy(name: str, q: np.ndarray) -> float:
    """V(q) = −Σ mᵢ·gᵀ·cᵢ(q), g = [0, 0, −9.81], from yourdfpy's inertials and the reference FK."""
    urdf = yourdfpy.URDF.load(str(catalog()[name].path), build_scene_graph=False, load_meshes=False)
    fk = rc.forward_kinematics(reference_chain(name), q)
    V = 0.0
    for link in urdf.robot.links:
        if link.inertial is None or not link.inertial.mass:
            continue
        origin = link.inertial.origin if link.inertial.origin is not None else np.eye(4)
        com = (fk[link.name] @ origin)[:3, 3]
        V += link.inertial.mass * 9.81 * com[2]
    return V


@pytest.mark.parametrize("name", ["ur5", "panda", "kinova", "double_pendulum_continuous", "pr2"])
def test_gravity_torques_are_the_gradient_of_potential_energy(client: TestClient, name: str) -> None:
    robot = builtin(name)
    q = random_q(robot, np.random.default_rng(6))
    body = post(client, f"/robots/{name}/torques", q=q.tolist(), wrench=[0] * 6, gravity=True)
    np.testing.assert_allclose(body["tau"], central_difference(lambda x: np.array([potential_energy(name, x)]), q)[0], atol=1e-5)
    F = [0, 0, -10.0, 0, 0, 0]
    both = post(client, f"/robots/{name}/torques", q=q.tolist(), wrench=F, gravity=True)
    alone = post(client, f"/robots/{name}/torques", q=q.tolist(), wrench=F)
    np.testing.assert_allclose(np.array(both["tau"]) - alone["tau"], body["tau"], atol=1e-9)


def test_gravity_without_inertia_is_422(client: TestClient) -> None:
    r = client.post("/robots/planar2/torques", json={"q": [0, 0], "wrench": [0] * 6, "gravity": True})
    assert r.status_code == 422 and "inertial" in r.json()["detail"]


def test_gravity_joint_wrenches_hold_the_links(client: TestClient) -> None:
    """With no tip load, the first joint's transmitted force carries the whole arm's weight."""
    robot = builtin("ur5")
    body = post(client, "/robots/ur5/torques", q=[0] * 6, wrench=[0] * 6, gravity=True, joint_wrenches=True)
    f1_local = np.array(body["joint_wrenches"][0][:3])
    mass_below = sum(robot.model.inertias[j].mass for j in range(1, robot.model.njoints))
    assert np.linalg.norm(f1_local) == pytest.approx(mass_below * 9.81, rel=1e-9)


def test_urdf_builtins_all_have_inertia() -> None:
    assert all(builtin(n).has_inertia for n in URDF_BUILTINS)
