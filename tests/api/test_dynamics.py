"""The dynamics endpoints over HTTP: identities that catch frame and sign errors a reference could share.

/inverse-dynamics at rest = /torques with gravity; forward ∘ inverse = identity; M symmetric positive definite;
Ṁ − 2C skew-symmetric (Ṁ by central differences); g the gradient of the potential energy; a point payload adds
exactly Jᵥᵀ·(−m·g); explicit payloads equal a model copy that carries them; 422s and 413s at the door. Robots with
mimic joints mid-chain (URDF axes that are not unit length or not along z, joint origins with rpy, fixed joints
between movable ones, prismatic and continuous joints, multipliers ≠ 1, negative too, offsets ≠ 0) against the
Newton–Euler reference of app/reference.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from fastapi.testclient import TestClient

from app.kinematics import dynamics as dyn
from app.reference import dynamics as rd

from ..conftest import builtin, client_with, load_robot, mimic_heavy_urdf, random_q, reference_chain, urdf_reference
from .test_npy import npy_bytes

ARMS = ["ur5", "panda", "kinova", "puma560", "stanford", "pr2"]  # DH, URDF, continuous joints, mimic joints, a tree
G = np.array([0.0, 0.0, -9.81])


def post(client: TestClient, path: str, **body: Any) -> dict[str, Any]:
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    return r.json()


def qs_for(name: str, n: int = 4, seed: int = 0) -> np.ndarray:
    robot, rng = builtin(name), np.random.default_rng(seed)
    return np.array([random_q(robot, rng) for _ in range(n)])


@pytest.mark.parametrize("name", ARMS)
def test_inverse_dynamics_at_rest_is_torques_with_gravity(client: TestClient, name: str) -> None:
    Q = qs_for(name)
    wrench = [3.0, -2.0, 5.0, 0.2, -0.1, 0.3]
    for reference in ("world", "local", "spatial"):
        extra = {"wrench": wrench, "reference": reference, "point": [0, 0, 0.05]}
        payload = {"mass": 1.5, "com": [0, 0.01, 0.03]}
        gravity_vector = [0.5, 0.0, -9.0]
        tau = post(
            client, f"/robots/{name}/inverse-dynamics", qs=Q.tolist(), **extra, payload=payload, gravity_vector=gravity_vector
        )["tau"]
        held = post(
            client,
            f"/robots/{name}/torques",
            qs=Q.tolist(),
            **extra,
            gravity=True,
            payload=payload,
            gravity_vector=gravity_vector,
        )
        np.testing.assert_allclose(tau, held["tau"], atol=1e-10)


@pytest.mark.parametrize("name", ARMS)
def test_forward_dynamics_inverts_inverse_dynamics(client: TestClient, name: str) -> None:
    Q = qs_for(name, seed=1)
    rng = np.random.default_rng(2)
    V, A = rng.uniform(-1, 1, Q.shape), rng.uniform(-2, 2, Q.shape)
    for extra in ({}, {"wrench": [1, 2, 3, 0.1, 0.2, 0.3], "payload": {"mass": 0.7}, "gravity_vector": [0, 9.81, 0]}):
        tau = post(client, f"/robots/{name}/inverse-dynamics", qs=Q.tolist(), qdots=V.tolist(), qddots=A.tolist(), **extra)["tau"]
        qddot = post(client, f"/robots/{name}/forward-dynamics", qs=Q.tolist(), qdots=V.tolist(), taus=tau, **extra)["qddot"]
        np.testing.assert_allclose(qddot, A, atol=1e-8)


@pytest.mark.parametrize("name", ARMS)
def test_mass_matrix_is_symmetric_positive_definite(client: TestClient, name: str) -> None:
    Q = qs_for(name, n=6, seed=3)
    M = np.array(post(client, f"/robots/{name}/mass-matrix", qs=Q.tolist())["mass_matrix"])
    assert M.shape == (6, builtin(name).dof, builtin(name).dof)
    np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))
    assert (np.linalg.eigvalsh(M) > 0).all()


@pytest.mark.parametrize("name", ARMS)
def test_mdot_minus_2c_is_skew_symmetric(client: TestClient, name: str) -> None:
    robot = builtin(name)
    rng = np.random.default_rng(4)
    q, v = random_q(robot, rng), rng.uniform(-1, 1, robot.dof)
    h = 1e-6
    payload = {"mass": 1.2, "com": [0.01, 0, 0.04], "inertia": [[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.03]]}
    for extra in ({}, {"payload": payload}):
        terms = post(client, f"/robots/{name}/dynamics-terms", q=q.tolist(), qdot=v.tolist(), **extra)
        ahead = post(client, f"/robots/{name}/mass-matrix", q=(q + h * v).tolist(), **extra)["mass_matrix"]
        behind = post(client, f"/robots/{name}/mass-matrix", q=(q - h * v).tolist(), **extra)["mass_matrix"]
        M_dot = (np.array(ahead) - np.array(behind)) / (2 * h)
        C = np.array(terms["coriolis_matrix"])
        N = M_dot - 2 * C
        scale = max(1.0, float(np.abs(M_dot).max()))
        np.testing.assert_allclose(N, -N.T, atol=1e-6 * scale)
        np.testing.assert_allclose(C @ v + terms["gravity_torques"], terms["nonlinear_effects"], atol=1e-10)
        np.testing.assert_allclose(
            terms["mass_matrix"], post(client, f"/robots/{name}/mass-matrix", q=q.tolist(), **extra)["mass_matrix"]
        )


@pytest.mark.parametrize("name", ["ur5", "panda", "stanford", "puma560"])
def test_gravity_torques_are_the_gradient_of_the_potential_energy(client: TestClient, name: str) -> None:
    """g(q) = ∂U/∂q with U = −Σ mᵢ·gᵀ·p_Cᵢ, for a tilted gravity vector too (central differences of the reference U)."""
    robot, chain = builtin(name), reference_chain(name)
    q = random_q(robot, np.random.default_rng(5))
    for gravity in (G, np.array([2.0, -1.0, -9.0])):
        g = post(client, f"/robots/{name}/dynamics-terms", q=q.tolist(), gravity_vector=gravity.tolist())["gravity_torques"]
        h = 1e-6
        grad = [
            (rd.potential_energy(chain, q + h * e, gravity) - rd.potential_energy(chain, q - h * e, gravity)) / (2 * h)
            for e in np.eye(robot.dof)
        ]
        np.testing.assert_allclose(g, grad, atol=1e-6)


@pytest.mark.parametrize("name", ["ur5", "panda", "puma560", "kinova"])
def test_a_point_payload_adds_jv_transpose_times_its_weight(client: TestClient, name: str) -> None:
    Q = qs_for(name, seed=6)
    com, mass = [0.02, -0.03, 0.1], 2.0
    gravity = np.array([0.3, -0.4, -9.7])
    base = dict(qs=Q.tolist(), wrench=[0] * 6, gravity=True, gravity_vector=gravity.tolist())
    plain = np.array(post(client, f"/robots/{name}/torques", **base)["tau"])
    loaded = np.array(post(client, f"/robots/{name}/torques", **base, payload={"mass": mass, "com": com})["tau"])
    J = np.array(post(client, f"/robots/{name}/jacobian", qs=Q.tolist(), point=com, include_pose=False)["jacobian"])
    np.testing.assert_allclose(loaded - plain, np.einsum("bij,i->bj", J[:, :3], -mass * gravity), atol=1e-10)


@pytest.mark.parametrize("name", ["ur5", "panda", "pr2", "stanford"])
def test_explicit_payload_equals_a_model_copy_that_carries_it(name: str) -> None:
    """The payload added explicitly (external force, Jᵀ·Y·J, one more body in C) = Pinocchio on a copy of the model
    whose joint inertia includes it, for τ, M, C, g and q̈; the shared model is left as it was."""
    robot = builtin(name)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(7)
    frame = robot.frame_ids[robot.frames[len(robot.frames) * 2 // 3]]  # not the tip: another body of the tree
    Y = np.array([[0.02, 0.003, 0.0], [0.003, 0.01, 0.001], [0.0, 0.001, 0.03]])
    payload = dyn.payload_at(model, frame, 1.7, np.array([0.03, 0.0, -0.02]), Y)
    assert payload is not None
    inertias_before = [Yi.copy() for Yi in model.inertias]
    copy = pin.Model(model)
    copy.inertias[payload.joint_id] = copy.inertias[payload.joint_id] + payload.inertia
    copy_data = copy.createData()
    mimic = dyn.has_mimic(model)
    for _ in range(3):
        q = robot.configurations(random_q(robot, rng)[None])[0]
        v, a = rng.uniform(-1, 1, robot.dof), rng.uniform(-1, 1, robot.dof)
        tau = dyn.inverse_dynamics(model, data, q, v, a, payload)
        np.testing.assert_allclose(tau, dyn.inverse_dynamics(copy, copy_data, q, v, a), atol=1e-10)
        np.testing.assert_allclose(dyn.mass_matrix(model, data, q, payload), dyn.mass_matrix(copy, copy_data, q), atol=1e-12)
        C_copy = dyn.coriolis_matrix(copy, copy_data, q, v, None, mimic)
        np.testing.assert_allclose(dyn.coriolis_matrix(model, data, q, v, payload, mimic), C_copy, atol=1e-12)
        np.testing.assert_allclose(
            dyn.gravity_torques(model, data, q, payload), dyn.gravity_torques(copy, copy_data, q), atol=1e-10
        )
        np.testing.assert_allclose(dyn.forward_dynamics(model, data, q, v, tau, payload, mimic), a, atol=1e-8)
    assert all(np.array_equal(Yi, Y0) for Yi, Y0 in zip(model.inertias, inertias_before, strict=True))


def test_gravity_vector_leaves_the_shared_model_alone(client: TestClient) -> None:
    q = [0.1, -1.2, 1.0, -0.5, 1.3, 0.2]
    moon = post(client, "/robots/ur5/inverse-dynamics", q=q, gravity_vector=[0, 0, -1.62])
    earth = post(client, "/robots/ur5/inverse-dynamics", q=q)
    assert moon["gravity_vector"] == [0, 0, -1.62] and earth["gravity_vector"] == [0, 0, -9.81]
    np.testing.assert_allclose(np.array(moon["tau"]) * 9.81 / 1.62, earth["tau"], atol=1e-10)  # g(q) is linear in gravity
    np.testing.assert_array_equal(builtin("ur5").model.gravity.linear, G)
    free = post(client, "/robots/ur5/forward-dynamics", q=q, tau=[0] * 6, gravity_vector=[0, 0, 0])
    np.testing.assert_array_equal(free["qddot"], [0] * 6)  # at rest, no torque, no gravity: no motion


def test_payload_on_a_world_fixed_frame_changes_nothing(client: TestClient) -> None:
    q = [0.1, -1.2, 1.0, -0.5, 1.3, 0.2]
    plain = post(client, "/robots/ur5/inverse-dynamics", q=q)["tau"]
    assert post(client, "/robots/ur5/inverse-dynamics", q=q, payload={"mass": 5, "frame": "world"})["tau"] == plain


# ----------------------------------------------------------------------------- DH inertial data
PLANAR = {"type": "revolute", "a": 1.0, "alpha": 0.0}


def test_dh_inertia_forms_and_placement(client: TestClient) -> None:
    """A planar 2R with point masses m at the link ends (r = 0 in link frame {i}, at the end of link i in the
    standard convention): M₁₁ = (m₁ + m₂)l² + m₂l² + 2m₂l²cos q₂ (Craig eq. 6.60 with l₁ = l₂ = l)."""

    def table(inertia: Any) -> dict[str, Any]:
        return {"name": "two", "links": [{**PLANAR, "m": 2.0, "I": inertia}, {**PLANAR, "m": 1.0, "r": [0, 0, 0], "I": inertia}]}

    q2 = 0.7
    ids = [
        client.post("/robots", json={"dh": table(inertia)}).json()["id"]
        for inertia in ([0.1, 0.2, 0.3, 0, 0, 0], [[0.1, 0, 0], [0, 0.2, 0], [0, 0, 0.3]])
    ]
    M6, M33 = (np.array(post(client, f"/robots/{i}/mass-matrix", q=[0.3, q2])["mass_matrix"]) for i in ids)
    np.testing.assert_array_equal(M6, M33)
    m1, m2 = 2.0, 1.0
    expected = np.array(
        [[m1 + 2 * m2 + 2 * m2 * np.cos(q2) + 0.6, m2 + m2 * np.cos(q2) + 0.3], [m2 + m2 * np.cos(q2) + 0.3, m2 + 0.3]]
    )  # + Izz of each link about its own centre
    np.testing.assert_allclose(M6, expected, atol=1e-12)


@pytest.mark.parametrize(
    ("link", "needle"),
    [
        ({"r": [0, 0, 0.1]}, "give m"),
        ({"m": 1.0, "I": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, "symmetric"),
        ({"m": 1.0, "I": [1, -1, 1, 0, 0, 0]}, "positive semi-definite"),
        ({"m": -1.0}, "greater than or equal"),
    ],
)
def test_bad_dh_inertia_is_422(client: TestClient, link: dict[str, Any], needle: str) -> None:
    r = client.post("/robots", json={"dh": {"name": "bad", "links": [{**PLANAR, **link}]}})
    assert r.status_code == 422 and needle in r.text, r.text


@pytest.mark.parametrize(
    ("endpoint", "extra"),
    [("inverse-dynamics", {}), ("mass-matrix", {}), ("dynamics-terms", {}), ("forward-dynamics", {"tau": [0, 0]})],
)
def test_a_robot_without_inertia_is_422_naming_its_links(client: TestClient, endpoint: str, extra: dict[str, Any]) -> None:
    r = client.post(f"/robots/planar2/{endpoint}", json={"q": [0, 0], **extra})
    assert r.status_code == 422
    assert "no inertial data" in r.json()["detail"] and "link1, link2" in r.json()["detail"]


def test_forward_dynamics_with_a_massless_link_is_422(client: TestClient) -> None:
    rid = client.post("/robots", json={"dh": {"name": "half", "links": [{**PLANAR, "m": 1.0}, PLANAR]}}).json()["id"]
    assert client.post(f"/robots/{rid}/inverse-dynamics", json={"q": [0.1, 0.2]}).status_code == 200
    r = client.post(f"/robots/{rid}/forward-dynamics", json={"qs": [[0.1, 0.2], [0.3, 0.4]], "tau": [0, 0]})
    assert r.status_code == 422 and "qs[0]" in r.text and "singular" in r.text and "link2" in r.text, r.text


@pytest.mark.parametrize(
    "extra",
    [{"tau": [1e308] * 6}, {"tau": [0.0] * 6, "qdot": [1e200] * 6}, {"tau": [0.0] * 6, "qdot": [1e200] * 6, "payload": {"mass": 2.0}}],
    ids=["tau", "qdot", "qdot-payload"],
)
def test_forward_dynamics_that_overflows_does_not_blame_the_mass_matrix(client: TestClient, extra: dict) -> None:
    """A q̈ that overflowed from finite but huge inputs is no singular M: the UR5's M(q) (every link has mass) is
    positive definite, and "the mass matrix of robot 'ur5' is singular here: some joint moves no inertia" would
    send the client looking for a massless link. Expected: the overflow 422 every other endpoint gives ("the
    result is not finite ..."); a truly singular M still says singular (above)."""
    r = client.post("/robots/ur5/forward-dynamics", json={"q": [0.1] * 6, **extra})
    assert r.status_code == 422
    assert "not finite" in r.json()["detail"] and "singular" not in r.json()["detail"], r.json()["detail"]


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ({"q": [0] * 6, "qdot": [0] * 5}, "qdot has 5 values"),
        ({"qs": [[0] * 6] * 2, "qddots": [[0] * 6]}, "qddots has 1 entries"),
        ({"q": [0] * 6, "payload": {"mass": 1, "frame": "nowhere"}}, "payload.frame"),
        ({"q": [0] * 6, "payload": {"mass": 1, "inertia": [[1, 0, 0], [0, -1, 0], [0, 0, 1]]}}, "positive semi-definite"),
        ({"q": [0] * 6, "gravity_vector": [0, 0]}, "gravity_vector"),
    ],
)
def test_bad_dynamics_bodies_are_4xx_naming_the_field(client: TestClient, body: dict[str, Any], needle: str) -> None:
    r = client.post("/robots/ur5/inverse-dynamics", json=body)
    assert r.status_code in (404, 422) and needle in r.text, r.text


