"""The object-store backend against a real S3-compatible store (SeaweedFS, started here on loopback ports).

Two kinserve processes share one bucket: a robot loaded through one computes
through the other, a delete through one answers 404 on the other within the
TTL, a robot deleted through one and loaded again through the other is stored
again, 50 concurrent identical loads through both store one record, and a store
that goes away answers 503 naming it, then recovers with nothing lost. A quota
lock held by another replica answers each waiting writer 503 within the lock's
timeout (a stand-in S3 client, no SeaweedFS needed).
Skipped without the ``weed`` binary unless KINSERVE_REQUIRE_S3=1 (as in .ci/run).
"""

from __future__ import annotations

import datetime as dt
import json
import threading
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from botocore.exceptions import ClientError
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.registry.registry import Registry
from app.registry.s3store import S3Store

from ..live import LiveServer, live_server
from ..seaweed import BUCKET, SeaweedFS
from .conftest import concurrent_loads, dh

TTL = 1.0  # KINSERVE_STORE_TTL of the servers here: how long a delete elsewhere may take to show


@pytest.fixture
def prefix() -> str:
    return f"t-{uuid.uuid4().hex[:10]}"


@pytest.fixture(scope="module")
def pair(weed: SeaweedFS, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, LiveServer]]:
    """Two kinserve processes on the bucket's prefix ``pair/``, each with its own (unused) data directory."""
    env = {**weed.env, "KINSERVE_STORE": f"s3://{BUCKET}/pair", "KINSERVE_STORE_TTL": str(TTL), "KINSERVE_STORE_TIMEOUT": "2"}
    with ExitStack() as stack:
        a = stack.enter_context(live_server(tmp_path_factory.mktemp("a"), env=env))
        b = stack.enter_context(live_server(tmp_path_factory.mktemp("b"), env=env))
        yield a, b


def app_on(weed: SeaweedFS, prefix: str, monkeypatch: pytest.MonkeyPatch, **kw: object) -> TestClient:
    """An in-process replica on ``s3://kinserve/<prefix>`` (its own store object, its own model cache)."""
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_DEFAULT_REGION"):
        monkeypatch.setenv(name, weed.env[name])
    settings = Settings(store=f"s3://{BUCKET}/{prefix}", s3_endpoint_url=weed.endpoint, store_timeout=2, **kw)  # type: ignore[arg-type]
    return TestClient(create_app(settings))


# -- two processes on one bucket ----------------------------------------------------------------------------------
def test_a_robot_loaded_through_one_replica_computes_through_the_other(pair: tuple[LiveServer, LiveServer]) -> None:
    a, b = pair
    arm = dh(1)
    r = httpx.post(f"{a.url}/robots", json={"dh": arm}, timeout=30)
    assert r.status_code == 201, r.text
    robot_id = r.json()["id"]
    q = [0.3, -0.7]
    r = httpx.post(f"{b.url}/robots/{robot_id}/fk", json={"q": q}, timeout=30)
    assert r.status_code == 200, r.text
    x, y, z = r.json()["poses"]["tool"]["translation"]
    # the planar arm's tip: x = a1·cos q1 + a2·cos(q1 + q2), y = a1·sin q1 + a2·sin(q1 + q2)
    assert abs(x - (1.001 * np.cos(0.3) + 0.5 * np.cos(-0.4))) < 1e-9 and abs(y - (1.001 * np.sin(0.3) + 0.5 * np.sin(-0.4))) < 1e-9
    assert robot_id in [s["id"] for s in httpx.get(f"{b.url}/robots", timeout=30).json()]
    assert httpx.post(f"{b.url}/robots", json={"dh": arm}, timeout=30).status_code == 200  # the same content: already there


def test_a_delete_through_one_replica_answers_404_on_the_other_within_the_ttl(pair: tuple[LiveServer, LiveServer]) -> None:
    a, b = pair
    robot_id = httpx.post(f"{a.url}/robots", json={"dh": dh(2)}, timeout=30).json()["id"]
    for server in (a, b):  # both have built it and trust it for TTL seconds
        assert httpx.post(f"{server.url}/robots/{robot_id}/fk", json={"q": [0, 0]}, timeout=30).status_code == 200
    assert httpx.delete(f"{a.url}/robots/{robot_id}", timeout=30).status_code == 204
    assert httpx.post(f"{a.url}/robots/{robot_id}/fk", json={"q": [0, 0]}, timeout=30).status_code == 404  # at once here
    deleted = time.monotonic()
    while True:
        r = httpx.post(f"{b.url}/robots/{robot_id}/fk", json={"q": [0, 0]}, timeout=30)
        if r.status_code == 404:
            break
        assert r.status_code == 200 and time.monotonic() - deleted < TTL + 0.5, (r.status_code, r.text)
        time.sleep(0.05)
    assert time.monotonic() - deleted <= TTL + 0.5
    for server in (a, b):  # and from then on everywhere
        assert httpx.get(f"{server.url}/robots/{robot_id}", timeout=30).status_code == 404
        assert robot_id not in [s["id"] for s in httpx.get(f"{server.url}/robots", timeout=30).json()]


