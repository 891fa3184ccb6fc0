"""Connection-level attackers and a well-behaved prober, for tests and bench/load.py (loopback only, bounded in time).

Each function runs until a deadline (``time.monotonic()`` value) and returns
what it saw; none of them runs longer than its deadline plus a socket timeout.
"""

from __future__ import annotations

import http.client
import select
import selectors
import socket
import time
from collections import Counter
from dataclasses import dataclass, field

FLOOD_CHUNK = b"a" * 16_384
FLOOD_MAX_BYTES = 64 << 20  # a connection that swallows this much of one header line counts as "unbounded"


def _status(data: bytes) -> str:
    """The status code of an HTTP answer's first bytes, or 'closed' for none."""
    parts = data.split(b" ", 2)
    return parts[1].decode() if len(parts) > 1 and data.startswith(b"HTTP/") else "closed"


def flood_headers(port: int, until: float) -> Counter[str]:
    """Send one endless header line per connection as fast as the socket takes it; reconnect when the server ends it.

    Returns the outcomes: the status the server answered ("431"), "closed"
    when it closed without an answer, "unbounded" when a connection took
    ``FLOOD_MAX_BYTES`` without being stopped, "deadline" when ``until`` came
    first (the server kept reading, slowly).
    """
    outcomes: Counter[str] = Counter()
    while time.monotonic() < until:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=0.5)
        except OSError:
            outcomes["connect failed"] += 1
            time.sleep(0.05)
            continue
        with sock:
            sent = 0
            outcome = "unbounded"
            try:
                sock.sendall(b"GET /health HTTP/1.1\r\nHost: localhost\r\nX-Flood: ")
                while sent < FLOOD_MAX_BYTES and time.monotonic() < until:
                    try:
                        sent += sock.send(FLOOD_CHUNK)
                    except TimeoutError:  # the server reads slowly: keep pushing until the deadline
                        continue
                    if select.select([sock], [], [], 0)[0]:  # an answer, a FIN or a reset
                        outcome = _status(sock.recv(64))
                        break
                else:
                    if sent < FLOOD_MAX_BYTES:
                        outcome = "deadline"
            except OSError:
                outcome = "closed"
            outcomes[outcome] += 1
    return outcomes


@dataclass
class SlowlorisReport:
    """Lifetimes (s) of the slow connections the server closed, and the ages of those still open at the end."""

    closed_after: list[float] = field(default_factory=list)
    open_at_end: list[float] = field(default_factory=list)
    connect_failed: int = 0


def slowloris(port: int, connections: int, until: float, byte_every: float = 1.0) -> SlowlorisReport:
    """Keep ``connections`` request heads open, each sent a byte every ``byte_every`` s; reopen those the server closes."""
    report = SlowlorisReport()
    sel = selectors.DefaultSelector()
    opened: dict[socket.socket, tuple[float, float]] = {}  # socket -> (opened at, next byte at)

    def open_one(now: float) -> None:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=2)
            sock.sendall(b"GET /health HTTP/1.1\r\nHost: localhost\r\nX-Slow: ")
        except OSError:
            report.connect_failed += 1
            return
        sock.setblocking(False)
        opened[sock] = (now, now + byte_every)
        sel.register(sock, selectors.EVENT_READ)

    def drop(sock: socket.socket, now: float) -> None:
        report.closed_after.append(now - opened.pop(sock)[0])
        sel.unregister(sock)
        sock.close()

    try:
        while (now := time.monotonic()) < until:
            for _ in range(min(20, connections - len(opened))):  # a few at a time: closes are still seen on time
                open_one(time.monotonic())
            for key, _ in sel.select(timeout=0.05):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                try:
                    sock.recv(4096)
                except BlockingIOError:
                    continue
                except OSError:
                    pass
                drop(sock, time.monotonic())  # readable = an answer, a FIN or a reset: the server ended it
            now = time.monotonic()
            for sock, (since, due) in list(opened.items()):
                if due <= now:
                    try:
                        sock.send(b"x")
                        opened[sock] = (since, now + byte_every)
                    except OSError:
                        drop(sock, now)
    finally:
        end = time.monotonic()
        for sock, (since, _) in opened.items():
            report.open_at_end.append(end - since)
            sock.close()
        sel.close()
    return report


def probe_health(port: int, until: float, every: float = 0.02) -> tuple[list[float], Counter[str]]:
    """A well-behaved client: ``GET /health`` on a fresh connection every ``every`` s; latencies (s) and statuses."""
    latencies: list[float] = []
    statuses: Counter[str] = Counter()
    while time.monotonic() < until:
        t = time.perf_counter()
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        try:
            conn.request("GET", "/health")
            response = conn.getresponse()
            response.read()
            statuses[str(response.status)] += 1
        except (OSError, http.client.HTTPException) as exc:
            statuses[type(exc).__name__] += 1
        finally:
            conn.close()
        latencies.append(time.perf_counter() - t)
        time.sleep(max(0.0, every - (time.perf_counter() - t)))
    return latencies, statuses
