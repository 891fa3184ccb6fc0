"""POST /robots/{id}/ik: every answer checked by the textbook FK of app/reference (not Pinocchio), joint limits,
partial poses, failures with reasons, determinism, batches, the door (422/413/406) and the served schema."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.reference import chain as rc
from app.reference.rotations import quaternion_from_matrix

from ..conftest import BUILTINS, builtin, client_with, load_robot, quiet, random_q, reference_chain
from .test_contract import response_schemas

TOL = 1e-6
SLACK = 1.05  # the reference FK and Pinocchio's agree to ~1e-12; the answer's own error is at most TOL
POSITION_ONLY = [True, True, True, False, False, False]
PLANAR = [True, True, False, False, False, True]
# A two-link planar arm whose joints reach only ±0.5 rad.
NARROW = {
    "name": "narrow",
    "convention": "standard",
    "links": [
        {"type": "revolute", "a": 1.0, "alpha": 0, "d": 0, "theta": 0, "qlim": [-0.5, 0.5]},
        {"type": "revolute", "a": 0.7, "alpha": 0, "d": 0, "theta": 0, "qlim": [-0.5, 0.5]},
    ],
}


def ik(client: TestClient, robot: str, **body: Any) -> dict[str, Any]:
    r = client.post(f"/robots/{robot}/ik", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def reference_pose(name: str, q: np.ndarray, point: list[float] | None = None) -> np.ndarray:
    """World pose of the tip frame (+ point) by the textbook chain."""
    T = rc.forward_kinematics(reference_chain(name), np.asarray(q, dtype=float))[builtin(name).tip_frame].copy()
    if point is not None:
        T[:3, 3] += T[:3, :3] @ np.asarray(point)
    return T


def errors(T: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation angle rad) between two poses; the angle as ‖R − R_T‖_F/√2 (exact to O(θ³))."""
    return float(np.linalg.norm(T[:3, 3] - target[:3, 3])), float(np.linalg.norm(T[:3, :3] - target[:3, :3]) / np.sqrt(2))


def assert_within_limits(name: str, q: list[float]) -> None:
    for value, joint in zip(q, builtin(name).joints, strict=True):
        if joint.lower is not None:
            assert joint.lower <= value <= joint.upper, (joint.name, value)
        if joint.type == "continuous":
            assert -np.pi < value <= np.pi, (joint.name, value)


# ----------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("name", BUILTINS)
def test_round_trip_on_every_builtin_robot(client: TestClient, name: str) -> None:
    """Random q within the limits → reference FK → IK (full pose, default seed, joint limits) → reference FK.
    Every built-in: the example-robot-data quadrupeds and humanoids (a foot or a hand as tip) converge too."""
    robot = builtin(name)
    rng = np.random.default_rng(sum(map(ord, name)))
    targets = [reference_pose(name, random_q(robot, rng)) for _ in range(3)]
    body = ik(client, name, targets=[{"matrix": T.tolist()} for T in targets])
    assert body["joint_names"] == robot.joint_names
    for k, target in enumerate(targets):
        assert body["success"][k], (name, k, body["reason"][k])
        assert body["reason"][k] is None
        q = body["q"][k]
        assert_within_limits(name, q)
        p_err, o_err = errors(reference_pose(name, np.array(q)), target)
        assert p_err <= TOL * SLACK and o_err <= TOL * SLACK, (name, k, p_err, o_err)
        assert body["position_error"][k] <= TOL and body["orientation_error"][k] <= TOL
        np.testing.assert_allclose(body["pose"][k]["matrix"], reference_pose(name, np.array(q)), atol=1e-9)


def test_tool_point_and_another_frame(client: TestClient) -> None:
    rng = np.random.default_rng(3)
    point = [0.0, 0.02, 0.15]
    target = reference_pose("ur5", random_q(builtin("ur5"), rng), point)
    body = ik(client, "ur5", target={"translation": target[:3, 3].tolist(), "rotation": target[:3, :3].tolist()}, point=point)
    assert body["success"]
    p_err, o_err = errors(reference_pose("ur5", np.array(body["q"]), point), target)
    assert p_err <= TOL * SLACK and o_err <= TOL * SLACK
    # a frame other than the tip: wrist_2_link of a random configuration
    q = random_q(builtin("ur5"), rng)
    wrist = rc.forward_kinematics(reference_chain("ur5"), q)["wrist_2_link"]
    body = ik(client, "ur5", target={"matrix": wrist.tolist()}, frame="wrist_2_link")
    assert body["success"]
    p_err, o_err = errors(rc.forward_kinematics(reference_chain("ur5"), np.array(body["q"]))["wrist_2_link"], wrist)
    assert p_err <= TOL * SLACK and o_err <= TOL * SLACK


