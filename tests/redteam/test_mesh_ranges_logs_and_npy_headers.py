"""Mesh and URDF routes (ranges, caching), /metrics and
X-Request-ID, the object store, the .npy header fast path, the summary's task space and opening pose), probed as
a hostile client. Each test reproduces one defect and asserts what shared/API.md (or the module's own
documentation) asks for."""

from __future__ import annotations

import asyncio
import datetime as dt
import fcntl
import os
import re
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from botocore.exceptions import ClientError
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from app.config import Settings
from app.main import create_app
from app.registry.registry import Registry
from app.registry.s3store import S3Store
from app.registry.visual import mesh_files

from ..live import live_server

UR5_BASE = "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
NPY = {"content-type": "application/x-npy"}


def quiet(client: TestClient) -> TestClient:
    """The same app, answering a server error as the 500 a client sees instead of raising it into the test."""
    return TestClient(client.app, raise_server_exceptions=False)


def npy_v1(header: bytes, data: bytes = b"", declared: int | None = None) -> bytes:
    """A version-1.0 .npy body with a hand-written header; ``declared`` overrides the header length field."""
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header) if declared is None else declared) + header + data


# ----------------------------------------------------------------------------- F1: Range errors are not JSON
@pytest.mark.parametrize(
    ("range_header", "status"),
    [("bytes=abc", 400), ("items=0-1", 400), ("bytes=5-1", 400), ("bytes=99999999-", 416)],
    ids=["not-numbers", "other-unit", "reversed", "past-the-end"],
)
def test_a_bad_range_on_a_mesh_answers_json_detail(client: TestClient, range_header: str, status: int) -> None:
    """API.md, Errors: "Every error answers JSON {"detail": …}". Starlette's FileResponse answers a Range it cannot
    serve with text/plain ("Malformed range header.", or an empty 416); neither status is in the operation's
    documented responses."""
    assert UR5_BASE in mesh_files("ur5")
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": range_header})
    assert r.status_code == status
    assert r.headers["content-type"].startswith("application/json"), (r.headers["content-type"], r.text)
    assert isinstance(r.json().get("detail"), str)


def test_a_mesh_range_answer_is_documented(client: TestClient) -> None:
    """FileResponse answers Range requests with 206 (and 416): the mesh operation documents 200, 401 and 404 only,
    so a client generated from /openapi.json (or a contract test) sees undocumented statuses."""
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": "bytes=0-9"})
    assert r.status_code == 206 and len(r.content) == 10
    documented = client.get("/openapi.json").json()["paths"]["/robots/{robot_id}/meshes/{path}"]["get"]["responses"]
    assert {"206", "416"} <= set(documented), sorted(documented)


# ----------------------------------------------------------------------------- F2: protected files marked public
def test_token_protected_meshes_and_urdf_are_not_cacheable_by_shared_caches(tmp_path: Path) -> None:
    """With KINSERVE_PROTECT_COMPUTE the mesh and URDF routes need the token, yet they answer
    ``Cache-Control: public, max-age=86400``: RFC 9111 §3.5 lets a shared cache (a proxy, a CDN, the Kubernetes
    ingress) store an answer to an authorised request only when it says ``public``, and then serve it to anyone
    without the token for a day. Behind the token the answer must be ``private`` (or carry no ``public``)."""
    settings = Settings(data_dir=tmp_path, api_token="s3cret-token", protect_compute=True)  # type: ignore[arg-type]
    with TestClient(create_app(settings)) as c:
        assert c.get(f"/robots/ur5/meshes/{UR5_BASE}").status_code == 401
        auth = {"Authorization": "Bearer s3cret-token"}
        for path in (f"/robots/ur5/meshes/{UR5_BASE}", "/robots/ur5/urdf"):
            r = c.get(path, headers=auth)
            assert r.status_code == 200
            cache = r.headers.get("cache-control", "")
            assert "public" not in cache, (path, cache)


