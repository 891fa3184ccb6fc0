"""IK with some axes answers alike in any batch, answer-field examples are the UR5 answers they claim, a single
target stops where the batch loop stops, and the model cache counts IK seed tables: each test reproduces a defect
found by probing IK worker processes, the catalog and the contract audit as a hostile or careful client, and
asserts what shared/API.md asks for."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.kinematics import ik
from app.kinematics.queries import frame_poses
from app.registry.registry import Registry, model_bytes
from app.registry.sources import DHTable
from tests.conftest import builtin, random_q

RESULT_FIELDS = ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses")


def _problem(name: str, axes: list[bool], n: int = 200) -> tuple[object, ik.IKProblem]:
    robot = builtin(name)
    rng = np.random.default_rng(1)
    fid = robot.frame_id(robot.tip_frame)
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(n)]), [fid])[:, 0]
    targets[::3, :3, 3] += 0.5  # a third out of reach: they take every restart
    seeds = np.stack([random_q(robot, rng) for _ in range(n)])
    return robot, ik.IKProblem(fid, None, targets, seeds, np.array(axes), 1e-6, 1e-6, 20, 4, True, 7)


@pytest.mark.parametrize("name", ["ur5", "solo12", "rrp"])
@pytest.mark.parametrize("axes", [[True, True, True, False, False, True], [True, True, True, False, False, False], [False, True, True, True, True, True]])
def test_ik_with_some_axes_answers_a_target_the_same_in_any_batch(name: str, axes: list[bool]) -> None:
    """F1: with `axes` selecting some rows, a target's answer depended on the batch it was solved in (up to 7e-15
    in q on UR5 for 4 of 200 targets): `J[:, rows]` and `e[:, rows]` are laid out with a row stride of the batch
    size, and the batched matmuls of the damped least-squares step round differently by layout. So the same
    request answered differently with KINSERVE_IK_PROCESSES=0 and 1, and on one server by load (a batch is
    shared only while a core is idle). The contract: a target's answer depends on nothing but random_seed, its
    number and its attempts (bit for bit)."""
    robot, problem = _problem(name, axes)
    whole = ik.solve(robot, problem)  # type: ignore[arg-type]
    split = ik.IKResult.joined([ik.solve(robot, ik.part(problem, lo, hi)) for lo, hi in ((0, 67), (67, 131), (131, 200))])  # type: ignore[arg-type]
    for field in RESULT_FIELDS:
        np.testing.assert_array_equal(getattr(split, field), getattr(whole, field), err_msg=field)
    assert split.reason == whole.reason


# ----------------------------------------------------------------------------- OpenAPI field examples
Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
QDOT = [0.1, 0.0, 0.0, 0.0, 0.0, 0.2]
POSE = {"translation": [0.1, 0.2, 0.3], "rpy": [0.0, 0.0, 1.5708]}
TOOL_TO_BASE = {"q": Q, "from_frame": "tool0", "to_frame": "base_link"}
ANSWERED_BY = [  # (answer schema, the request its field examples answer, its fields that request answers)
    ("FKAnswer", "/robots/ur5/fk", {"q": Q}, None),
    ("JacobianAnswer", "/robots/ur5/jacobian", {"q": Q, "qdot": QDOT}, ("jacobian", "jacobian_dot")),
    ("VelocityAnswer", "/robots/ur5/velocity", {"q": Q, "qdot": QDOT}, None),
    ("InverseVelocityAnswer", "/robots/ur5/inverse-velocity", {"q": Q, "twist": [0, 0, 0.1, 0, 0, 0]}, None),
    ("TorquesAnswer", "/robots/ur5/torques", {"q": Q, "wrench": [0, 20, 0, 0, 0, 0], "joint_wrenches": True}, None),
    ("ConditioningAnswer", "/robots/ur5/conditioning", {"q": Q}, None),
    ("InverseDynamicsAnswer", "/robots/ur5/inverse-dynamics", {"q": Q}, None),
    ("MassMatrixAnswer", "/robots/ur5/mass-matrix", {"q": Q}, None),
    ("DynamicsTermsAnswer", "/robots/ur5/dynamics-terms", {"q": Q, "qdot": QDOT}, None),
    ("ForwardDynamicsAnswer", "/robots/ur5/forward-dynamics", {"q": Q, "tau": [0] * 6}, None),
    ("RobotTransformAnswer", "/robots/ur5/transforms/twist", {**TOOL_TO_BASE, "twist": [0, 0, 0.1, 0, 0, 0]}, ("twist", "matrix")),
    ("RobotTransformAnswer", "/robots/ur5/transforms/wrench", {**TOOL_TO_BASE, "wrench": [0, 20, 0, 0, 0, 0]}, ("wrench",)),
    ("TransformAnswer", "/transforms/twist", {"pose": POSE, "twist": [0.1, 0, 0, 0, 0, 1]}, ("twist", "matrix")),
    ("TransformAnswer", "/transforms/wrench", {"pose": POSE, "wrench": [0, 0, -9.81, 0, 0, 0]}, ("wrench",)),
]


def _numbers(value: object) -> list[float]:
    """The numbers of a JSON value in document order (dict values by key), for comparing examples with answers."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return []
    if isinstance(value, int | float):
        return [float(value)]
    if isinstance(value, dict):
        return [x for k in sorted(value) for x in _numbers(value[k])]
    assert isinstance(value, list)
    return [x for v in value for x in _numbers(v)]