def test_forward_dynamics_needs_tau(client: TestClient) -> None:
    r = client.post("/robots/ur5/forward-dynamics", json={"q": [0] * 6})
    assert r.status_code == 422 and "tau is required" in r.text


# ----------------------------------------------------------------------------- formats and limits
def npy(r: Any) -> np.ndarray:
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-npy", r.text
    return np.load(io.BytesIO(r.content))


def test_npy_answers_and_bodies(client: TestClient) -> None:
    Q = qs_for("ur5", n=5)
    accept = {"accept": "application/x-npy"}
    for endpoint, field, extra in (
        ("inverse-dynamics", "tau", {"qddot": [0.1] * 6}),
        ("mass-matrix", "mass_matrix", {}),
        ("dynamics-terms", "mass_matrix", {"qdot": [0.1] * 6}),
        ("forward-dynamics", "qddot", {"tau": [1.0] * 6}),
    ):
        as_json = post(client, f"/robots/ur5/{endpoint}", qs=Q.tolist(), **extra)[field]
        np.testing.assert_array_equal(
            npy(client.post(f"/robots/ur5/{endpoint}", json={"qs": Q.tolist(), **extra}, headers=accept)), as_json
        )
        single = npy(client.post(f"/robots/ur5/{endpoint}", json={"q": Q[0].tolist(), **extra}, headers=accept))
        np.testing.assert_array_equal(single, as_json[0])
        buffer = io.BytesIO()
        np.save(buffer, Q)
        query = "&".join(f"{k}=[{','.join(map(str, v))}]" for k, v in extra.items())
        r = client.post(
            f"/robots/ur5/{endpoint}?{query}", content=buffer.getvalue(), headers={**accept, "content-type": "application/x-npy"}
        )
        np.testing.assert_array_equal(npy(r), as_json)


