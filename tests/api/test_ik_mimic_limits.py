"""IK keeps mimic joints within their own URDF limits (``joint_limits: true``).

A URDF mimic joint (value a·q_leader + b) has its own ``<limit>``, which Pinocchio 4.1 drops (the joint has no
coordinate), so they must reach the leader's bounds some other way. COUPLED is a 2-DoF arm whose mimic limits are
tighter than what the leaders' own limits allow: m1 = −1.5·j1 + 0.3 ∈ [−3, 3] ⇔ j1 ∈ [−1.8, 2.2] (j1's own
[−2.5, 2.5]); m2 = 2·j2 + 0.5 ∈ [−1, 2] ⇔ j2 ∈ [−0.75, 0.75] (j2's own [−1, 1]). The tip is
Rz(φ1)·(1 + 0.5·cos φ2, 0, −0.5·sin φ2) with φ1 = j1 + m1 = 0.3 − 0.5·j1 and φ2 = j2 + m2 = 3·j2 + 0.5, so a
target's position fixes φ1 and φ2 modulo 2π, and within the leaders' own limits (φ1 spans 2.5 rad, φ2 6 rad) one
(j1, j2) reaches it: a target whose solution puts a mimic joint outside its limits cannot be reached within
them. Targets come from the textbook chain built from the URDF by yourdfpy (app/reference), not Pinocchio.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.config import Settings
from app.kinematics import ik as solver
from app.kinematics import jacobians
from app.kinematics.robot import Robot
from app.main import create_app
from app.reference.chain import forward_kinematics
from app.reference.urdf import chain_from_urdf_joints
from app.registry.catalog import catalog
from app.registry.registry import Registry

from ..conftest import builtin, urdf_rows


def joint(name: str, parent: str, child: str, axis: str, lower: float, upper: float, extra: str = "") -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>{extra}<axis xyz="{axis}"/>'
        f'<limit lower="{lower}" upper="{upper}" effort="1" velocity="1"/>'
    )


COUPLED = (
    '<robot name="coupled"><link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="tip"/>'
    + joint("j1", "base", "a", "0 0 1", -2.5, 2.5) + "</joint>"
    + joint("m1", "a", "b", "0 0 1", -3, 3) + '<mimic joint="j1" multiplier="-1.5" offset="0.3"/></joint>'
    + joint("j2", "b", "c", "0 1 0", -1, 1, '<origin xyz="1 0 0"/>') + "</joint>"
    + joint("m2", "c", "d", "0 1 0", -1, 2) + '<mimic joint="j2" multiplier="2" offset="0.5"/></joint>'
    + '<joint name="t" type="fixed"><parent link="d"/><child link="tip"/><origin xyz="0.5 0 0"/></joint></robot>'
)  # fmt: skip
MIMICS = {"m1": ("j1", -1.5, 0.3, -3.0, 3.0), "m2": ("j2", 2.0, 0.5, -1.0, 2.0)}  # mimic: leader, a, b, lower, upper
LEADER_BOUNDS = np.array([[-2.5, 2.5], [-1.0, 1.0]])
ALLOWED = np.array([[-1.8, 2.2], [-0.75, 0.75]])  # the leaders' values that keep every joint within its limits


@pytest.fixture(scope="module")
def chain(tmp_path_factory: pytest.TempPathFactory) -> Any:
    path = tmp_path_factory.mktemp("coupled") / "coupled.urdf"
    path.write_text(COUPLED)
    parsed = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    return chain_from_urdf_joints(urdf_rows(parsed), ["j1", "j2"])


def tip(chain: Any, q: np.ndarray) -> np.ndarray:
    return forward_kinematics(chain, np.asarray(q, dtype=float))["tip"]


def mimic_values(q: list[float]) -> dict[str, float]:
    values = dict(zip(["j1", "j2"], q, strict=True))
    return {name: a * values[leader] + b for name, (leader, a, b, _, _) in MIMICS.items()}


def within_every_limit(q: list[float]) -> bool:
    own = all(lo <= v <= hi for v, (lo, hi) in zip(q, LEADER_BOUNDS, strict=True))
    return own and all(MIMICS[name][3] <= v <= MIMICS[name][4] for name, v in mimic_values(q).items())


def load(client: TestClient) -> str:
    r = client.post("/robots", json={"urdf": COUPLED, "tip_frame": "tip"})
    assert r.status_code in (200, 201), r.text
    return str(r.json()["id"])


def ik(client: TestClient, robot: str, **body: Any) -> dict[str, Any]:
    r = client.post(f"/robots/{robot}/ik", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def test_the_pinocchio_model_couples_as_the_urdf_says(client: TestClient, chain: Any) -> None:
    """The premise: the served FK is the textbook chain's (mimic a and b applied) and the tip is the formula above."""
    robot = load(client)
    q = [2.22, 0.3]
    phi1, phi2 = 0.3 - 0.5 * q[0], 3 * q[1] + 0.5
    expected = [np.cos(phi1) * (1 + 0.5 * np.cos(phi2)), np.sin(phi1) * (1 + 0.5 * np.cos(phi2)), -0.5 * np.sin(phi2)]
    np.testing.assert_allclose(tip(chain, np.array(q))[:3, 3], expected, atol=1e-12)
    r = client.post(f"/robots/{robot}/fk", json={"q": q, "frames": ["tip"]})
    assert r.status_code == 200, r.text
    np.testing.assert_allclose(r.json()["poses"]["tip"]["matrix"], tip(chain, np.array(q)), atol=1e-12)


