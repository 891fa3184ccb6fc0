"""Benchmark: the service over loopback HTTP against raw Pinocchio and the Robotics Toolbox, in one run.

    python bench/bench.py            # full run (~7 minutes), table + bench/results/<date>.json
    python bench/bench.py --quick    # fewer repetitions
    KINSERVE_RTB_PATH=/dir python bench/bench.py   # the toolbox from a folder (see bench/peers.py)

Prints µs per call in-process (raw Pinocchio: UR5 Jacobian, RNEA, CRBA; the
toolbox's DH PUMA 560 ``jacob0`` (DH and ETS), ``rne`` and ``inertia`` if
installed: bench/peers.py), single-request latency and requests/s at
concurrency 1 and 8, batch throughput (configurations/s end to end, the
client decoding with orjson or ``numpy.load``) for /jacobian, /torques,
/conditioning, /inverse-dynamics and /mass-matrix at batch sizes 1 to
10 000, with 1 and 2 workers (both servers up, measured in alternating
rounds), and the ratios. Numbers are measured, not asserted: this is a
script, not a test.
"""

from __future__ import annotations

import argparse
import base64
import gc
import json
import multiprocessing as mp
import os
import platform
import re
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack
from datetime import UTC, datetime
from pathlib import Path

import httpx
import numpy as np
import orjson
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from peers import in_process_us  # noqa: E402  (bench/peers.py: this folder is sys.path[0])

from kinserve.npy import from_npy, to_npy  # noqa: E402
from tests.live import live_server  # noqa: E402

BATCHES = (1, 100, 1000, 10_000)
ENDPOINTS = ("jacobian", "torques", "conditioning")
NPY_ENDPOINTS = ("jacobian", "torques")  # answered as application/x-npy too
DYNAMICS = ("inverse-dynamics", "mass-matrix")  # JSON, .npy answers, .npy both ways
# The UR5 rows compared at a batch of 1000 with an in-process peer: row -> (name in the ratios, raw Pinocchio's
# µs per configuration, the toolbox's µs per call, the toolbox peer's name in the ratios).
RATIO_ROWS = {
    "jacobian": ("json", "raw_pinocchio_jacobian_us", "rtb_ets_jacob0_us", "rtb_ets"),
    "jacobian (no pose)": ("json_no_pose", "raw_pinocchio_jacobian_us", "rtb_ets_jacob0_us", "rtb_ets"),
    "jacobian (npy)": ("npy_answer", "raw_pinocchio_jacobian_us", "rtb_ets_jacob0_us", "rtb_ets"),
    "jacobian (npy in+out)": ("npy_both", "raw_pinocchio_jacobian_us", "rtb_ets_jacob0_us", "rtb_ets"),
    **{
        f"{ep}{variant}": (f"{ep.replace('-', '_')}_{slug}", raw, rtb, name)
        for ep, raw, rtb, name in (
            ("inverse-dynamics", "raw_pinocchio_rnea_us", "rtb_puma_rne_us", "rtb_rne"),
            ("mass-matrix", "raw_pinocchio_crba_us", "rtb_puma_inertia_us", "rtb_inertia"),
        )
        for variant, slug in (("", "json"), (" (npy)", "npy_answer"), (" (npy in+out)", "npy_both"))
    },
}
ID_QUERY = {"qdot": [0.1, 0.2, 0.3, 0.1, 0.2, 0.3], "qddot": [1, 0, 1, 0, 1, 0]}  # one q̇, q̈ for an .npy body
# The /jacobian .npy rows against raw Pinocchio's Python loop (computeFrameJacobian per configuration), with the
# compiled core (app/kinematics/core.py) computing the batch: batch size -> the least ratio targeted.
CORE_TARGETS = {"1000": 1.0, "10000": 2.0}
CORE_ROWS = {"jacobian (npy)": "npy_answer", "jacobian (npy in+out)": "npy_both"}
# The dynamics .npy rows (both ways) against raw Pinocchio's Python loops (rnea, crba per configuration), with the
# compiled core computing the batch: ratio -> the least targeted.
DYNAMICS_TARGETS = {
    "batch1000_inverse_dynamics_npy_both_vs_raw_pinocchio": 1.0,
    "batch1000_mass_matrix_npy_both_vs_raw_pinocchio": 1.0,
}


