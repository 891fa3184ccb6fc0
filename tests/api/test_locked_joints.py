"""`locked_joints`: a URDF robot with joints fixed at values, as a reduced model.

Checked against the full model with those joints at their values (itself cross-checked against the textbook
reference for every built-in): poses of every frame equal, the free joints' Jacobian columns equal. The panda's
`panda_finger_joint2` mimics `panda_finger_joint1`, so locking the leader locks both: a 7-DoF arm.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.kinematics import queries
from app.kinematics.jacobians import FrameQuery
from app.registry.catalog import catalog
from app.registry.erd_manifest import BUILTIN_LIMITS
from app.registry.urdf import build_urdf_robot

from .test_robots import MIMIC_URDF

PANDA = catalog()["panda"].path.read_text()
ARM_Q = np.array([[0.1, -0.5, 0.3, -1.8, 0.2, 1.5, 0.7], [-1.2, 0.4, -0.9, -0.6, 1.1, 2.9, -2.0]])
FINGERS = 0.025


def test_locked_joints_match_the_full_model_with_those_joints_fixed() -> None:
    full = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS, tip_frame="panda_hand")
    arm = build_urdf_robot(PANDA, limits=BUILTIN_LIMITS, tip_frame="panda_hand", locked_joints={"panda_finger_joint1": FINGERS})
    assert arm.dof == 7 and arm.joint_names == full.joint_names[:7]
    assert arm.locked_joints == {"panda_finger_joint1": FINGERS, "panda_finger_joint2": FINGERS}
    assert set(arm.frames) == set(full.frames) and not arm.mimic_joints
    Q_full = np.hstack([ARM_Q, np.full((len(ARM_Q), 1), FINGERS)])
    names = ["panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_link4", "panda_finger_joint2"]
    np.testing.assert_allclose(
        queries.frame_poses(arm, ARM_Q, [arm.frame_id(n) for n in names]),
        queries.frame_poses(full, Q_full, [full.frame_id(n) for n in names]),
        rtol=0,
        atol=1e-12,
    )
    for name in names:
        for reference in ("world", "local", "spatial"):
            J = queries.jacobians(arm, ARM_Q, FrameQuery(arm.frame_id(name), reference)).J
            J_full = queries.jacobians(full, Q_full, FrameQuery(full.frame_id(name), reference)).J
            np.testing.assert_allclose(J, J_full[:, :, :7], rtol=0, atol=1e-12, err_msg=f"{name} {reference}")
    M, M_full = queries.mass_matrices(arm, ARM_Q), queries.mass_matrices(full, Q_full)
    np.testing.assert_allclose(M, M_full[:, :7, :7], rtol=0, atol=1e-10)  # the fingers' mass rides on the hand


def test_a_locked_continuous_joint_and_a_leader_with_its_mimic_joint() -> None:
    """MIMIC_URDF: j3 mimics j2 (a = −2, b = 0.1), j4 is continuous; locking j2 and j4 leaves j1 alone."""
    full = build_urdf_robot(MIMIC_URDF)
    locked = build_urdf_robot(MIMIC_URDF, locked_joints={"j2": 0.4, "j4": 2.5})
    assert locked.joint_names == ["j1"] and locked.locked_joints == {"j2": 0.4, "j4": 2.5, "j3": -2 * 0.4 + 0.1}
    q1 = np.array([[0.3], [-1.7]])
    q_full = np.array([[0.3, 0.4, 2.5], [-1.7, 0.4, 2.5]])
    ids = [locked.frame_id(n) for n in ("c", "d")]
    np.testing.assert_allclose(
        queries.frame_poses(locked, q1, ids), queries.frame_poses(full, q_full, [full.frame_id(n) for n in ("c", "d")]), atol=1e-12
    )


def test_locked_joints_load_over_http_with_their_own_id(client: TestClient) -> None:
    plain = client.post("/robots", json={"urdf": MIMIC_URDF}).json()
    body = {"urdf": MIMIC_URDF, "locked_joints": {"j4": 1.0}}
    first = client.post("/robots", json=body)
    assert first.status_code == 201, first.text
    summary = first.json()
    assert summary["id"] != plain["id"] and summary["locked_joints"] == {"j4": 1.0} and plain["locked_joints"] == {}
    assert [j["name"] for j in summary["joints"]] == ["j1", "j2"] and summary["dof"] == 2
    again = client.post("/robots", json={"urdf": MIMIC_URDF, "locked_joints": {"j4": 1.0}})
    assert again.status_code == 200 and again.json()["id"] == summary["id"]
    other = client.post("/robots", json={"urdf": MIMIC_URDF, "locked_joints": {"j4": 1.5}})
    assert other.status_code == 201 and other.json()["id"] != summary["id"]
    J = client.post(f"/robots/{summary['id']}/jacobian", json={"q": [0.2, 0.3], "frame": "d"})
    assert J.status_code == 200 and np.asarray(J.json()["jacobian"]).shape == (6, 2), J.text
    uploaded = client.post(
        "/robots/upload", files={"file": ("m.urdf", MIMIC_URDF, "application/xml")}, data={"locked_joints": json.dumps({"j4": 1.0})}
    )
    assert uploaded.status_code == 200 and uploaded.json()["id"] == summary["id"], uploaded.text


@pytest.mark.parametrize(
    ("locks", "words"),
    [
        ({"j9": 0.0}, "locked_joints: joint 'j9' is not in the URDF"),
        ({"j3": 0.0}, "joint 'j3' mimics 'j2'; lock 'j2' instead"),
        ({"j2": 3.0}, "joint 'j2': 3.0 is outside its limits [-2.0, 2.0]"),
        ({"j1": 0.0, "j2": 0.0, "j4": 0.0}, "locks every movable joint"),
    ],
    ids=["unknown", "mimic-joint", "outside-limits", "everything"],
)
def test_bad_locks_are_refused_naming_the_joint(client: TestClient, locks: dict[str, float], words: str) -> None:
    answer = client.post("/robots", json={"urdf": MIMIC_URDF, "locked_joints": locks})
    assert answer.status_code == 422 and words in answer.json()["detail"], answer.text
    assert client.get("/robots").json() == []


def test_locks_of_the_wrong_shape_are_refused_before_any_build(client: TestClient) -> None:
    for body in ({"builtin": "ur5", "locked_joints": {"j": 0}}, {"urdf": MIMIC_URDF, "locked_joints": {"j4": "x"}}):
        answer = client.post("/robots", json=body)
        assert answer.status_code == 422 and "locked_joints" in answer.text, answer.text
    bad = client.post("/robots/upload", files={"file": ("m.urdf", MIMIC_URDF, "application/xml")}, data={"locked_joints": "{j4: 1"})
    assert bad.status_code == 422 and "locked_joints" in bad.text, bad.text