GRID = np.array([[j1, j2] for j1 in (-2.4, -2.0, -1.5, -0.5, 0.5, 1.5, 2.1, 2.35) for j2 in (-0.95, -0.85, -0.6, 0.0, 0.6, 0.85, 0.95)])


def test_every_success_keeps_the_mimic_joints_within_their_limits(client: TestClient, chain: Any) -> None:
    """Targets at joint values across the leaders' own limits: those whose one solution keeps both mimic joints
    within their limits are reached there; the others fail (``joint limits``), their best q within every limit."""
    robot = load(client)
    body = ik(client, robot, targets=[{"matrix": tip(chain, q).tolist()} for q in GRID])
    inside = np.all((GRID >= ALLOWED[:, 0]) & (GRID <= ALLOWED[:, 1]), axis=1)
    assert 0 < inside.sum() < len(GRID)
    for k, q_star in enumerate(GRID):
        q = body["q"][k]
        assert within_every_limit(q), (q_star.tolist(), q, mimic_values(q))
        assert body["success"][k] == inside[k], (q_star.tolist(), q, mimic_values(q), body["reason"][k])
        if inside[k]:
            np.testing.assert_allclose(q, q_star, atol=1e-5)
        else:
            assert body["reason"][k].startswith("joint limits"), body["reason"][k]


@pytest.mark.parametrize(
    "q_star",
    [[2.22, 0.0], [-1.9, 0.2], [0.4, 0.8], [-0.3, -0.8]],
    ids=["m1=-3.03<-3", "m1=3.15>3", "m2=2.1>2", "m2=-1.1<-1"],
)
def test_a_target_reachable_only_outside_the_mimic_limits(client: TestClient, chain: Any, q_star: list[float]) -> None:
    """Reachable only with a mimic joint outside its limits (each leader within its own): success false with
    joint_limits, the best q within every limit; success true without, at q*."""
    robot = load(client)
    target = {"matrix": tip(chain, np.array(q_star)).tolist()}
    free = ik(client, robot, target=target, joint_limits=False)
    assert free["success"], free["reason"]
    np.testing.assert_allclose(free["q"], q_star, atol=1e-5)
    assert not within_every_limit(free["q"])
    bounded = ik(client, robot, target=target)
    assert within_every_limit(bounded["q"]), (bounded["q"], mimic_values(bounded["q"]))
    assert not bounded["success"], (bounded["q"], mimic_values(bounded["q"]))
    assert bounded["reason"].startswith("joint limits"), bounded["reason"]


def test_the_default_seed_is_the_middle_of_the_limits_every_joint_allows(client: TestClient, chain: Any) -> None:
    """``max_iterations: 1, restarts: 0`` at the target of the middle: the seed is [0.2, 0] (the middle of
    [−1.8, 2.2] × [−0.75, 0.75]), not j1's own middle 0; that seed already reaches it."""
    robot = load(client)
    body = ik(client, robot, target={"matrix": tip(chain, np.array([0.2, 0.0])).tolist()}, max_iterations=1, restarts=0)
    assert body["success"] and body["iterations"] == 0, body
    np.testing.assert_allclose(body["q"], [0.2, 0.0], atol=1e-12)


def test_the_limits_survive_a_restart_and_a_cache_eviction(tmp_path: Path, chain: Any) -> None:
    """A robot rebuilt from its stored record (a new process on the same data directory; a model cache that holds
    one robot, so using another evicts it) still keeps its mimic joints within their limits."""
    target = {"matrix": tip(chain, np.array([2.22, 0.0])).tolist()}
    with TestClient(create_app(Settings(data_dir=tmp_path / "data"))) as first:
        robot = load(first)
    app = create_app(Settings(data_dir=tmp_path / "data", model_cache_bytes=1 << 20))
    with TestClient(app) as second:
        for _ in range(2):
            body = ik(second, robot, target=target)
            assert not body["success"] and within_every_limit(body["q"]), body
            assert second.post("/robots/ur5/fk", json={"q": [0] * 6}).status_code == 200
            assert robot not in app.state.registry._cache  # evicted by ur5: the next request rebuilds it