def test_position_only_on_a_five_dof_arm(client: TestClient) -> None:
    """so100's gripper frame has five arm joints: any reachable position, any orientation."""
    rng = np.random.default_rng(5)
    robot = builtin("so100")
    goals = [reference_pose("so100", random_q(robot, rng))[:3, 3] for _ in range(4)]
    body = ik(client, "so100", targets=[{"translation": p.tolist()} for p in goals], axes=POSITION_ONLY)
    for k, p in enumerate(goals):
        assert body["success"][k], body["reason"][k]
        assert body["orientation_error"][k] == 0.0
        assert_within_limits("so100", body["q"][k])
        assert np.linalg.norm(reference_pose("so100", np.array(body["q"][k]))[:3, 3] - p) <= TOL * SLACK


@pytest.mark.parametrize("name", ["planar2", "planar3"])
def test_planar_arm_with_axes(client: TestClient, name: str) -> None:
    """[x, y, yaw] for the 3-link arm, [x, y] for the 2-link one; the target's z, roll and pitch are not asked for."""
    robot = builtin(name)
    rng = np.random.default_rng(7)
    axes = PLANAR if robot.dof == 3 else [True, True, False, False, False, False]
    for _ in range(3):
        target = reference_pose(name, random_q(robot, rng))
        body = ik(client, name, target={"translation": target[:3, 3].tolist(), "rotation": target[:3, :3].tolist()}, axes=axes)
        assert body["success"], body["reason"]
        reached = reference_pose(name, np.array(body["q"]))
        assert np.linalg.norm(reached[:2, 3] - target[:2, 3]) <= TOL * SLACK
        if robot.dof == 3:
            yaw = np.arctan2(reached[1, 0], reached[0, 0]) - np.arctan2(target[1, 0], target[0, 0])
            assert abs((yaw + np.pi) % (2 * np.pi) - np.pi) <= TOL * SLACK
        assert all(-np.pi < v <= np.pi for v in body["q"])  # unbounded revolute joints answer (−π, π]


# ----------------------------------------------------------------------------- failures
def test_a_target_out_of_reach_answers_the_best_configuration_and_why(client: TestClient) -> None:
    body = ik(client, "ur5", target={"translation": [5.0, 0.0, 0.0]}, restarts=5)
    assert body["success"] is False
    assert "out of reach" in body["reason"], body["reason"]
    reached = reference_pose("ur5", np.array(body["q"]))
    # the best configuration points the arm at the target: the tool is about 5 m − reach away, no nearer
    assert body["position_error"] == pytest.approx(np.linalg.norm(reached[:3, 3] - [5, 0, 0]), abs=1e-9)
    assert 3.8 < body["position_error"] < 4.5
    assert body["attempts"] == 6 and body["iterations"] > 0
    np.testing.assert_allclose(body["pose"]["matrix"], reached, atol=1e-9)


@pytest.mark.parametrize("name", ["ur5", "panda", "puma560"])
@pytest.mark.parametrize("options", [{"restarts": 0}, {"restarts": 0, "max_iterations": 3}, {"restarts": 2, "max_iterations": 4}])
def test_a_failed_answer_is_one_configuration(client: TestClient, name: str, options: dict[str, int]) -> None:
    """The pose and errors answered for a failure are those of the answered q (the best found), not of the
    last iterate: single and batched, by the reference FK. (The single-target path once answered the pose of
    its last step, read from a view into Pinocchio's data that the next step overwrote.)"""
    far = {"translation": [2.5, 0.4, 0.3]}
    near = {"matrix": reference_pose(name, random_q(builtin(name), np.random.default_rng(5))).tolist()}
    for body in (ik(client, name, target=far, **options), ik(client, name, targets=[far, near, far], **options)):
        single = not isinstance(body["success"], list)
        answers = [body] if single else [{k: v[b] for k, v in body.items() if isinstance(v, list) and k != "joint_names"} for b in range(3)]
        for answer, target in zip(answers, [far] if single else [far, near, far], strict=True):
            reached = reference_pose(name, np.array(answer["q"]))
            np.testing.assert_allclose(answer["pose"]["matrix"], reached, atol=1e-9)
            if "translation" in target:
                assert answer["success"] is False
                assert answer["position_error"] == pytest.approx(np.linalg.norm(reached[:3, 3] - target["translation"]), abs=1e-9)


def test_a_target_reachable_only_outside_the_limits(client: TestClient) -> None:
    robot_id = client.post("/robots", json={"dh": NARROW}).json()["id"]
    q_out = np.array([1.2, 0.3])  # joint 1 beyond its 0.5 rad
    T = rc.forward_kinematics(rc_chain := _narrow_chain(), q_out)["tool"]
    request = {"target": {"matrix": T.tolist()}, "axes": PLANAR}
    limited = ik(client, robot_id, **request)
    assert limited["success"] is False and limited["reason"].startswith("joint limits"), limited["reason"]
    assert all(-0.5 <= v <= 0.5 for v in limited["q"])
    assert limited["position_error"] > 0.1
    free = ik(client, robot_id, **request, joint_limits=False)
    assert free["success"] is True and free["reason"] is None
    p_err, o_err = errors(rc.forward_kinematics(rc_chain, np.array(free["q"]))["tool"], T)
    assert p_err <= TOL * SLACK and o_err <= TOL * SLACK
    np.testing.assert_allclose(free["q"], q_out, atol=1e-5)  # [x, y, yaw] of a 2-link arm: one solution