@pytest.mark.parametrize(("schema_name", "path", "body", "fields"), ANSWERED_BY, ids=[f"{a[0]}:{a[1]}" for a in ANSWERED_BY])
def test_answer_field_examples_are_the_ur5_answers_they_claim(client: TestClient, schema_name: str, path: str, body: dict[str, Any], fields: tuple[str, ...] | None) -> None:
    """F2: app/api/field_examples.py says its values "are those of the built-in UR5 at q = [0.1, −1.0, 1.0, 0.2,
    0.3, 0.0] rad (rounded)", but answers' fields were looked up by name and got the *request* field of that name:
    InverseDynamicsAnswer.tau showed /torques' Jᵀ·F (12.1007, …; the answer at rest is 0, −39.1453, …),
    InverseVelocityAnswer.qdot the request's joint rates, VelocityAnswer.twist and RobotTransformAnswer.twist/
    wrench the request's vectors, TransformAnswer.wrench a /torques wrench, the ellipsoid 3 of 6 radii and
    identity axes, joint_wrenches the first joint's row six times, RobotTransformAnswer.matrix the adjoint of
    a made-up pose. Each example must be the answer (to its 4 printed decimals) of the request it documents."""
    properties = client.get("/openapi.json").json()["components"]["schemas"][schema_name]["properties"]
    answer = client.post(path, json=body)
    assert answer.status_code == 200, answer.text
    got = answer.json()
    wrong = []
    for field in fields or tuple(properties):
        example = properties[field]["examples"][0]
        expected, actual = _numbers(example), _numbers(got[field])
        if expected and (len(expected) != len(actual) or not np.allclose(expected, actual, rtol=1e-3, atol=1e-3)):
            wrong.append(f"{field}: example {str(example)[:80]}, answer {str(got[field])[:80]}")
    assert wrong == []


# ----------------------------------------------------------------------------- a single target's scalar first attempt
def test_a_single_targets_first_attempt_stops_where_the_batch_loop_stops() -> None:
    """F3: a single target's first attempt runs in scalar code (`_scalar_attempt`), documented as "the same steps as
    the batch loop", but it measured stalling against the lowest score so far while the batch loop measures it
    against the last score that gained PROGRESS: on z1, first attempts stopped after 8/11/13/9 steps alone and
    10/14/29/11 in a batch (q up to 0.93 rad apart), so `targets: [T]` and `targets: [T, U]` answered T with
    different iterations, errors and reasons, against the IK docs ("it gets the same answer whatever else the
    batch holds"). The steps must be the batch loop's (q equal up to rounding)."""
    robot = builtin("z1")
    fid = robot.frame_id(robot.tip_frame)
    rng = np.random.default_rng(3)
    n = 120
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(n)]), [fid])[:, 0]
    targets[::4, :3, 3] += 0.3  # a quarter out of reach: their first attempts stall
    seeds = np.tile(ik.Limits.of(robot).middle(), (n, 1))
    ones = np.ones(6, dtype=bool)
    pairs = ik.solve(robot, ik.IKProblem(fid, None, np.repeat(targets, 2, axis=0), np.repeat(seeds, 2, axis=0), ones, 1e-6, 1e-6, 30, 0, True, 9))
    for k in range(n):
        alone = ik.first_attempt(robot, ik.IKProblem(fid, None, targets[k : k + 1], seeds[k : k + 1], ones, 1e-6, 1e-6, 30, 0, True, 9))
        assert (k, alone.steps, alone.success) == (k, pairs.iterations[2 * k], pairs.success[2 * k])
        np.testing.assert_allclose(alone.q, pairs.Q[2 * k], atol=1e-9, err_msg=f"target {k}")


# ----------------------------------------------------------------------------- memory
def test_the_model_cache_counts_the_ik_seed_tables_a_robot_holds(tmp_path: Path) -> None:
    """F4: each robot keeps up to TABLE_FRAMES IK seed tables (1024 configurations and frame poses each, built by
    restarts for the frames asked), kept as long as the robot is, but the model cache (KINSERVE_MODEL_CACHE_BYTES)
    sized a robot by its model alone: a 1-joint DH robot is counted 276 kB and its 8 tables hold 330 kB more, a
    6-joint one 0.91 MB and 1.2 MB more, so a cache of small robots IK'd at several frames took over twice its
    budget. A robot's size must cover the tables it may build."""
    registry = Registry(tmp_path / "data")
    table = DHTable.model_validate({"name": "one", "convention": "standard", "links": [{"type": "revolute", "a": 0.3, "alpha": 0.0}]})
    robot = registry.load_dh(table)[1]
    frames = robot.frames[: ik.TABLE_FRAMES]
    tables = [ik.SeedTable.of(robot, robot.frame_ids[f]) for f in frames]
    held = sum(t.Q.nbytes + t.p.nbytes + t.R.nbytes for t in tables) * ik.TABLE_FRAMES // len(tables)
    assert registry.robot_bytes(robot) >= model_bytes(robot.model) + held