class Client:
    """A keep-alive HTTP/1.1 client on a raw socket: one ``sendall`` per request, the answer framed by its
    Content-Length. ``http.client`` parses every header through ``email.parser`` (~0.2 ms a request), which
    would be measured as the service's latency."""

    def __init__(self, url: str) -> None:
        host, port = url.removeprefix("http://").split(":")
        self.host = host
        self.sock = socket.create_connection((host, int(port)))
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.pending = b""

    def post(self, path: str, body: bytes, content_type: str = "application/json", npy: bool = False) -> object:
        accept = "application/x-npy" if npy else "application/json"
        head = (
            f"POST {path} HTTP/1.1\r\nHost: {self.host}\r\nContent-Type: {content_type}\r\n"
            f"Accept: {accept}\r\nContent-Length: {len(body)}\r\n\r\n"
        )
        self.sock.sendall(head.encode() + body)
        data = self.pending
        while (end := data.find(b"\r\n\r\n")) < 0:
            data += self._recv()
        header, rest = data[:end], data[end + 4 :]
        match = re.search(rb"(?im)^content-length:\s*(\d+)", header)
        if match is None:
            raise RuntimeError(f"{path}: no Content-Length in {header[:200]!r}")
        length = int(match.group(1))
        payload = bytearray(length)  # the answer read into place: an .npy answer's array is a view of it
        have = min(len(rest), length)
        payload[:have], self.pending = rest[:have], rest[have:]
        view = memoryview(payload)
        while have < length:
            got = self.sock.recv_into(view[have:])
            if not got:
                raise ConnectionError("the server closed the connection")
            have += got
        if header[9:12] != b"200":
            raise RuntimeError(f"{path}: {header[:12]!r} {bytes(payload[:200])!r}")
        return from_npy(payload) if npy else orjson.loads(payload)

    def _recv(self) -> bytes:
        chunk = self.sock.recv(1 << 20)
        if not chunk:
            raise ConnectionError("the server closed the connection")
        return chunk


class StreamClient:
    """A WebSocket client on a raw socket, as lean as :class:`Client`: the handshake, then one ``sendall`` per
    message (masked with a zero key, so the payload goes as it is) and its answer framed by its length (a
    keepalive ping from the server, every 20 s, is answered on the way)."""

    def __init__(self, url: str, path: str) -> None:
        host, port = url.removeprefix("http://").split(":")
        self.sock = socket.create_connection((host, int(port)))
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            f"GET {path} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
        )
        data = b""
        while b"\r\n\r\n" not in data:
            data += self._recv()
        head, self.pending = data.split(b"\r\n\r\n", 1)
        if not head.startswith(b"HTTP/1.1 101"):
            raise RuntimeError(f"{path}: {head[:200]!r}")

    def call(self, payload: bytes) -> object:
        self._send(0x81, payload)
        while True:
            self._need(2)
            opcode, length, offset = self.pending[0] & 0x0F, self.pending[1] & 0x7F, 2
            if length == 126:
                self._need(4)
                length, offset = struct.unpack("!H", self.pending[2:4])[0], 4
            elif length == 127:
                self._need(10)
                length, offset = struct.unpack("!Q", self.pending[2:10])[0], 10
            self._need(offset + length)
            answer, self.pending = self.pending[offset : offset + length], self.pending[offset + length :]
            if opcode < 0x8:  # text or binary: the answer
                break
            if opcode == 0x8:
                raise ConnectionError(f"the server closed the stream: {answer[:200]!r}")
            if opcode == 0x9:
                self._send(0x8A, answer)  # a ping: its pong
        if answer.startswith(b'{"status":'):
            raise RuntimeError(f"stream: {answer[:200]!r}")
        return orjson.loads(answer)

    def _send(self, first: int, payload: bytes) -> None:
        n = len(payload)
        if n < 126:
            head = struct.pack("!BB", first, 0x80 | n)
        elif n < 1 << 16:
            head = struct.pack("!BBH", first, 0x80 | 126, n)
        else:
            head = struct.pack("!BBQ", first, 0x80 | 127, n)
        self.sock.sendall(head + b"\0\0\0\0" + payload)

    def _need(self, n: int) -> None:
        while len(self.pending) < n:
            self.pending += self._recv()

    def _recv(self) -> bytes:
        chunk = self.sock.recv(1 << 20)
        if not chunk:
            raise ConnectionError("the server closed the connection")
        return chunk


