"""Mimic pairs with continuous joints are right for every q, beyond ±π too.

Pinocchio holds a continuous joint as (cos θ, sin θ), and a mimic joint of one follows a·atan2(sin θ, cos θ) + b:
θ modulo 2π, a whole half turn off for a = 0.5 once θ leaves (−π, π]. A continuous joint in a mimic pair is built
by angle instead (an unbounded revolute joint, nq = 1), which also lets a revolute joint mimic a continuous one
and the reverse. Each PAIRS robot is a 2-DoF arm: the leader j (about z), its mimic joint m (about y, 0.3 m out),
a revolute k (about y, 0.4 m further) and a tip; every link has mass. Answers are checked against the textbook
chain built from the URDF by yourdfpy (app/reference), not Pinocchio, and against finite differences of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import yourdfpy

from app.kinematics import ik, queries
from app.kinematics.jacobians import FrameQuery
from app.reference import chain as rc
from app.reference import dynamics as rd
from app.reference.numeric import first_order_difference_jacobian
from app.reference.urdf import chain_from_urdf_joints
from app.registry.urdf import build_urdf_robot

from ..conftest import urdf_rows
from ..live import live_server

TOL = 1e-9
G = np.array([0.0, 0.0, -9.81])
Q = np.array([[4.0, 0.3], [-5.5, -1.2], [7.0, 1.9], [0.5, 0.0], [-3.2, 0.7], [13.0, -0.4]])  # leader beyond ±π


def limit(lower: float, upper: float) -> str:
    return f'<limit lower="{lower}" upper="{upper}" effort="5" velocity="2"/>'


def inertial(mass: float, x: float) -> str:
    return (
        f'<inertial><origin xyz="{x} 0.01 0.02" rpy="0.1 0.2 0.3"/><mass value="{mass}"/>'
        '<inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.003" izz="0.04"/></inertial>'
    )


def arm(leader: str, leader_limit: str, follower: str, follower_limit: str, a: float, b: float) -> str:
    return (
        '<robot name="pair"><link name="base"/>'
        + f'<link name="l1">{inertial(1.5, 0.1)}</link><link name="l2">{inertial(0.8, 0.2)}</link>'
        + f'<link name="l3">{inertial(0.5, 0.15)}</link><link name="tip"/>'
        + f'<joint name="j" type="{leader}"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>'
        + f'<axis xyz="0 0 1"/>{leader_limit}</joint>'
        + f'<joint name="m" type="{follower}"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0" rpy="0.2 0 0"/>'
        + f'<axis xyz="0 1 0"/>{follower_limit}<mimic joint="j" multiplier="{a}" offset="{b}"/></joint>'
        + '<joint name="k" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>'
        + f'{limit(-2.5, 2.5)}</joint>'
        + '<joint name="t" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.3 0 0.05" rpy="0.3 -0.2 0.5"/></joint>'
        + "</robot>"
    )


PAIRS = {
    "continuous-continuous": arm("continuous", "", "continuous", "", 0.5, 0.3),
    "revolute-follows-continuous": arm("continuous", "", "revolute", limit(-3, 3), 0.5, -0.2),  # j ∈ [−5.6, 6.4]
    "continuous-follows-revolute": arm("revolute", limit(-14, 14), "continuous", "", -1.5, 0.1),
}
LEADER_TYPE = {"continuous-continuous": "continuous", "revolute-follows-continuous": "continuous", "continuous-follows-revolute": "revolute"}


def reference(text: str, tmp_path: Path) -> Any:
    path = tmp_path / "pair.urdf"
    path.write_text(text)
    parsed = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    return chain_from_urdf_joints(urdf_rows(parsed), ["j", "k"])


@pytest.mark.parametrize("pair", PAIRS)
def test_the_pair_loads_with_its_continuous_joints_held_by_angle(pair: str) -> None:
    robot = build_urdf_robot(PAIRS[pair])
    assert robot.joint_names == ["j", "k"] and robot.model.nq == 2
    leader = robot.joints[0]
    assert leader.type == LEADER_TYPE[pair] and leader.nq == 1
    if leader.type == "continuous":
        assert (leader.lower, leader.upper) == (None, None)
    assert [(m.name, m.leader) for m in robot.mimic_joints] == [("m", "j")]


@pytest.mark.parametrize("pair", PAIRS)
def test_poses_and_jacobians_match_the_reference_beyond_pi(pair: str, tmp_path: Path) -> None:
    """Every frame's pose and world / local / spatial Jacobian against the reference to 1e-9, at leader angles
    from −5.5 to 13 rad (the old model put the tip of the continuous pair 0.6 m off at q = 4)."""
    robot, chain = build_urdf_robot(PAIRS[pair]), reference(PAIRS[pair], tmp_path)
    frames = ["l1", "l2", "l3", "tip"]
    poses = queries.frame_poses(robot, Q, [robot.frame_id(f) for f in frames])
    for name in frames:
        fid = robot.frame_id(name)
        world = queries.jacobians(robot, Q, FrameQuery(fid, "world")).J
        local = queries.jacobians(robot, Q, FrameQuery(fid, "local")).J
        spatial = queries.jacobians(robot, Q, FrameQuery(fid, "spatial")).J
        for b, q in enumerate(Q):
            fk = rc.forward_kinematics(chain, q)
            np.testing.assert_allclose(poses[b, frames.index(name)], fk[name], rtol=0, atol=TOL, err_msg=f"{name} at {q}")
            np.testing.assert_allclose(world[b], rc.geometric_jacobian(chain, q, name), rtol=0, atol=TOL, err_msg=f"{name} at {q}")
            np.testing.assert_allclose(local[b], rc.velocity_propagation_jacobian(chain, q, name)[0], rtol=0, atol=TOL)
            np.testing.assert_allclose(spatial[b], rc.spatial_jacobian(chain, q, name), rtol=0, atol=TOL)


@pytest.mark.parametrize("pair", PAIRS)
def test_the_tip_jacobian_matches_finite_differences_beyond_pi(pair: str, tmp_path: Path) -> None:
    robot, chain = build_urdf_robot(PAIRS[pair]), reference(PAIRS[pair], tmp_path)
    J = queries.jacobians(robot, Q, FrameQuery(robot.frame_id("tip"))).J
    for b, q in enumerate(Q):
        Jfd = first_order_difference_jacobian(lambda x: rc.forward_kinematics(chain, x)["tip"], q, central=True)
        np.testing.assert_allclose(J[b], Jfd, rtol=0, atol=1e-7, err_msg=f"at {q}")


@pytest.mark.parametrize("pair", PAIRS)
def test_dynamics_match_the_reference_beyond_pi(pair: str, tmp_path: Path) -> None:
    """τ (RNEA), M, C and g against the reference's Newton–Euler and Σ Jᵀ·Y·J, to 1e-9 of their size."""
    robot, chain = build_urdf_robot(PAIRS[pair]), reference(PAIRS[pair], tmp_path)
    rng = np.random.default_rng(3)
    V, A = rng.uniform(-1.5, 1.5, Q.shape), rng.uniform(-3, 3, Q.shape)
    tau = queries.inverse_dynamics(robot, Q, V, A)
    M = queries.mass_matrices(robot, Q)
    terms = queries.dynamics_terms(robot, Q, V)
    for b, q in enumerate(Q):
        for actual, expected in (
            (tau[b], rd.newton_euler(chain, q, V[b], A[b], G)),
            (M[b], rd.mass_matrix(chain, q)),
            (terms.C[b], rd.coriolis_matrix(chain, q, V[b])),
            (terms.g[b], rd.gravity_torques(chain, q, G)),
        ):
            np.testing.assert_allclose(actual, expected, rtol=0, atol=TOL * max(1.0, float(np.abs(expected).max())), err_msg=f"{q}")


