"""Collision-aware IK (`/ik` with `avoid_collisions`): every success is collision-free and on target.

Each answer is checked independently of the solver: its pose by /fk, its collisions by /collisions with the
same scene. UR5 over a table top: targets drawn from random joint values, so some can be reached only through
the table (no collision-free solution) and some only by a configuration plain IK may not pick.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

TABLE = [{"shape": "box", "size": [2.0, 2.0, 0.05], "pose": {"translation": [0.0, 0.0, -0.03]}, "name": "table"}]


@pytest.fixture
def targets(client: TestClient) -> list[dict[str, Any]]:
    rng = np.random.default_rng(1)
    qs = rng.uniform(-3.0, 3.0, (16, 6)).tolist()
    poses = client.post("/robots/ur5/fk", json={"qs": qs}).json()["poses"]
    return [{"matrix": p["tool0"]["matrix"]} for p in poses]


def ik(client: TestClient, **body: Any) -> dict[str, Any]:
    r = client.post("/robots/ur5/ik", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def test_every_success_is_collision_free_and_on_target(client: TestClient, targets: list[dict[str, Any]]) -> None:
    answer = ik(client, targets=targets, avoid_collisions=True, obstacles=TABLE)
    flags = client.post("/robots/ur5/collisions", json={"qs": answer["q"], "obstacles": TABLE}).json()["in_collision"]
    assert answer["collision_free"] == [not f for f in flags]
    reached = client.post("/robots/ur5/fk", json={"qs": answer["q"]}).json()["poses"]
    for k, ok in enumerate(answer["success"]):
        if ok:
            assert answer["collision_free"][k]
            np.testing.assert_allclose(reached[k]["tool0"]["matrix"], targets[k]["matrix"], atol=1e-5)
    plain = ik(client, targets=targets)
    plain_flags = client.post("/robots/ur5/collisions", json={"qs": plain["q"], "obstacles": TABLE}).json()["in_collision"]
    plain_free = sum(s and not f for s, f in zip(plain["success"], plain_flags, strict=True))
    assert sum(answer["success"]) >= plain_free > 0  # never fewer collision-free successes than plain IK happens on
    assert sum(answer["success"]) < len(targets)  # some targets lie under the table top


def test_a_target_reachable_only_through_the_table_fails_saying_so(client: TestClient) -> None:
    under = {"translation": [0.4, 0.1, -0.2], "rpy": [3.1416, 0.0, 0.0]}
    plain = ik(client, target=under)
    assert plain["success"]  # the arm reaches it, through the table
    answer = ik(client, target=under, avoid_collisions=True, obstacles=TABLE, restarts=10)
    assert not answer["success"] and "every solution found is in collision" in answer["reason"]
    flag = client.post("/robots/ur5/collisions", json={"q": answer["q"], "obstacles": TABLE}).json()["in_collision"]
    assert answer["collision_free"] is (not flag)


def test_collision_aware_answers_are_deterministic_and_alike_alone_and_in_a_batch(client: TestClient, targets: list[dict[str, Any]]) -> None:
    body = {"targets": targets[:4], "avoid_collisions": True, "obstacles": TABLE, "random_seed": 7}
    first, again = ik(client, **body), ik(client, **body)
    assert first == again
    alone = ik(client, target=targets[2], avoid_collisions=True, obstacles=TABLE, random_seed=7)
    assert alone["success"] == first["success"][2] and alone["collision_free"] == first["collision_free"][2]


def test_plain_ik_answers_have_no_collision_field_and_a_scene_needs_avoid_collisions(client: TestClient, targets: list[dict[str, Any]]) -> None:
    assert "collision_free" not in ik(client, target=targets[0])
    r = client.post("/robots/ur5/ik", json={"target": targets[0], "obstacles": TABLE})
    assert r.status_code == 422 and "avoid_collisions" in r.text
    r = client.post("/robots/planar2/ik", json={"target": {"translation": [1.0, 0.5, 0.0]}, "axes": [True, True, False, False, False, False], "avoid_collisions": True})
    assert r.status_code == 200  # DH capsules: a planar arm has a collision model too


def low_targets(client: TestClient, count: int) -> list[dict[str, Any]]:
    """Tip poses of collision-free ur5 configurations whose tip is within 20 cm of the table top (bench/collisions.py's
    "low" targets: the elbow of many of their solutions is in the table)."""
    rng = np.random.default_rng(2)
    qs = rng.uniform(-3.0, 3.0, (40 * count, 6))
    free = qs[~np.array(client.post("/robots/ur5/collisions", json={"qs": qs.tolist(), "obstacles": TABLE}).json()["in_collision"])]
    poses = client.post("/robots/ur5/fk", json={"qs": free.tolist()}).json()["poses"]
    return [{"matrix": p["tool0"]["matrix"]} for p in poses if p["tool0"]["matrix"][2][3] < 0.2][:count]


def test_restarts_seeded_at_collision_free_entries_succeed_more_often_than_rejection(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """With 3 restarts, seeding them at the nearest collision-free table entries solves more low targets than starting
    them at the nearest entries whatever they touch (FREE_POOL = NEAREST: rejection after convergence alone)."""
    from app.kinematics import ik as solver

    targets = low_targets(client, 40)
    body = {"targets": targets, "restarts": 3, "avoid_collisions": True, "obstacles": TABLE}
    seeded = ik(client, **body)
    monkeypatch.setattr(solver, "FREE_POOL", solver.NEAREST)
    rejection = ik(client, **body)
    for answer in (seeded, rejection):
        flags = client.post("/robots/ur5/collisions", json={"qs": answer["q"], "obstacles": TABLE}).json()["in_collision"]
        assert all(not f for f, ok in zip(flags, answer["success"], strict=True) if ok)
    assert sum(seeded["success"]) > sum(rejection["success"]), (sum(seeded["success"]), sum(rejection["success"]))


def test_the_seeding_entries_are_the_nearest_collision_free_ones(client: TestClient) -> None:
    """_Starts' ranked starts are, per target, the first NEAREST entries of the pose ranking that /collisions finds
    free (checked here over HTTP, not by the solver's own check)."""
    from app.kinematics import ik as solver
    from tests.conftest import builtin

    robot = builtin("ur5")
    targets = low_targets(client, 6)
    T = np.array([t["matrix"] for t in targets])
    calls: list[int] = []

    def accept(Q: np.ndarray) -> np.ndarray:
        calls.append(len(Q))
        flags = client.post("/robots/ur5/collisions", json={"qs": Q.tolist(), "obstacles": TABLE}).json()["in_collision"]
        return ~np.array(flags, dtype=bool)

    problem = solver.IKProblem(robot.frame_id("tool0"), None, T, np.zeros((len(T), 6)), np.ones(6, dtype=bool), 1e-6, 1e-6, 30, 3, True, 0, accept=accept)
    starts = solver._Starts(robot, problem, solver.Limits.of(robot))
    chosen = starts(np.repeat(np.arange(len(T)), 3), np.tile([2, 3, 4], len(T))).reshape(len(T), 3, 6)
    table = solver.SeedTable.of(robot, robot.frame_id("tool0"))
    ranking = table.nearest(T, None, np.ones(6, dtype=bool), solver.FREE_POOL)
    for k in range(len(T)):
        free = [e for e in ranking[k] if accept(table.Q[e][None])[0]]
        expected = (free + [e for e in ranking[k] if e not in free])[:3]
        np.testing.assert_array_equal(chosen[k], table.Q[expected])
    assert max(calls[: len(T) * 3]) <= solver.NEAREST  # the pool is checked a few entries at a time, nearest first


@pytest.mark.parametrize("ignored", [False, True])
def test_the_checks_that_stop_at_the_first_collision_flag_exactly_what_the_full_checks_do(ignored: bool) -> None:
    """Collision-aware IK's check (``first=True``) against the full one, on panda over the table: the same flag for
    every configuration, and a reported pair that is in collision; with a pair ignored too (Pinocchio's own early
    stop would stop at it)."""
    from app.kinematics.collision import Obstacle, Scene, check, collision_model, geometry
    from app.kinematics.ik import Limits
    from tests.conftest import builtin

    robot = builtin("panda")
    cm = collision_model(robot)
    assert not isinstance(cm, Exception)
    X = np.eye(4)
    X[2, 3] = -0.03
    Q = robot.configurations(Limits.of(robot).random(np.random.default_rng(5), np.zeros((300, robot.dof))))
    full = check(robot, cm, Q, Scene((Obstacle("table", geometry("box", [2.0, 2.0, 0.05]), X),)))
    ignore = frozenset()
    if ignored:  # the self pair found in collision most often
        counts: dict[tuple[str, str], int] = {}
        for o in full:
            for pair in o.pairs:
                if pair[1] != "table":
                    counts[pair] = counts.get(pair, 0) + 1
        ignore = frozenset({frozenset(max(counts, key=counts.__getitem__))})
    scene = Scene((Obstacle("table", geometry("box", [2.0, 2.0, 0.05]), X),), ignore)
    expected = check(robot, cm, Q, scene)
    quick = check(robot, cm, Q, Scene((Obstacle("table", geometry("box", [2.0, 2.0, 0.05]), X),), ignore), first=True)
    assert [o.in_collision for o in quick] == [o.in_collision for o in expected]
    assert 0.05 < np.mean([o.in_collision for o in quick]) < 0.9
    for fast, slow in zip(quick, expected, strict=True):
        assert len(fast.pairs) == (1 if slow.in_collision else 0) and set(fast.pairs) <= set(slow.pairs)
