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
import threading
import time
from collections import Counter
from collections.abc import Callable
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


def probe_until(
    port: int, stop: threading.Event, latencies: list[float], every: float = 0.02, each: Callable[[], None] | None = None
) -> None:
    """A well-behaved client until ``stop`` is set: ``GET /health`` on a fresh connection every ``every`` s, each
    latency appended to ``latencies`` (s; a failure counts as 99 s), then ``each()`` if given."""
    while not stop.is_set():
        t = time.perf_counter()
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", "/health")
            ok = conn.getresponse().status == 200
            conn.close()
        except (OSError, http.client.HTTPException):
            ok = False
        latencies.append(time.perf_counter() - t if ok else 99.0)
        if each is not None:
            each()
        stop.wait(every)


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


def answer_label(head: bytes) -> str:
    """How an answer's first bytes count: its status, "503 retry-after" for a 503 that says when to retry (the
    budgets summed over requests in flight answer that), or "closed" for none."""
    status = _status(head)
    if status == "503" and b"\r\nretry-after:" in head.split(b"\r\n\r\n", 1)[0].lower():
        return "503 retry-after"
    return status


def request_bytes(method: str, path: str, body: bytes = b"", content_type: str = "application/json") -> bytes:
    """One HTTP/1.1 request, keep-alive, with its Content-Length."""
    head = f"{method} {path} HTTP/1.1\r\nHost: localhost\r\nContent-Type: {content_type}\r\nContent-Length: {len(body)}\r\n\r\n"
    return head.encode() + body


@dataclass
class SlowReaderReport:
    """How the answers began (``answer_label``), and how each 200 that was never read ended when it was read at
    last: "cut" (the server closed it before the whole answer was sent), "whole" (all of it had waited for the reader)."""

    answers: Counter[str] = field(default_factory=Counter)
    unread: Counter[str] = field(default_factory=Counter)


def slow_readers(port: int, path: str, body: bytes, connections: int, until: float, rcvbuf: int = 4096) -> SlowReaderReport:
    """Keep ``connections`` connections open that each send ``body`` to ``path`` with a ``rcvbuf``-byte receive buffer
    and read only the first bytes of the answer: a 200 is then left unread until ``until``; others are closed and
    opened again. At ``until`` every unread 200 is read to its end (or the server's close), to see how it ended."""
    report = SlowReaderReport()
    request = request_bytes("POST", path, body)
    unread: list[tuple[socket.socket, bytes]] = []  # a 200 left unread, and what was read of it
    waiting: dict[socket.socket, float] = {}  # sent, no answer yet -> when sent
    sel = selectors.DefaultSelector()
    try:
        while time.monotonic() < until:
            while len(unread) + len(waiting) < connections and time.monotonic() < until:
                try:
                    sock = socket.socket()
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
                    sock.settimeout(10)
                    sock.connect(("127.0.0.1", port))
                    sock.sendall(request)
                except OSError:
                    report.answers["connect failed"] += 1
                    sock.close()
                    time.sleep(0.1)
                    break
                sock.setblocking(False)
                waiting[sock] = time.monotonic()
                sel.register(sock, selectors.EVENT_READ)
            for key, _ in sel.select(timeout=0.05):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                try:
                    data = sock.recv(512)
                except BlockingIOError:
                    continue
                except OSError:
                    data = b""
                sel.unregister(sock)
                del waiting[sock]
                label = answer_label(data)
                report.answers[label] += 1
                if label == "200":
                    unread.append((sock, data))
                else:
                    sock.close()
    finally:
        for sock in waiting:
            sock.close()
        sel.close()
    for sock, first in unread:
        report.unread[_how_it_ends(sock, first)] += 1
        sock.close()
    return report


def _how_it_ends(sock: socket.socket, first: bytes, patience: float = 5.0) -> str:
    """Read an unread answer on: "whole" once its Content-Length has come, "cut" when the server closed the
    connection first, "stalled" when nothing came for ``patience`` s."""
    head, _, rest = first.partition(b"\r\n\r\n")
    length = _content_length(head)
    got = len(rest)
    sock.settimeout(patience)
    try:
        while length is None or got < length:
            chunk = sock.recv(1 << 20)
            if not chunk:
                return "cut"
            got += len(chunk)
    except TimeoutError:
        return "stalled"
    except OSError:
        return "cut"  # reset
    return "whole"


def _content_length(head: bytes) -> int | None:
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            return int(line.split(b":", 1)[1])
    return None


def repeat_posts(port: int, path: str, body: bytes, until: float) -> Counter[str]:
    """POST ``body`` to ``path`` on fresh connections until ``until``; each answer counted by ``answer_label``."""
    answers: Counter[str] = Counter()
    request = request_bytes("POST", path, body)
    while time.monotonic() < until:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=60) as sock:
                sock.sendall(request)
                answers[answer_label(_read_answer(sock))] += 1
        except OSError as exc:
            answers[type(exc).__name__] += 1
            time.sleep(0.1)
    return answers


def _read_answer(sock: socket.socket) -> bytes:
    """An answer's head, its body read and dropped (by its Content-Length, or until the server closes)."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            return data
        data += chunk
    head, _, rest = data.partition(b"\r\n\r\n")
    length, got = _content_length(head), len(rest)
    while length is None or got < length:
        chunk = sock.recv(1 << 20)
        if not chunk:
            break
        got += len(chunk)
    return head + b"\r\n\r\n"


def head_flood(port: int, until: float, paths: tuple[str, ...] = ("/health", "/robots/catalog", "/openapi.json")) -> Counter[str]:
    """``HEAD`` requests one after another on one keep-alive connection, reopened only when the server drops it;
    answers counted by ``answer_label``, and "dropped" for each connection the server ended."""
    answers: Counter[str] = Counter()
    k = 0
    while time.monotonic() < until:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        try:
            while time.monotonic() < until:
                conn.request("HEAD", paths[k % len(paths)])
                k += 1
                r = conn.getresponse()
                r.read()
                answers[str(r.status)] += 1
        except (OSError, http.client.HTTPException):
            answers["dropped"] += 1
            time.sleep(0.05)
        finally:
            conn.close()
    return answers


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




def sum_attacks(chain64_id: str) -> dict[str, tuple[str, bytes]]:
    """Requests each within every per-request limit, harmful only many at once: (path, body) by name."""
    rng = np.random.default_rng(1)
    target = {"translation": [0.4, 0.1, 0.4], "rpy": [0.0, 3.0, 0.0]}
    return {
        # a 49 MB JSON answer each: sent to readers that never read it
        "slow readers jacobian chain64 x6000": (
            f"/robots/{chain64_id}/jacobian",
            orjson.dumps({"qs": rng.uniform(-3, 3, (6000, 64))}, option=orjson.OPT_SERIALIZE_NUMPY),
        ),
        # a 13 MB body each, accepted, parsed and computed
        "big bodies fk chain64 x10000": (
            f"/robots/{chain64_id}/fk",
            orjson.dumps({"qs": rng.uniform(-3, 3, (10_000, 64))}, option=orjson.OPT_SERIALIZE_NUMPY),
        ),
        # refused for its cost (413), which must be known before any target is read
        "ik ur5 x10000 targets": ("/robots/ur5/ik", orjson.dumps({"targets": [target] * 10_000, "restarts": 8})),
    }