def test_big_batches_are_refused_at_the_door(client: TestClient) -> None:
    qs = np.zeros((10_000, 20)).tolist()
    r = client.post("/robots/pr2/mass-matrix", json={"qs": qs})
    assert r.status_code == 413 and "KINSERVE_MAX_ANSWER_BYTES" in r.text
    assert client.post("/robots/ur5/inverse-dynamics", json={"qs": [[0] * 6] * 10_001}).status_code == 413
    r = client.post("/robots/ur5/inverse-dynamics", json={"qs": [[0] * 6] * 2, "qddots": [[0] * 6] * 10_001})
    assert r.status_code == 413 and "qddots" in r.text


def test_joint_wrenches_follow_the_gravity_vector(client: TestClient) -> None:
    robot = builtin("ur5")
    mass = sum(robot.model.inertias[j].mass for j in range(1, robot.model.njoints))
    body = post(
        client, "/robots/ur5/torques", q=[0] * 6, wrench=[0] * 6, gravity=True, joint_wrenches=True, gravity_vector=[0, 0, -1.62]
    )
    assert np.linalg.norm(body["joint_wrenches"][0][:3]) == pytest.approx(mass * 1.62, rel=1e-9)
    loaded = post(
        client,
        "/robots/ur5/torques",
        q=[0] * 6,
        wrench=[0] * 6,
        gravity=True,
        joint_wrenches=True,
        gravity_vector=[0, 0, -1.62],
        payload={"mass": 1},
    )
    assert np.linalg.norm(loaded["joint_wrenches"][0][:3]) == pytest.approx((mass + 1) * 1.62, rel=1e-9)  # the base carries it