def stream_latency_samples(url: str, seconds: float) -> list[float]:
    """Seconds per /jacobian round trip over one stream (the body of :func:`latency_samples`' requests; bench/floor.py
    answers its fixed JSON to it)."""
    client = StreamClient(url, "/robots/ur5/stream")
    _, body, _ = request_for("jacobian", np.array([[0.1, -1.0, 1.2, 0.3, 0.5, 0.0]]))
    message = b'{"op":"jacobian",' + body[1:]
    times = []
    end = time.perf_counter() + seconds
    for _ in range(50):
        client.call(message)
    while time.perf_counter() < end:
        t = time.perf_counter()
        client.call(message)
        times.append(time.perf_counter() - t)
    return times


def stream_ratio(post: list[float], stream: list[float], floor: list[float] | None = None) -> dict[str, float]:
    """p50 of a stream round trip against a single POST's, both for one UR5 /jacobian with its pose; with ``floor``
    (bench/floor.py's stream, in the same rounds), its p50 too."""
    p50_post, p50_stream = sorted(post)[len(post) // 2], sorted(stream)[len(stream) // 2]
    row = {"post_p50_ms": p50_post * 1e3, "stream_p50_ms": p50_stream * 1e3, "ratio": p50_stream / p50_post}
    if floor:
        row["floor_p50_ms"] = sorted(floor)[len(floor) // 2] * 1e3
    return row


STREAM_TARGET = 0.5  # the stream's p50 round trip should be at most half a single POST's
FLOOR_TARGET = 1.25  # a single /jacobian's p50 should be at most this times the minimal FastAPI app's
# bench/floor.py on the same uvicorn as the service (httptools, asyncio's loop, the service's WebSocket protocol)
FLOOR_ARGS = ["bench.floor:app", "--http", "httptools", "--loop", "asyncio", "--no-access-log", "--ws-max-queue", "1"]
FLOOR = {"module": "uvicorn", "args": [*FLOOR_ARGS, "--ws", "app.server:GuardedWebSocketProtocol"]}
FLOOR_ASGI = {"module": "uvicorn", "args": [*FLOOR_ARGS, "--ws", "websockets-sansio"]}  # uvicorn's own: every message through ASGI


def request_for(
    endpoint: str, Q: np.ndarray, pose: bool = True, npy_body: bool = False, rates: np.ndarray | None = None
) -> tuple[str, bytes, str]:
    """(path, body, content type) of a request for the configurations ``Q`` (B, 6), encoded as a numpy client
    would: orjson straight from the array, or ``numpy.save`` for an application/x-npy body.

    /inverse-dynamics carries ``rates`` (2, B, 6), q̇ and q̈ per configuration, in a JSON body; an ``.npy``
    body holds the qs only, with one q̇ and q̈ (:data:`ID_QUERY`) in the query string.
    """
    extra: dict[str, object] = {"wrench": [0, 0, 10, 0, 0, 0]} if endpoint == "torques" else {}
    if not pose:
        extra["include_pose"] = False
    path = f"/robots/ur5/{endpoint}"
    if npy_body:
        extra |= ID_QUERY if endpoint == "inverse-dynamics" else {}
        query = "&".join(f"{k}={orjson.dumps(v).decode()}" for k, v in extra.items())
        return f"{path}?{query}" if query else path, to_npy(Q[0] if len(Q) == 1 else Q), "application/x-npy"
    if rates is not None:
        V, A = rates
        extra |= {"qdot": V[0], "qddot": A[0]} if len(Q) == 1 else {"qdots": V, "qddots": A}
    key, value = ("q", Q[0]) if len(Q) == 1 else ("qs", Q)
    return path, orjson.dumps({key: value, **extra}, option=orjson.OPT_SERIALIZE_NUMPY), "application/json"


def latency_samples(url: str, seconds: float) -> list[float]:
    """Seconds per single /jacobian request, one client, back to back."""
    client = Client(url)
    Q = np.array([[0.1, -1.0, 1.2, 0.3, 0.5, 0.0]])
    times = []
    end = time.perf_counter() + seconds
    for _ in range(50):
        client.post(*request_for("jacobian", Q))
    while time.perf_counter() < end:
        t = time.perf_counter()
        client.post(*request_for("jacobian", Q))
        times.append(time.perf_counter() - t)
    return times


def latency_summary(times: list[float]) -> dict[str, float]:
    times = sorted(times)
    return {
        "p50_ms": times[len(times) // 2] * 1e3,
        "p99_ms": times[int(len(times) * 0.99)] * 1e3,
        "requests_per_s": len(times) / sum(times),
    }


def _hammer(url: str, seconds: float, queue: mp.Queue) -> None:
    client = Client(url)
    request = request_for("jacobian", np.array([[0.1, -1.0, 1.2, 0.3, 0.5, 0.0]]))
    for _ in range(20):
        client.post(*request)
    count, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        client.post(*request)
        count += 1
    queue.put(count)


WRK_SCRIPT = """wrk.method = "POST"
wrk.body = '{"q": [0.1, -1.0, 1.2, 0.3, 0.5, 0.0]}'
wrk.headers["Content-Type"] = "application/json"
"""


def throughput_wrk(url: str, concurrency: int, seconds: float) -> float:
    """Requests/s measured by wrk (C, so the client leaves the CPU to the server on a small machine)."""
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as fh:
        fh.write(WRK_SCRIPT)
    target = f"{url}/robots/ur5/jacobian"
    threads = str(min(2, concurrency))
    subprocess.run(
        ["wrk", "-t", threads, "-c", str(concurrency), "-d", "2s", "-s", fh.name, target], check=True, capture_output=True
    )
    out = subprocess.run(
        ["wrk", "-t", threads, "-c", str(concurrency), "-d", f"{max(1, round(seconds))}s", "-s", fh.name, target],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    os.unlink(fh.name)
    return float(next(line.split()[1] for line in out.splitlines() if line.startswith("Requests/sec")))


def throughput(url: str, concurrency: int, seconds: float) -> float:
    """Requests/s at ``concurrency``: wrk where installed, else client processes with keep-alive connections."""
    if shutil.which("wrk"):
        return throughput_wrk(url, concurrency, seconds)
    queue: mp.Queue = mp.Queue()
    procs = [mp.Process(target=_hammer, args=(url, seconds, queue)) for _ in range(concurrency)]
    for p in procs:
        p.start()
    total = sum(queue.get() for _ in procs)
    for p in procs:
        p.join()
    return total / seconds


def batch_rate(
    url: str, endpoint: str, size: int, min_seconds: float, npy: bool = False, pose: bool = True, npy_body: bool = False
) -> float:
    """Configurations/s end to end: encoding the request, the round trip, decoding the answer."""
    client = Client(url)
    rng = np.random.default_rng(size)
    Q = rng.uniform(-3, 3, (size, 6))
    rates = rng.uniform(-1, 1, (2, size, 6)) if endpoint == "inverse-dynamics" else None
    client.post(*request_for(endpoint, Q, pose, npy_body, rates), npy=npy)
    n, elapsed = 0, 0.0
    while elapsed < min_seconds or n < 3:
        t = time.perf_counter()
        client.post(*request_for(endpoint, Q, pose, npy_body, rates), npy=npy)
        elapsed += time.perf_counter() - t
        n += 1
    return n * size / elapsed


def measure_round(url: str, quick: bool) -> dict[str, object]:
    """One round of every service measurement against the server at ``url``."""
    seconds = 1.0 if quick else 2.0
    span = 0.3 if quick else 1.0
    rates = {ep: {str(n): batch_rate(url, ep, n, span) for n in BATCHES} for ep in ENDPOINTS}
    rates["jacobian (no pose)"] = {str(n): batch_rate(url, "jacobian", n, span, pose=False) for n in BATCHES}
    for ep in NPY_ENDPOINTS:
        rates[f"{ep} (npy)"] = {str(n): batch_rate(url, ep, n, span, npy=True) for n in BATCHES}
        rates[f"{ep} (npy in+out)"] = {str(n): batch_rate(url, ep, n, span, npy=True, npy_body=True) for n in BATCHES}
    for ep in DYNAMICS:
        rates[ep] = {str(n): batch_rate(url, ep, n, span) for n in BATCHES}
        rates[f"{ep} (npy)"] = {str(n): batch_rate(url, ep, n, span, npy=True) for n in BATCHES}
        rates[f"{ep} (npy in+out)"] = {str(n): batch_rate(url, ep, n, span, npy=True, npy_body=True) for n in BATCHES}
    return {
        "latency": latency_samples(url, seconds),
        "stream_latency": stream_latency_samples(url, seconds),
        "requests_per_s_c1": throughput(url, 1, seconds),
        "requests_per_s_c8": throughput(url, 8, seconds),
        "batch_configs_per_s": rates,
    }


def measure_services(quick: bool, rounds: int) -> tuple[dict[str, float | None], dict[int, dict[str, object]]]:
    """(in-process peers, service with 1 and 2 workers), measured in alternating rounds so that drift on a
    shared machine hits all of them alike.

    Rates and µs are the best round (as ``timeit`` takes the best repetition: noise only ever slows a run
    down); latency percentiles come from the samples of all rounds together.
    """
    peer_runs = [in_process_us(quick)]
    # The in-process runs loaded Pinocchio and the toolbox into this (client) process. Freeze them out of the
    # cyclic GC, as a lean client would not carry them: otherwise every JSON decode of a big answer pays for
    # collections that rescan those objects (~2× the decode time), and that would be charged to the service.
    gc.collect()
    gc.freeze()
    with ExitStack() as stack:
        urls = {}
        for workers in (1, 2):
            data = Path(stack.enter_context(tempfile.TemporaryDirectory()))
            urls[workers] = stack.enter_context(live_server(data, workers=workers)).url
        floor = stack.enter_context(live_server(Path(stack.enter_context(tempfile.TemporaryDirectory())), **FLOOR)).url
        cores = {w: httpx.get(f"{url}/health", timeout=10).json().get("core", "numpy") for w, url in urls.items()}
        runs: dict[int, list[dict[str, object]]] = {1: [], 2: []}
        floor_times: list[float] = []
        floor_stream: list[float] = []
        for r in range(rounds):
            if r:
                peer_runs.append(in_process_us(quick))
            for workers, url in urls.items():
                runs[workers].append(measure_round(url, quick))
            floor_times += latency_samples(floor, 1.0 if quick else 2.0)
            floor_stream += stream_latency_samples(floor, 1.0 if quick else 2.0)
    peers: dict[str, float | None] = {}
    for key in peer_runs[0]:
        values = [p[key] for p in peer_runs]
        peers[key] = None if None in values else min(v for v in values if v is not None)
    out: dict[int, dict[str, object]] = {}
    for workers, results in runs.items():
        batches: dict[str, dict[str, float]] = {}
        for result in results:
            for ep, row in result["batch_configs_per_s"].items():  # type: ignore[attr-defined]
                best = batches.setdefault(ep, {})
                for n, rate in row.items():
                    best[n] = max(best.get(n, 0.0), rate)
        out[workers] = {
            "core": cores[workers],  # which core computed FK and Jacobians (GET /health; "numpy" before it said)
            "rounds": rounds,
            "latency_c1": latency_summary([t for r in results for t in r["latency"]]),  # type: ignore[attr-defined]
            "stream_vs_post": stream_ratio(
                [t for r in results for t in r["latency"]],  # type: ignore[attr-defined]
                [t for r in results for t in r["stream_latency"]],  # type: ignore[attr-defined]
                floor_stream,
            ),
            "requests_per_s_c1": max(r["requests_per_s_c1"] for r in results),  # type: ignore[type-var]
            "requests_per_s_c8": max(r["requests_per_s_c8"] for r in results),  # type: ignore[type-var]
            "batch_configs_per_s": batches,
        }
    out[0] = {"latency_c1": latency_summary(floor_times)}  # the floor: bench/floor.py
    return peers, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds per worker count (default 3)")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument(
        "--stream-only", action="store_true", help="only the stream row: /jacobian over the stream against a single POST"
    )
    parser.add_argument("--port", type=int, default=None, help="with --stream-only: the server's port (default: a free one)")
    parser.add_argument(
        "--baseline",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --stream-only: also a server of the checkout in DIR (a worktree of another commit), in the same rounds",
    )
    args = parser.parse_args()
    if args.stream_only:
        stream_only(args.rounds, 1.0 if args.quick else 3.0, args.port, args.baseline)
        return

    result: dict[str, object] = {
        "concurrency_client": "wrk" if shutil.which("wrk") else "python processes (install wrk for a lighter client)",
        "when": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "pinocchio": pin.__version__,
    }
    load_before = os.getloadavg()  # the machine may be shared: say how busy it was
    peers, services = measure_services(args.quick, args.rounds)
    result["load_average_1_5_15_min"] = {"start": load_before, "end": os.getloadavg()}
    result.update(peers)
    floor = services.pop(0)["latency_c1"]
    result["floor_latency_c1"] = floor
    result["service"] = {str(w): s for w, s in services.items()}
    result["core"] = services[1]["core"]

    one = services[1]
    rows = one["batch_configs_per_s"]
    ratios: dict[str, float | None] = {}
    for row, (slug, raw_key, rtb_key, rtb_name) in RATIO_ROWS.items():
        rate = rows[row]["1000"]  # type: ignore[index]
        raw, rtb = peers[raw_key], peers[rtb_key]
        ratios[f"batch1000_{slug}_vs_raw_pinocchio"] = None if raw is None else rate * raw / 1e6
        ratios[f"batch1000_{slug}_vs_{rtb_name}"] = None if rtb is None else rate * rtb / 1e6
    raw = peers["raw_pinocchio_jacobian_us"]
    core_ratios: dict[str, float | None] = {}
    for row, slug in CORE_ROWS.items():
        for size in CORE_TARGETS:
            core_ratios[f"batch{size}_jacobian_{slug}_vs_raw_pinocchio"] = (
                None if raw is None else rows[row][size] * raw / 1e6  # type: ignore[index]
            )
    ratios.update(core_ratios)
    ratios["two_workers_vs_one_c8"] = services[2]["requests_per_s_c8"] / one["requests_per_s_c8"]  # type: ignore[operator]
    ratios["single_jacobian_p50_vs_floor"] = one["latency_c1"]["p50_ms"] / floor["p50_ms"]  # type: ignore[index]
    result["ratios"] = ratios

    print(f"machine: {result['machine']}, pinocchio {pin.__version__}, load average {result['load_average_1_5_15_min']}")
    print("in-process µs (raw Pinocchio: per UR5 configuration, batch 1000; toolbox: per PUMA 560 call):")
    for key, value in peers.items():
        print(f"  {key:<32} {'n/a (pip install -e .[bench], or KINSERVE_RTB_PATH)' if value is None else f'{value:.2f}'}")
    for w, s in services.items():
        lat = s["latency_c1"]
        print(
            f"\n{w} worker(s): single /jacobian p50 {lat['p50_ms']:.3f} ms, p99 {lat['p99_ms']:.3f} ms; "  # type: ignore[index]
            f"requests/s c1 {s['requests_per_s_c1']:.0f}, c8 {s['requests_per_s_c8']:.0f}"
        )
        print(f"  {'configs/s':<30}" + "".join(f"{b:>12}" for b in BATCHES))
        for ep, row in s["batch_configs_per_s"].items():  # type: ignore[attr-defined]
            print(f"  {ep:<30}" + "".join(f"{row[str(b)]:>12.0f}" for b in BATCHES))
        print_stream_row(s["stream_vs_post"])  # type: ignore[arg-type]
    print("\nratios:")
    for key, value in ratios.items():
        print(f"  {key:<56} {'n/a' if value is None else f'{value:.3f}'}")
    vs_floor = ratios["single_jacobian_p50_vs_floor"]
    assert vs_floor is not None
    print(
        f"\nsingle /jacobian p50 {one['latency_c1']['p50_ms']:.3f} ms against the minimal FastAPI app's {floor['p50_ms']:.3f} ms "  # type: ignore[index]
        f"(bench/floor.py): {vs_floor:.2f}× ({'meets' if vs_floor <= FLOOR_TARGET else 'misses'} the target ≤ {FLOOR_TARGET}×)"
    )
    print(f"\n/jacobian .npy rows against raw Pinocchio's Python loop (the service's core: {result['core']}):")
    for key, value in core_ratios.items():
        target = CORE_TARGETS[key.removeprefix("batch").split("_")[0]]
        verdict = "n/a" if value is None else f"{value:.2f}× ({'meets' if value >= target else 'misses'} the target ≥ {target}×)"
        print(f"  {key:<56} {verdict}")
    print(f"\n/inverse-dynamics and /mass-matrix .npy both ways against raw Pinocchio's rnea and crba loops (core: {result['core']}):")
    for key, target in DYNAMICS_TARGETS.items():
        value = ratios[key]
        verdict = "n/a" if value is None else f"{value:.2f}× ({'meets' if value >= target else 'misses'} the target ≥ {target}×)"
        print(f"  {key:<56} {verdict}")

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"bench-{datetime.now(UTC):%Y%m%dT%H%M%SZ}.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"written {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")


def print_stream_row(row: dict[str, float]) -> None:
    verdict = "meets" if row["ratio"] <= STREAM_TARGET else "misses"
    print(
        f"  stream /jacobian p50 {row['stream_p50_ms']:.3f} ms vs single POST p50 {row['post_p50_ms']:.3f} ms: "
        f"{row['ratio']:.2f}× ({verdict} the target ≤ {STREAM_TARGET}×)"
    )
    if "floor_p50_ms" in row:
        print_floor(row["floor_p50_ms"])


def print_floor(p50_ms: float) -> None:
    print(f"  stream floor p50 {p50_ms:.3f} ms (bench/floor.py: a fixed 6×6 JSON, taken as read)")


def stream_only(rounds: int, seconds: float, port: int | None, baseline: Path | None = None) -> None:
    """The stream row alone, against one server of 1 worker: POST and stream samples in alternating rounds, with the
    stream's floors in the same rounds (bench/floor.py: on the service's protocol, and on uvicorn's through ASGI).
    With ``baseline``, a server of that checkout beside it, measured in the same rounds, each first every other
    round (on a shared machine, runs one after the other differ more than the two versions may)."""
    floors: dict[str, list[float]] = {"direct": [], "asgi": []}
    with ExitStack() as stack:
        servers = {"": stack.enter_context(live_server(Path(stack.enter_context(tempfile.TemporaryDirectory())), port=port)).url}
        if baseline is not None:
            data = Path(stack.enter_context(tempfile.TemporaryDirectory()))
            servers = {f"{baseline}: ": stack.enter_context(live_server(data, cwd=baseline)).url, "this checkout: ": servers[""]}
        floor_urls = {
            name: stack.enter_context(live_server(Path(stack.enter_context(tempfile.TemporaryDirectory())), **how)).url
            for name, how in (("direct", FLOOR), ("asgi", FLOOR_ASGI))
        }
        samples: dict[str, tuple[list[float], list[float]]] = {name: ([], []) for name in servers}
        for r in range(rounds):
            for name in list(servers) if r % 2 == 0 else list(servers)[::-1]:
                samples[name][0].extend(latency_samples(servers[name], seconds))
                samples[name][1].extend(stream_latency_samples(servers[name], seconds))
            for name, url in floor_urls.items():
                floors[name] += stream_latency_samples(url, seconds)
    print(f"machine: {os.cpu_count()} cpus, load average {os.getloadavg()}; {rounds} rounds of {seconds:g} s")
    for name, (post, stream) in samples.items():
        print(f"{name}{len(post)} POSTs, {len(stream)} stream messages")
        print_stream_row(stream_ratio(post, stream))
    print_floor(sorted(floors["direct"])[len(floors["direct"]) // 2] * 1e3)
    asgi = sorted(floors["asgi"])[len(floors["asgi"]) // 2] * 1e3
    print(f"  stream floor through ASGI p50 {asgi:.3f} ms (bench/floor.py on uvicorn's own WebSocket protocol)")


if __name__ == "__main__":
    main()
