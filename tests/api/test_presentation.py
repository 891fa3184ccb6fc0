"""The robot summary's task space, task rows and opening pose (what the page starts from).

The opening-pose guarantee is checked on every built-in (66, cheap: one summary and one conditioning each)."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.registry.catalog import catalog


def test_planar_and_five_axis_arms_name_their_task_space(client: TestClient) -> None:
    planar2 = client.get("/robots/planar2").json()
    assert planar2["task_space"] == ["vx", "vy", "wz"] and planar2["task_rows"] == ["vx", "vy"]
    assert client.get("/robots/planar3").json()["task_rows"] == ["vx", "vy", "wz"]
    scara = client.get("/robots/scara").json()
    assert scara["task_space"] == ["vx", "vy", "vz", "wz"] == scara["task_rows"]
    so100 = client.get("/robots/so100").json()  # 5 arm joints and a jaw: position and two rotations
    assert so100["task_rows"][:3] == ["vx", "vy", "vz"] and len(so100["task_rows"]) == 5
    assert client.get("/robots/ur5").json()["task_rows"] == ["vx", "vy", "vz", "wx", "wy", "wz"]


def test_planar2_rows_have_nonzero_manipulability_where_all_six_have_none(client: TestClient) -> None:
    q = client.get("/robots/planar2").json()["opening_q"]
    task = client.post("/robots/planar2/conditioning", json={"q": q, "rows": ["vx", "vy"]}).json()
    every = client.post("/robots/planar2/conditioning", json={"q": q}).json()
    assert every["manipulability"] == 0.0
    # planar2 (a1 = a2 = 1 m): w = a1·a2·|sin q2|
    assert task["manipulability"] == pytest.approx(abs(np.sin(q[1])), rel=1e-9)
    assert not task["is_singular"]


def test_the_panda_opens_at_its_srdf_default_pose(client: TestClient) -> None:
    panda = client.get("/robots/panda").json()
    assert panda["opening_source"] == "srdf:default"
    assert panda["opening_q"][:7] == pytest.approx([0, -0.785398, 0, -2.35619, 0, 1.5707, 0.785398])


@pytest.mark.parametrize("name", sorted(catalog()))
def test_every_built_in_opens_within_its_limits_away_from_singularities(client: TestClient, name: str) -> None:
    robot = client.get(f"/robots/{name}").json()
    q = robot["opening_q"]
    assert len(q) == robot["dof"]
    for value, joint in zip(q, robot["joints"], strict=True):
        assert (joint["lower"] is None or value >= joint["lower"] - 1e-9) and (joint["upper"] is None or value <= joint["upper"] + 1e-9)
    c = client.post(f"/robots/{name}/conditioning", json={"q": q, "rows": robot["task_rows"], "gradient": False}).json()
    assert not c["is_singular"] and c["inverse_condition"] > 0.02, (name, c["inverse_condition"])
    assert robot["opening_source"] == "default" or robot["opening_source"].startswith("srdf:")


def test_a_rounded_axis_is_no_task_row_and_a_short_arm_opens_at_its_best(client: TestClient) -> None:
    """borinot's two joints turn about y but for an rpy of 1.5708 ≈ π/2 (3.7e-6 rad off): its task rows are the xz
    plane's, not a vy of 1e-6. hextilt's 5-joint arm (0.3 m) reaches σmin/σmax ≈ 0.029 at best within its limits,
    so no default candidate reaches 0.05 and the best of 256 seeded random configurations is its opening pose."""
    borinot = client.get("/robots/borinot_flying_arm_2").json()
    assert borinot["task_rows"] == ["vx", "vz"]
    hextilt = client.get("/robots/hextilt_flying_arm_5").json()
    assert hextilt["opening_source"] == "default" and hextilt["task_rows"] == ["vx", "vy", "vz", "wx", "wy"]
    c = client.post("/robots/hextilt_flying_arm_5/conditioning", json={"q": hextilt["opening_q"], "rows": hextilt["task_rows"]})
    assert 0.02 < c.json()["inverse_condition"] < 0.05
    rng = np.random.default_rng(0)
    lo, hi = np.array([[j["lower"], j["upper"]] for j in hextilt["joints"]]).T
    qs = (lo + (hi - lo) * rng.uniform(size=(200, 5))).tolist()
    scan = client.post("/robots/hextilt_flying_arm_5/conditioning", json={"qs": qs, "rows": hextilt["task_rows"], "gradient": False})
    assert max(scan.json()["inverse_condition"]) < 0.03  # the arm itself, not the search, caps it


def planar_arm(limit: str) -> str:
    """Two revolute joints about z, 0.5 m apart, each with ``limit``, and a tool 0.5 m further."""
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>{limit}</joint>'
        for i in range(2)
    )
    tool = '<joint name="t" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.5 0 0"/></joint>'
    links = "".join(f'<link name="l{i}"/>' for i in range(3)) + '<link name="tip"/>'
    return f'<robot name="planar_huge">{links}{joints}{tool}</robot>'


def test_an_arm_with_huge_finite_limits_still_names_its_task_space(client: TestClient) -> None:
    """A planar 2-link arm (z axes) moves vx, vy and wz whatever its limits. With finite limits ±1e308 (the URDF
    check accepts them: they are finite) sampling between them by ``lo + u·(hi − lo)`` would overflow to inf,
    every sample q inf, the Jacobians NaN, and the summary answer task_space = task_rows = [] (so the page and
    /conditioning's default rows would analyse nothing). Expected: [vx, vy, wz] / [vx, vy], as with ±3."""
    tame = client.post(
        "/robots", json={"urdf": planar_arm('<limit lower="-3" upper="3" effort="1" velocity="1"/>'), "tip_frame": "tip"}
    )
    assert tame.status_code == 201 and tame.json()["task_space"] == ["vx", "vy", "wz"], tame.text
    r = client.post("/robots", json={"urdf": planar_arm('<limit lower="-1e308" upper="1e308" effort="1" velocity="1"/>'), "tip_frame": "tip"})
    assert r.status_code == 201, r.text
    summary = r.json()
    assert summary["task_space"] == ["vx", "vy", "wz"], summary["task_space"]
    assert summary["task_rows"] == ["vx", "vy"], summary["task_rows"]