def test_batched_rnea_on_a_one_joint_robot(client: TestClient) -> None:
    """A batch from the batched RNEA path (≥ PARALLEL_MIN_BATCH) equals the answers one by one, on a 1-DoF model
    (Pinocchio's shapes differ there)."""
    link = {**PLANAR, "m": 1.0, "r": [-0.5, 0, 0], "I": [0.01, 0.02, 0.02, 0, 0, 0]}
    upright = {"rpy": [np.pi / 2, 0, 0]}  # the arm's plane is vertical: x–z
    rid = client.post("/robots", json={"dh": {"name": "one", "links": [link], "base": upright}}).json()["id"]
    qs = np.linspace(-3, 3, 20)[:, None]
    down = {"qddot": [0.5]}  # the default gravity: the model's own, so the batched path runs
    batch = post(client, f"/robots/{rid}/inverse-dynamics", qs=qs.tolist(), **down)["tau"]
    single = [post(client, f"/robots/{rid}/inverse-dynamics", q=q.tolist(), **down)["tau"] for q in qs]
    np.testing.assert_allclose(batch, single, atol=1e-12)
    expected = 9.81 * 0.5 * np.cos(qs[:, 0]) + (0.25 + 0.02) * 0.5  # m·g·(l/2)·cos q + (m·(l/2)² + Izz)·q̈
    np.testing.assert_allclose(np.array(batch)[:, 0], expected, atol=1e-12)


