"""`srdf` and `group`: a URDF robot with its SRDF (groups, named poses, the end effector's tip) and a group kept free.

The panda's SRDF as example-robot-data ships it: groups `arm` (a chain, panda_link0 → panda_link8), `hand` and
`arm_and_hand`, the group state `default` (of `arm_and_hand`), the end effector on `panda_hand_tcp`. `group: "arm"`
locks the fingers at the `default` state's 0.001 m, the same robot as `locked_joints` at that value; `group:
"hand"` locks the arm at the `default` pose.
"""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.kinematics import queries
from app.registry.catalog import catalog
from app.registry.erd_manifest import BUILTIN_LIMITS, srdf_path
from app.registry.urdf import build_urdf_robot

PANDA = catalog()["panda"].path.read_text()
SRDF_PATH = srdf_path(catalog()["panda"].path)
assert SRDF_PATH is not None
SRDF = SRDF_PATH.read_text()
ARM = [f"panda_joint{k}" for k in range(1, 8)]
DEFAULT = {"panda_joint1": 0.0, "panda_joint2": -0.785398, "panda_joint3": 0.0, "panda_joint4": -2.35619, "panda_joint5": 0.0, "panda_joint6": 1.5707, "panda_joint7": 0.785398}


def test_the_srdf_gives_groups_named_poses_and_the_tip() -> None:
    robot = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS, srdf=SRDF)
    assert robot.groups == {"arm": ARM, "hand": ["panda_finger_joint1"], "arm_and_hand": [*ARM, "panda_finger_joint1"]}
    assert robot.named_poses == {"default": {**DEFAULT, "panda_finger_joint1": 0.001}}
    assert robot.tip_frame == "panda_hand_tcp" and robot.dof == 8


CHAINS = (
    '<robot name="panda"><group name="chain"><chain base_link="panda_link0" tip_link="panda_link8"/></group>'
    '<group name="by_link"><link name="panda_leftfinger"/><link name="panda_link0"/></group>'
    '<group name="both"><group name="chain"/><group name="by_link"/></group></robot>'
)


def test_chains_links_and_subgroups_resolve_to_joints_in_the_order_of_q() -> None:
    """A chain is the joints from its base down to its tip; a link, the joint above it (none above the root)."""
    robot = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS, srdf=CHAINS)
    assert robot.groups == {"chain": ARM, "by_link": ["panda_finger_joint1"], "both": [*ARM, "panda_finger_joint1"]}
    assert robot.named_poses == {} and robot.tip_frame == robot.default_tip  # no end effector: the default tip


def test_a_group_is_the_robot_with_every_other_joint_locked_at_its_default() -> None:
    arm = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS, srdf=SRDF, group="arm")
    locked = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS, locked_joints={"panda_finger_joint1": 0.001}, tip_frame="panda_hand_tcp")
    assert arm.joint_names == ARM and arm.locked_joints == {"panda_finger_joint1": 0.001, "panda_finger_joint2": 0.001}
    Q = np.random.default_rng(4).uniform(-1.5, 1.5, (5, 7))
    ids = [arm.frame_id(f) for f in ("panda_leftfinger", "panda_rightfinger", "panda_hand_tcp")]
    np.testing.assert_allclose(queries.frame_poses(arm, Q, ids), queries.frame_poses(locked, Q, ids), rtol=0, atol=1e-12)
    hand = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS, srdf=SRDF, group="hand")
    assert hand.joint_names == ["panda_finger_joint1"] and {k: hand.locked_joints[k] for k in ARM} == DEFAULT
    full = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS)
    q_full = np.array([[*DEFAULT.values(), 0.03]])
    fid, full_fid = hand.frame_id("panda_leftfinger"), full.frame_id("panda_leftfinger")
    np.testing.assert_allclose(queries.frame_poses(hand, np.array([[0.03]]), [fid]), queries.frame_poses(full, q_full, [full_fid]), atol=1e-12)


