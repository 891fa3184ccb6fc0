"""The model cache: an LRU bounded in bytes, dropped on delete, built once per id; the memory estimate behind it."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pinocchio as pin
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.errors import NotFound, TooLarge
from app.kinematics import ik
from app.kinematics.robot import Robot
from app.main import create_app
from app.registry.cache import ByteLRU
from app.registry.registry import Registry, model_bytes
from app.registry.sources import DHTable
from app.registry.urdf import build_urdf_robot

from ..conftest import mimic_heavy_urdf
from ..live import live_server, rss_kib


def dh(k: int, links: int = 6) -> DHTable:
    """A distinct DH arm per ``k``."""
    return DHTable.model_validate({"name": f"r{k}", "links": [{"a": 0.1 + k * 1e-6, "alpha": 1.57, "d": 0.2}] * links})


def chain(n: int) -> pin.Model:
    model = pin.Model()
    parent = 0
    for i in range(n):
        parent = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.1, 0, 0])), f"j{i}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"l{i}", parent, pin.SE3.Identity(), pin.FrameType.BODY))
    return model


# -- the LRU itself -------------------------------------------------------------------------------------------------
def test_least_recently_used_entries_go_first_once_over_the_byte_budget() -> None:
    cache: ByteLRU[str] = ByteLRU(10, len)
    cache.put("a", "aaaa")
    cache.put("b", "bbbb")
    assert cache.get("a") == "aaaa"  # now b is the least recently used
    cache.put("c", "cccc")
    assert "b" not in cache and "a" in cache and "c" in cache
    assert len(cache) == 2 and cache.total_bytes == 8
    assert cache.put("a", "other") == "aaaa"  # the first value stays
    cache.discard("a")
    cache.discard("missing")
    assert len(cache) == 1 and cache.total_bytes == 4


def test_a_refused_value_is_not_cached() -> None:
    def refuse(value: str) -> int:
        raise TooLarge("too big")

    cache: ByteLRU[str] = ByteLRU(10, refuse)
    with pytest.raises(TooLarge):
        cache.get_or_build("a", lambda: "aaaa")
    assert len(cache) == 0 and cache.total_bytes == 0 and not cache._flights


def test_concurrent_callers_build_one_key_once_and_distinct_keys_in_parallel() -> None:
    cache: ByteLRU[object] = ByteLRU(1000, lambda v: 1)
    builds: list[str] = []

    def build(key: str) -> object:
        builds.append(key)
        time.sleep(0.2)
        return object()

    results: list[object] = []
    keys = ["same"] * 8 + ["k1", "k2", "k3"]
    threads = [threading.Thread(target=lambda k=k: results.append(cache.get_or_build(k, lambda: build(k)))) for k in keys]
    start = time.monotonic()
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert time.monotonic() - start < 0.6  # four builds of 0.2 s ran side by side
    assert sorted(builds) == ["k1", "k2", "k3", "same"]
    assert len({id(r) for r in results}) == 4 and not cache._flights


def test_a_build_may_look_up_its_own_key_and_a_failed_build_is_retried() -> None:
    cache: ByteLRU[str] = ByteLRU(1000, len)
    done: list[str] = []
    nested = threading.Thread(target=lambda: done.append(cache.get_or_build("x", lambda: cache.get_or_build("x", lambda: "v"))))
    nested.start()
    nested.join(timeout=5)
    assert done == ["v"]

    def fail() -> str:
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        cache.get_or_build("y", fail)
    assert cache.get_or_build("y", lambda: "ok") == "ok"


# -- the memory estimate --------------------------------------------------------------------------------------------
MEASURE = """
import sys
sys.path.insert(0, sys.argv[1])
from tests.conftest import mimic_heavy_urdf
from tests.registry.test_cache import chain
from app.registry.urdf import build_urdf_robot
def rss():
    return next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmRSS:"))
