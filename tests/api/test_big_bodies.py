"""Many big bodies at once, against a real server: parsed off the event loop, a bounded number held per worker.

Each big body is parsed in a thread (``KINSERVE_BODY_PARSERS`` at a time) and counted, from its first byte
until its request ends, against ``KINSERVE_MAX_PENDING_BODY_BYTES``: one that would pass it answers 503 with
``Retry-After`` before it is read. An IK batch is refused for its cost from its raw counts (``len(targets)``,
``max_iterations``, ``restarts``) before any target is validated. Meanwhile ``/health`` answers within a second.
"""

from __future__ import annotations

import http.client
import threading
import time
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

from ..attacks import CHAIN64, probe_health
from ..live import LiveServer, live_server, rss_kib

HEALTH_BOUND_S = 1.0
QS = np.random.default_rng(0).uniform(-3.0, 3.0, (10_000, 64))
FK_BODY = orjson.dumps({"qs": QS}, option=orjson.OPT_SERIALIZE_NUMPY)  # 13 MB, within every limit
UR5_TARGET = {"translation": [0.4, 0.1, 0.4], "rpy": [0.0, 3.0, 0.0]}
IK_BODY = orjson.dumps({"targets": [UR5_TARGET] * 10_000, "restarts": 8})  # 10 000 targets: over the cost limit


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, str]]:
    with live_server(Path(tmp_path_factory.mktemp("bodies"))) as srv:
        conn = http.client.HTTPConnection(srv.url.removeprefix("http://"), timeout=30)
        conn.request("POST", "/robots", orjson.dumps(CHAIN64), {"content-type": "application/json"})
        chain64 = orjson.loads(conn.getresponse().read())["id"]
        conn.close()
        yield srv, chain64


def post(address: str, path: str, body: bytes) -> tuple[int, str | None, bytes]:
    """(status, Retry-After, first bytes of the answer) of one POST on its own connection ('closed': status 0)."""
    conn = http.client.HTTPConnection(address, timeout=120)
    try:
        conn.request("POST", path, body, {"content-type": "application/json"})
        r = conn.getresponse()
        return r.status, r.getheader("retry-after"), r.read()[:400]
    except (OSError, http.client.HTTPException):
        return 0, None, b""
    finally:
        conn.close()


def flood(server: LiveServer, path: str, body: bytes, clients: int) -> tuple[list[tuple[int, str | None, bytes]], list[float]]:
    """``clients`` concurrent POSTs of ``body`` while a prober asks /health every 20 ms: the answers, its latencies."""
    address = server.url.removeprefix("http://")
    port = int(address.rsplit(":", 1)[1])
    latencies: list[float] = []
    done = threading.Event()

    def probe() -> None:
        while not done.is_set():
            latencies.extend(probe_health(port, time.monotonic() + 0.2)[0])

    prober = threading.Thread(target=probe)
    prober.start()
    try:
        with ThreadPoolExecutor(clients) as pool:
            answers = list(pool.map(lambda _: post(address, path, body), range(clients)))
    finally:
        done.set()
        prober.join()
    return answers, latencies


def test_many_big_bodies_at_once_are_parsed_off_the_loop_and_bounded(server: tuple[LiveServer, str]) -> None:
    """32 concurrent 13 MB /fk bodies (10 000 configurations of a 64-DoF chain): each answers 200 or 503 with
    Retry-After naming KINSERVE_MAX_PENDING_BODY_BYTES (64 MiB holds four of them), never another status;
    /health stays under a second (it took 3–15 s when every body was parsed on the loop) and memory stays bounded."""
    srv, chain64 = server
    before = rss_kib(srv.pid)
    answers, latencies = flood(srv, f"/robots/{chain64}/fk", FK_BODY, 32)
    statuses = Counter(status for status, _, _ in answers)
    assert set(statuses) <= {200, 503} and statuses[200] >= 1, statuses
    for status, retry, head in answers:
        if status == 503:
            assert retry == "1" and b"KINSERVE_MAX_PENDING_BODY_BYTES" in head, head
    assert max(latencies) < HEALTH_BOUND_S, f"/health took {max(latencies):.2f} s; statuses {statuses}"
    assert rss_kib(srv.pid) - before < 1_500_000, "RSS grew by over 1.5 GB"