@pytest.mark.parametrize(
    ("mimic", "limit"),
    [('multiplier="0" offset="0.5"', (-0.2, 0.2)), ('multiplier="1" offset="0"', (2.6, 3.0)), ('multiplier="-2" offset="1"', (6.5, 7.0))],
    ids=["a=0, b outside", "beyond the leader's upper", "negative a, beyond the leader's lower"],
)
def test_mimic_limits_no_leader_value_satisfies_are_refused(client: TestClient, mimic: str, limit: tuple[float, float]) -> None:
    """j1 ∈ [−2.5, 2.5]: a·j1 + b never reaches m1's limits, so no configuration is within the limits: 422 naming m1."""
    urdf = (
        '<robot name="empty"><link name="base"/><link name="a"/><link name="b"/>'
        + joint("j1", "base", "a", "0 0 1", -2.5, 2.5) + "</joint>"
        + joint("m1", "a", "b", "0 0 1", *limit) + f'<mimic joint="j1" {mimic}/></joint></robot>'
    )  # fmt: skip
    r = client.post("/robots", json={"urdf": urdf})
    assert r.status_code == 422, r.text
    assert "'m1'" in r.text and "'j1'" in r.text, r.text


def tiny_multiplier_urdf(leader_limit: str) -> str:
    """Leader a, and m = 1e-310·a + 2 with limits [-1, 1]: only |a| ≥ 1e310 (no float) would put m within them."""
    return (
        '<robot name="tiny_mimic"><link name="b"/><link name="l1"/><link name="l2"/>'
        '<joint name="a" type="revolute"><parent link="b"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>'
        f"{leader_limit}</joint>"
        '<joint name="m" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="a" multiplier="1e-310" offset="2"/></joint>'
        "</robot>"
    )


@pytest.mark.parametrize(
    "leader_limit",
    [
        pytest.param('<limit lower="0" upper="0" effort="1" velocity="1"/>', id="leader-unbounded"),
        pytest.param('<limit lower="-3" upper="3" effort="1" velocity="1"/>', id="leader-bounded"),
    ],
)
def test_mimic_limits_no_finite_leader_value_satisfies_are_refused_at_load(client: TestClient, leader_limit: str) -> None:
    """A mimic joint m = a·q + b whose limits no float q satisfies is refused at load (422 naming both joints), on a
    leader without limits as on a bounded one. With a = 1e-310 and b outside [lower, upper] the leader range
    [(lower − b)/a, (upper − b)/a] overflows to [−inf, −inf], which `lower <= upper` alone lets through on a leader
    without limits (−inf, inf): the robot would load with bounds [−inf, −inf], a default seed of −inf, and every
    IK with joint limits answer 422 'the result is not finite', a reason about the request for a defect of the
    robot. A leader's bounds must hold a float (lower <= upper, lower < inf, upper > -inf)."""
    r = client.post("/robots", json={"urdf": tiny_multiplier_urdf(leader_limit), "tip_frame": "l2"})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "'m'" in str(detail) and "'a'" in str(detail), detail


LOCKED_MIMIC = (
    '<robot name="locked_mimic"><link name="b"/><link name="l1"/><link name="l2"/>'
    '<joint name="a" type="revolute"><parent link="b"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>'
    '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
    '<joint name="m" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>'
    '<limit lower="0.9" upper="0.9" effort="1" velocity="1"/><mimic joint="a" multiplier="0.7" offset="0.2"/></joint>'
    '<link name="tip"/><joint name="t" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.2 0 0"/></joint>'
    "</robot>"
)


def test_a_mimic_joint_locked_by_its_limits_loads_and_holds_its_leader(client: TestClient) -> None:
    """m = 0.7·a + 0.2 with limits [0.9, 0.9] (a joint locked by its limits) holds a at 1. But 0.7·1.0 + 0.2 is
    0.8999999999999999 and no float within 8 ulps of 1 gives 0.9 exactly, so the ends of the leader range computed
    from the limits cross, and the URDF (which Pinocchio and yourdfpy read) would be refused with 422 'no
    configuration is within the joint limits', /fk and every other endpoint with it: 39 % of random locked mimic
    joints (20 000 draws of a, b, v) would be. ik.mimic_range turns ends that rounding alone crossed into the
    rounded (lower − b)/a (its midpoint to upper): the leader is held at the float nearest (v − b)/a."""
    r = client.post("/robots", json={"urdf": LOCKED_MIMIC, "tip_frame": "tip"})
    assert r.status_code in (200, 201), r.text
    rid = r.json()["id"]
    fk = client.post(f"/robots/{rid}/fk", json={"q": [0.5], "frames": ["tip"]})
    assert fk.status_code == 200, fk.text
    answer = ik(client, rid, target={"matrix": fk.json()["poses"]["tip"]["matrix"]})
    assert answer["q"][0] == pytest.approx(1.0, abs=1e-12)  # held where the locked mimic joint allows


