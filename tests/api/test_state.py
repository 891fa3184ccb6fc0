"""Every answer is computed from the request that asked for it, never from what an earlier request left in
Pinocchio's ``data`` (``computeFrameJacobian`` with LOCAL places nothing, with WORLD no frame: shared/NOTES.md).

For every endpoint that answers a pose or uses one, in every reference and option: the answer at q₂ on a fresh
worker, on a warm worker right after a request at q₁ ≠ q₂ (with another option, so ``data`` holds other
placements), and as row 1 of a batch [q₁, q₂] must all be equal, and the poses must be the reference FK at q₂.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.reference import chain as rc

from ..conftest import builtin, reference_chain

Q1 = {"ur5": [0.3, -1.0, 1.0, 0.2, 0.1, 0.0], "puma560": [0.4, 0.9, 2.0, -0.3, 0.7, 0.2], "panda": [0.2, -0.4, 0.1, -2.0, 0.3, 1.5, 0.6, 0.02]}
Q2 = {"ur5": [0.0] * 6, "puma560": [-0.5, 0.2, 1.0, 0.8, -0.6, 1.1], "panda": [-0.3, 0.5, -0.2, -1.2, -0.4, 2.0, -0.7, 0.03]}
OTHER = {"ur5": "wrist_1_link", "puma560": "link3", "panda": "panda_link4"}
POINT = [0.02, -0.03, 0.1]


def cases(name: str) -> list[tuple[str, dict]]:
    other = OTHER[name]
    out: list[tuple[str, dict]] = [("fk", {}), ("fk", {"frames": [builtin(name).tip_frame, other]})]
    for reference in ("world", "local", "spatial"):
        for extra in ({}, {"point": POINT}, {"kind": "analytical"}, {"qdot": [0.3] * len(Q1[name])}):
            out.append(("jacobian", {"reference": reference, **extra}))
        out.append(("jacobian", {"reference": reference, "kind": "analytical", "orientation": "rpy_xyz", "qdot": [0.2] * len(Q1[name])}))
        out.append(("torques", {"reference": reference, "wrench": [1, -2, 3, 0.1, 0.2, -0.3], "point": POINT, "joint_wrenches": True}))
        out.append(("velocity", {"reference": reference, "qdot": [0.1] * len(Q1[name]), "point": POINT}))
        out.append(("inverse-velocity", {"reference": reference, "twist": [0.01, 0, 0.02, 0, 0.1, 0]}))
        out.append(("conditioning", {"reference": reference}))
    out += [
        ("jacobian", {"expressed_in": other}),
        ("jacobian", {"expressed_in": other, "point": POINT, "qdot": [0.1] * len(Q1[name])}),
        ("torques", {"expressed_in": other, "wrench": [0, 0, 5, 0, 1, 0], "joint_wrenches": True}),
        ("transforms/twist", {"from_frame": other, "to_frame": builtin(name).tip_frame, "twist": [1, 2, 3, 0.1, 0.2, 0.3]}),
        ("transforms/wrench", {"from_frame": builtin(name).tip_frame, "to_frame": other, "wrench": [1, 2, 3, 0.1, 0.2, 0.3]}),
    ]
    return out


@pytest.fixture(scope="module")
def warm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(data_dir=tmp_path_factory.mktemp("warm")))) as c:
        yield c


def fresh(tmp: Path) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp)))


def ok(client: TestClient, path: str, body: dict) -> dict:
    r = client.post(path, json=body)
    assert r.status_code == 200, (path, body, r.text)
    return r.json()


def assert_same(a: object, b: object, where: str) -> None:
    np.testing.assert_equal(a, b, err_msg=where)


def poses_of(answer: dict) -> list[np.ndarray]:
    """Every 4×4 pose in an answer."""
    if "poses" in answer:
        return [np.array(p["matrix"]) for p in answer["poses"].values()]
    if answer.get("pose"):
        return [np.array(answer["pose"]["matrix"])]
    return []


def expected_poses(name: str, endpoint: str, body: dict) -> list[np.ndarray]:
    fk = rc.forward_kinematics(reference_chain(name), np.array(Q2[name]))
    robot = builtin(name)
    if endpoint == "fk":
        return [fk[f] for f in body.get("frames", [robot.tip_frame])]
    if endpoint == "jacobian" and body.get("include_pose", True):
        T = fk[robot.tip_frame].copy()
        if "point" in body:
            T[:3, 3] += T[:3, :3] @ np.array(body["point"])
        return [T]
    return []


@pytest.mark.parametrize("name", sorted(Q1))
def test_answers_at_q2_do_not_depend_on_an_earlier_request(name: str, warm: TestClient, tmp_path: Path) -> None:
    for i, (endpoint, extra) in enumerate(cases(name)):
        path = f"/robots/{name}/{endpoint}"
        where = f"{name} {endpoint} {extra}"
        with fresh(tmp_path / str(i)) as cold:
            first = ok(cold, path, {"q": Q2[name], **extra})  # a fresh worker: data has never been used
        ok(warm, f"/robots/{name}/jacobian", {"q": Q1[name], "reference": "local"})  # data left at q₁
        ok(warm, path, {"q": Q1[name], **extra})
        again = ok(warm, path, {"q": Q2[name], **extra})
        assert_same(again, first, f"warm vs fresh: {where}")
        batch = ok(warm, path, {"qs": [Q1[name], Q2[name]], **extra})
        for key, value in first.items():
            if isinstance(batch[key], list) and key in ("jacobian", "pose", "poses", "tau", "twist", "qdot", "matrix", "wrench",
                                                        "jacobian_dot", "angles", "joint_wrenches", "singular_values"):
                np.testing.assert_allclose(np.array(_numbers(batch[key][1])), np.array(_numbers(value)), atol=1e-12, err_msg=where)
        for T, expected in zip(poses_of(again), expected_poses(name, endpoint, extra), strict=True):
            np.testing.assert_allclose(T, expected, atol=1e-9, err_msg=f"pose vs reference FK: {where}")


def _numbers(value: object) -> list[float]:
    """The numbers in a (nested) answer value, in order: poses and dicts flattened."""
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in _numbers(v)]
    return [float(value)]  # type: ignore[arg-type]


def test_jacobian_pose_in_local_and_spatial_is_the_pose_at_this_q(warm: TestClient) -> None:
    """The issue's reproduction: a request at another q, then local at q = 0, answered the pose of the first."""
    ok(warm, "/robots/ur5/jacobian", {"q": [0.3, -1, 1, 0.2, 0.1, 0]})
    fk = ok(warm, "/robots/ur5/fk", {"q": [0] * 6})["poses"]["tool0"]
    for reference in ("local", "spatial"):
        ok(warm, "/robots/ur5/jacobian", {"q": [0.3, -1, 1, 0.2, 0.1, 0], "reference": "world"})
        pose = ok(warm, "/robots/ur5/jacobian", {"q": [0] * 6, "reference": reference})["pose"]
        np.testing.assert_allclose(pose["translation"], fk["translation"], atol=1e-12)
        np.testing.assert_allclose(pose["translation"], [0.8173, 0.1915, -0.0055], atol=1e-4)