def test_srdf_and_group_load_over_http_into_the_summary_and_the_id(client: TestClient) -> None:
    plain = client.post("/robots", json={"urdf": PANDA}).json()
    with_srdf = client.post("/robots", json={"urdf": PANDA, "srdf": SRDF})
    assert with_srdf.status_code == 201, with_srdf.text
    summary = with_srdf.json()
    assert summary["id"] != plain["id"] and summary["tip_frame"] == "panda_hand_tcp"
    assert summary["groups"]["arm"] == ARM and summary["named_poses"]["default"]["panda_joint4"] == -2.35619
    arm = client.post("/robots", json={"urdf": PANDA, "srdf": SRDF, "group": "arm"})
    assert arm.status_code == 201 and arm.json()["dof"] == 7 and arm.json()["id"] != summary["id"], arm.text
    assert arm.json()["locked_joints"] == {"panda_finger_joint1": 0.001, "panda_finger_joint2": 0.001}
    uploaded = client.post(
        "/robots/upload", files={"file": ("panda.urdf", PANDA, "application/xml")}, data={"srdf": SRDF, "group": "arm"}
    )
    assert uploaded.status_code == 200 and uploaded.json()["id"] == arm.json()["id"], uploaded.text
    assert client.get(f"/robots/{arm.json()['id']}").json()["groups"] == summary["groups"]


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ({"group": "arm"}, "group names a group of an SRDF: send the robot's srdf with it"),
        ({"srdf": SRDF, "group": "panda_arm"}, "group 'panda_arm' is not a group of the srdf"),
        ({"srdf": SRDF.replace('joint name="panda_joint4"', 'joint name="panda_joint44"')}, "names joint 'panda_joint44', which the URDF does not have"),
        ({"srdf": SRDF.replace('parent_link="panda_hand_tcp"', 'parent_link="nowhere"')}, "names link 'nowhere', which the URDF does not have"),
        ({"srdf": CHAINS.replace('tip_link="panda_link8"', 'tip_link="panda_link0"').replace('base_link="panda_link0"', 'base_link="panda_link8"')}, "link 'panda_link8' is not above link 'panda_link0'"),
        ({"srdf": '<robot name="p" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:include filename="x"/></robot>'}, "srdf is a xacro file"),
        ({"srdf": "<robot name='p'><group name='g'>"}, "srdf is not well-formed XML"),
        ({"srdf": "<robot name='p'><group name='a'><group name='b'/></group><group name='b'><group name='a'/></group></robot>"}, "contains itself"),
    ],
    ids=["group-without-srdf", "unknown-group", "unknown-joint", "unknown-link", "upside-down-chain", "xacro", "not-xml", "cycle"],
)
def test_a_bad_srdf_or_group_is_refused_saying_what(client: TestClient, body: dict, words: str) -> None:
    answer = client.post("/robots", json={"urdf": PANDA, **body})
    assert answer.status_code == 422 and words in answer.json()["detail"], answer.text
    assert client.get("/robots").json() == []


def test_an_srdf_with_more_groups_or_states_than_the_summary_lists_is_refused(client: TestClient) -> None:
    """At most 32 groups and 32 group states (each is listed in the summary, stored with the robot): 413. So
    subgroups nest at most 32 deep (5000 nested groups were a RecursionError before any bound)."""
    groups = "".join(f"<group name='g{k}'><joint name='panda_joint1'/></group>" for k in range(33))
    states = "".join(f"<group_state name='s{k}' group='g'><joint name='panda_joint1' value='0'/></group_state>" for k in range(33))
    too_deep = "".join(f"<group name='g{k}'><group name='g{k + 1}'/></group>" for k in range(5000))
    for srdf, words in ((groups, "33 groups; at most 32"), (states, "33 group states; at most 32"), (too_deep, "5000 groups")):
        answer = client.post("/robots", json={"urdf": PANDA, "srdf": f"<robot name='panda'>{srdf}</robot>"})
        assert answer.status_code == 413 and words in answer.json()["detail"], answer.text
    fits = "".join(f"<group name='g{k}'><joint name='panda_joint1'/></group>" for k in range(32))
    assert client.post("/robots", json={"urdf": PANDA, "srdf": f"<robot name='panda'>{fits}</robot>"}).status_code == 201
    nested = "".join(f"<group name='n{k}'><group name='n{k + 1}'/></group>" for k in range(31)) + "<group name='n31'><joint name='panda_joint2'/></group>"
    deep = client.post("/robots", json={"urdf": PANDA, "srdf": f"<robot name='panda'>{nested}</robot>"})
    assert deep.status_code == 201 and deep.json()["groups"]["n0"] == ["panda_joint2"], deep.text  # 32 deep: every group resolved