def _narrow_chain() -> rc.Chain:
    from app.reference.dh import chain_from_dh

    return chain_from_dh(NARROW["links"], "standard")


def test_iteration_limit_is_a_reason(client: TestClient) -> None:
    target = reference_pose("panda", random_q(builtin("panda"), np.random.default_rng(11)))
    body = ik(client, "panda", target={"matrix": target.tolist()}, max_iterations=1, restarts=0)
    assert body["success"] is False and body["reason"].startswith("iteration limit"), body["reason"]
    assert body["iterations"] == 1 and body["attempts"] == 1


# ----------------------------------------------------------------------------- determinism, batches, seeds
def test_random_seed_makes_answers_reproducible(client: TestClient) -> None:
    """Few steps per attempt, so the answer depends on the random restarts."""
    robot = builtin("panda")
    rng = np.random.default_rng(13)
    targets = [{"matrix": reference_pose("panda", random_q(robot, rng)).tolist()} for _ in range(4)]
    request = {"targets": targets, "max_iterations": 4, "restarts": 20}
    first = ik(client, "panda", **request, random_seed=42)
    assert max(first["attempts"]) > 1
    assert ik(client, "panda", **request, random_seed=42) == first
    others = [ik(client, "panda", **request, random_seed=s) for s in (1, 2, 3)]
    assert any(o["q"] != first["q"] for o in others)


def test_batch_answers_keep_the_order_of_the_targets(client: TestClient) -> None:
    robot = builtin("kinova")
    rng = np.random.default_rng(17)
    Ts = [reference_pose("kinova", random_q(robot, rng)) for _ in range(5)]
    for order in (range(5), reversed(range(5))):
        chosen = [Ts[k] for k in order]
        body = ik(client, "kinova", targets=[{"matrix": T.tolist()} for T in chosen])
        assert len(body["q"]) == len(body["pose"]) == len(body["reason"]) == 5
        for k, T in enumerate(chosen):
            assert body["success"][k]
            p_err, o_err = errors(reference_pose("kinova", np.array(body["q"][k])), T)
            assert p_err <= TOL * SLACK and o_err <= TOL * SLACK
    single = ik(client, "kinova", target={"matrix": Ts[0].tolist()})
    batch = ik(client, "kinova", targets=[{"matrix": Ts[0].tolist()}, {"matrix": Ts[1].tolist()}])
    np.testing.assert_allclose(single["q"], batch["q"][0], atol=1e-9)  # solved alike, alone or in a batch
    assert single["iterations"] == batch["iterations"][0]


def test_a_redundant_arm_stays_near_its_seed(client: TestClient) -> None:
    """A target close to the seed's pose is answered close to the seed, not in another arm configuration."""
    robot = builtin("panda")
    rng = np.random.default_rng(19)
    for _ in range(3):
        seed = random_q(robot, rng)
        seed[:7] = np.clip(seed[:7], [j.lower + 0.2 for j in robot.joints[:7]], [j.upper - 0.2 for j in robot.joints[:7]])
        nearby = seed + rng.uniform(-0.05, 0.05, robot.dof) * (np.arange(robot.dof) < 7)
        body = ik(client, "panda", target={"matrix": reference_pose("panda", nearby).tolist()}, seed=seed.tolist())
        assert body["success"] and body["attempts"] == 1
        assert np.abs(np.array(body["q"]) - seed).max() < 0.3


def test_seed_per_target_and_seed_from_previous(client: TestClient) -> None:
    robot = builtin("ur5")
    rng = np.random.default_rng(23)
    q0 = random_q(robot, rng)
    path = [q0 + 0.02 * k * np.array([1, -1, 1, 0.5, 0.5, 1]) for k in range(6)]
    targets = [{"matrix": reference_pose("ur5", q).tolist()} for q in path]
    body = ik(client, "ur5", targets=targets, seed=q0.tolist(), seed_from_previous=True)
    assert all(body["success"])
    steps = np.abs(np.diff(np.array(body["q"]), axis=0)).max()
    assert steps < 0.1  # continuous along the path
    per_target = ik(client, "ur5", targets=targets, seed=[q.tolist() for q in path])
    assert all(per_target["success"]) and all(i <= 2 for i in per_target["iterations"])
    by_name = ik(client, "ur5", target=targets[0], seed=dict(zip(robot.joint_names, q0.tolist(), strict=True)))
    assert by_name["success"]