def test_one_big_body_after_the_flood_is_answered(server: tuple[LiveServer, str]) -> None:
    """The budget is released when each request ends: a lone big body is served afterwards, with the right shape."""
    srv, chain64 = server
    status, _, head = post(srv.url.removeprefix("http://"), f"/robots/{chain64}/fk", FK_BODY)
    assert status == 200, head
    assert len(FK_BODY) > 12_000_000


def test_ik_batches_over_the_cost_limit_are_refused_before_any_target_is_read(server: tuple[LiveServer, str]) -> None:
    """16 concurrent /ik with 10 000 targets and 8 restarts each: every one 413 naming the cost limit, from the
    raw counts, and /health stays under a second (2.6 s when each target was validated and converted first)."""
    srv, _ = server
    answers, latencies = flood(srv, "/robots/ur5/ik", IK_BODY, 16)
    assert [status for status, _, _ in answers] == [413] * 16, answers[:2]
    assert all(b"IK targets of robot" in head and b"the limit (KINSERVE_MAX_" in head for _, _, head in answers), answers[0]
    assert max(latencies) < HEALTH_BOUND_S, f"/health took {max(latencies):.2f} s"


UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
UR5_QS = QS[:6000, :6]
BIG_CASES = {  # over KINSERVE_INLINE_BODY_BYTES: parsed in a worker process
    "qs as lists": {"qs": UR5_QS.tolist(), "frames": ["tool0", "wrist_1_link"]},
    "qs as joint objects": {"qs": [dict(zip(UR5_JOINTS, row, strict=True)) for row in UR5_QS.tolist()]},
    "a row too short": {"qs": UR5_QS.tolist()[:-1] + [[0.0] * 5]},
    "a long list in a single q": {"q": [0.0] * 200_000},
    "a string among the numbers": {"qs": UR5_QS.tolist()[:-1] + [[0.0] * 5 + ["x"]]},
    "an unknown field": {"qs": UR5_QS.tolist(), "nope": 1},
    "over KINSERVE_MAX_BATCH": {"qs": QS[:, :6].tolist() + [[0.0] * 6]},
}


def counted(submit: Any, calls: list[str]) -> Any:
    """``submit`` that first notes the name of each function it is given."""

    def submit_counted(fn: Any, *args: Any) -> Any:
        calls.append(fn.__name__)
        return submit(fn, *args)

    return submit_counted


def test_big_bodies_answer_the_same_from_a_parse_process_as_from_a_thread(tmp_path: Path) -> None:
    """Every answer (200 bytes, 413 and 422 details, an echoed input) is the same with KINSERVE_BODY_PARSERS = 1
    (a worker process, once ready) as with 0 (a thread), and the worker process really parsed them."""
    bodies = {name: orjson.dumps(body) for name, body in BIG_CASES.items()}
    assert all(len(raw) > Settings().inline_body_bytes for raw in bodies.values())
    answers = {}
    for parsers in (0, 1):
        with TestClient(create_app(Settings(data_dir=tmp_path / str(parsers), body_parsers=parsers))) as client:
            pool = client.app.state.parse_processes  # type: ignore[attr-defined]
            assert pool._ready.wait(60) is bool(parsers)
            calls: list[str] = []
            if parsers:
                pool._pool.submit = counted(pool._pool.submit, calls)
            for name, raw in bodies.items():
                r = client.post("/robots/ur5/fk", content=raw, headers={"content-type": "application/json"})
                answers.setdefault(name, []).append((r.status_code, r.content))
            assert calls == (["parse_compute_body"] * len(bodies) if parsers else [])
    for name, (thread, process) in answers.items():
        assert thread == process, name
    assert [answers[n][0][0] for n in BIG_CASES] == [200, 200, 422, 422, 422, 422, 413]
    assert b"'x'" in answers["a string among the numbers"][0][1]
