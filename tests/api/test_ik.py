"""POST /robots/{id}/ik: every answer checked by the textbook FK of app/reference (not Pinocchio), joint limits,
partial poses, failures with reasons, determinism, batches, the door (422/413/406) and the served schema."""

from __future__ import annotations

from typing import Any

import jsonschema
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.reference import chain as rc

from ..conftest import BUILTINS, builtin, random_q, reference_chain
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