# ----------------------------------------------------------------------------- the door
BAD_BODIES = [
    ({"target": {"translation": [0.3, 0, 0.3]}, "seed": [0, 0, 0]}, "seed has 3 values"),
    ({"targets": [{"translation": [0.3, 0, 0.3]}] * 2, "seed": [[0] * 6] * 3}, "seed has 3 configurations; there are 2 targets"),
    ({"target": {"translation": [0.3, 0, 0.3]}, "seed": [[0] * 6, [0] * 5]}, "seed has 2 configurations; there is 1 target"),
    ({"target": {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1.1]]}}, "target.rotation is not a rotation matrix"),
    ({"targets": [{}, {"rotation": [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]}]}, "targets[1].rotation is not a rotation matrix"),
    ({"target": {"quaternion": [0, 0, 0, 1.001]}}, "target.quaternion [x, y, z, w] must have unit norm"),
    ({"target": {"translation": [0.3, 0, 0.3]}, "axes": [False] * 6}, "axes"),
    ({"target": {"translation": [0.3, 0, 0.3]}, "tolerance": {"position": 0}}, "tolerance.position"),
    ({"target": {"translation": [0.3, 0, 0.3]}, "tolerance": {"orientation": -1e-3}}, "tolerance.orientation"),
    ({"target": {"translation": [0.3, 0, 0.3]}, "max_iterations": 0}, "max_iterations"),
    ({"target": {"translation": [0.3, 0, 0.3]}, "restarts": True}, "restarts"),
    ({"targets": []}, "targets"),
    ({}, "give exactly one of target"),
    ({"target": {}, "targets": [{}]}, "give exactly one of target"),
    ({"targets": [{}], "seed": [[0] * 6], "seed_from_previous": True}, "seed_from_previous"),
]


@pytest.mark.parametrize(("body", "named"), BAD_BODIES)
def test_bad_bodies_answer_422_naming_the_field(client: TestClient, body: dict[str, Any], named: str) -> None:
    r = client.post("/robots/ur5/ik", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    text = detail if isinstance(detail, str) else " ".join(f"{d['field']} {d['msg']}" for d in detail)
    assert named in text, text


def test_unknown_robot_and_frame_are_404(client: TestClient) -> None:
    assert client.post("/robots/nope/ik", json={"target": {}}).status_code == 404
    r = client.post("/robots/ur5/ik", json={"target": {}, "frame": "tool9"})
    assert r.status_code == 404 and "tool0" in r.text


def test_json_only(client: TestClient) -> None:
    r = client.post("/robots/ur5/ik", json={"target": {}}, headers={"accept": "application/x-npy"})
    assert r.status_code == 406
    r = client.post("/robots/ur5/ik", content=b"\x93NUMPY", headers={"content-type": "application/x-npy"})
    assert r.status_code == 422 and "JSON body" in r.text


def test_limits_are_checked_before_validation_and_work(tmp_path: Any) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path / "d", max_batch=3, max_compute_seconds=1.0))) as client:
        r = client.post("/robots/ur5/ik", json={"targets": ["not a pose"] * 4})
        assert r.status_code == 413 and "KINSERVE_MAX_BATCH" in r.text and "targets has 4" in r.text
        r = client.post("/robots/ur5/ik", json={"targets": [{}], "seed": [[0] * 6] * 4})
        assert r.status_code == 413 and "KINSERVE_MAX_BATCH" in r.text
        r = client.post("/robots/ur5/ik", json={"targets": [{}] * 3, "max_iterations": 1000, "restarts": 1000})
        assert r.status_code == 413 and "KINSERVE_MAX_COMPUTE_SECONDS" in r.text


# ----------------------------------------------------------------------------- the served schema
def test_answers_fit_the_served_schema(client: TestClient) -> None:
    document = client.get("/openapi.json").json()
    single, batch = response_schemas(document, "/robots/{robot_id}/ik")
    target = {"matrix": reference_pose("kinova", random_q(builtin("kinova"), np.random.default_rng(29))).tolist()}
    far = {"translation": [9.0, 0.0, 0.0]}
    for body, schema in (
        ({"target": target}, single),
        ({"target": far, "restarts": 1}, single),
        ({"targets": [target, far], "restarts": 1}, batch),
        ({"target": {"translation": [0.3, 0.1, 0.4]}, "axes": POSITION_ONLY}, single),
    ):
        answer = ik(client, "kinova", **body)
        jsonschema.validate(answer, schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**answer, "extra": 1}, single)
    request = document["components"]["schemas"]["IKRequest"]
    for field in ("target", "targets", "seed", "axes", "tolerance", "max_iterations", "restarts", "joint_limits", "random_seed", "seed_from_previous"):
        assert request["properties"][field].get("description"), field
    assert "previous" in request["description"]  # says whether a batch seeds from the previous answer


