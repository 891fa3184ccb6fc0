"""The leader bounds IK derives from mimic joints' limits (app/kinematics/ik.py ``mimic_range``, ``Limits``), against
the definition: q is allowed exactly when lower ≤ a·q + b ≤ upper (and q within its own limits)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.errors import InvalidRobot
from app.kinematics import ik
from app.kinematics.robot import MimicLimits
from app.registry.urdf import build_urdf_robot


def within(m: MimicLimits, q: float) -> bool:
    return m.lower <= m.multiplier * q + m.offset <= m.upper


def test_mimic_range_is_the_set_the_definition_allows_to_a_few_ulps() -> None:
    """Random a (either sign, 1e-3…1e3), b and limits: both ends are allowed, within rounding of the exact
    [(lower − b)/a, (upper − b)/a], and a step outwards that moves a·q + b by 1e-13 of the numbers' scale is not."""
    rng = np.random.default_rng(5)
    for _ in range(2000):
        a = float(rng.choice([-1, 1]) * 10 ** rng.uniform(-3, 3))
        b = float(rng.uniform(-2, 2))
        lower, upper = sorted(rng.uniform(-5, 5, 2).tolist())
        m = MimicLimits("m", "j", a, b, lower, upper)
        lo, hi = ik.mimic_range(m)
        assert lo <= hi and within(m, lo) and within(m, hi), (m, lo, hi)
        step = 1e-13 * (1 + abs(b) + abs(lower) + abs(upper)) / abs(a)
        assert not within(m, lo - step) and not within(m, hi + step), (m, lo, hi)
        np.testing.assert_allclose(sorted(((lower - b) / a, (upper - b) / a)), [lo, hi], rtol=1e-15, atol=1e-15)


def test_mimic_range_edge_cases() -> None:
    assert ik.mimic_range(MimicLimits("m", "j", 0.0, 0.5, 0.0, 1.0)) == (-math.inf, math.inf)  # a = 0, b within
    lo, hi = ik.mimic_range(MimicLimits("m", "j", 0.0, 1.5, 0.0, 1.0))  # a = 0, b outside: nothing
    assert lo > hi
    assert ik.mimic_range(MimicLimits("m", "j", -2.0, 1.0, -math.inf, 3.0)) == (-1.0, math.inf)  # one-sided
    assert ik.mimic_range(MimicLimits("m", "j", -1.0, 0.0, 0.0, 0.548)) == (-0.548, 0.0)
    assert str(ik.mimic_range(MimicLimits("m", "j", -1.0, 0.0, 0.0, 0.548))[1]) == "0.0"  # not −0.0


def urdf(leader_limit: str, mimics: str, leader_type: str = "revolute") -> str:
    return (
        '<robot name="r"><link name="base"/><link name="a"/><link name="b"/>'
        + ('<link name="c"/>' if 'child link="c"' in mimics else "")
        +         f'<joint name="j" type="{leader_type}"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>{leader_limit}</joint>'
        + mimics
        + "</robot>"
    )


def mimic(name: str, child: str, parent: str, a: float, b: float, limit: str, kind: str = "revolute") -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><axis xyz="0 0 1"/>{limit}'
        f'<mimic joint="j" multiplier="{a}" offset="{b}"/></joint>'
    )


def limit(lower: float, upper: float) -> str:
    return f'<limit lower="{lower}" upper="{upper}" effort="1" velocity="1"/>'


def test_two_mimic_joints_of_one_leader_both_narrow_it() -> None:
    """m1 = 2j ∈ [−1, 1] ⇒ j ∈ [−0.5, 0.5]; m2 = −j + 0.2 ∈ [0, 0.6] ⇒ j ∈ [−0.4, 0.2]: j ∈ [−0.4, 0.2]."""
    robot = build_urdf_robot(urdf(limit(-2, 2), mimic("m1", "b", "a", 2, 0, limit(-1, 1)) + mimic("m2", "c", "b", -1, 0.2, limit(0, 0.6))))
    limits = ik.Limits.of(robot)
    np.testing.assert_allclose([limits.lower[0], limits.upper[0]], [-0.4, 0.2], rtol=1e-15)
    assert (limits.lower_by[0], limits.upper_by[0]) == ("m2", "m2")


def test_an_unbounded_leader_is_bounded_by_its_mimic_joint_and_no_longer_wrapped() -> None:
    """j without limits (lower = upper = 0: unbounded, answered in (−π, π]) and m = 0.5j ∈ [−3, 3]: j ∈ [−6, 6],
    not wrapped (a turn of j moves m by π)."""
    robot = build_urdf_robot(urdf(limit(0, 0), mimic("m", "b", "a", 0.5, 0, limit(-3, 3))))
    assert robot.joints[0].lower is None
    limits = ik.Limits.of(robot)
    assert (limits.lower[0], limits.upper[0]) == (-6.0, 6.0) and not limits.wrap[0] and limits.full_turn[0]


def test_mimic_joints_without_limits_constrain_nothing() -> None:
    """A continuous mimic joint has no limits (nor bounds its leader), nor has one with lower = upper = 0 (as for any joint); a prismatic
    mimic joint of a prismatic leader narrows it like a revolute one."""
    robot = build_urdf_robot(urdf("", mimic("m", "b", "a", -1.5, 0.3, "", kind="continuous"), leader_type="continuous"))
    limits = ik.Limits.of(robot)
    assert robot.mimic_limits == () and not np.isfinite(limits.lower[0]) and not np.isfinite(limits.upper[0])
    assert not limits.wrap[0]  # a turn of the leader moves its mimic joint 1.5 turns: its angle is kept, not wrapped
    robot = build_urdf_robot(urdf(limit(-2, 2), mimic("m", "b", "a", 1, 0.5, limit(0, 0))))
    assert robot.mimic_limits == () and (ik.Limits.of(robot).lower[0], ik.Limits.of(robot).upper[0]) == (-2.0, 2.0)
    robot = build_urdf_robot(urdf(limit(0, 0.5), mimic("m", "b", "a", 2, -0.1, limit(-0.1, 0.5), kind="prismatic"), "prismatic"))
    np.testing.assert_allclose([ik.Limits.of(robot).lower[0], ik.Limits.of(robot).upper[0]], [0.0, 0.3], rtol=1e-15)


def test_two_mimic_joints_that_leave_nothing_between_them_are_refused() -> None:
    """Each alone allows some j, together none: m1 = j ∈ [0.5, 1], m2 = j ∈ [−1, 0.2]."""
    text = urdf(limit(-2, 2), mimic("m1", "b", "a", 1, 0, limit(0.5, 1)) + mimic("m2", "c", "b", 1, 0, limit(-1, 0.2)))
    with pytest.raises(InvalidRobot, match=r"mimic joint 'm2' .* 'j'"):
        build_urdf_robot(text)