def test_analytical_jacobian_with_qdot_on_a_one_joint_robot(client: TestClient) -> None:
    """A 1-DoF model answers (6,) Jacobians from Pinocchio; the analytical Jacobian and its derivative reshape once."""
    r = client.post("/robots", json={"dh": {"name": "one", "links": [{"a": 0.5, "alpha": 0.3}], "tool": {"translation": [0, 0, 0.1]}}})
    robot_id = r.json()["id"]
    q, qdot = 0.7, 0.4
    body = ok(client, f"/robots/{robot_id}/jacobian", {"q": [q], "kind": "analytical", "qdot": [qdot]})
    J, dJ = np.array(body["jacobian"]), np.array(body["jacobian_dot"])
    assert J.shape == (6, 1) and dJ.shape == (6, 1)
    # one revolute joint about the base z axis: yaw rate = q̇, roll and pitch constant
    np.testing.assert_allclose(J[3:, 0], [0, 0, 1], atol=1e-12)
    h = 1e-6

    def pos(x: float) -> np.ndarray:
        return np.array(ok(client, f"/robots/{robot_id}/fk", {"q": [x]})["poses"]["tool"]["translation"])
    np.testing.assert_allclose(J[:3, 0], (pos(q + h) - pos(q - h)) / (2 * h), atol=1e-8)
    J_next = np.array(ok(client, f"/robots/{robot_id}/jacobian", {"q": [q + h * qdot], "kind": "analytical"})["jacobian"])
    J_prev = np.array(ok(client, f"/robots/{robot_id}/jacobian", {"q": [q - h * qdot], "kind": "analytical"})["jacobian"])
    np.testing.assert_allclose(dJ, (J_next - J_prev) / (2 * h), atol=1e-8)
    batch = ok(client, f"/robots/{robot_id}/jacobian", {"qs": [[q], [q + 0.1]], "kind": "analytical", "qdots": [[qdot], [qdot]]})
    np.testing.assert_allclose(batch["jacobian_dot"][0], dJ, atol=1e-12)