@pytest.mark.parametrize("name", ["ur5", "puma560", "panda"])
def test_joint_wrenches_carry_the_payload_like_a_model_that_has_it(name: str) -> None:
    """With gravity, a payload's weight reaches every joint's transmitted wrench (Craig's fᵢ, nᵢ) exactly as on a
    copy of the model whose tip body includes the payload; τ too."""
    from app.kinematics import queries
    from app.kinematics.jacobians import FrameQuery
    from app.kinematics.robot import Robot

    robot = builtin(name)
    tip = robot.frame_id(robot.tip_frame)
    mass, com, Y = 1.3, np.array([0.01, -0.02, 0.05]), np.diag([0.002, 0.003, 0.001])
    payload = dyn.payload_at(robot.model, tip, mass, com, Y)
    assert payload is not None
    copy = pin.Model(robot.model)
    copy.inertias[payload.joint_id] = copy.inertias[payload.joint_id] + payload.inertia
    carrying = Robot(copy, name=f"{name}+payload", source="test", tip_frame=robot.tip_frame)
    rng = np.random.default_rng(11)
    Q = np.array([random_q(robot, rng) for _ in range(4)])
    wrenches = rng.normal(size=(4, 6))
    for reference in ("world", "local"):
        query = FrameQuery(tip, reference, point=np.array([0.0, 0.0, 0.03]))
        explicit = queries.torques(robot, Q, query, wrenches, True, True, payload=queries.PayloadIn(tip, mass, com, Y))
        expected = queries.torques(carrying, Q, query, wrenches, True, True)
        assert explicit.joint_wrenches is not None and expected.joint_wrenches is not None
        np.testing.assert_allclose(explicit.joint_wrenches, expected.joint_wrenches, atol=1e-10)
        np.testing.assert_allclose(explicit.tau, expected.tau, atol=1e-10)