def test_fifty_concurrent_identical_loads_through_both_store_one_record(pair: tuple[LiveServer, LiveServer], weed: SeaweedFS) -> None:
    a, b = pair
    arm = dh(3)
    start = threading.Barrier(50)

    def load(k: int) -> tuple[int, str]:
        with httpx.Client(base_url=(a, b)[k % 2].url, timeout=60) as c:
            start.wait(timeout=30)
            r = c.post("/robots", json={"dh": arm})
            return r.status_code, r.json()["id"]

    with ThreadPoolExecutor(max_workers=50) as pool:
        answers = list(pool.map(load, range(50)))
    assert sorted(code for code, _ in answers) == [200] * 49 + [201], answers
    [robot_id] = {robot_id for _, robot_id in answers}
    assert weed.keys(f"pair/robots/{robot_id}") == [f"pair/robots/{robot_id}.json"]
    assert weed.keys("pair/locks/") == []  # every writer released the quota lock


def test_a_store_that_goes_away_answers_503_and_recovers_with_nothing_lost(pair: tuple[LiveServer, LiveServer], weed: SeaweedFS) -> None:
    a, b = pair
    kept = httpx.post(f"{a.url}/robots", json={"dh": dh(4)}, timeout=30).json()["id"]
    unbuilt = httpx.post(f"{a.url}/robots", json={"dh": dh(5)}, timeout=30).json()["id"]  # b has never built it
    weed.stop_gateway()
    try:
        answers = [
            httpx.post(f"{a.url}/robots", json={"dh": dh(6)}, timeout=30),
            httpx.get(f"{b.url}/robots", timeout=30),
            httpx.post(f"{b.url}/robots/{unbuilt}/fk", json={"q": [0, 0]}, timeout=30),
            httpx.delete(f"{b.url}/robots/{kept}", timeout=30),
        ]
        for r in answers:
            assert r.status_code == 503, r.text
            detail = r.json()["detail"]
            assert f"s3://{BUCKET}/pair/" in detail and "cannot be reached" in detail and "KINSERVE_S3_ENDPOINT_URL" in detail, detail
        time.sleep(TTL)  # past the TTL a replica cannot confirm even a robot it has built: 503, never a stale answer
        r = httpx.post(f"{a.url}/robots/{kept}/fk", json={"q": [0, 0]}, timeout=30)
        assert r.status_code == 503 and "cannot be reached" in r.json()["detail"], r.text
        assert httpx.post(f"{a.url}/robots/ur5/fk", json={"q": [0] * 6}, timeout=30).status_code == 200  # built-ins need no store
        health = httpx.get(f"{b.url}/health", timeout=30)
        assert health.status_code == 200 and health.json()["status"] == "ok"
        metrics = httpx.get(f"{b.url}/metrics", timeout=30).text
        assert 'kinserve_store_errors_total{backend="s3",error="unavailable"}' in metrics
    finally:
        weed.start_gateway()
    r = httpx.post(f"{a.url}/robots", json={"dh": dh(6)}, timeout=30)
    assert r.status_code == 201, r.text
    for server in (a, b):
        ids = [s["id"] for s in httpx.get(f"{server.url}/robots", timeout=30).json()]
        assert {kept, unbuilt, r.json()["id"]} <= set(ids), ids
        assert httpx.post(f"{server.url}/robots/{unbuilt}/fk", json={"q": [0, 0]}, timeout=30).status_code == 200
    deadline = time.monotonic() + 10
    while httpx.get(f"{b.url}/health", timeout=30).json()["store"] != "ok":  # the background check catches up
        assert time.monotonic() < deadline
        time.sleep(0.2)


# -- one store object at a time (in-process replicas) -------------------------------------------------------------
def test_max_robots_holds_across_two_replicas(weed: SeaweedFS, prefix: str, monkeypatch: pytest.MonkeyPatch) -> None:
    replicas = [app_on(weed, prefix, monkeypatch, max_robots=10) for _ in range(2)]
    start = threading.Barrier(16)

    def load(k: int) -> tuple[int, str]:
        start.wait(timeout=30)
        r = replicas[k % 2].post("/robots", json={"dh": dh(100 + k)})
        return r.status_code, r.text

    with ThreadPoolExecutor(max_workers=16) as pool:
        codes = list(pool.map(load, range(16)))
    assert sorted(code for code, _ in codes) == [201] * 10 + [409] * 6, codes
    assert all("KINSERVE_MAX_ROBOTS" in text for code, text in codes if code == 409)
    assert len(weed.keys(f"{prefix}/robots/")) == 10 and weed.keys(f"{prefix}/locks/") == []


