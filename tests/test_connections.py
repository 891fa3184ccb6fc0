"""Bounded connections on a real server: head size, head/body/idle deadlines, the connection cap, and /health under attack."""

from __future__ import annotations

import json
import os
import resource
import socket
import struct
import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from .attacks import SlowlorisReport, flood_headers, probe_health, slowloris
from .live import LiveServer, live_server, rss_kib

HEADER_TIMEOUT = 2.0
BODY_TIMEOUT = 2.0
KEEPALIVE = 1
MAX_HEADER = 16_384
SHORT = {
    "KINSERVE_HEADER_TIMEOUT": str(HEADER_TIMEOUT),
    "KINSERVE_BODY_TIMEOUT": str(BODY_TIMEOUT),
    "KINSERVE_KEEPALIVE_TIMEOUT": str(KEEPALIVE),
    "KINSERVE_MAX_HEADER_BYTES": str(MAX_HEADER),
}


def _port(server: LiveServer) -> int:
    return int(server.url.rsplit(":", 1)[1])


def _connect(server: LiveServer, timeout: float = 5) -> socket.socket:
    return socket.create_connection(("127.0.0.1", _port(server)), timeout=timeout)


def _read_all(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes (or the socket's timeout passes)."""
    chunks = []
    try:
        while chunk := sock.recv(65536):
            chunks.append(chunk)
    except (TimeoutError, ConnectionResetError):
        pass
    return b"".join(chunks)


def _get_health(sock: socket.socket) -> bytes:
    """One keep-alive ``GET /health`` on ``sock``: the whole answer, read by its content-length."""
    sock.sendall(b"GET /health HTTP/1.1\r\nHost: localhost\r\n\r\n")
    data = b""
    while b"\r\n\r\n" not in data:
        data += sock.recv(4096)
    head, body = data.split(b"\r\n\r\n", 1)
    length = int(head.lower().split(b"content-length: ")[1].split(b"\r\n")[0])
    while len(body) < length:
        body += sock.recv(4096)
    return head + b"\r\n\r\n" + body


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("conn-data"), env=SHORT) as s:
        yield s


def test_a_head_over_the_limit_gets_431_and_one_under_it_is_served(server: LiveServer) -> None:
    head = b"GET /health HTTP/1.1\r\nHost: localhost\r\nX-Pad: "
    with _connect(server) as sock:
        sock.sendall(head + b"a" * (MAX_HEADER - len(head) - 100) + b"\r\n\r\n")
        assert sock.recv(12) == b"HTTP/1.1 200"
    with _connect(server) as sock:
        sock.sendall(head + b"a" * MAX_HEADER + b"\r\n\r\n")
        answer = _read_all(sock)
        assert answer.startswith(b"HTTP/1.1 431") and b"KINSERVE_MAX_HEADER_BYTES" in answer


def test_a_head_that_never_completes_is_closed_after_the_header_timeout(server: LiveServer) -> None:
    with _connect(server, timeout=HEADER_TIMEOUT + 3) as sock:
        start = time.monotonic()
        sock.sendall(b"GET /health HTTP/1.1\r\nHost: localhost\r\nX-Slow: ")
        for _ in range(10):  # a byte every 0.3 s: activity does not extend the deadline
            time.sleep(0.3)
            try:
                sock.sendall(b"x")
            except OSError:
                break
        assert _read_all(sock) == b""
        assert HEADER_TIMEOUT - 0.1 < time.monotonic() - start < HEADER_TIMEOUT + 1.5


def test_a_connection_that_sends_nothing_is_closed_after_the_header_timeout(server: LiveServer) -> None:
    with _connect(server, timeout=HEADER_TIMEOUT + 3) as sock:
        start = time.monotonic()
        assert _read_all(sock) == b""
        assert HEADER_TIMEOUT - 0.1 < time.monotonic() - start < HEADER_TIMEOUT + 1.5


def test_a_slow_body_gets_408_after_the_body_timeout(server: LiveServer) -> None:
    with _connect(server, timeout=BODY_TIMEOUT + 3) as sock:
        start = time.monotonic()
        sock.sendall(
            b"POST /robots/ur5/jacobian HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{"
        )
        answer = _read_all(sock)
        assert answer.startswith(b"HTTP/1.1 408") and b"KINSERVE_BODY_TIMEOUT" in answer
        assert BODY_TIMEOUT - 0.1 < time.monotonic() - start < BODY_TIMEOUT + 1.5
    assert "Exception in ASGI application" not in server.stderr.read_text()


def test_an_idle_keep_alive_connection_is_closed_after_the_keepalive_timeout(server: LiveServer) -> None:
    with _connect(server, timeout=KEEPALIVE + 3) as sock:
        assert _get_health(sock).startswith(b"HTTP/1.1 200")
        start = time.monotonic()
        assert _read_all(sock) == b""
        assert KEEPALIVE - 0.1 < time.monotonic() - start < KEEPALIVE + 1.0


def test_keep_alive_requests_each_get_a_fresh_head_deadline(server: LiveServer) -> None:
    with _connect(server) as sock:
        for _ in range(3):  # 3 × 0.9 s > HEADER_TIMEOUT on one connection: each head has its own deadline
            time.sleep(0.9)
            assert _get_health(sock).startswith(b"HTTP/1.1 200")


def _answers(data: bytes, methods: list[str]) -> list[tuple[bytes, bytes]]:
    """(head, body) of each answer in ``data``, one per request method in order (a HEAD answer has no body)."""
    out = []
    for method in methods:
        head, _, data = data.partition(b"\r\n\r\n")
        length = 0 if method == "HEAD" else int(head.lower().split(b"content-length: ")[1].split(b"\r\n")[0])
        out.append((head, data[:length]))
        data = data[length:]
    assert data == b""
    return out


def test_pipelined_requests_are_answered_in_order_whether_their_body_came_with_them_or_later(server: LiveServer) -> None:
    """Requests read whole with their data start at once (app.eager), the rest as tasks: the answers still come in
    order, one each, and a Jacobian is the closed form of planar2 (unit links) whichever way it started."""
    q1, q2 = 0.3, -0.5
    body = json.dumps({"q": [q1, q2]}).encode()
    jacobian = b"POST /robots/planar2/jacobian HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
    jacobian += b"Content-Length: %d\r\n\r\n" % len(body)
    health = b"GET /health HTTP/1.1\r\nHost: localhost\r\n"
    with _connect(server) as sock:
        sock.sendall(health + b"\r\n" + jacobian + body + b"HEAD /health HTTP/1.1\r\nHost: localhost\r\n\r\n" + jacobian)
        time.sleep(0.2)
        sock.sendall(body[:5])  # the last Jacobian's body comes later, in two pieces
        time.sleep(0.2)
        sock.sendall(body[5:] + health + b"Connection: close\r\n\r\n")
        answers = _answers(_read_all(sock), ["GET", "POST", "HEAD", "POST", "GET"])
    assert [head.split(b"\r\n", 1)[0] for head, _ in answers] == [b"HTTP/1.1 200 OK"] * 5
    assert json.loads(answers[0][1])["status"] == "ok" and answers[4][1] == answers[0][1]
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    expected = [[-s1 - s12, -s12], [c1 + c12, c12], [0, 0], [0, 0], [0, 0], [1, 1]]
    for _, answer in (answers[1], answers[3]):
        np.testing.assert_allclose(json.loads(answer)["jacobian"], expected, atol=1e-12)
    ids = [dict(line.split(b": ", 1) for line in head.lower().split(b"\r\n")[1:]).get(b"x-request-id") for head, _ in answers]
    assert None not in ids and len(set(ids)) == 5  # each request its own context


def test_a_client_resetting_a_big_answer_mid_way_leaves_no_writes_into_the_closed_connection(server: LiveServer) -> None:
    """A 13 MB answer (10 000 UR5 Jacobians with poses), the client reading its first MiB and then resetting the
    connection, ten times: the answer's remaining pieces are dropped as soon as the server sees the reset, not
    written into the closed transport one after another (asyncio warns "socket.send() raised exception." for each
    write past the fifth), and the server answers the next request."""
    qs = np.random.default_rng(3).uniform(-3, 3, (10_000, 6)).round(6).tolist()
    body = json.dumps({"qs": qs}).encode()
    request = b"POST /robots/ur5/jacobian HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: %d\r\n\r\n" % len(body)
    before = server.stderr.read_text(errors="replace").count("socket.send() raised exception")
    for _ in range(10):
        sock = _connect(server, timeout=30)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
        sock.sendall(request + body)
        got = 0
        while got < (1 << 20):
            chunk = sock.recv(1 << 16)
            assert chunk, "the server closed the connection before the answer's first MiB"
            got += len(chunk)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close() sends a reset
        sock.close()
    time.sleep(0.5)
    with _connect(server) as sock:
        assert _get_health(sock).startswith(b"HTTP/1.1 200")
    log = server.stderr.read_text(errors="replace")
    assert log.count("socket.send() raised exception") == before, log[-1500:]


def test_header_flood_and_slowloris_leave_health_fast_and_memory_flat(server: LiveServer) -> None:
    """4 endless-header flooders and 200 slowloris heads for 8 s; a well-behaved client's /health stays fast."""
    port = _port(server)
    rss_before = rss_kib(server.pid)
    seconds = 8.0
    until = time.monotonic() + seconds
    floods: list[Counter[str]] = []
    loris: list[SlowlorisReport] = []
    peak = [rss_before]
    threads = [threading.Thread(target=lambda: floods.append(flood_headers(port, until))) for _ in range(4)]
    threads.append(threading.Thread(target=lambda: loris.append(slowloris(port, 200, until, byte_every=0.5))))

    def sample() -> None:
        while time.monotonic() < until:
            peak[0] = max(peak[0], rss_kib(server.pid))
            time.sleep(0.25)

    threads.append(threading.Thread(target=sample))
    for t in threads:
        t.start()
    time.sleep(0.5)  # let the attack reach full strength
    latencies, statuses = probe_health(port, until - 0.5)
    for t in threads:
        t.join(timeout=seconds + 10)
    p50, p99 = (float(np.percentile(latencies, p)) * 1e3 for p in (50, 99))
    flood = sum(floods, Counter())
    report = loris[0]
    print(
        f"\n/health under attack: n={len(latencies)} p50={p50:.1f} ms p99={p99:.1f} ms max={max(latencies) * 1e3:.1f} ms; "
        f"flood outcomes {dict(flood)}; slowloris closed {len(report.closed_after)} "
        f"(after {min(report.closed_after, default=0):.2f}–{max(report.closed_after, default=0):.2f} s); "
        f"RSS {rss_before} → peak {peak[0]} KiB"
    )
    assert statuses == Counter({"200": len(latencies)})
    assert p99 < 250
    assert flood["431"] > 0 and set(flood) <= {"431", "closed", "deadline"}  # "closed": the reset beat the 431
    assert flood["deadline"] <= 4  # only the connection each flooder had open when the run ended
    assert len(report.closed_after) >= 200  # every slow head of the first round was ended
    assert all(HEADER_TIMEOUT - 0.1 < t < HEADER_TIMEOUT + 1.5 for t in report.closed_after)
    assert all(age < HEADER_TIMEOUT + 1.5 for age in report.open_at_end)
    assert peak[0] - rss_before < 100 * 1024


@pytest.fixture()
def capped(tmp_path: Path) -> Iterator[LiveServer]:
    """A server with a cap of 32 connections, started with a lowered soft descriptor limit."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, 512), hard))
    try:
        with live_server(tmp_path, env={**SHORT, "KINSERVE_HEADER_TIMEOUT": "30", "KINSERVE_MAX_CONNECTIONS": "32"}) as s:
            yield s
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_startup_raises_the_descriptor_limit_to_the_hard_limit(capped: LiveServer) -> None:
    limits = Path(f"/proc/{capped.pid}/limits").read_text()
    soft, hard = next(line.split()[3:5] for line in limits.splitlines() if line.startswith("Max open files"))
    assert soft == hard


def test_idle_connections_beyond_the_cap_make_room_for_a_new_client(capped: LiveServer) -> None:
    fds_before = len(os.listdir(f"/proc/{capped.pid}/fd"))
    idle = [_connect(capped) for _ in range(100)]  # 3 × the cap, sending nothing (a head timeout of 30 s)
    try:
        time.sleep(0.5)
        assert len(os.listdir(f"/proc/{capped.pid}/fd")) <= fds_before + 32 + 4
        latencies, statuses = probe_health(_port(capped), time.monotonic() + 1.0)
        assert statuses == Counter({"200": len(latencies)}) and max(latencies) < 1.0
        for sock in idle[:60]:  # the longest-waiting ones were closed to make room
            sock.settimeout(2)
            assert _read_all(sock) == b""
    finally:
        for sock in idle:
            sock.close()
