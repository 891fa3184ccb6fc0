"""The object-store backend when the store misbehaves, against a real SeaweedFS behind a proxy (:class:`StoreProxy`)
that slows its answers, drips them byte by byte or cuts it off.

A store that goes away while a writer holds the quota lock: the writer releases its lock as soon as the store is
back, so writes work again within seconds, not after the lock's lease. A store that drips its answers: each call
ends at its deadline, at most KINSERVE_STORE_THREADS of them wait at once (the others answer 503 with Retry-After
at once), and requests that need no store answer as usual. Slow calls and a listing of many pages: the lease
covers the writer's time under the lock, retries included, a writer whose lock was taken over stores nothing and
leaves the other's lock alone, and two racing writers never exceed KINSERVE_MAX_ROBOTS. A store that accepts
connections and never answers is tried once more, then answered 503.
Skipped without the ``weed`` binary unless KINSERVE_REQUIRE_S3=1 (as in .ci/run).
"""

from __future__ import annotations

import json
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.errors import KinserveError, StoreFull
from app.main import create_app
from app.registry.s3store import S3Store

from ..live import LiveServer, live_server
from ..seaweed import BUCKET, SeaweedFS, StoreProxy
from .conftest import dh

TIMEOUT = 2.0  # KINSERVE_STORE_TIMEOUT of the servers here, s
THREADS = 4  # KINSERVE_STORE_THREADS of the servers here
MESH = "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"


@pytest.fixture
def proxy(weed: SeaweedFS) -> Iterator[StoreProxy]:
    front = StoreProxy(weed.endpoint)
    try:
        yield front
    finally:
        front.stop()


@pytest.fixture(scope="module")
def servers(weed: SeaweedFS, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, LiveServer, StoreProxy]]:
    """Two kinserve processes on the prefix ``faults/``: A reaches the store through a proxy, B directly."""
    front = StoreProxy(weed.endpoint)
    env = {
        **weed.env,
        "KINSERVE_STORE": f"s3://{BUCKET}/faults",
        "KINSERVE_STORE_TTL": "1",
        "KINSERVE_STORE_TIMEOUT": str(TIMEOUT),
        "KINSERVE_STORE_THREADS": str(THREADS),
    }
    with ExitStack() as stack:
        stack.callback(front.stop)
        a = stack.enter_context(
            live_server(tmp_path_factory.mktemp("a"), env={**env, "KINSERVE_S3_ENDPOINT_URL": front.endpoint})
        )
        b = stack.enter_context(live_server(tmp_path_factory.mktemp("b"), env=env))
        yield a, b, front


CLIENT = httpx.Client(timeout=10, limits=httpx.Limits(max_connections=64))  # made once: a client costs ~20 ms of CPU


def timed(method: str, url: str, client: httpx.Client = CLIENT, **kw: Any) -> tuple[int | None, float, httpx.Response | None]:
    """(status, seconds, answer) of one request; status None when it did not answer within 10 s."""
    start = time.monotonic()
    try:
        r = client.request(method, url, **kw)
    except httpx.TimeoutException:
        return None, time.monotonic() - start, None
    return r.status_code, time.monotonic() - start, r