# ----------------------------------------------------------------------------- the built-ins with mimic joints
CONSISTENT = {"panda": 1, "panda_collision": 1, "baxter": 2, "tiago_pro": 10}  # their mimic joints with limits


def own_bounds(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    lower = np.array([-np.inf if j.lower is None else j.lower for j in robot.joints])
    return lower, np.array([np.inf if j.upper is None else j.upper for j in robot.joints])


@pytest.mark.parametrize("name", sorted(CONSISTENT))
def test_consistent_mimic_limits_leave_the_bounds_as_they_were(name: str) -> None:
    """Each mimic joint's limits are a·(its leader's) + b exactly (±1, 0): the IK bounds are the joints' own, bit
    for bit, so nothing IK answers changes. Built as an IK worker process rebuilds a built-in (its catalog entry)."""
    robot = Registry.build_entry(catalog()[name])
    assert len(robot.mimic_limits) == CONSISTENT[name]
    limits, (lower, upper) = solver.Limits.of(robot), own_bounds(robot)
    assert np.array_equal(limits.lower, lower) and np.array_equal(limits.upper, upper)
    for m in robot.mimic_limits:
        lo, hi = solver.mimic_range(m)
        k = robot.joint_names.index(m.leader)
        assert (lo, hi) == (lower[k], upper[k]), m


def test_panda_ik_answers_as_without_mimic_limits() -> None:
    """panda (panda_finger_joint2 = panda_finger_joint1, both [0, 0.04]): the same answers, bit for bit, as the same
    model with no mimic limits, for a batch and for a lone target (its scalar first attempt), from the default seed."""
    panda = builtin("panda")
    bare = Robot(panda.model, name="panda", source="urdf", tip_frame=panda.tip_frame)
    assert bare.mimic_limits == () and panda.mimic_limits
    rng = np.random.default_rng(7)
    lower, upper = own_bounds(panda)
    Q = rng.uniform(lower, upper, (12, panda.dof))
    with panda.data() as data:
        _, p, R = jacobians.point_frame_jacobians(
            panda.model, data, panda.configurations(Q), jacobians.PointFrame.of(panda.model, panda.frame_id(panda.tip_frame), None)
        )
    T = np.tile(np.eye(4), (len(Q), 1, 1))
    T[:, :3, :3], T[:, :3, 3] = R, p
    T[-1, :3, 3] += 2.0  # out of reach: every restart runs
    seeds = np.tile(solver.Limits.of(panda).middle(), (len(Q), 1))
    for targets, seed in ((T, seeds), (T[:1], seeds[:1])):
        problem = solver.IKProblem(panda.frame_id(panda.tip_frame), None, targets, seed, np.ones(6, bool), 1e-6, 1e-6, 30, 10, True, 0)
        a, b = solver.solve(panda, problem), solver.solve(bare, problem)
        for field in ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        assert a.reason == b.reason
        assert a.success[:11].all() and not a.success[11:].any()


def test_pr2_gripper_limits_hold_its_leader_closed() -> None:
    """pr2's example-robot-data URDF gives r_gripper_r_parallel_root_joint = −1·r_gripper_l_finger_joint the limits
    [0, 0.548] of its leader: only a closed gripper (leader 0) keeps it within them (and likewise on the left),
    so IK holds those two leaders at 0. Every other bound is the joint's own."""
    pr2 = builtin("pr2")
    limits, (lower, upper) = solver.Limits.of(pr2), own_bounds(pr2)
    pinned = {"r_gripper_l_finger_joint": "r_gripper_r_parallel_root_joint", "l_gripper_l_finger_joint": "l_gripper_r_parallel_root_joint"}
    for k, name in enumerate(pr2.joint_names):
        if name in pinned:
            assert (lower[k], upper[k]) == (0.0, 0.548)
            assert (limits.lower[k], limits.upper[k]) == (0.0, 0.0) and limits.upper_by[k] == pinned[name]
            assert str(limits.upper[k]) == "0.0"  # not −0.0
        else:
            assert (limits.lower[k], limits.upper[k]) == (lower[k], upper[k]), name