def test_the_listing_pages_through_the_bucket_oldest_first(weed: SeaweedFS, prefix: str, monkeypatch: pytest.MonkeyPatch) -> None:
    with app_on(weed, prefix, monkeypatch) as c:
        store = c.app.state.registry.store  # type: ignore[attr-defined]
        store.page_size = 2
        loaded = []
        for k in range(3):  # two pages
            loaded.append(c.post("/robots", json={"dh": dh(200 + k)}).json()["id"])
            time.sleep(1.05)  # Last-Modified has one-second resolution
        assert store.ids() == loaded
        assert [s["id"] for s in c.get("/robots").json()] == loaded


def test_a_malformed_object_is_skipped_and_can_be_deleted(weed: SeaweedFS, prefix: str, monkeypatch: pytest.MonkeyPatch) -> None:
    bad = "dh-0000000000000001"
    weed.client().put_object(Bucket=BUCKET, Key=f"{prefix}/robots/{bad}.json", Body=json.dumps({"id": bad, "kind": "dh"}).encode())
    with app_on(weed, prefix, monkeypatch) as c:
        assert c.post("/robots", json={"builtin": "ur5"}).status_code == 201
        assert [s["id"] for s in c.get("/robots").json()] == ["ur5"]
        r = c.post(f"/robots/{bad}/fk", json={"q": [0, 0]})
        assert r.status_code == 404 and "no content" in r.json()["detail"] and "DELETE" in r.json()["detail"], r.text
        assert c.delete(f"/robots/{bad}").status_code == 204 and c.delete(f"/robots/{bad}").status_code == 404
        assert weed.keys(f"{prefix}/robots/") == [f"{prefix}/robots/ur5.json"]


def test_a_stale_quota_lock_is_broken_and_a_held_one_answers_503(weed: SeaweedFS, prefix: str, monkeypatch: pytest.MonkeyPatch) -> None:
    weed.client().put_object(Bucket=BUCKET, Key=f"{prefix}/locks/quota", Body=b'{"token": "a writer that died"}')
    monkeypatch.setattr("app.registry.s3store.LOCK_TIMEOUT_S", 0.5)
    with app_on(weed, prefix, monkeypatch) as c:
        r = c.post("/robots", json={"dh": dh(300)})
        assert r.status_code == 503 and "quota lock" in r.json()["detail"] and "try again" in r.json()["detail"], r.text
        c.app.state.registry.store.lease_s = 1.0  # type: ignore[attr-defined]
        time.sleep(2.1)  # older than the lease by the store's clock (one-second resolution)
        assert c.post("/robots", json={"dh": dh(300)}).status_code == 201
    assert weed.keys(f"{prefix}/locks/") == []


class HeldLockS3:
    """An S3 client stand-in whose quota lock is held by a live writer of another replica (taken just now, by
    the store's clock), so every create-if-absent PUT of the lock answers 412. Records: none."""

    def __init__(self) -> None:
        self.lock_puts = 0
        self.lock = threading.Lock()

    @staticmethod
    def _error(status: int, code: str, op: str) -> ClientError:
        return ClientError({"Error": {"Code": code, "Message": code}, "ResponseMetadata": {"HTTPStatusCode": status}}, op)

    def put_object(self, Bucket: str, Key: str, **kw: Any) -> dict[str, Any]:  # noqa: N803 (boto3's names)
        if Key.endswith("locks/quota"):
            with self.lock:
                self.lock_puts += 1
            raise self._error(412, "PreconditionFailed", "PutObject")
        return {"ETag": '"r"'}

    def head_object(self, Bucket: str, Key: str, **kw: Any) -> dict[str, Any]:  # noqa: N803
        if Key.endswith("locks/quota"):
            now = dt.datetime.now(dt.UTC)
            date = now.strftime("%a, %d %b %Y %H:%M:%S GMT")
            return {"ResponseMetadata": {"HTTPHeaders": {"date": date}}, "LastModified": now, "ETag": '"held"'}
        raise self._error(404, "404", "HeadObject")

    def get_object(self, Bucket: str, Key: str, **kw: Any) -> dict[str, Any]:  # noqa: N803
        raise self._error(404, "NoSuchKey", "GetObject")

    def delete_object(self, Bucket: str, Key: str, **kw: Any) -> dict[str, Any]:  # noqa: N803
        return {}

    def get_paginator(self, name: str) -> Any:
        class Pages:
            def paginate(self, **kw: Any) -> list[dict[str, Any]]:
                return [{"Contents": []}]

        return Pages()