@pytest.mark.slow  # 10 000 configurations of the 999-joint chain
@pytest.mark.parametrize("mode", ["numpy", "auto"])
def test_inverse_dynamics_of_a_big_batch_does_not_hold_the_gil_for_seconds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, mode: str
) -> None:
    """`pin.rneaInParallel` holds the GIL from start to end (0.2 µs per configuration and joint): on the 999-joint
    chain (64 DoF, 935 mimic joints), 10 000 configurations (KINSERVE_MAX_BATCH; estimated at 5 s, under the 30 s
    limit) in one call would hold it for 2.0 s, and a live server's /health would wait as long (shared/API.md:
    never more than a second). Expected, on the numpy path: no single call over more than 50 000
    configuration-joints (≈ 10 ms); with the compiled core (which releases the GIL for the whole batch:
    tests/kinematics/test_dynamics_core.py), no such call at all. Either way the answer is the same, bit for bit,
    as Pinocchio's rnea one configuration at a time."""
    from app.kinematics import core

    monkeypatch.setattr(core, "_policy", core._policy)  # create_app sets the process's policy: put it back afterwards
    calls: list[int] = []
    parallel = pin.rneaInParallel

    def counted(threads: int, pool: Any, q: np.ndarray, *rest: Any) -> Any:
        calls.append(q.shape[1] * pool.getModel(0).njoints)
        return parallel(threads, pool, q, *rest)

    monkeypatch.setattr(pin, "rneaInParallel", counted)
    with client_with(tmp_path, core=mode) as c:
        rid = load_robot(c, urdf=mimic_heavy_urdf())["id"]
        Q = np.random.default_rng(0).uniform(-1, 1, (10_000, 64))
        headers = {"content-type": "application/x-npy", "accept": "application/x-npy"}
        tau = npy(c.post(f"/robots/{rid}/inverse-dynamics", content=npy_bytes(Q), headers=headers))
        robot = c.app.state.registry.get(rid)  # type: ignore[attr-defined]
    if core.in_use() == "compiled":
        assert not calls, "the compiled core computes the batch"
    else:
        assert calls and max(calls) <= 50_000, f"{len(calls)} calls, the largest over {max(calls, default=0)} configuration-joints"
    data = robot.model.createData()
    zero = np.zeros(64)
    for b in (0, 1, 4999, 9999):
        np.testing.assert_array_equal(tau[b], pin.rnea(robot.model, data, robot.configurations(Q[b : b + 1])[0], zero, zero))