def test_a_leader_that_a_turn_does_not_bring_back_is_not_wrapped() -> None:
    """A leader of a = 0.5 (a turn moves its mimic joint by π) is never wrapped into (−π, π], and its restarts draw
    over its mimic joint's period (two turns); a leader of a = −2 (a turn is two turns of its mimic joint) still is."""
    limits = ik.Limits.of(build_urdf_robot(PAIRS["continuous-continuous"]))
    assert not limits.wrap[0] and limits.span is not None and limits.span[0] == 2 * np.pi
    assert limits.wrapped(np.array([[4.0, 0.3]]))[0, 0] == 4.0
    draws = limits.random(np.random.default_rng(0), np.zeros((2000, 2)))
    assert draws[:, 0].min() < -np.pi < np.pi < draws[:, 0].max() <= 2 * np.pi
    integer = build_urdf_robot(arm("continuous", "", "continuous", "", -2, 0.3))
    assert ik.Limits.of(integer).wrap[0] and ik.Limits.of(integer).span[0] == np.pi  # type: ignore[index]


def test_ik_reaches_a_target_whose_leader_is_beyond_pi_and_answers_that_angle(tmp_path: Path) -> None:
    """Through a real server: the continuous pair loads (201), FK at q = (4, 0.3) is the reference's, and IK from
    a seed near it answers the leader at 4 rad (not 4 − 2π, which puts the mimic joint π away), reaching the target;
    from the default seed it answers some q whose reference pose is the target."""
    text = PAIRS["continuous-continuous"]
    chain = reference(text, tmp_path)
    q_star = np.array([4.0, 0.3])
    target = rc.forward_kinematics(chain, q_star)["tip"]
    with live_server(tmp_path / "data") as server, httpx.Client(base_url=server.url, timeout=60) as client:
        loaded = client.post("/robots", json={"urdf": text, "tip_frame": "tip"})
        assert loaded.status_code == 201, loaded.text
        robot_id = loaded.json()["id"]
        joints = {j["name"]: j for j in client.get(f"/robots/{robot_id}").json()["joints"]}
        assert (joints["j"]["type"], joints["j"]["lower"], joints["j"]["upper"]) == ("continuous", None, None)
        fk = client.post(f"/robots/{robot_id}/fk", json={"q": q_star.tolist()})
        assert fk.status_code == 200, fk.text
        np.testing.assert_allclose(fk.json()["poses"]["tip"]["matrix"], target, rtol=0, atol=TOL)
        body = {"target": {"matrix": target.tolist()}, "frame": "tip"}
        near = client.post(f"/robots/{robot_id}/ik", json={**body, "seed": [3.7, 0.2]})
        assert near.status_code == 200, near.text
        answer = near.json()
        assert answer["success"], answer
        np.testing.assert_allclose(answer["q"], q_star, rtol=0, atol=1e-6)
        free = client.post(f"/robots/{robot_id}/ik", json=body).json()
        assert free["success"], free
        for q in (answer["q"], free["q"]):
            np.testing.assert_allclose(rc.forward_kinematics(chain, np.array(q))["tip"], target, rtol=0, atol=1e-5)