def test_writers_queued_behind_a_held_quota_lock_each_answer_503_within_the_lock_timeout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """LOCK_TIMEOUT_S is the "longest wait for the quota lock before answering 503". A process-wide writers' lock
    taken with no timeout before the LOCK_TIMEOUT_S wait for the lock object would queue this process's writers
    while another replica holds the lock: the k-th of N concurrent writers would answer 503 after k × LOCK_TIMEOUT_S
    (10 s, 20 s, … 400 s for the 40 threads of the pool, each thread held all that time, so every other sync route
    would wait too). Every writer has its 503 within about LOCK_TIMEOUT_S."""
    timeout = 0.5
    monkeypatch.setattr("app.registry.s3store.LOCK_TIMEOUT_S", timeout)
    store = S3Store(HeldLockS3(), "bucket", "p")
    app = create_app(Settings(data_dir=tmp_path))
    app.state.registry = Registry(tmp_path, store=store)
    answers = concurrent_loads(app, 4)
    assert all(status == 503 for status, _ in answers), answers
    slowest = max(seconds for _, seconds in answers)
    assert slowest < 2 * timeout + 0.5, f"slowest 503 after {slowest:.2f} s; LOCK_TIMEOUT_S is {timeout} s: {answers}"


def test_reloading_a_robot_another_replica_deleted_stores_it_again(
    weed: SeaweedFS, prefix: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Replica A loads a robot, replica B deletes it, A loads it again: A must not trust its memory of having seen
    the record (kept for KINSERVE_STORE_TTL, 30 s here) and answer 200 ("already loaded") writing nothing, for the
    robot would then be gone from the bucket though its client was told it is stored, and B (and A once the TTL is
    over) answer 404. docs/robots.md: loaded robots survive; a load answers 201 when new. Expected: the second load stores
    it again (201), and B finds it."""
    slide = {"name": "slide", "links": [{"type": "prismatic", "a": 0, "alpha": 0}]}
    with (
        app_on(weed, prefix, monkeypatch, data_dir=tmp_path / "a", store_ttl=30) as a,
        app_on(weed, prefix, monkeypatch, data_dir=tmp_path / "b", store_ttl=30) as b,
    ):
        first = a.post("/robots", json={"dh": slide})
        assert first.status_code == 201, first.text
        robot_id = first.json()["id"]
        assert b.delete(f"/robots/{robot_id}").status_code == 204
        again = a.post("/robots", json={"dh": slide})
        assert again.status_code == 201, again.text
        assert b.get(f"/robots/{robot_id}").status_code == 200
        assert f"{prefix}/robots/{robot_id}.json" in weed.keys(prefix)


def test_wrong_credentials_answer_503_naming_the_variables(weed: SeaweedFS, prefix: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "wrong")
    settings = Settings(store=f"s3://{BUCKET}/{prefix}", s3_endpoint_url=weed.endpoint, store_timeout=2)  # type: ignore[arg-type]
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", weed.env["AWS_ACCESS_KEY_ID"])
    monkeypatch.setenv("AWS_DEFAULT_REGION", weed.env["AWS_DEFAULT_REGION"])
    with TestClient(create_app(settings)) as c:
        r = c.post("/robots", json={"dh": dh(400)})
        assert r.status_code == 503 and "AWS_SECRET_ACCESS_KEY" in r.json()["detail"], r.text
        assert c.get("/health").json()["store"].startswith("unavailable:")


def test_the_data_directory_stays_the_default(tmp_path: Path) -> None:
    assert Settings().store == "dir"
    with TestClient(create_app(Settings(data_dir=tmp_path))) as c:
        assert c.post("/robots", json={"dh": dh(500)}).status_code == 201
        assert len(list((tmp_path / "robots").glob("*.json"))) == 1 and c.get("/health").json()["store"] == "ok"


def test_a_record_the_store_would_not_read_back_is_refused_before_it_is_written(
    weed: SeaweedFS, prefix: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """413 naming the sizes, and nothing in the bucket: stored, it would be refused on every read (lost)."""
    with app_on(weed, prefix, monkeypatch) as c:
        c.app.state.registry.store.max_record_bytes = 500  # type: ignore[attr-defined]  (a DH record with its summary is more)
        r = c.post("/robots", json={"dh": dh(300)})
        assert r.status_code == 413 and "over the 500 a stored record may have" in r.json()["detail"], r.text
        assert weed.keys(f"{prefix}/robots/") == [] and weed.keys(f"{prefix}/locks/") == []