# ----------------------------------------------------------------------------- F3: access-log forging
def test_a_newline_in_the_path_cannot_forge_a_text_access_log_line(tmp_path: Path) -> None:
    """The default log format is text; the access line writes the decoded path as is, so ``%0A`` in a URL starts
    a new log line with whatever the client wrote: here a forged ``DELETE /robots/ur5 204`` by a request id of
    the client's choosing. Each request must stay one line (escape control characters, or log raw_path)."""
    forged = "2026-12-14 21:00:00,000 INFO kinserve.access [forged] DELETE /robots/ur5 204 1.0 ms"
    with live_server(tmp_path, env={"KINSERVE_LOG_LEVEL": "info"}) as server:
        r = httpx.get(f"{server.url}/nope%0A{forged.replace(' ', '%20')}", timeout=30)
        assert r.status_code == 404
        time.sleep(0.3)
        log = server.stderr.read_text(errors="replace")
    lines = log.splitlines()
    assert not any(line.startswith(forged) for line in lines), log[-800:]
    assert any(line.startswith(tuple("0123456789")) and "GET /nope\\n2026-12-14 21:00:00" in line for line in lines), log[-800:]  # one line, escaped


# ----------------------------------------------------------------------------- F4: X-Request-ID's trailing newline
def test_a_request_id_ending_in_a_newline_is_replaced_not_echoed(client: TestClient) -> None:
    """SAFE_ID is ``^[…]{1,128}$`` used with ``.match``: Python's ``$`` also matches before a final newline, so
    ``abc\\n`` counts as safe and is echoed in the response header and written to the logs. uvicorn's parser
    refuses such a header, but an ASGI server that passes it on (or a TestClient) gets a header value with a
    line feed, which RFC 9110 forbids. (The store's ``_ID`` has the same ``$``: ``urdf-…\\n`` passes it.)"""
    r = client.get("/health", headers={"X-Request-ID": "abc\n"})
    rid = r.headers["x-request-id"]
    assert "\n" not in rid and re.fullmatch(r"[0-9a-f]{32}", rid), repr(rid)


# ----------------------------------------------------------------------------- F5/F6: .npy headers that 500
@pytest.mark.parametrize(
    "body",
    [
        # numpy.save's header, its length field saying 5: numpy's reader gets "{'des" and raises tokenize.TokenError
        npy_v1(b"{'descr': '<f8', 'fortran_order': False, 'shape': (6,), }\n", b"\0" * 48, declared=5),
        npy_v1(b"{'descr\n"),  # an unterminated string
        npy_v1(b"{\n"),  # an unclosed brace
    ],
    ids=["length-lies-short", "unterminated-string", "unclosed-brace"],
)
def test_an_npy_header_that_does_not_tokenize_is_a_4xx(client: TestClient, body: bytes) -> None:
    """parse_npy_header catches ValueError, OSError, EOFError and SyntaxError from numpy's header reader; a header
    that ends inside a bracket or string makes numpy's fallback tokenizer raise ``tokenize.TokenError`` (none of
    those): 500. API.md: "The service never answers 500 to a client's input"."""
    r = quiet(client).post("/robots/ur5/fk", content=body, headers=NPY)
    assert 400 <= r.status_code < 500, (r.status_code, r.text)
    assert "npy" in r.json()["detail"]


@pytest.mark.parametrize(
    ("header", "data"),
    [("(True, 6)", 48), ("(True,)", 8), ("(False, 6)", 0)],
    ids=["true-rows", "true-1d", "false-rows"],
)
def test_an_npy_shape_of_booleans_is_a_4xx(client: TestClient, header: str, data: int) -> None:
    """numpy's header reader accepts ``True``/``False`` as dimensions (bool is an int subclass); read_npy's
    checks pass (True > max_batch is False, prod is 6), then ``reshape((True, 6))`` raises TypeError: 500."""
    text = "{'descr': '<f8', 'fortran_order': False, 'shape': " + header + ", }\n"
    r = quiet(client).post("/robots/ur5/fk", content=npy_v1(text.encode(), b"\0" * data), headers=NPY)
    assert 400 <= r.status_code < 500, (r.status_code, r.text)


# ----------------------------------------------------------------------------- F7/F8: the quota lock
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


