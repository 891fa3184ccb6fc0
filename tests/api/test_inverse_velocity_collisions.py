"""`/inverse-velocity` with `collision_margin`: a null-space term that keeps the nearest pair separating.

Checked independently of the service's gradient: the distance rate is the central finite difference of
/collisions' own `min_distance` along the answered q̇ (same scene), and it must equal both the answer's
`distance_rate` and, when pushed, collision_gain·(margin − d); the twist on the selected rows is the one
/inverse-velocity answers without the margin (to 1e-9); outside the margin, or without a null space, q̇ is
exactly the plain answer. Robots: DH capsules and primitive obstacles (smooth distances): planar3 with its
position rows (one redundant joint), p8 with all six rows (two), ur5 (none).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

POSITION = [True, True, False, False, False, False]
BALL = [{"shape": "sphere", "size": 0.2, "pose": {"translation": [1.2, 1.2, 0.0]}, "name": "ball"}]  # link2 reaches into it
FAR = [{"shape": "sphere", "size": 0.1, "pose": {"translation": [2.0, 1.6, 0.0]}, "name": "far"}]  # 12 cm from link3
H = 1e-5  # s: the finite-difference step along q̇


def inverse_velocity(client: TestClient, robot: str, **body: Any) -> dict[str, Any]:
    r = client.post(f"/robots/{robot}/inverse-velocity", json=body)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def distance(client: TestClient, robot: str, q: np.ndarray, obstacles: list[dict[str, Any]] | None) -> float:
    body: dict[str, Any] = {"q": q.tolist(), "distance": True, **({"obstacles": obstacles} if obstacles else {})}
    r = client.post(f"/robots/{robot}/collisions", json=body)
    assert r.status_code == 200, r.text
    return float(r.json()["min_distance"])


def rate_by_differences(client: TestClient, robot: str, q: list[float], qdot: list[float], obstacles: list[dict[str, Any]] | None) -> float:
    """d/dt of /collisions' min_distance along q̇, by central differences."""
    q0, v = np.array(q), np.array(qdot)
    return (distance(client, robot, q0 + H * v, obstacles) - distance(client, robot, q0 - H * v, obstacles)) / (2 * H)


CASES = [  # robot, q, twist, axes, obstacles, margin: the nearest pair within the margin, the twist bringing it closer
    ("planar3", [0.3, 0.9, -1.2], [0.1, 0.0, 0.0, 0.0, 0.0, 0.0], POSITION, BALL, 0.5),
    ("planar3", [0.6, 0.6, -0.9], [0.0, 0.2, 0.0, 0.0, 0.0, 0.0], POSITION, BALL, 0.3),
    ("p8", [-0.48, 0.14, -1.02, 2.13, -1.18, -1.41, -0.2, -1.02], [0.0, 0.05, 0.0, 0.0, 0.0, 0.1], None, None, 0.15),  # self: link1–link3
    ("p8", [0.1, -0.2, 0.3, -0.6, 0.9, 0.2, 0.5, -0.4], [0.05, 0.0, -0.05, 0.0, 0.0, 0.0], None,
     [{"shape": "sphere", "size": 0.08, "pose": {"translation": [0.2, 0.0, 0.3]}}], 0.2),
    ("planar3", [0.4, 1.2, 1.1], [0.1, 0.1, 0.0, 0.0, 0.0, 0.0], POSITION,  # a ball held by link1's frame
     [{"shape": "sphere", "size": 0.15, "pose": {"translation": [-0.4, 0.45, 0.0]}, "attach_to": "link1", "name": "held"}], 0.4),
]


@pytest.mark.parametrize(("robot", "q", "twist", "axes", "obstacles", "margin"), CASES, ids=["ball", "ball-2", "p8-self", "p8-ball", "held"])
def test_within_the_margin_the_pair_separates_at_the_gain_rate_and_the_twist_is_unchanged(
    client: TestClient, robot: str, q: list[float], twist: list[float], axes: list[bool] | None, obstacles: list[dict[str, Any]] | None, margin: float
) -> None:
    plain_body = {"q": q, "twist": twist, **({"axes": axes} if axes else {})}
    scene = {"obstacles": obstacles} if obstacles else {}
    gain = 2.0
    plain = inverse_velocity(client, robot, **plain_body)
    answer = inverse_velocity(client, robot, **plain_body, collision_margin=margin, collision_gain=gain, **scene)
    nearest = answer["nearest"]
    d = distance(client, robot, np.array(q), obstacles)
    assert nearest["distance"] == d and d < margin
    rows = np.array(axes if axes else [True] * 6)
    np.testing.assert_allclose(np.array(answer["achieved_twist"])[rows], np.array(plain["achieved_twist"])[rows], atol=1e-9)
    np.testing.assert_allclose(np.array(answer["achieved_twist"])[rows], np.array(twist)[rows], atol=1e-9)
    before = rate_by_differences(client, robot, q, plain["qdot"], obstacles)
    after = rate_by_differences(client, robot, q, answer["qdot"], obstacles)
    assert before < gain * (margin - d)  # the plain answer closes in, or separates too slowly
    assert nearest["pushed"] and after > 0
    assert after == pytest.approx(gain * (margin - d), rel=1e-6, abs=1e-8)
    assert nearest["distance_rate"] == pytest.approx(after, rel=1e-6, abs=1e-8)


