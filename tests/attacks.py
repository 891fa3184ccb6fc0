"""Connection-level attackers and a well-behaved prober, for tests and bench/load.py (loopback only, bounded in time).

Each function runs until a deadline (``time.monotonic()`` value) and returns
what it saw; none of them runs longer than its deadline plus a socket timeout.
"""

from __future__ import annotations

import http.client
import io
import select
import selectors
import socket
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import orjson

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


# ----------------------------------------------------------------------------- request-level attacks
PR2_DOF = 20
CHAIN64 = {"dh": {"name": "chain64", "convention": "standard", "links": [{"a": 0.1, "alpha": 0.3}] * 64}}


def npy_bomb() -> bytes:
    """A 176-byte .npy file (one row of 6 zeros) whose header declares shape (1000000000, 6)."""
    buf = io.BytesIO()
    np.save(buf, np.zeros((1, 6)))
    data = buf.getvalue()
    head = data[:128].replace(b"(1, 6), }", b"(1000000000, 6), }").replace(b" " * 9 + b"\n", b"\n")
    assert len(head) == 128
    return head + data[128:]


def chain_urdf(joints: int) -> str:
    links = "".join(f'<link name="l{i}"/>' for i in range(joints + 1))
    chain = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
        for i in range(joints)
    )
    return f'<robot name="chain{joints}">{links}{chain}</robot>'


def request_attacks(chain64_id: str) -> dict[str, tuple[str, bytes, str]]:
    """Request-level attacks by name: (path, body, content type); each should get a 4xx."""
    zeros = np.zeros
    singular = {"q": [0, 0], "twist": [0, 0.1, 0, 0, 0, 0], "method": "dls"}
    return {
        "fk puma560 frames=tool x1e6 (8 MB)": (
            "/robots/puma560/fk",
            orjson.dumps({"q": [0] * 6, "frames": ["tool"] * 1_000_000}),
            "application/json",
        ),
        "fk pr2 frames=all x10000 qs": (
            "/robots/pr2/fk",
            orjson.dumps({"qs": zeros((10_000, PR2_DOF)), "frames": "all"}, option=orjson.OPT_SERIALIZE_NUMPY),
            "application/json",
        ),
        "conditioning chain64 x10000 qs": (
            f"/robots/{chain64_id}/conditioning",
            orjson.dumps({"qs": zeros((10_000, 64))}, option=orjson.OPT_SERIALIZE_NUMPY),
            "application/json",
        ),
        "jacobian ur5 .npy declaring (1e9, 6)": ("/robots/ur5/jacobian", npy_bomb(), "application/x-npy"),
        "inverse-velocity planar2 dls damping=0 singular": (
            "/robots/planar2/inverse-velocity",
            orjson.dumps({**singular, "damping": 0}),
            "application/json",
        ),
        "inverse-velocity planar2 dls damping=1e200": (
            "/robots/planar2/inverse-velocity",
            orjson.dumps({**singular, "q": [0.3, 0.5], "damping": 1e200}),
            "application/json",
        ),
        "urdf 999-joint chain": ("/robots", orjson.dumps({"urdf": chain_urdf(999)}), "application/json"),
    }


