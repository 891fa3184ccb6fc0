"""Red-team findings, session 8b (main at 5e5e23b): each test reproduces one defect found by probing the changes
merged in session 8 (8c27655..5e5e23b), and asserts what shared/API.md asks for."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient


# ----------------------------------------------------------------------------- G1: mimic limits no finite q satisfies
def _tiny_multiplier_urdf(leader_limit: str) -> str:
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
def test_g1_mimic_limits_no_finite_leader_value_satisfies_are_refused_at_load(client: TestClient, leader_limit: str) -> None:
    """G1: a mimic joint m = a·q + b whose limits no float q satisfies is refused at load (422 naming both joints),
    as a bounded leader's already was. With a = 1e-310 and b outside [lower, upper] the leader range
    [(lower − b)/a, (upper − b)/a] overflows to [−inf, −inf]; on a leader without limits (−inf, inf) the
    intersection check `lower <= upper` held (−inf <= −inf), so the robot loaded with bounds [−inf, −inf], a
    default seed of −inf, and every IK with joint limits answered 422 'the result is not finite: the inputs are so
    large that the computation overflowed' — a reason about the request for a defect of the robot. Fixed: a
    leader's bounds must hold a float (lower <= upper, lower < inf, upper > -inf)."""
    r = client.post("/robots", json={"urdf": _tiny_multiplier_urdf(leader_limit), "tip_frame": "l2"})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "'m'" in str(detail) and "'a'" in str(detail), detail