def test_outside_the_margin_and_without_a_null_space_nothing_changes(client: TestClient) -> None:
    q, twist = [0.3, 0.9, -1.2], [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    plain = inverse_velocity(client, "planar3", q=q, twist=twist, axes=POSITION)
    d = distance(client, "planar3", np.array(q), FAR)
    assert d > 0.1
    far = inverse_velocity(client, "planar3", q=q, twist=twist, axes=POSITION, collision_margin=d - 1e-3, obstacles=FAR)
    assert far["qdot"] == plain["qdot"] and not far["nearest"]["pushed"] and far["nearest"]["b"] == "far"
    assert far["nearest"]["distance_rate"] == pytest.approx(rate_by_differences(client, "planar3", q, plain["qdot"], FAR), rel=1e-6)
    # moving away faster than the gain asks: nothing added either
    away = inverse_velocity(client, "planar3", q=q, twist=[-0.5, -0.5, 0.0, 0.0, 0.0, 0.0], axes=POSITION, collision_margin=d + 0.01, collision_gain=0.1, obstacles=FAR)
    alone = inverse_velocity(client, "planar3", q=q, twist=[-0.5, -0.5, 0.0, 0.0, 0.0, 0.0], axes=POSITION)
    assert away["nearest"]["distance_rate"] > 0.1 * 0.01 and away["qdot"] == alone["qdot"] and not away["nearest"]["pushed"]
    # ur5 with the full twist has no null space: within the margin of a table, q̇ stays J⁻¹V
    table = [{"shape": "box", "size": [2.0, 2.0, 0.05], "pose": {"translation": [0.0, 0.0, -0.03]}}]
    body = {"q": [0.1, -1.0, 1.0, 0.2, 0.3, 0.0], "twist": [0.0, 0.0, -0.1, 0.0, 0.0, 0.0]}
    stiff = inverse_velocity(client, "ur5", **body, collision_margin=5.0, obstacles=table)
    assert not stiff["nearest"]["pushed"] and stiff["qdot"] == inverse_velocity(client, "ur5", **body)["qdot"]


def test_a_batch_answers_each_configuration_as_alone(client: TestClient) -> None:
    qs = [[0.3, 0.9, -1.2], [0.6, 0.6, -0.9], [0.0, 0.0, 0.0]]
    body = {"twist": [0.1, 0.0, 0.0, 0.0, 0.0, 0.0], "axes": POSITION, "collision_margin": 0.4, "obstacles": BALL}
    batch = inverse_velocity(client, "planar3", qs=qs, twists=[body["twist"]] * 3, **{k: v for k, v in body.items() if k != "twist"})
    assert batch["form"] == "batch" and len(batch["nearest"]) == 3
    for k, q in enumerate(qs):
        alone = inverse_velocity(client, "planar3", q=q, **body)
        assert alone["nearest"] == batch["nearest"][k]
        np.testing.assert_allclose(alone["qdot"], batch["qdot"][k], atol=1e-12)


def test_a_scene_needs_a_margin_and_bad_margins_are_refused(client: TestClient) -> None:
    base = {"q": [0.3, 0.9, -1.2], "twist": [0.1, 0, 0, 0, 0, 0], "axes": POSITION}
    r = client.post("/robots/planar3/inverse-velocity", json={**base, "obstacles": BALL})
    assert r.status_code == 422 and "collision_margin" in r.text
    for margin in (0, -0.1, "inf"):
        assert client.post("/robots/planar3/inverse-velocity", json={**base, "collision_margin": margin}).status_code == 422
    plain = inverse_velocity(client, "planar3", **base)
    assert "nearest" not in plain or plain["nearest"] is None
    urdf = """<robot name="bare"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/>
      <child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
    robot = client.post("/robots", json={"urdf": urdf}).json()["id"]
    r = client.post(f"/robots/{robot}/inverse-velocity", json={"q": [0.0], "twist": [0, 0, 0, 0, 0, 0.1], "collision_margin": 0.1})
    assert r.status_code == 422 and "no collision geometry" in r.json()["detail"]