async def concurrent_loads(app: Any, n: int) -> list[tuple[int, float]]:
    """(status, seconds) of ``n`` concurrent POST /robots of distinct DH arms (sync routes: the thread pool)."""

    async def timed(c: httpx.AsyncClient, k: int) -> tuple[int, float]:
        start = time.perf_counter()
        r = await c.post("/robots", json={"dh": {"name": f"arm{k}", "links": [{"a": 1 + k / 100, "alpha": 0}]}})
        return r.status_code, time.perf_counter() - start

    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t", timeout=60) as c:
        return list(await asyncio.gather(*(timed(c, k) for k in range(n))))


def test_writers_queued_behind_a_held_quota_lock_each_answer_503_within_the_lock_timeout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """LOCK_TIMEOUT_S is the "longest wait for the quota lock before answering 503". S3Store._quota_lock first
    takes the process-wide ``self._writers`` lock with no timeout, and only then starts its LOCK_TIMEOUT_S wait
    for the lock object: while another replica holds the lock, the k-th of N concurrent writers of this process
    answers 503 after k × LOCK_TIMEOUT_S (10 s, 20 s, … 400 s for the 40 threads of the pool, each thread held
    all that time, so every other sync route waits too). Every writer must have its 503 within about
    LOCK_TIMEOUT_S. (RobotStore._exclusive has the same shape: ``_thread_lock`` before the flock deadline.)"""
    timeout = 0.5
    monkeypatch.setattr("app.registry.s3store.LOCK_TIMEOUT_S", timeout)
    store = S3Store(HeldLockS3(), "bucket", "p")
    app = create_app(Settings(data_dir=tmp_path))
    app.state.registry = Registry(tmp_path, store=store)
    answers = asyncio.run(concurrent_loads(app, 4))
    assert all(status == 503 for status, _ in answers), answers
    slowest = max(seconds for _, seconds in answers)
    assert slowest < 2 * timeout + 0.5, f"slowest 503 after {slowest:.2f} s; LOCK_TIMEOUT_S is {timeout} s: {answers}"


def test_writers_queued_behind_a_held_folder_lock_each_answer_503_within_the_lock_timeout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The filesystem store has the same shape (``_thread_lock``, then the flock deadline): while another process
    holds ``.robots.lock``, the k-th concurrent writer of this process answers 503 after k × LOCK_TIMEOUT_S."""
    timeout = 0.5
    monkeypatch.setattr("app.registry.store.LOCK_TIMEOUT_S", timeout)
    app = create_app(Settings(data_dir=tmp_path))
    holder = os.open(tmp_path / ".robots.lock", os.O_RDWR | os.O_CREAT, 0o644)  # another open file: another owner
    fcntl.flock(holder, fcntl.LOCK_EX)
    try:
        answers = asyncio.run(concurrent_loads(app, 4))
    finally:
        os.close(holder)
    assert all(status == 503 for status, _ in answers), answers
    slowest = max(seconds for _, seconds in answers)
    assert slowest < 2 * timeout + 0.5, f"slowest 503 after {slowest:.2f} s; LOCK_TIMEOUT_S is {timeout} s: {answers}"


def test_the_stale_lock_lease_outlasts_a_live_writer_that_retries(tmp_path: Path) -> None:
    """A lock older than ``lease_s`` = 3 × KINSERVE_STORE_TIMEOUT + 5 s is broken as a dead writer's ("a writer
    holding the lock finishes within three calls' timeouts"). But every call may be tried three times (see
    F10) with separate connect and read timeouts: a live writer on a slow store (HEAD, listing, PUT while holding
    the lock) may take 3 × 3 × (connect + read) = 90 s at the default 5 s (45 s counting read timeouts only),
    well over the 20 s lease. Another replica then deletes a live lock and both count and write: the quota overshoots, which the
    docs say cannot happen ("exact, no overshoot", docs/deployment.md)."""
    settings = Settings(data_dir=tmp_path, store="s3://bucket/p", s3_endpoint_url="http://127.0.0.1:9", store_timeout=5)  # type: ignore[arg-type]
    store = S3Store.from_settings(settings)  # port 9 refuses at once: the probe only records "unavailable"
    config = store.client.meta.config
    per_attempt = float(config.connect_timeout) + float(config.read_timeout)
    attempts = int(config.retries["total_max_attempts"])  # botocore: retries={"max_attempts": 2} is 2 retries, 3 attempts
    calls_under_the_lock = 3  # exists (HEAD), ids (one listing page), the record's PUT
    longest_live_hold = calls_under_the_lock * attempts * per_attempt
    assert store.lease_s > longest_live_hold, f"lease {store.lease_s} s, a live writer may hold the lock {longest_live_hold} s"


# ----------------------------------------------------------------------------- F9: huge finite limits
HUGE_LIMIT = '<limit lower="-1e308" upper="1e308" effort="1" velocity="1"/>'


def two_link(limit: str) -> str:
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
    check accepts them: they are finite) ``hi - lo`` overflows to inf in task._samples, every sample q is inf,
    the Jacobians are NaN, and the summary answers task_space = task_rows = [] (so the page and
    /conditioning's default rows analyse nothing). The same arm with ±1e300 answers [vx, vy, wz] / [vx, vy]."""
    tame = client.post(
        "/robots", json={"urdf": two_link('<limit lower="-3" upper="3" effort="1" velocity="1"/>'), "tip_frame": "tip"}
    )
    assert tame.status_code == 201 and tame.json()["task_space"] == ["vx", "vy", "wz"], tame.text
    r = client.post("/robots", json={"urdf": two_link(HUGE_LIMIT), "tip_frame": "tip"})
    assert r.status_code == 201, r.text
    summary = r.json()
    assert summary["task_space"] == ["vx", "vy", "wz"], summary["task_space"]
    assert summary["task_rows"] == ["vx", "vy"], summary["task_rows"]


