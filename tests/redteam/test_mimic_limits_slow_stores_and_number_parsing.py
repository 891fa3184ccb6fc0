"""Mimic limits no leader value satisfies (refused at load) or that lock a joint (held), a slow store that must not
hold the compute pool, and long malformed numbers refused in linear time: each test reproduces one defect, and
asserts what shared/API.md asks for."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from tests.redteam.test_gil_urdf_numbers_and_build_memory import client_with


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
def test_mimic_limits_no_finite_leader_value_satisfies_are_refused_at_load(client: TestClient, leader_limit: str) -> None:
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


# ----------------------------------------------------------------------------- G2: store I/O in the compute pool
def test_a_slow_store_does_not_hold_the_compute_pool(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """G2: since robot builds take the compute pool (f5c792f), the whole of a lookup runs there, the store's own
    calls included: reading an evicted or unknown robot's record (an S3 GET: up to 2 attempts × 5 s connect + 5 s
    read) and, for POST /robots, the existence check and the locked write. With KINSERVE_COMPUTE_THREADS = 2, two
    requests waiting on a slow store held both compute threads, and a /fk on a cached built-in, which never touches
    the store, waited for them (1.25 s measured; before f5c792f those calls ran in the plain thread pool). The
    store's waits must not hold compute threads; the build itself may. Fixed: lookups and loads run in the plain
    thread pool and hand only the model build to the compute pool (offload.from_worker)."""
    with client_with(tmp_path, compute_threads=2) as client:
        registry = client.app.state.registry  # type: ignore[attr-defined]
        assert client.post("/robots", json={"builtin": "ur5"}).status_code in (200, 201)
        real_read = registry.store.read

        def slow_read(robot_id: str) -> Any:
            if robot_id.startswith("urdf-0000"):
                time.sleep(1.5)  # a slow object store
            return real_read(robot_id)

        monkeypatch.setattr(registry.store, "read", slow_read)
        rng = np.random.default_rng(0)
        qs = rng.uniform(-3, 3, (3000, 6)).tolist()  # estimated well over the switch interval: offloaded
        waiting = [
            threading.Thread(target=client.post, args=(f"/robots/urdf-0000{k}/fk",), kwargs={"json": {"q": [0] * 6}})
            for k in range(2)
        ]
        for t in waiting:
            t.start()
        time.sleep(0.3)  # both lookups are in the store now
        began = time.perf_counter()
        r = client.post("/robots/ur5/fk", json={"qs": qs})
        took = time.perf_counter() - began
        for t in waiting:
            t.join()
        assert r.status_code == 200, r.text
        assert took < 0.8, f"/fk of a cached built-in waited {took:.2f} s for two store reads"


# ----------------------------------------------------------------------------- G3: the number pattern backtracks
def test_a_long_malformed_number_is_refused_in_linear_time(client: TestClient) -> None:
    """G3: the pattern of urdfdom's decimal form (70edb7b) read ``[0-9]+\\.?[0-9]*``: on digits followed by anything
    that is not a number, the two runs of digits split the input in every way before failing, O(n²) under the
    GIL. Measured: 1 000 digits 0.024 s, 4 000 0.39 s, 16 000 4.1 s; a 2 MB URDF (KINSERVE_MAX_URDF_BYTES) of one
    such attribute would hold the GIL, and the whole server with it (/health too), for hours. 12 000 digits and an
    'x' must answer the 422 at once (2.36 s before the fix). Fixed: [0-9]+(?:\\.[0-9]*)?, the same language
    (checked on 200 000 random words), linear: a million digits 0.08 s."""
    digits = "1" * 12_000 + "x"
    urdf = (
        '<robot name="long"><link name="b"/><link name="l1"/><joint name="j" type="revolute"><parent link="b"/>'
        f'<child link="l1"/><axis xyz="0 0 1"/><limit lower="{digits}" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    began = time.perf_counter()
    r = client.post("/robots", json={"urdf": urdf})
    took = time.perf_counter() - began
    assert r.status_code == 422, r.text
    assert "lower must be a number" in r.text
    assert took < 0.3, f"{took:.2f} s to refuse one malformed number"


# ----------------------------------------------------------------------------- G4: a locked mimic joint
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
    """G4: m = 0.7·a + 0.2 with limits [0.9, 0.9] (a joint locked by its limits) holds a at 1; but 0.7·1.0 + 0.2 is
    0.8999999999999999 and no float within 8 ulps of 1 gives 0.9 exactly, so mimic_range's ends crossed and the URDF
    (which loaded before 389ef1a, and which Pinocchio and yourdfpy read) answered 422 'no configuration is within the
    joint limits' — /fk and every other endpoint lost with it. 39 % of random locked mimic joints (20 000 draws of
    a, b, v) were refused so. The leader must be held at the float nearest (v − b)/a instead. Fixed in
    ik.mimic_range: ends that rounding alone crossed become the rounded (lower − b)/a (its midpoint to upper)."""
    r = client.post("/robots", json={"urdf": LOCKED_MIMIC, "tip_frame": "tip"})
    assert r.status_code in (200, 201), r.text
    rid = r.json()["id"]
    fk = client.post(f"/robots/{rid}/fk", json={"q": [0.5], "frames": ["tip"]})
    assert fk.status_code == 200, fk.text
    ik = client.post(f"/robots/{rid}/ik", json={"target": {"matrix": fk.json()["poses"]["tip"]["matrix"]}})
    assert ik.status_code == 200, ik.text
    assert ik.json()["q"][0] == pytest.approx(1.0, abs=1e-12)  # held where the locked mimic joint allows