kind, sizes, copies = sys.argv[2], [int(a) for a in sys.argv[3].split(",")], int(sys.argv[4])
model = chain(*sizes) if kind == "chain" else build_urdf_robot(mimic_heavy_urdf(*sizes)).model
before = rss()
datas = [model.createData() for _ in range(copies)]
print((rss() - before) / copies)
"""


def measured_data_bytes(kind: str, sizes: tuple[int, ...], copies: int) -> float:
    """The resident memory one pin.Data takes, measured over ``copies`` of them in a fresh process, of ``chain(*sizes)``
    (``kind`` "chain") or of the URDF ``mimic_heavy_urdf(*sizes)`` (``kind`` "mimic")."""
    root = str(Path(__file__).resolve().parents[2])
    argv = [sys.executable, "-c", MEASURE, root, kind, ",".join(map(str, sizes)), str(copies)]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=root)
    return float(out.stdout.strip() or "nan")


@pytest.mark.parametrize("n", [20, 40])  # below ~20 joints a Data is ~100 KiB: the allocator's granularity, not Pinocchio
def test_the_estimate_of_a_data_matches_measured_resident_memory(n: int) -> None:
    measured = measured_data_bytes("chain", (n,), 50)
    model = chain(n)
    estimate = model_bytes(model, 1) - model_bytes(model, 0)
    assert 0.6 < measured / estimate < 1.4, (measured, estimate)


@pytest.mark.parametrize(("moving", "joints"), [(64, 999), (20, 999)])
def test_the_model_memory_estimate_counts_mimic_joints(moving: int, joints: int) -> None:
    """The model cache (KINSERVE_MODEL_CACHE_BYTES) counts each robot by `model_bytes`. Pinocchio sizes part of a
    Data by nvExtended, the joints mimic ones included: a Data of the 999-joint chain with 935 mimic joints
    measures 45 MiB, where the fit for chains without mimic joints (32·nv³ + 400·nv² + 16 KiB per joint) gives 25
    (20 DoF and 979 mimic joints: 30 for 16), and a cache counting so holds about twice its budget."""
    measured = measured_data_bytes("mimic", (moving, joints), 5)
    model = build_urdf_robot(mimic_heavy_urdf(moving, joints)).model
    estimate = model_bytes(model, 1) - model_bytes(model, 0)
    assert 0.7 < measured / estimate < 1.4, (measured / 2**20, estimate / 2**20)


def test_the_estimate_grows_like_the_cube_of_the_joints() -> None:
    small, big = model_bytes(chain(10), 4), model_bytes(chain(200), 4)
    assert 0.9 < big / (4 * 32 * 200**3) < 1.15
    assert big > 500 * small  # 20× the joints: far beyond linear (20×) or quadratic (400×) growth


def test_the_model_cache_counts_the_ik_seed_tables_a_robot_holds(tmp_path: Path) -> None:
    """Each robot keeps up to TABLE_FRAMES IK seed tables (1024 configurations and frame poses each, built by
    restarts for the frames asked), kept as long as the robot is: a 1-joint DH robot's model is 276 kB and its 8
    tables 330 kB more, a 6-joint one's 0.91 MB and 1.2 MB more, so a cache that sized robots by their model alone
    would take over twice its budget with small robots IK'd at several frames. A robot's size covers the tables it
    may build."""
    registry = Registry(tmp_path / "data")
    table = DHTable.model_validate({"name": "one", "convention": "standard", "links": [{"type": "revolute", "a": 0.3, "alpha": 0.0}]})
    robot = registry.load_dh(table)[1]
    frames = robot.frames[: ik.TABLE_FRAMES]
    tables = [ik.SeedTable.of(robot, robot.frame_ids[f]) for f in frames]
    held = sum(t.Q.nbytes + t.p.nbytes + t.R.nbytes for t in tables) * ik.TABLE_FRAMES // len(tables)
    assert registry.robot_bytes(robot) >= model_bytes(robot.model) + held


# -- the registry's cache -------------------------------------------------------------------------------------------
def test_deleted_robots_leave_the_cache_and_a_reloaded_id_works(tmp_path: Path) -> None:
    registry = Registry(tmp_path)
    first = ""
    for k in range(40):
        robot_id, _, created = registry.load_dh(dh(k))
        first = first or robot_id
        assert created and registry.get(robot_id).dof == 6
        registry.delete(robot_id)
        assert registry.cache_info()["entries"] == 0 and registry.cache_info()["bytes"] == 0
    robot_id, robot, created = registry.load_dh(dh(0))
    assert robot_id == first and created and registry.get(robot_id) is robot
    assert registry.cache_info()["entries"] == 1


def test_the_cache_stays_within_its_budget_and_evicted_robots_rebuild(tmp_path: Path) -> None:
    probe = Registry(tmp_path / "probe")
    one = probe.robot_bytes(probe.load_dh(dh(0))[1])  # its model and the IK seed tables it may build
    registry = Registry(tmp_path / "data", model_cache_bytes=int(3.5 * one))
    puma = registry.builtin("puma560")  # a built-in DH arm: its model and capsules cost what a loaded one does
    ids = [registry.load_dh(dh(k))[0] for k in range(10)]
    info = registry.cache_info()
    assert info["entries"] == 3 and info["bytes"] <= info["max_bytes"]
    assert registry.cached(ids[0]) is None and registry.cached("puma560") is None  # built-ins are evicted too
    assert registry.get(ids[0]).dof == 6 and registry.builtin("puma560").dof == puma.dof  # rebuilt on demand
    assert registry.cache_info()["entries"] == 3
    assert [s["id"] for s, _ in registry.summaries()] == sorted(ids)
    assert registry.cache_info()["bytes"] <= info["max_bytes"]


def test_a_robot_deleted_by_another_process_is_forgotten(tmp_path: Path) -> None:
    a, b = Registry(tmp_path), Registry(tmp_path)
    robot_id, _, _ = a.load_dh(dh(1))
    assert a.cached(robot_id) is not None
    b.delete(robot_id)
    assert a.cached(robot_id) is None and a.cache_info()["entries"] == 0
    with pytest.raises(NotFound):
        a.get(robot_id)
    assert a.load_dh(dh(1))[2] is True and a.get(robot_id).dof == 6


def test_concurrent_requests_build_a_stored_robot_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    robot_id, _, _ = Registry(tmp_path).load_dh(dh(2))
    fresh = Registry(tmp_path)  # another process: the robot is stored but not built here
    builds: list[str] = []
    original = Registry._build

    def slow_build(self: Registry, record: dict, *more: object) -> Robot:
        builds.append(record.id)
        time.sleep(0.1)
        return original(self, record, *more)  # type: ignore[arg-type]

    monkeypatch.setattr(Registry, "_build", slow_build)
    robots: list[Robot] = []
    threads = [threading.Thread(target=lambda: robots.append(fresh.get(robot_id))) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert builds == [robot_id] and len(robots) == 8 and len({id(r) for r in robots}) == 1


def test_a_robot_over_the_model_cache_budget_is_refused_with_413(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "data", model_cache_bytes=1 << 20)
    with TestClient(create_app(settings)) as c:
        r = c.post("/robots", json={"dh": dh(3, links=30).model_dump(exclude_none=True)})
        assert r.status_code == 413, r.text
        assert "KINSERVE_MODEL_CACHE_BYTES" in r.json()["detail"] and "30 joints" in r.json()["detail"]
        assert c.get("/health").json()["robots"] == 0 and not list((tmp_path / "data" / "robots").glob("*.json"))
        assert c.post("/robots", json={"dh": dh(3, links=2).model_dump(exclude_none=True)}).status_code == 201
        assert c.post("/robots/ur5/fk", json={"q": [0] * 6}).status_code == 200


def test_a_stored_robot_over_a_lowered_budget_answers_413_and_stays_listed_until_deleted(tmp_path: Path) -> None:
    """Its summary is stored with it, so the listing shows it without building it; computing answers 413."""
    with TestClient(create_app(Settings(data_dir=tmp_path))) as c:
        big = c.post("/robots", json={"dh": dh(4, links=30).model_dump(exclude_none=True)}).json()["id"]
        small = c.post("/robots", json={"dh": dh(4, links=2).model_dump(exclude_none=True)}).json()["id"]
    with TestClient(create_app(Settings(data_dir=tmp_path, model_cache_bytes=1 << 20))) as c:
        r = c.post(f"/robots/{big}/fk", json={"q": [0] * 30})
        assert r.status_code == 413 and "KINSERVE_MODEL_CACHE_BYTES" in r.json()["detail"]
        assert [s["id"] for s in c.get("/robots").json()] == sorted([big, small])
        assert c.delete(f"/robots/{big}").status_code == 204
        assert [s["id"] for s in c.get("/robots").json()] == [small]


def test_forty_load_compute_delete_cycles_keep_server_memory_flat(tmp_path: Path) -> None:
    """Each cycle loads, uses and deletes 40 distinct robots (1600 in all): resident memory must level off."""
    rss: list[int] = []
    with live_server(tmp_path) as server, httpx.Client(base_url=server.url, timeout=60) as c:
        for cycle in range(40):
            for k in range(40):
                r = c.post("/robots", json={"dh": dh(cycle * 40 + k).model_dump(exclude_none=True)})
                assert r.status_code == 201, r.text
                robot_id = r.json()["id"]
                assert c.post(f"/robots/{robot_id}/jacobian", json={"qs": [[0.1] * 6] * 50}).status_code == 200
                assert c.delete(f"/robots/{robot_id}").status_code == 204
            rss.append(rss_kib(server.pid))
        assert c.get("/health").json()["robots"] == 0
    growth_mib = (rss[-1] - rss[9]) / 1024
    assert growth_mib < 60, json.dumps(rss)