# ----------------------------------------------------------------------------- mimic joints mid-chain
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


def _mid_chain_mimic_urdf() -> str:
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


MID_CHAIN_MIMIC_URDF = _mid_chain_mimic_urdf()


@pytest.fixture
def mid_chain_mimic(client: TestClient) -> str:
    return str(load_robot(client, urdf=MID_CHAIN_MIMIC_URDF, tip_frame="tip")["id"])


def test_mass_matrix_with_a_mid_chain_mimic_joint_stays_right_call_after_call(client: TestClient, mid_chain_mimic: str) -> None:
    """Pinocchio 4.1's crba (LOCAL convention, its default) with a mimic joint followed by a movable joint adds to
    M on every call with the same Data: /mass-matrix would drift call after call (34 kg·m² off by the fourth), and
    forward dynamics answer 422 "singular" for a positive definite M. The service uses the WORLD convention for
    such models."""
    rid, chain = mid_chain_mimic, urdf_reference(MID_CHAIN_MIMIC_URDF, DOF_NAMES)
    rng = np.random.default_rng(1)
    for _ in range(4):  # the same pooled Data serves every call
        q = rng.uniform(-1.2, 1.2, 4)
        M = np.array(post(client, f"/robots/{rid}/mass-matrix", q=q.tolist())["mass_matrix"])
        np.testing.assert_allclose(M, rd.mass_matrix(chain, q), atol=1e-8)
        terms = post(client, f"/robots/{rid}/dynamics-terms", q=q.tolist())
        np.testing.assert_allclose(terms["mass_matrix"], rd.mass_matrix(chain, q), atol=1e-8)
        qdd = rng.normal(size=4)
        tau = post(client, f"/robots/{rid}/inverse-dynamics", q=q.tolist(), qddot=qdd.tolist())["tau"]
        np.testing.assert_allclose(tau, rd.mass_matrix(chain, q) @ qdd + rd.gravity_torques(chain, q, G), atol=1e-8)
        back = post(client, f"/robots/{rid}/forward-dynamics", q=q.tolist(), tau=tau)["qddot"]
        np.testing.assert_allclose(back, qdd, atol=1e-8)