def test_bad_matrices_in_a_batch_are_named(client: TestClient) -> None:
    good = np.eye(4).tolist()
    for bad, named in (
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], "targets.1.matrix"),  # the schema's own check (4 rows)
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "targets[1].matrix: the last row"),
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]], "targets[1].matrix[:3][:3] is not a rotation matrix"),
        ([[1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "targets.1.matrix.0"),  # (4 numbers a row)
    ):
        r = client.post("/robots/ur5/ik", json={"targets": [{"matrix": good}, {"matrix": bad}]})
        assert r.status_code == 422 and named in r.text, r.text


# ----------------------------------------------------------------------------- one selected axis
ONE_AXIS = [[i == k for i in range(6)] for k in range(6)]


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """log(R) (angle·axis, angle in [0, π]) from the reference quaternion [x, y, z, w], w ≥ 0: 2·atan2(‖v‖, w)·v/‖v‖."""
    quat = quaternion_from_matrix(R)
    s = float(np.linalg.norm(quat[:3]))
    return np.zeros(3) if s == 0 else 2.0 * np.arctan2(s, quat[3]) * quat[:3] / s


def pose_error(T: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The contract's e = [p_T − p; log(R_T·Rᵀ)] (world axes) of pose T against ``target``."""
    return np.concatenate([target[:3, 3] - T[:3, 3], rotation_vector(target[:3, :3] @ T[:3, :3].T)])


@pytest.mark.parametrize("axes", ONE_AXIS, ids=[f"axis{k}" for k in range(6)])
@pytest.mark.parametrize("path", [False, True], ids=["single", "seed_from_previous"])
def test_a_single_selected_axis_is_solved_not_a_500(client: TestClient, axes: list[bool], path: bool) -> None:
    """`axes` selecting one component (say `[false, false, true, false, false, false]`: only the height) is a valid
    request (API.md: 422 only when all are false), for a single target and for every target of a
    `seed_from_previous` path, solved one at a time, as for a batch. A single target's first attempt solves a 1×1
    damped system, where eigenpy's LLT `solve` returns a (1, 1) array for a length-1 vector: taken as is, the step
    Aᵀ·x would be (n, 1) and q + δq an (n, n) matrix, which Pinocchio refuses (a 500)."""
    q = random_q(builtin("ur5"), np.random.default_rng(31))
    T = reference_pose("ur5", q)
    target = {"matrix": T.tolist()}
    body: dict[str, Any] = {"axes": axes}
    body.update({"targets": [target, target], "seed_from_previous": True} if path else {"target": target})
    r = quiet(client).post("/robots/ur5/ik", json=body)
    assert r.status_code == 200, r.text[:200]
    answers = r.json()
    for k in range(2 if path else 1):
        q_k = answers["q"][k] if path else answers["q"]
        ok = answers["success"][k] if path else answers["success"]
        assert ok
        assert abs(pose_error(reference_pose("ur5", q_k), T)[axes.index(True)]) <= 1e-6


# ----------------------------------------------------------------------------- continuous joints, tolerances, success
def test_a_continuous_joint_never_answers_minus_pi(client: TestClient) -> None:
    """API.md: "Continuous joints answer angles in (−π, π]". Wrapping by π − mod(π − q, 2π) turns a q a rounding
    above π (the last steps of a solve converging onto π from the seed side) into −π, the one angle the contract
    excludes: mod(−4.4e-16, 2π) rounds to 2π exactly. On double_pendulum_continuous with targets at joint1 = π
    and tolerance 1e-12, about 1 target in 400 converges so; here three of them."""
    cases = [  # (seed, joint values of the target): from a sweep of seeds near π
        ([3.141308244429158, -1.6168209007776948], [np.pi, -1.6161467460375154]),
        ([3.1410107902054394, 2.110526213851832], [np.pi, 2.111255473405542]),
        ([3.1411216179260153, -0.9502703601632962], [np.pi, -0.9495440987631882]),
    ]
    tight = {"position": 1e-12, "orientation": 1e-12}
    for seed, q_target in cases:
        target = {"matrix": reference_pose("double_pendulum_continuous", np.array(q_target)).tolist()}
        for body in ({"target": target}, {"targets": [target, target]}):
            answer = client.post("/robots/double_pendulum_continuous/ik", json={**body, "seed": seed, "tolerance": tight}).json()
            q = answer["q"] if "target" in body else answer["q"][0]
            assert answer["success"] if "target" in body else answer["success"][0]
            assert all(-np.pi < v <= np.pi for v in q), q


_DISAGREE = [  # planar2's tool is at exactly (2, 0, 0) at the default seed q = 0; e = target − (2, 0, 0) exactly
    [2.000065540518764, -1.8160172726167745e-05, 9.918737534611899e-06],
    [1.9999906995778962, -7.319166055056706e-05, -1.9377402710574155e-05],
    [2.0000693996741266, -7.510793349690404e-05, 4.671809221474068e-05],
]


@pytest.mark.parametrize("translation", _DISAGREE)
def test_success_means_the_answered_errors_are_within_tolerance(client: TestClient, translation: list[float]) -> None:
    """API.md: success means both errors are within `tolerance`. CPython's own vector norm (`math.hypot(*e)`) and
    libm's nested hypot (`np.hypot.reduce(e)`) differ in the last bit for about 1 error vector in 6: with the
    tolerance between the two, judging convergence by one and reporting the other would answer `success: true`
    with `position_error` 1 ulp above `tolerance.position` (planar2 from q = 0, tolerance 6.872941748335804e-05,
    position_error 6.872941748335805e-05). A single target is judged by the norm it reports."""
    e = np.asarray(translation) - [2.0, 0.0, 0.0]
    tolerance = math.hypot(*e)
    assert tolerance < float(np.hypot.reduce(e))  # the case: the two norms straddle the tolerance
    answer = client.post(
        "/robots/planar2/ik",
        json={"target": {"translation": translation}, "axes": [True, True, True, False, False, False], "tolerance": {"position": tolerance}},
    ).json()
    # planar2 has no joint limits: success is exactly "the answered position error is within the tolerance"
    assert answer["success"] == (answer["position_error"] <= tolerance), (answer["success"], answer["position_error"], tolerance)


@pytest.mark.parametrize("field", ["position", "orientation"])
def test_an_ik_tolerance_whose_square_overflows_is_a_422_naming_it(client: TestClient, field: str) -> None:
    """{"target": …, "tolerance": {"position": 1e300}} is finite and positive, but a single target's first attempt
    squares the tolerance as a Python float, and ``1e300**2`` raises OverflowError. Expected: 422 naming
    tolerance.<field> (or an answer); never a 500 (API.md, Errors)."""
    body = {"target": {"translation": [0.4, 0.1, 0.4]}, "tolerance": {field: 1e300}}
    r = quiet(client).post("/robots/ur5/ik", json=body)
    assert r.status_code == 422, r.text[:300]
    detail = r.json()["detail"]
    assert isinstance(detail, list), detail
    assert ["body", "tolerance", field] in [e["loc"] for e in detail]


def test_the_largest_accepted_ik_tolerance_answers(client: TestClient) -> None:
    """At the bound (1e100 m) every pose is within tolerance: success at the seed, the answer schema-valid."""
    body = {"target": {"translation": [0.4, 0.1, 0.4]}, "tolerance": {"position": 1e100, "orientation": 1e100}}
    r = client.post("/robots/ur5/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    assert r.json()["success"] is True and r.json()["iterations"] == 0


# ----------------------------------------------------------------------------- what a request costs
SLIDE = {"name": "slide", "links": [{"type": "prismatic", "a": 0, "alpha": 0}]}


def test_an_ik_path_is_costed_as_targets_solved_one_after_another(tmp_path: Path) -> None:
    """seed_from_previous solves the targets one after another, each a single target whose first attempt runs in
    scalar code (IK_SCALAR_STEP_US = 80 µs a step), not as one shared batch (3.6 µs per target and step for one
    joint, the 300 µs loop step paid once). A one-joint slide sent to z = 190 m and back, 40 times (918 damped
    steps each, no stall), computes for 2.4 s, which the batch cost puts at 0.44 s; 4500 such targets would be
    estimated at 16.5 s (under the 30 s limit) and compute for about 4 minutes. Expected: 413 naming
    KINSERVE_MAX_COMPUTE_SECONDS before any work, as for every request whose cost is over the limit."""
    with client_with(tmp_path, max_compute_seconds=1.0) as c:
        rid = load_robot(c, dh=SLIDE)["id"]
        targets = [{"translation": [0.0, 0.0, 190.0 * (i % 2)]} for i in range(1, 41)]
        body = {"targets": targets, "restarts": 0, "max_iterations": 1000, "axes": POSITION_ONLY, "seed_from_previous": True}
        start = time.perf_counter()
        r = c.post(f"/robots/{rid}/ik", json=body)
        elapsed = time.perf_counter() - start
    assert r.status_code == 413, f"{r.status_code} after {elapsed:.1f} s: {r.text[:200]}"
    assert "KINSERVE_MAX_COMPUTE_SECONDS" in r.json()["detail"]


def test_one_leg_of_the_same_path_is_served_and_lands_on_the_target(tmp_path: Path) -> None:
    """The same request with two targets (0.1 s of work) is under the limit and answers the textbook joint values
    (a slide along z: q = z)."""
    with client_with(tmp_path, max_compute_seconds=1.0) as c:
        rid = load_robot(c, dh=SLIDE)["id"]
        targets = [{"translation": [0.0, 0.0, 190.0]}, {"translation": [0.0, 0.0, 0.0]}]
        body = {"targets": targets, "restarts": 0, "max_iterations": 1000, "axes": POSITION_ONLY, "seed_from_previous": True}
        r = c.post(f"/robots/{rid}/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    np.testing.assert_allclose(np.array(r.json()["q"])[:, 0], [190.0, 0.0], atol=1e-6)
    assert r.json()["success"] == [True, True]


def test_an_ik_batch_without_restarts_is_not_refused_for_restarts_it_cannot_run(tmp_path: Path) -> None:
    """With restarts = 0 exactly B attempts run (and a batch fans out BATCH_FANOUT = 3), not B × FANOUT +
    MIN_LANES (FANOUT = 8, a single target's fan-out): counted so, a batch of 10 000 targets (KINSERVE_MAX_BATCH)
    with restarts 0 is refused with 413 ("about 380 MiB of working memory") at the defaults, for ~47 MiB of lanes.
    Here the same at a 16 MiB work limit: 1000 reachable UR5 targets, restarts 0, 38 MiB counted so for 4.7 MiB of
    lanes. Expected: 200, and each answered pose that of its q (textbook UR5 chain)."""
    rng = np.random.default_rng(6)
    Q = rng.uniform(-0.5, 0.5, (1000, 6))
    targets = [{"matrix": reference_pose("ur5", q).tolist()} for q in Q]
    with client_with(tmp_path, max_work_bytes=16 * 2**20) as c:
        r = c.post("/robots/ur5/ik", json={"targets": targets, "restarts": 0, "seed": Q[0].tolist()})
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    for k in (0, 1, 500, 999):
        np.testing.assert_allclose(np.array(answer["pose"][k]["matrix"]), reference_pose("ur5", np.array(answer["q"][k])), atol=1e-9)
    assert sum(answer["success"]) > 900  # from one seed in ±0.5 rad of each target's q


def test_a_list_of_ik_seeds_over_the_batch_limit_is_refused_before_validation(tmp_path: Path) -> None:
    """`targets` over KINSERVE_MAX_BATCH is refused with 413 at the door, before validation, and so is a list of
    `seed`s (2 million one-number seeds would take 1.7 s of the event loop to validate): a list over the limit with
    one bad entry answers the 413, not the validation's 422 after the full walk."""
    with client_with(tmp_path, max_batch=10) as c:
        seeds: list[Any] = [[0.0] * 6] * 11 + [["not a number"] * 6]
        r = c.post("/robots/ur5/ik", json={"targets": [{"translation": [0.4, 0.1, 0.4]}] * 10, "seed": seeds})
    assert r.status_code == 413, r.text[:300]
    assert "seed has 12 configurations" in r.json()["detail"] and "KINSERVE_MAX_BATCH" in r.json()["detail"]


def test_a_single_target_with_a_thousand_restarts_is_served(client: TestClient) -> None:
    """A single target's restarts run MIN_LANES = 128 at once, not one after another: {"target": …, "restarts":
    1000, "max_iterations": 100} (restarts ≤ 10 000 documented), costed as iterations × attempts × the 300 µs loop
    step, would be refused with 413 ("about 30.7 s", the limit 30 s); it computes in 0.5 s. Expected: 200, and for
    a target 2 m away from a UR5 (reach about 0.95 m) an answer that says so, with the error of its own pose."""
    r = client.post("/robots/ur5/ik", json={"target": {"translation": [2.0, 0.0, 0.3]}, "restarts": 1000, "max_iterations": 100})
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    assert answer["success"] is False and answer["attempts"] == 1001
    assert answer["reason"].startswith("target out of reach")
    reached = np.array(answer["pose"]["translation"])
    assert answer["position_error"] == pytest.approx(float(np.linalg.norm(np.array([2.0, 0.0, 0.3]) - reached)), rel=1e-9)
    assert answer["position_error"] > 2.0 - 1.0  # the UR5's reach from its shoulder is under 1 m


# ----------------------------------------------------------------------------- the answer is the pose of its q
WHEEL = """<robot name="wheel"><link name="base"/><link name="l1"/><link name="tip"/>
<joint name="c1" type="continuous"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/></joint>
<joint name="f" type="fixed"><parent link="l1"/><child link="tip"/><origin xyz="1 0 0"/></joint></robot>"""


@pytest.mark.parametrize("seed", [1e12, 1e15, 1e300])
def test_the_ik_pose_is_the_pose_of_the_answered_q_from_a_huge_continuous_seed(client: TestClient, seed: float) -> None:
    """A continuous joint (a 1 m arm turning about z: tip = [cos q, sin q, 0]) seeded at 1e15 rad: the solver's
    steps are computed at q ≈ 1e15, and the answer's q is then wrapped into (−π, π] by float64 arithmetic (off by
    the error of 2π times 1.6e14 turns), so a `pose` and `position_error` taken from the steps are not those of
    `q` (pose x −0.0389 where the answered q's tip is at x −0.0943; at 1e12 rad success false for a reachable
    target). Expected: the pose of q, its true error, and success (the target [0, 1, 0] is reachable)."""
    rid = load_robot(client, urdf=WHEEL, tip_frame="tip")["id"]
    body = {"target": {"translation": [0.0, 1.0, 0.0]}, "seed": [seed], "restarts": 0, "axes": [True, True, False, False, False, False]}
    r = client.post(f"/robots/{rid}/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    (q,) = answer["q"]
    assert -np.pi < q <= np.pi
    tip = np.array([np.cos(q), np.sin(q), 0.0])
    np.testing.assert_allclose(answer["pose"]["translation"], tip, atol=1e-12)
    assert answer["position_error"] == pytest.approx(float(np.hypot(tip[0], tip[1] - 1.0)), rel=1e-6, abs=1e-15)
    assert answer["success"] is True


def test_ik_errors_below_the_square_root_of_the_smallest_double_are_not_zero(client: TestClient) -> None:
    """A planar arm of two 1e-200 m links at q = 0 (tip [2e-200, 0, 0]), target [1e-200, 1e-200, 0], restarts 0,
    position tolerance 1e-210 m: the squared error underflows to 0, which would answer success true, iterations 0,
    position_error 0.0, though the answer's own pose is |[−1e-200, 1e-200]| = 1.414e-200 m from the target.
    Expected: the error of the answered pose (or a 422 for a tolerance or robot below the solver's range)."""
    rid = load_robot(client, dh={"name": "tiny", "links": [{"a": 1e-200, "alpha": 0}, {"a": 1e-200, "alpha": 0}]})["id"]
    body = {"target": {"translation": [1e-200, 1e-200, 0]}, "restarts": 0, "seed": [0.0, 0.0], "max_iterations": 1}
    body["tolerance"] = {"position": 1e-210, "orientation": 1e-6}
    r = client.post(f"/robots/{rid}/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    reached = np.array(answer["pose"]["translation"])
    true_error = float(np.hypot(*(reached[:2] / 1e-200 - [1.0, 1.0]))) * 1e-200
    assert answer["position_error"] == pytest.approx(true_error, rel=1e-9)
    assert answer["success"] is (true_error <= 1e-210)


@pytest.mark.parametrize("batched", [False, True], ids=["target", "targets"])
@pytest.mark.parametrize("restarts", [0, 1])
def test_ik_answer_for_a_target_whose_squared_error_overflows_is_consistent(
    client: TestClient, batched: bool, restarts: int
) -> None:
    """Target translation [1e200, 0.2, 0.3] m (finite, so accepted): ‖e‖² overflows to inf, and an attempt that
    keeps its best by `score < best_score` (inf < inf is never true) would keep its placeholder: position_error 0.0
    and orientation_error 0.0 (the true error is 1e200 m), a reason saying "best position error 0 m", and a pose
    that is not the pose of the answered q (the identity for `target`; for `targets` with a restart an all-zero 4×4
    "matrix"). Expected (API.md, IK): either a 422 naming the target, or an answer whose `pose` is the pose of its
    `q` and whose position_error is |p_target − p(q)|."""
    target = {"translation": [1e200, 0.2, 0.3]}
    body = {"targets": [target]} if batched else {"target": target}
    r = client.post("/robots/ur5/ik", json={**body, "restarts": restarts})
    if r.status_code == 422:
        assert "target" in r.text
        return
    assert r.status_code == 200, r.text[:300]
    a = r.json()
    q = a["q"][0] if batched else a["q"]
    pose = a["pose"][0] if batched else a["pose"]
    pe = a["position_error"][0] if batched else a["position_error"]
    fk = client.post("/robots/ur5/fk", json={"q": q}).json()["poses"]["tool0"]
    np.testing.assert_allclose(pose["matrix"], fk["matrix"], atol=1e-9)
    p = np.array(fk["translation"])
    assert pe == pytest.approx(float(np.linalg.norm(np.array(target["translation"]) - p)), rel=1e-9)


def test_ik_answer_from_a_seed_whose_squared_error_overflows_is_consistent(client: TestClient) -> None:
    """The same from the other side: a DH robot with two unbounded prismatic joints (then a revolute one), seed
    [1e200, 0, 0] (finite, the right length), position-only target [0.1, 0, 0.3]: FK of that q puts the tool at
    z = 1e200, so position_error 0.0 with pose = the identity would contradict q. Expected: 422 (the result is not
    finite / the seed is out of any physical range) or a pose that is FK(q) with position_error = |p_target − p(q)|."""
    links = [{"type": "prismatic", "a": 0, "alpha": 0}] * 2 + [{"a": 0.1, "alpha": 0.2}]
    rid = load_robot(client, dh={"name": "slides3", "convention": "standard", "links": links})["id"]
    target = [0.1, 0.0, 0.3]
    body = {"target": {"translation": target}, "seed": [1e200, 0, 0], "restarts": 0, "axes": POSITION_ONLY}
    r = client.post(f"/robots/{rid}/ik", json=body)
    if r.status_code == 422:
        return
    assert r.status_code == 200, r.text[:300]
    a = r.json()
    fk = client.post(f"/robots/{rid}/fk", json={"q": a["q"]}).json()["poses"]["tool"]
    np.testing.assert_allclose(a["pose"]["matrix"], fk["matrix"], rtol=1e-12, atol=1e-9)
    # the distance, scaled (np.linalg.norm squares: |1e200|² overflows to inf although the distance is 1e200 m)
    assert a["position_error"] == pytest.approx(float(np.hypot.reduce(np.array(target) - fk["translation"])), rel=1e-9)