def wait_for(condition: Callable[[], bool], seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, f"not within {seconds} s"
        time.sleep(0.02)


# -- the store goes away while a writer holds the quota lock ------------------------------------------------------
def test_writes_work_within_seconds_of_the_store_returning_after_it_died_under_a_writer(
    servers: tuple[LiveServer, LiveServer, StoreProxy], weed: SeaweedFS
) -> None:
    a, b, front = servers
    front.delay = 0.3  # A's write takes a while under the lock: the store dies meanwhile
    died = time.monotonic()
    try:
        with ThreadPoolExecutor(1) as pool:
            first = pool.submit(httpx.post, f"{a.url}/robots", json={"dh": dh(1)}, timeout=30)
            wait_for(lambda: weed.keys("faults/locks/") == ["faults/locks/quota"], 10)
            weed.stop_gateway()
            died = time.monotonic()
            assert first.result().status_code == 503, first.result().text
    finally:
        front.delay = 0.0
        time.sleep(max(0.0, 4 - (time.monotonic() - died)))  # four seconds without a store
        weed.start_gateway()
    back = time.monotonic()
    status, seconds, r = timed("POST", f"{b.url}/robots", json={"dh": dh(2)})  # another replica's write
    assert status == 201 and time.monotonic() - back < 3, (status, seconds, r and r.text)
    status, seconds, r = timed("POST", f"{a.url}/robots", json={"dh": dh(3)})  # and the one whose write failed
    assert status == 201 and time.monotonic() - back < 4, (status, seconds, r and r.text)
    assert weed.keys("faults/locks/") == []


# -- the store answers byte by byte -------------------------------------------------------------------------------
def test_a_store_answering_byte_by_byte_holds_at_most_the_store_threads_and_no_route_that_needs_none(
    servers: tuple[LiveServer, LiveServer, StoreProxy],
) -> None:
    a, _, front = servers
    front.drip = 0.05  # s per byte: an answer takes 20 s or more, every socket read gets a byte in time
    try:
        with ThreadPoolExecutor(45) as pool:
            lookups = [pool.submit(timed, "GET", f"{a.url}/robots/dh-{k:016x}") for k in range(45)]  # 45 unknown robots
            time.sleep(0.5)  # every lookup waits on (or was refused by) the dripping store
            with httpx.Client(timeout=10) as other:  # connections of their own
                builtin = timed("POST", f"{a.url}/robots/puma560/fk", json={"q": [0.1] * 6}, client=other)  # first use: built now
                mesh = timed("GET", f"{a.url}/robots/ur5/meshes/{MESH}", client=other)
                health = timed("GET", f"{a.url}/health", client=other)
            answers = [f.result() for f in lookups]
    finally:
        front.drip = 0.0
    for name, (status, seconds, _) in (("built-in", builtin), ("mesh", mesh), ("health", health)):
        assert status == 200 and seconds < 2, (name, status, seconds)
    assert [status for status, _, _ in answers] == [503] * 45, [(s, round(t, 1)) for s, t, _ in answers]
    assert max(seconds for _, seconds, _ in answers) < TIMEOUT + 1.5, [round(t, 1) for _, t, _ in answers]
    refused = [r for _, _, r in answers if r is not None and "retry-after" in r.headers]
    assert len(refused) >= 45 - THREADS, len(refused)  # at most THREADS calls waited on the store
    assert all("KINSERVE_STORE_THREADS" in r.json()["detail"] for r in refused)
    timed_out = [r for _, _, r in answers if r is not None and "retry-after" not in r.headers]
    assert all("KINSERVE_STORE_TIMEOUT" in r.json()["detail"] for r in timed_out), [r.text for r in timed_out]
    # the dripping calls finish in the background once the store answers at speed again, and free their threads
    deadline = time.monotonic() + 5
    while (status := timed("GET", f"{a.url}/robots/dh-{45:016x}")[0]) != 404:
        assert status == 503 and time.monotonic() < deadline, status
        time.sleep(0.1)


# -- slow calls under the quota lock ------------------------------------------------------------------------------
def store_for(endpoint: str, prefix: str, **kw: Any) -> S3Store:
    """A store object on ``s3://kinserve/<prefix>`` at ``endpoint``, as a replica's (its settings ``kw``)."""
    settings = Settings(store=f"s3://{BUCKET}/{prefix}", s3_endpoint_url=endpoint, **kw)  # type: ignore[arg-type]
    return S3Store.from_settings(settings)


def record(robot_id: str) -> dict[str, Any]:
    return {"id": robot_id, "kind": "builtin", "content": "ur5"}


def test_the_stale_lock_lease_outlasts_a_live_writer_that_retries(tmp_path: Path) -> None:
    """A lock older than ``lease_s`` is broken as a dead writer's ("a writer holding the lock finishes within three
    calls' timeouts"). Every call may be tried once more (two attempts), with separate connect and read timeouts:
    a live writer on a slow store (HEAD, listing, PUT while holding the lock) may take 3 × attempts × (connect +
    read). The lease must outlast that, or another replica would delete a live lock and both count and write: the
    quota would overshoot, which the docs say cannot happen ("exact, no overshoot", docs/deployment.md)."""
    store = store_for("http://127.0.0.1:9", "p", data_dir=tmp_path, store_timeout=5)  # port 9 refuses at once: the probe only records "unavailable"
    config = store.client.meta.config
    per_attempt = float(config.connect_timeout) + float(config.read_timeout)
    attempts = int(config.retries["total_max_attempts"])  # botocore: retries={"max_attempts": 2} is 2 retries, 3 attempts
    calls_under_the_lock = 3  # exists (HEAD), ids (one listing page), the record's PUT
    longest_live_hold = calls_under_the_lock * attempts * per_attempt
    assert store.lease_s > longest_live_hold, f"lease {store.lease_s} s, a live writer may hold the lock {longest_live_hold} s"


def test_a_writer_whose_lock_was_taken_over_stores_nothing_and_leaves_the_new_lock(
    weed: SeaweedFS, proxy: StoreProxy, monkeypatch: pytest.MonkeyPatch
) -> None:
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_DEFAULT_REGION"):
        monkeypatch.setenv(name, weed.env[name])
    prefix = f"t-{uuid.uuid4().hex[:10]}"
    store = store_for(proxy.endpoint, prefix, store_timeout=2.0, max_robots=10)
    proxy.delay = 0.3
    client = weed.client()
    with ThreadPoolExecutor(1) as pool:
        writing = pool.submit(store.write, record("dh-00000000000000aa"), 10)
        wait_for(lambda: weed.keys(f"{prefix}/locks/") == [f"{prefix}/locks/quota"], 10)
        # another writer takes the lock over (as if it had broken it as a dead writer's)
        client.delete_object(Bucket=BUCKET, Key=f"{prefix}/locks/quota")
        other = client.put_object(
            Bucket=BUCKET, Key=f"{prefix}/locks/quota", Body=json.dumps({"token": "another writer"}).encode()
        )
        with pytest.raises(KinserveError) as refused:
            writing.result()
    assert refused.value.status_code == 503 and "taken over" in refused.value.message, refused.value.message
    assert weed.keys(f"{prefix}/robots/") == []  # nothing stored
    assert client.head_object(Bucket=BUCKET, Key=f"{prefix}/locks/quota")["ETag"] == other["ETag"]  # its lock stays


def test_two_writers_racing_with_slow_calls_and_a_paged_listing_never_exceed_max_robots(
    weed: SeaweedFS, proxy: StoreProxy, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Writer A's calls take 0.1 s or more each and its count pages through the records one key per page, so it
    holds the lock for about 13 s, over 12 × its 0.5 s call deadline + 5 s; writer B's calls are fast and it
    keeps trying while A holds the lock."""
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_DEFAULT_REGION"):
        monkeypatch.setenv(name, weed.env[name])
    monkeypatch.setattr(S3Store, "page_size", 1)
    prefix, limit = f"t-{uuid.uuid4().hex[:10]}", 120
    client = weed.client()
    for k in range(1, limit):  # one short of the limit; B's record sorts first, A's last
        client.put_object(
            Bucket=BUCKET, Key=f"{prefix}/robots/dh-{k:016x}.json", Body=json.dumps(record(f"dh-{k:016x}")).encode()
        )
    settings = {"store_timeout": 0.5, "max_robots": limit}
    slow = store_for(proxy.endpoint, prefix, **settings)
    fast = store_for(weed.endpoint, prefix, **settings)
    proxy.delay = 0.1

    def write(store: S3Store, robot_id: str, after: float) -> str:
        time.sleep(after)
        deadline = time.monotonic() + 40
        while True:
            try:
                return "201" if store.write(record(robot_id), limit) else "200"
            except StoreFull:
                return "409"
            except KinserveError as exc:  # 503: the lock is held, try again
                assert exc.status_code == 503 and time.monotonic() < deadline, exc.message
                time.sleep(0.1)

    with ThreadPoolExecutor(2) as pool:
        a = pool.submit(write, slow, "dh-ffffffffffffffff", 0.0)
        b = pool.submit(write, fast, "dh-0000000000000000", 0.5)
        outcomes = sorted([a.result(), b.result()])
    stored = weed.keys(f"{prefix}/robots/")
    assert len(stored) == limit and outcomes == ["201", "409"], (len(stored), outcomes)
    assert weed.keys(f"{prefix}/locks/") == []


# -- a store that never answers -------------------------------------------------------------------------------------
def test_a_store_that_never_answers_is_tried_once_more_not_twice(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The docs (docs/configuration.md): ``KINSERVE_STORE_TIMEOUT`` is the time "one object-store call may take (one retry, then 503)".
    botocore reads ``retries={"max_attempts": 2}`` as the number of *retries* (total_max_attempts 3): against a store
    that accepts connections and never answers, a robot lookup would connect three times and answer 503 after 3 ×
    the timeout (15 s at the default), not 2 ×. Expected: two connections for one lookup."""
    for name, value in (("AWS_ACCESS_KEY_ID", "k"), ("AWS_SECRET_ACCESS_KEY", "s"), ("AWS_DEFAULT_REGION", "us-east-1")):
        monkeypatch.setenv(name, value)
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(64)
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        listener.settimeout(0.1)
        while not stop.is_set():
            try:
                held.append(listener.accept()[0])  # kept open, never answered
            except TimeoutError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        endpoint = f"http://127.0.0.1:{listener.getsockname()[1]}"
        settings = Settings(data_dir=tmp_path, store="s3://bucket/p", s3_endpoint_url=endpoint, store_timeout=0.5)  # type: ignore[arg-type]
        with TestClient(create_app(settings)) as c:
            before = len(held)  # the startup probe's connections
            start = time.perf_counter()
            r = c.get("/robots/urdf-0123456789abcdef")
            elapsed = time.perf_counter() - start
            assert r.status_code == 503, r.text
            connections = len(held) - before
    finally:
        stop.set()
        thread.join()
        for s in held:
            s.close()
        listener.close()
    assert connections == 2, f"{connections} connections for one lookup ({elapsed:.1f} s); documented: one retry"