@pytest.mark.parametrize("frame", ["tip", "l5", "m2"])  # the tip, and the bodies of the two mimic joints
def test_dynamics_of_a_mid_chain_mimic_robot_with_a_payload_match_the_reference(
    client: TestClient, mid_chain_mimic: str, frame: str
) -> None:
    """The same robot (mimic joints with multipliers −1.5 and 2, offsets 0.3 and 0.1, joints after them) with a
    payload on a mimic joint's body: M, C (its Ṁ − 2C skew), g with a tilted gravity, τ and q̈ against Newton–Euler."""
    mass, com, inertia = 1.7, np.array([0.03, -0.02, 0.05]), np.array([[0.02, 0.001, 0], [0.001, 0.03, 0.002], [0, 0.002, 0.01]])
    chain = rd.with_payload(urdf_reference(MID_CHAIN_MIMIC_URDF, DOF_NAMES), frame, mass, com, inertia)
    payload = {"mass": mass, "com": com.tolist(), "inertia": inertia.tolist(), "frame": frame}
    gravity = np.array([1.0, -2.0, -9.0])
    rng = np.random.default_rng(4)
    rid = mid_chain_mimic
    for _ in range(2):
        q, qd, qdd = rng.uniform(-1.2, 1.2, 4), rng.normal(size=4), rng.normal(size=4)
        extra = {"payload": payload, "gravity_vector": gravity.tolist()}
        terms = post(client, f"/robots/{rid}/dynamics-terms", q=q.tolist(), qdot=qd.tolist(), **extra)
        np.testing.assert_allclose(terms["mass_matrix"], rd.mass_matrix(chain, q), atol=1e-10)
        np.testing.assert_allclose(terms["coriolis_matrix"], rd.coriolis_matrix(chain, q, qd), atol=1e-10)
        np.testing.assert_allclose(terms["gravity_torques"], rd.gravity_torques(chain, q, gravity), atol=1e-10)
        h = 1e-6
        M_dot = (rd.mass_matrix(chain, q + h * qd) - rd.mass_matrix(chain, q - h * qd)) / (2 * h)
        N = M_dot - 2 * np.array(terms["coriolis_matrix"])
        np.testing.assert_allclose(N, -N.T, atol=1e-7)
        tau = post(client, f"/robots/{rid}/inverse-dynamics", q=q.tolist(), qdot=qd.tolist(), qddot=qdd.tolist(), **extra)["tau"]
        np.testing.assert_allclose(tau, rd.newton_euler(chain, q, qd, qdd, gravity), atol=1e-10)
        back = post(client, f"/robots/{rid}/forward-dynamics", q=q.tolist(), qdot=qd.tolist(), tau=tau, **extra)["qddot"]
        np.testing.assert_allclose(back, qdd, atol=1e-9)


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
    """Pinocchio 4.1's crba (either convention, fresh Data too) is wrong when a mimic joint's body has two child
    joints (M off by 0.06 kg·m², while rnea, the Jacobians and C are right: random trees with mimic joints against
    the Newton–Euler reference show it), so /mass-matrix, /dynamics-terms and forward dynamics would be too. The
    service computes M = Σ Jᵢᵀ·Yᵢ·Jᵢ from the joint Jacobians for models with mimic joints."""
    xml = _branching_mimic_urdf()
    rid = load_robot(client, urdf=xml)["id"]
    chain = urdf_reference(xml, ["a", "c", "d"])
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
