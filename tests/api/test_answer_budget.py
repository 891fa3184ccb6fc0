"""Big answers that are never read, on a real server: the answer budget refuses what would not fit (503 with
Retry-After, before any work), the send deadline closes the connections that do not drain, /health keeps
answering, and the memory comes back once the clients leave.

Each attacker opens a connection with a 4 KiB receive buffer, asks a 64-DoF chain's Jacobian for
``BATCH`` configurations (an ~8 MB JSON answer, within every per-request limit) and never reads.
"""

from __future__ import annotations

import http.client
import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import orjson
import pytest

from ..attacks import CHAIN64, probe_until
from ..live import LiveServer, live_server, rss_kib

ATTACKERS = 24
BATCH = 1000  # configurations per request: an 8.2 MB answer (9.2 MB estimated)
BUDGET = 20 * 2**20  # KINSERVE_MAX_PENDING_ANSWER_BYTES: two such answers at once
GRACE = 1.0  # KINSERVE_SEND_GRACE, s
MIN_RATE = 65_536  # KINSERVE_MIN_SEND_RATE, bytes/s
ENV = {
    "KINSERVE_MAX_PENDING_ANSWER_BYTES": str(BUDGET),
    "KINSERVE_SEND_GRACE": str(GRACE),
    "KINSERVE_MIN_SEND_RATE": str(MIN_RATE),
}
CLOSE_MARGIN = 4.0  # s beyond the grace for the last answer to be computed, start sending and be closed
RSS_MARGIN_KIB = 64 * 1024  # RSS after the attack, above the RSS before it (the old code: +108 MB)


def _port(server: LiveServer) -> int:
    return int(server.url.rsplit(":", 1)[1])


def _sockets(pid: int) -> int:
    """Open socket descriptors of a process."""
    count = 0
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            count += os.readlink(f"/proc/{pid}/fd/{fd}").startswith("socket:")
        except OSError:
            continue
    return count


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, bytes]]:
    with live_server(Path(tmp_path_factory.mktemp("budget-data")), env=ENV) as srv:
        conn = http.client.HTTPConnection("127.0.0.1", _port(srv), timeout=30)
        conn.request("POST", "/robots", orjson.dumps(CHAIN64), {"content-type": "application/json"})
        robot = orjson.loads(conn.getresponse().read())["id"]
        qs = np.random.default_rng(7).uniform(-1, 1, (BATCH, 64)).round(6).tolist()
        body = orjson.dumps({"qs": qs})
        for _ in range(2):  # a reader gets the whole answer; its buffers are the baseline's, not the attack's
            conn.request("POST", f"/robots/{robot}/jacobian", body, {"content-type": "application/json"})
            response = conn.getresponse()
            assert response.status == 200 and len(response.read()) > 8_000_000
        conn.close()
        head = (
            f"POST /robots/{robot}/jacobian HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
            f"Connection: close\r\nContent-Length: {len(body)}\r\n\r\n"
        ).encode()
        yield srv, head + body


def _attacker(port: int, request: bytes) -> socket.socket:
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", port))
    sock.sendall(request)
    return sock


def _received(sock: socket.socket, cap: int = 16 << 20) -> tuple[bytes, bool]:
    """What the server sent, read until it closed the connection (True) or ``cap`` bytes or 2 s came first."""
    sock.settimeout(2)
    data = bytearray()
    try:
        while len(data) < cap:
            chunk = sock.recv(65536)
            if not chunk:
                return bytes(data), True
            data += chunk
    except ConnectionResetError:
        return bytes(data), True
    except TimeoutError:
        pass
    return bytes(data), False


def test_answers_never_read_are_refused_over_the_budget_and_closed_below_the_send_rate(
    server: tuple[LiveServer, bytes],
) -> None:
    srv, request = server
    port = _port(srv)
    time.sleep(1.5)  # the warm-up answers released and trimmed
    rss_before = rss_kib(srv.pid)
    sockets_before = _sockets(srv.pid)

    stop = threading.Event()
    health: list[float] = []
    peak = [rss_before]

    def sample_rss() -> None:
        peak[0] = max(peak[0], rss_kib(srv.pid))

    prober = threading.Thread(target=probe_until, args=(port, stop, health, 0.05, sample_rss))
    prober.start()
    attackers: list[socket.socket] = []
    try:
        senders = [threading.Thread(target=lambda: attackers.append(_attacker(port, request))) for _ in range(ATTACKERS)]
        for t in senders:
            t.start()
        for t in senders:
            t.join()
        sent = time.monotonic()
        assert len(attackers) == ATTACKERS
        # every attacker's connection is closed by the server: the refused ones once their 503 is written, the
        # admitted ones by the send deadline, GRACE s after their answer stopped draining
        closed_after = None
        while time.monotonic() < sent + GRACE + CLOSE_MARGIN + 5:
            if _sockets(srv.pid) <= sockets_before:
                closed_after = time.monotonic() - sent
                break
            time.sleep(0.05)
        stop.set()
        prober.join()
        received = [_received(sock) for sock in attackers]
    finally:
        stop.set()
        for sock in attackers:
            sock.close()

    heads = [data for data, _ in received]
    statuses = [h.split(b" ", 2)[1].decode() if h.startswith(b"HTTP/1.1 ") else "none" for h in heads]
    refused = [h for h, s in zip(heads, statuses, strict=True) if s == "503"]
    admitted = [(h, closed) for (h, closed), s in zip(received, statuses, strict=True) if s == "200"]
    assert sorted(set(statuses)) == ["200", "503"], statuses  # no 500 (MemoryError), nothing unanswered
    assert len(admitted) <= 6 and len(refused) >= ATTACKERS - 6, statuses  # ~2 fit at once; the rest are refused
    for h in refused:
        assert b"\r\nretry-after: 1\r\n" in h.lower() and b"KINSERVE_MAX_PENDING_ANSWER_BYTES" in h, h[:600]
    for h, closed in admitted:  # cut short: the answer never went out whole to a client that did not read
        head, _, body = h.partition(b"\r\n\r\n")
        length = int(head.lower().split(b"content-length: ")[1].split(b"\r\n")[0])
        assert closed and len(body) < length, (closed, len(body), length)
    assert closed_after is not None and closed_after < GRACE + CLOSE_MARGIN, (closed_after, _sockets(srv.pid), sockets_before)
    assert max(health) < 1.0, max(health)
    assert peak[0] - rss_before < 200 * 1024, (peak[0], rss_before)  # the old code: all 24 answers held, +263 MB

    rss_after = rss_before + 10**9
    until = time.monotonic() + 5
    while time.monotonic() < until:  # the freed answers' pages go back to the system within about a second
        rss_after = rss_kib(srv.pid)
        if rss_after - rss_before < RSS_MARGIN_KIB:
            break
        time.sleep(0.25)
    assert rss_after - rss_before < RSS_MARGIN_KIB, (rss_before, rss_after)
    log = srv.stderr.read_text()
    assert "Exception in ASGI application" not in log and "MemoryError" not in log, log[-2000:]