# ----------------------------------------------------------------------------- F10: "one retry" is two
def test_a_store_that_never_answers_is_tried_once_more_not_twice(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The docs (docs/configuration.md): ``KINSERVE_STORE_TIMEOUT`` is the time "one object-store call may take (one retry, then 503)", and
    from_settings passes ``retries={"max_attempts": 2}`` meaning it. botocore reads ``max_attempts`` as the number
    of *retries* (total_max_attempts 3): against a store that accepts connections and never answers, a robot
    lookup connects three times and answers 503 after 3 × the timeout (15 s at the default), not 2 ×."""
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


# ----------------------------------------------------------------------------- F11: /metrics grows with 405s
METHODS = ("GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", "BREW")


def concrete(template: str) -> str:
    return re.sub(r"\{path(:path)?\}", "a", template.replace("{robot_id}", "ur5"))


def test_methods_a_route_does_not_serve_do_not_multiply_the_scrape(client: TestClient) -> None:
    """app.metrics: "Label values come from small fixed sets, so a scrape stays a few kilobytes however many robots
    or paths clients try". A 405 is counted under the route it partially matched with the method sent, so one
    request per (route, method) adds a request series and a 17-line latency histogram: measured on 03be69c,
    a scrape after every documented operation's own answers (200/404/422…) is 62 kB; after one request of each
    of 8 methods to each route it is 406 kB (3.7k lines), ~110 ms of event-loop time per scrape on this machine
    (/metrics is an ``async def``, open without PROTECT_COMPUTE). Methods a route does not serve should share
    one label (``other``) or the ``<unmatched>`` route, so they cannot grow the scrape 8-fold."""
    spec = client.get("/openapi.json").json()["paths"]
    served = {t: {m.upper() for m in ops} | ({"HEAD"} if "get" in ops else set()) for t, ops in spec.items()}
    for template in spec:
        for method in METHODS:
            client.request(method, concrete(template))
    text = client.get("/metrics").text
    stray = set()
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            if sample.name == "kinserve_http_request_duration_seconds_count" and sample.labels["route"] in served:
                method, route = sample.labels["method"], sample.labels["route"]
                if method not in served[route] | {"other"}:
                    stray.add((method, route))
    assert not stray, f"{len(stray)} latency histograms for methods their route does not serve, e.g. {sorted(stray)[:4]}"
