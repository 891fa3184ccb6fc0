"""Data-directory faults: malformed records, read-only or missing folders, the atomic quota (and its lock held by
another process), stale temporaries."""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.registry.registry import record_bytes
from app.registry.store import RobotStore
from app.registry.urdf import UrdfLimits

from ..live import live_server
from .conftest import concurrent_loads

PLANAR = {"name": "p2", "links": [{"a": 1, "alpha": 0}, {"a": 0.5, "alpha": 0}]}
BROKEN_XML_URDF = "<robot name='x'><link name='a'>"


def dh(k: int) -> dict:
    """A distinct two-link DH table per ``k``."""
    return {"name": f"arm{k}", "links": [{"a": 1 + k / 1000, "alpha": 0}, {"a": 0.5, "alpha": 0}]}


def make_client(data_dir: Path, **kw: object) -> TestClient:
    return TestClient(create_app(Settings(data_dir=data_dir, **kw)))


def healthy(c: TestClient | httpx.Client) -> int:
    r = c.get("/health")
    assert r.status_code == 200 and r.json()["status"] == "ok"
    return int(r.json()["robots"])


# -- 1. malformed records -------------------------------------------------------------------------------------------
DEEP = "[" * 3000 + "]" * 3000
DEFAULTS = Settings()
RECORD_LIMIT = record_bytes(  # the largest record read with KINSERVE_MAX_URDF_BYTES = 1024, as below
    UrdfLimits(1024, DEFAULTS.max_links, DEFAULTS.max_joints, DEFAULTS.max_dof, DEFAULTS.max_name_chars)
)
MALFORMED: dict[str, tuple[str, bytes, str]] = {
    # case: (file stem, file bytes, words the 404 must give)
    "not json": ("urdf-0000000000000001", b'{"id": "urdf-0000000000000001", "kind": "urdf", "content": ', "does not parse"),
    "not an object": ("urdf-0000000000000002", b"[1, 2, 3]", "not an object"),
    "no content": ("urdf-0000000000000003", b'{"id": "urdf-0000000000000003", "kind": "urdf"}', "no content"),
    "content wrong type": ("urdf-0000000000000004", b'{"id": "urdf-0000000000000004", "kind": "urdf", "content": 5}', "text"),
    "name wrong type": (
        "urdf-0000000000000005",
        b'{"id": "urdf-0000000000000005", "kind": "urdf", "content": "<robot/>", "name": [1]}',
        "name is not a string",
    ),
    "unknown kind": ("mesh-1", b'{"id": "mesh-1", "kind": "mesh", "content": "x"}', "unknown kind 'mesh'"),
    "nested 3000 deep": (
        "dh-0000000000000006",
        f'{{"id": "dh-0000000000000006", "kind": "dh", "content": {DEEP}}}'.encode(),
        "RecursionError",
    ),
    "huge number": (
        "dh-0000000000000007",
        b'{"id": "dh-0000000000000007", "kind": "dh", "content": {"a": ' + b"9" * 5000 + b"}}",
        "does not parse",
    ),
    "id differs from file name": (
        "dh-0000000000000008",
        b'{"id": "dh-0000000000000009", "kind": "dh", "content": {}}',
        "differs from its file name",
    ),
    "not utf-8": ("dh-000000000000000a", b'{"id": "dh-000000000000000a", "kind": "dh", "content": "\xff\xfe"}', "does not parse"),
    "urdf that no longer builds": (
        "urdf-000000000000000b",
        json.dumps({"id": "urdf-000000000000000b", "kind": "urdf", "content": BROKEN_XML_URDF}).encode(),
        "does not build: urdf is not well-formed XML",
    ),
    "dh that no longer builds": (
        "dh-000000000000000c",
        json.dumps({"id": "dh-000000000000000c", "kind": "dh", "content": {"name": "x", "links": []}}).encode(),
        "does not build",
    ),
    "over the record size limit": ("urdf-000000000000000d", b" " * (RECORD_LIMIT + 1), "bytes, over"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_record_is_skipped_everywhere_and_can_be_deleted(
    tmp_path: Path, case: str, caplog: pytest.LogCaptureFixture
) -> None:
    stem, raw, words = MALFORMED[case]
    data = tmp_path / "data"
    with make_client(data, max_urdf_bytes=1024) as c:
        assert c.post("/robots", json={"builtin": "ur5"}).status_code == 201
        (data / "robots" / f"{stem}.json").write_bytes(raw)
        caplog.set_level(logging.WARNING, logger="kinserve")
        for _ in range(2):
            r = c.get("/robots")
            assert r.status_code == 200 and [s["id"] for s in r.json()] == ["ur5"], r.text
            assert healthy(c) == 1
        r = c.post(f"/robots/{stem}/fk", json={"q": [0, 0]})
        assert r.status_code == 404 and words in r.json()["detail"] and "DELETE" in r.json()["detail"], r.text
        assert c.get(f"/robots/{stem}").status_code == 404
        warnings = [rec for rec in caplog.records if stem in rec.getMessage()]
        assert len(warnings) == 1, [w.getMessage() for w in warnings]  # one warning per version of the file
        assert c.delete(f"/robots/{stem}").status_code == 204
        assert not (data / "robots" / f"{stem}.json").exists()
        assert c.post("/robots", json={"dh": PLANAR}).status_code == 201  # the store still works
        assert healthy(c) == 2


def test_a_broken_record_under_a_builtin_name_still_serves_the_builtin(tmp_path: Path) -> None:
    data = tmp_path / "data"
    with make_client(data) as c:
        (data / "robots" / "ur3.json").write_text('{"id": "ur3", "kind": "builtin", "content": "ur10"}')
        assert c.get("/robots").json() == [] and healthy(c) == 0
        assert c.get("/robots/ur3").json()["name"] == "ur3"
        assert c.delete("/robots/ur3").status_code == 204


def test_a_repaired_record_is_read_again(tmp_path: Path) -> None:
    data = tmp_path / "data"
    with make_client(data) as c:
        robot_id = c.post("/robots", json={"dh": PLANAR}).json()["id"]
    path = data / "robots" / f"{robot_id}.json"
    good = path.read_bytes()
    path.write_text("{")
    with make_client(data) as c:  # a process that has not built it yet
        assert c.get(f"/robots/{robot_id}").status_code == 404 and healthy(c) == 0
        path.write_bytes(good)
        os.utime(path, ns=(time.time_ns() + 10**9, time.time_ns() + 10**9))  # a new version even on coarse clocks
        assert [s["id"] for s in c.get("/robots").json()] == [robot_id] and healthy(c) == 1


# -- 2. read-only, missing, vanished data directory ---------------------------------------------------------------
def test_an_unwritable_folder_answers_507_naming_it_and_stores_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    data = tmp_path / "data"
    with make_client(data) as c:
        assert c.post("/robots", json={"builtin": "ur5"}).status_code == 201

        def denied(*args: object, **kw: object) -> None:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

        monkeypatch.setattr(tempfile, "mkstemp", denied)
        monkeypatch.setattr(os, "unlink", denied)
        r = c.post("/robots", json={"dh": PLANAR})
        assert r.status_code == 507 and "Permission denied" in r.json()["detail"] and str(data / "robots") in r.json()["detail"]
        r = c.delete("/robots/ur5")
        assert r.status_code == 507 and "Permission denied" in r.json()["detail"] and str(data / "robots") in r.json()["detail"]
        monkeypatch.undo()
        assert [s["id"] for s in c.get("/robots").json()] == ["ur5"] and healthy(c) == 1
        assert sorted(p.name for p in (data / "robots").iterdir()) == ["ur5.json"]


@contextmanager
def tmpfs(path: Path) -> Iterator[Path]:
    path.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(path)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_a_read_only_filesystem_answers_507_and_reads_still_work(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "mnt") as data, make_client(data) as c:
        assert c.post("/robots", json={"builtin": "ur5"}).status_code == 201
        subprocess.run(["mount", "-o", "remount,ro", str(data)], check=True)
        try:
            for r in (c.post("/robots", json={"dh": PLANAR}), c.delete("/robots/ur5")):
                assert r.status_code == 507, r.text
                assert "Read-only file system" in r.json()["detail"] and str(data / "robots") in r.json()["detail"]
            assert [s["id"] for s in c.get("/robots").json()] == ["ur5"] and healthy(c) == 1
            assert c.post("/robots/ur5/fk", json={"q": [0] * 6}).status_code == 200
        finally:
            subprocess.run(["mount", "-o", "remount,rw", str(data)], check=True)
        assert sorted(p.name for p in (data / "robots").iterdir()) == ["ur5.json"]


def test_a_data_dir_that_cannot_be_created_answers_503_and_health_still_answers(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("not a folder")
    data = tmp_path / "file" / "data"
    with make_client(data) as c:
        assert healthy(c) == 0
        for r in (c.get("/robots"), c.post("/robots", json={"dh": PLANAR}), c.get("/robots/dh-0123456789abcdef")):
            assert r.status_code == 503, r.text
            assert str(data / "robots") in r.json()["detail"] and "KINSERVE_DATA_DIR" in r.json()["detail"]
        assert c.post("/robots/ur5/fk", json={"q": [0] * 6}).status_code == 200  # built-ins need no folder
        assert "Not a directory" in c.get("/robots").json()["detail"]


def test_a_data_dir_that_disappears_answers_503_and_health_still_answers(tmp_path: Path) -> None:
    data = tmp_path / "data"
    with make_client(data) as c:
        robot_id = c.post("/robots", json={"dh": PLANAR}).json()["id"]
        assert c.post(f"/robots/{robot_id}/fk", json={"q": [0, 0]}).status_code == 200
        shutil.rmtree(data)
        assert healthy(c) == 0
        responses = [
            c.get("/robots"),
            c.post(f"/robots/{robot_id}/fk", json={"q": [0, 0]}),
            c.post("/robots", json={"dh": dh(1)}),
            c.delete(f"/robots/{robot_id}"),
        ]
        for r in responses:
            assert r.status_code == 503, r.text
            assert str(data / "robots") in r.json()["detail"] and "KINSERVE_DATA_DIR" in r.json()["detail"]
        assert c.get("/robots/ur5").status_code == 200
    with make_client(data) as c:  # a restart recreates it
        assert c.get("/robots").json() == [] and c.post("/robots", json={"dh": PLANAR}).status_code == 201


# -- 3. the quota holds across threads and processes ----------------------------------------------------------------
def _assert_forty(codes: list[tuple[int, str]], folder: Path) -> None:
    assert sorted(code for code, _ in codes) == [201] * 40 + [409] * 10, codes
    assert all("KINSERVE_MAX_ROBOTS" in text for code, text in codes if code == 409)
    assert len(list(folder.glob("*.json"))) == 40
    assert not list(folder.glob(".tmp-*"))


def test_max_robots_holds_under_fifty_parallel_loads(tmp_path: Path) -> None:
    data = tmp_path / "data"
    with make_client(data, max_robots=40) as c:
        codes: list[tuple[int, str]] = []
        start = threading.Barrier(50)

        def load(k: int) -> None:
            start.wait(timeout=30)
            r = c.post("/robots", json={"dh": dh(k)})
            codes.append((r.status_code, r.text))

        threads = [threading.Thread(target=load, args=(k,)) for k in range(50)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
        _assert_forty(codes, data / "robots")
        assert healthy(c) == 40 and len(c.get("/robots").json()) == 40


def test_max_robots_holds_across_two_worker_processes(tmp_path: Path) -> None:
    with live_server(tmp_path, workers=2, env={"KINSERVE_MAX_ROBOTS": "40"}) as server:

        def load(k: int) -> tuple[int, str]:
            with httpx.Client(base_url=server.url, timeout=60) as c:  # a fresh connection: either worker
                r = c.post("/robots", json={"dh": dh(k)})
                return r.status_code, r.text

        with ThreadPoolExecutor(max_workers=25) as pool:
            codes = list(pool.map(load, range(50)))
        _assert_forty(codes, tmp_path / "robots")
        with httpx.Client(base_url=server.url, timeout=30) as c:
            assert healthy(c) == 40


def test_writers_queued_behind_a_held_folder_lock_each_answer_503_within_the_lock_timeout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """While another process holds ``.robots.lock``, each concurrent writer of this process answers 503 within
    about LOCK_TIMEOUT_S, not after k × LOCK_TIMEOUT_S for the k-th (as a thread lock taken with no deadline before
    the flock deadline would make it)."""
    timeout = 0.5
    monkeypatch.setattr("app.registry.store.LOCK_TIMEOUT_S", timeout)
    app = create_app(Settings(data_dir=tmp_path))
    holder = os.open(tmp_path / ".robots.lock", os.O_RDWR | os.O_CREAT, 0o644)  # another open file: another owner
    fcntl.flock(holder, fcntl.LOCK_EX)
    try:
        answers = concurrent_loads(app, 4)
    finally:
        os.close(holder)
    assert all(status == 503 for status, _ in answers), answers
    slowest = max(seconds for _, seconds in answers)
    assert slowest < 2 * timeout + 0.5, f"slowest 503 after {slowest:.2f} s; LOCK_TIMEOUT_S is {timeout} s: {answers}"


# -- 4. temporaries of a killed writer are swept at startup ----------------------------------------------------------
KILLED_WRITER = """
import os, sys, time
from pathlib import Path
from app.registry.store import RobotStore
store = RobotStore(Path(sys.argv[1]))
os.link = lambda *a, **k: time.sleep(60)  # hang between the fsync'ed temporary and the link
store.write({"id": "dh-00000000000000ff", "kind": "dh", "content": {}})
"""


def test_temporaries_of_a_writer_killed_mid_write_are_swept_at_startup(tmp_path: Path) -> None:
    data = tmp_path / "data"
    folder = data / "robots"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(data)], cwd=Path(__file__).resolve().parents[2])
    try:
        deadline = time.monotonic() + 30
        while not list(folder.glob(".tmp-*.partial")) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
    finally:
        proc.kill()  # SIGKILL: no cleanup runs
        proc.wait(timeout=10)
    [left] = list(folder.glob(".tmp-*.partial"))
    fresh = folder / ".tmp-concurrent.partial"  # another worker's write in progress: never touched
    fresh.write_bytes(b"{")
    with make_client(data) as c:
        assert left.exists() and fresh.exists()  # younger than the grace period
        assert c.get("/robots").json() == []
    old = time.time() - 3600
    os.utime(left, (old, old))
    with make_client(data) as c:
        assert not left.exists() and fresh.exists()
        assert c.get("/robots").json() == [] and healthy(c) == 0
    store = RobotStore(data)
    assert store.sweep(0) == 1 and not fresh.exists()


def test_records_broken_before_startup_are_reported_at_startup_and_never_counted(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    folder = tmp_path / "data" / "robots"
    folder.mkdir(parents=True)
    (folder / "dh-0000000000000001.json").write_text('{"id": "dh-0000000000000001", "kind": "dh"}')
    caplog.set_level(logging.WARNING, logger="kinserve")
    with make_client(tmp_path / "data") as c:
        assert any("dh-0000000000000001" in rec.getMessage() and "no content" in rec.getMessage() for rec in caplog.records)
        assert healthy(c) == 0  # before any listing
        assert c.post("/robots", json={"dh": PLANAR}).status_code == 201 and healthy(c) == 1


def test_a_record_the_store_would_not_read_back_is_refused_before_it_is_written(tmp_path: Path) -> None:
    """The filesystem store writes nothing it would refuse to read: 413 naming the sizes, no file left."""
    app = create_app(Settings(data_dir=tmp_path))
    with TestClient(app) as client:
        app.state.registry.store.max_record_bytes = 500  # a DH record with its summary is more
        r = client.post("/robots", json={"dh": {"name": "rr", "links": [{"a": 1, "alpha": 0}, {"a": 0.5, "alpha": 0}]}})
        assert r.status_code == 413 and "over the 500 a stored record may have" in r.json()["detail"], r.text
        assert list((tmp_path / "robots").glob("*")) == [] and client.get("/robots").json() == []
