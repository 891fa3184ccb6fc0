"""Bounded load test on loopback: many clients, mixed endpoints and robots, some bad requests.

    python bench/load.py                      # 32 clients for 30 s against a fresh server
    python bench/load.py --clients 8 --seconds 5
    python bench/load.py --attack             # the same load with attackers running beside it
    python bench/load.py --latency            # one request at a time: guarded httptools vs plain httptools vs h11

Starts its own server (on 127.0.0.1 only), runs a fixed mix for a fixed time,
then stops. Reports requests/s, p50/p99 latency, unexpected answers (any 5xx,
or a status other than the one each request should get) and the server's
resident memory before, during (every 5 s) and after, and its growth over
the second half of the run. Exits non-zero on any unexpected answer.

``--attack`` first runs the load alone for up to 10 s (its p99 is reported
beside the attacked one), then runs, in a separate process for the same time
as the load: 4 header flooders (one endless header line per connection, as
fast as the socket takes it), 200 slowloris connections (a request head sent
a byte every 2 s), one thread per request-level attack, each sending its
request again and again and expecting a 4xx, and the attacks that only harm
many at once: 100 connections that ask a 64-joint chain's Jacobian at 6 000
configurations (a 49 MB answer) and never read it, 8 clients sending 13 MB
``/fk`` bodies, 4 clients sending ``/ik`` batches of 10 000 targets (413), 2
connections sending HEAD after HEAD; a ``/health`` prober runs in a process of its own. It reports the
well-behaved clients' p50/p99, the statuses each attack got, the 5xx total
(must be 0; a 503 with ``Retry-After`` is a budget answering, not counted),
``/health``'s p99 (must stay under 250 ms) and the server's peak RSS (must
stay under ``--max-rss-mb``, default 2048); it exits non-zero otherwise. On this shared machine the server runs with an address-space
limit and is killed if its RSS passes the bound (the report then names the
attacks in flight).
"""

from __future__ import annotations

import argparse
import http.client
import json
import multiprocessing
import os
import queue
import resource
import signal
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager, nullcontext
from pathlib import Path

import numpy as np
import orjson

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.attacks import (  # noqa: E402
    CHAIN64,
    SlowlorisReport,
    SlowReaderReport,
    flood_headers,
    head_flood,
    probe_health,
    repeat_posts,
    request_attacks,
    slow_readers,
    slowloris,
    sum_attacks,
)
from tests.live import LiveServer, live_server, rss_kib  # noqa: E402

DOF = {"ur5": 6, "panda": 8, "puma560": 6, "pr2": 20, "planar2": 2, "kinova": 6}


def mix(rng: np.random.Generator) -> list[tuple[str, bytes, int]]:
    """(path, body, expected status): good requests of every kind and a share of bad ones."""
    out: list[tuple[str, bytes, int]] = []
    for name, dof in DOF.items():
        q = rng.uniform(-1, 1, dof).tolist()
        qs = rng.uniform(-1, 1, (50, dof)).tolist()
        out += [
            (f"/robots/{name}/fk", orjson.dumps({"q": q, "frames": "all"}), 200),
            (f"/robots/{name}/jacobian", orjson.dumps({"q": q}), 200),
            (f"/robots/{name}/jacobian", orjson.dumps({"qs": qs, "reference": "local"}), 200),
            (f"/robots/{name}/velocity", orjson.dumps({"q": q, "qdot": q}), 200),
            (f"/robots/{name}/inverse-velocity", orjson.dumps({"q": q, "twist": [0.1, 0, 0, 0, 0, 0], "method": "dls"}), 200),
            (f"/robots/{name}/torques", orjson.dumps({"qs": qs, "wrench": [0, 0, 5, 0, 0, 0]}), 200),
            (f"/robots/{name}/conditioning", orjson.dumps({"q": q}), 200),
            # bad ones: wrong length, unknown frame, non-finite number, malformed JSON
            (f"/robots/{name}/jacobian", orjson.dumps({"q": q[:-1]}), 422),
            (f"/robots/{name}/jacobian", orjson.dumps({"q": q, "frame": "nowhere"}), 404),
            (f"/robots/{name}/torques", b'{"q": ' + orjson.dumps(q)[:-1] + b', NaN], "wrench": [0,0,0,0,0,0]}', 422),
            (f"/robots/{name}/fk", b'{"q": [', 422),
        ]
    out += [
        ("/robots/nonexistent/fk", orjson.dumps({"q": [0]}), 404),
        ("/robots", orjson.dumps({"urdf": '<!DOCTYPE x [<!ENTITY a "b">]><robot name="x"/>'}), 422),
        ("/transforms/twist", orjson.dumps({"pose": {"rpy": [0.1, 0.2, 0.3]}, "twist": [1, 2, 3, 4, 5, 6]}), 200),
    ]
    return out


def client(url: str, requests: list[tuple[str, bytes, int]], until: float, seed: int, sink: list) -> None:
    host, port = url.removeprefix("http://").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=30)
    rng = np.random.default_rng(seed)
    latencies: list[float] = []
    unexpected: list[tuple] = []
    while time.perf_counter() < until:
        path, body, expected = requests[int(rng.integers(len(requests)))]
        t = time.perf_counter()
        try:
            conn.request("POST", path, body, {"content-type": "application/json"})
            response = conn.getresponse()
            response.read()
            status = response.status
        except (OSError, http.client.HTTPException) as exc:
            unexpected.append((path, repr(exc)))
            conn = http.client.HTTPConnection(host, int(port), timeout=30)
            time.sleep(0.05)  # a server that is gone is not hammered
            continue
        latencies.append(time.perf_counter() - t)
        if status != expected:
            unexpected.append((path, status, expected))
    sink.append((latencies, unexpected))


def run(url: str, requests: list[tuple[str, bytes, int]], clients: int, seconds: float, sink: list) -> float:
    until = time.perf_counter() + seconds
    threads = [threading.Thread(target=client, args=(url, requests, until, i, sink)) for i in range(clients)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return time.perf_counter() - start


ATTACK_AS_BYTES = 8 << 30  # the attacked server's address-space limit: a runaway allocation fails instead of filling the machine
HEALTH_P99_BOUND_S = 0.25  # with --attack: /health's p99 under every attack at once


def repeat_attack(port: int, path: str, body: bytes, content_type: str, until: float, in_flight: dict, name: str) -> dict:
    """Send one attack again and again until ``until``; statuses counted, the slowest answer kept."""
    statuses: Counter[str] = Counter()
    slowest = 0.0
    while time.monotonic() < until:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        t = time.perf_counter()
        in_flight[name] = time.monotonic()
        try:
            conn.request("POST", path, body, {"content-type": content_type})
            response = conn.getresponse()
            answer = response.read()
            retry = response.status == 503 and response.getheader("retry-after") is not None
            statuses["503 retry-after" if retry else str(response.status)] += 1
            if path == "/robots" and response.status < 300:  # unload it, so the next upload does the work again
                robot_id = orjson.loads(answer)["id"]
                conn.request("DELETE", f"/robots/{robot_id}")
                conn.getresponse().read()
        except (OSError, http.client.HTTPException) as exc:
            statuses[type(exc).__name__] += 1
            time.sleep(0.2)
        finally:
            in_flight.pop(name, None)
            conn.close()
        slowest = max(slowest, time.perf_counter() - t)
    return {"statuses": dict(statuses), "slowest_s": round(slowest, 2)}


def attackers(port: int, seconds: float, chain64_id: str, only: str, out: multiprocessing.Queue) -> None:
    """The attack process: header flooders, slowloris and the request attacks, all for ``seconds``; results on ``out``."""
    until = time.monotonic() + seconds
    results: dict[str, object] = {}
    in_flight: dict[str, float] = {}
    floods: list[Counter[str]] = []
    loris: list[SlowlorisReport] = []

    def reporter() -> None:  # names of the attacks in flight, for a report written after the server is killed
        while time.monotonic() < until:
            out.put(("in_flight", sorted(in_flight)))
            time.sleep(0.5)

    threads = [threading.Thread(target=lambda: floods.append(flood_headers(port, until))) for _ in range(4)]
    threads.append(threading.Thread(target=lambda: loris.append(slowloris(port, 200, until, byte_every=2.0))))
    chosen = {n: a for n, a in request_attacks(chain64_id).items() if not only or any(w in n for w in only.split(","))}
    for name, (path, body, ctype) in chosen.items():
        threads.append(
            threading.Thread(
                target=lambda n=name, p=path, b=body, c=ctype: results.update(
                    {n: repeat_attack(port, p, b, c, until, in_flight, n)}
                )
            )
        )
    sums = sum_attacks(chain64_id)
    readers: list[SlowReaderReport] = []
    posts: dict[str, list[Counter[str]]] = {}
    heads: list[Counter[str]] = []
    for name, (path, body) in sums.items():
        if only and not any(w in name for w in only.split(",")):
            continue
        if name.startswith("slow readers"):
            threads.append(threading.Thread(target=lambda p=path, b=body: readers.append(slow_readers(port, p, b, 100, until))))
            continue
        posts[name] = []
        for _ in range(8 if name.startswith("big bodies") else 4):
            threads.append(threading.Thread(target=lambda n=name, p=path, b=body: posts[n].append(repeat_posts(port, p, b, until))))
    threads += [threading.Thread(target=lambda: heads.append(head_flood(port, until))) for _ in range(2)]
    threads.append(threading.Thread(target=reporter, daemon=True))
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=seconds + 60)
    summary: dict[str, object] = {"header flood": dict(sum(floods, Counter()))}
    for reader in readers:
        summary["slow readers jacobian chain64 x6000"] = {"statuses": dict(reader.answers), "unread 200s ended": dict(reader.unread)}
    for name, counters in posts.items():
        summary[name] = {"statuses": dict(sum(counters, Counter()))}
    summary["head flood"] = {"statuses": dict(sum(heads, Counter()))}
    for report in loris:
        closed = report.closed_after
        summary["slowloris"] = {
            "closed": len(closed),
            "closed_after_s": [round(min(closed), 2), round(max(closed), 2)] if closed else None,
            "open_at_end": len(report.open_at_end),
            "oldest_open_at_end_s": round(max(report.open_at_end, default=0), 2),
        }
    summary.update(results)
    out.put(("done", summary))


def prober(port: int, seconds: float, out: multiprocessing.Queue) -> None:
    """``GET /health`` every 20 ms for ``seconds``, in a process of its own (a thread beside the attackers or the
    clients would time their GIL too); its latencies' summary on ``out``."""
    latencies, statuses = probe_health(port, time.monotonic() + seconds)
    percentile = lambda p: round(float(np.percentile(latencies, p)) * 1e3, 1) if latencies else None  # noqa: E731
    out.put({"statuses": dict(statuses), "p50_ms": percentile(50), "p99_ms": percentile(99), "max_ms": percentile(100)})


@contextmanager
def probing(port: int, seconds: float, into: dict) -> Iterator[None]:
    """Run :func:`prober` for ``seconds`` beside the block; its summary lands in ``into["health probe"]``."""
    out: multiprocessing.Queue = multiprocessing.get_context("spawn").Queue()
    process = multiprocessing.get_context("spawn").Process(target=prober, args=(port, seconds, out))
    process.start()
    try:
        yield
    finally:
        try:
            into["health probe"] = out.get(timeout=seconds + 60)
        except queue.Empty:
            into["health probe"] = {}
        process.join(timeout=10)


class AttackResults:
    """Reads the attack process's queue while the load runs: the attacks in flight (until the server is killed), then the results."""

    def __init__(self, out: multiprocessing.Queue, process: multiprocessing.process.BaseProcess, killed: list[int]) -> None:
        self.in_flight: list[str] = []
        self._report: dict = {}
        self._thread = threading.Thread(target=self._read, args=(out, process, killed))
        self._thread.start()

    def _read(self, out: multiprocessing.Queue, process: multiprocessing.process.BaseProcess, killed: list[int]) -> None:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            try:
                kind, value = out.get(timeout=1)
            except queue.Empty:
                if not process.is_alive():
                    return
                continue
            if kind == "in_flight" and not killed:
                self.in_flight = value
            elif kind == "done":
                self._report = value
                return

    def result(self) -> dict:
        self._thread.join(timeout=120)
        return self._report


@contextmanager
def address_space_limit(limit: int) -> Iterator[None]:
    """Lower this process's soft RLIMIT_AS while a child is started (the child keeps it), then restore it."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def latency(args: argparse.Namespace) -> None:
    """Single-request latency, one at a time on a keep-alive connection: kinserve vs plain uvicorn httptools vs h11."""
    uvicorn_args = ["app.main:create_app", "--factory", "--log-level", "warning", "--no-access-log", "--http"]
    variants = {
        "kinserve (httptools + guard)": {},
        "uvicorn httptools (no guard)": {"module": "uvicorn", "args": [*uvicorn_args, "httptools"]},
        "uvicorn h11": {"module": "uvicorn", "args": [*uvicorn_args, "h11"]},
    }
    probes = [("GET", "/health", b""), ("POST", "/robots/ur5/jacobian", b'{"q":[0,0,0,0,0,0]}')]
    samples: dict[tuple[str, str], list[float]] = {(v, p): [] for v in variants for _, p, _ in probes}
    with tempfile.TemporaryDirectory() as data, ExitStack() as stack:
        conns = {}
        for name, kw in variants.items():
            server: LiveServer = stack.enter_context(live_server(Path(data) / name.split()[0], **kw))
            conns[name] = http.client.HTTPConnection(*server.url.removeprefix("http://").split(":"))
        for _ in range(args.rounds):  # rounds interleave the servers, so drift on this shared machine hits them alike
            for name, conn in conns.items():
                for method, path, body in probes:
                    for i in range(args.requests + 50):
                        t = time.perf_counter()
                        conn.request(method, path, body, {"content-type": "application/json"})
                        response = conn.getresponse()
                        response.read()
                        if i >= 50:  # the first ones warm up
                            samples[(name, path)].append(time.perf_counter() - t)
                        assert response.status == 200, (name, path, response.status)
    report = {
        f"{name} {path}": {f"p{p}_us": round(float(np.percentile(lat, p)) * 1e6) for p in (50, 99)}
        for (name, path), lat in samples.items()
    }
    print(json.dumps(report, indent=2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clients", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--warmup", type=float, default=10.0, help="seconds of the same load before RSS is read")
    parser.add_argument("--attack", action="store_true", help="run the attackers beside the load (see above)")
    parser.add_argument("--max-rss-mb", type=float, default=2048, help="with --attack: the peak RSS bound")
    parser.add_argument(
        "--attacks", default="", help="with --attack: only the request attacks whose names contain one of these (comma-separated)"
    )
    parser.add_argument("--latency", action="store_true", help="single-request latency of three server setups")
    parser.add_argument("--rounds", type=int, default=4, help="with --latency: rounds over the servers")
    parser.add_argument("--requests", type=int, default=500, help="with --latency: requests per endpoint per round")
    args = parser.parse_args()
    if args.latency:
        latency(args)
        return
    requests = mix(np.random.default_rng(0))
    with tempfile.TemporaryDirectory() as data, ExitStack() as stack:
        with address_space_limit(ATTACK_AS_BYTES) if args.attack else nullcontext():
            server = stack.enter_context(live_server(Path(data), workers=args.workers))
        warm = http.client.HTTPConnection(*server.url.removeprefix("http://").split(":"))
        for path, body, _ in requests:  # build every model once before measuring memory
            warm.request("POST", path, body, {"content-type": "application/json"})
            warm.getresponse().read()
        run(server.url, requests, args.clients, args.warmup, [])  # every worker thread builds its pin.Data once
        samples: list[int] = []
        stop = threading.Event()
        killed: list[int] = []

        def sample() -> None:  # RSS every second: a leak grows steadily, warm-up levels off
            while not stop.wait(0.25 if args.attack else 1.0):
                rss = rss_kib(server.pid)
                samples.append(rss)
                if args.attack and rss > args.max_rss_mb * 1024 and not killed:
                    killed.append(rss)
                    os.kill(server.pid, signal.SIGKILL)  # this machine is shared: end a runaway at the bound

        sampler = threading.Thread(target=sample)
        alone: list = []
        health_alone: dict = {}
        port = int(server.url.rsplit(":", 1)[1])
        if args.attack:  # the same load without attackers first, for its p99 beside the attacked one
            seconds = min(args.seconds, 10.0)
            with probing(port, seconds, health_alone):
                run(server.url, requests, args.clients, seconds, alone)
        rss_before = rss_kib(server.pid)
        attack = None
        drain: AttackResults | None = None
        if args.attack:
            chain = http.client.HTTPConnection(*server.url.removeprefix("http://").split(":"))
            chain.request("POST", "/robots", orjson.dumps(CHAIN64), {"content-type": "application/json"})
            chain64_id = orjson.loads(chain.getresponse().read())["id"]
            out: multiprocessing.Queue = multiprocessing.get_context("spawn").Queue()
            attack = multiprocessing.get_context("spawn").Process(
                target=attackers, args=(port, args.seconds, chain64_id, args.attacks, out)
            )
            attack.start()
            drain = AttackResults(out, attack, killed)
        sampler.start()
        sink: list = []
        health_attacked: dict = {}
        with probing(port, args.seconds, health_attacked) if args.attack else nullcontext():
            elapsed = run(server.url, requests, args.clients, args.seconds, sink)
        attack_report = drain.result() if drain is not None else {}
        in_flight = drain.in_flight if drain is not None else []
        if attack is not None:
            attack.join(timeout=10)
            if attack.is_alive():
                attack.kill()
        stop.set()
        sampler.join()
        rss_after = rss_kib(server.pid)
        log_tail = [line for line in server.stderr.read_text(errors="replace").splitlines() if line.strip()][-12:]
    latencies = np.sort(np.concatenate([np.array(lat) for lat, _ in sink if lat]))
    unexpected = [u for _, us in sink for u in us]
    report = {
        "clients": args.clients,
        "seconds": round(elapsed, 1),
        "workers": args.workers,
        "requests": int(latencies.size),
        "requests_per_s": round(latencies.size / elapsed, 1),
        "p50_ms": round(float(np.percentile(latencies, 50)) * 1e3, 2),
        "p99_ms": round(float(np.percentile(latencies, 99)) * 1e3, 2),
        "unexpected": len(unexpected),
        "rss_kib_before": rss_before,
        "rss_kib_after": rss_after,
        "rss_kib_second_half_growth": samples[-1] - samples[len(samples) // 2] if samples else None,
        "rss_kib_every_5s": samples[4::5] if not args.attack else samples[19::20],
    }
    failed = bool(unexpected)
    if args.attack:
        five = sum(1 for u in unexpected if len(u) == 3 and u[1] >= 500)
        five += sum(
            n
            for a in attack_report.values()
            if isinstance(a, dict) and "statuses" in a
            for s, n in a["statuses"].items()
            if s.isdigit() and int(s) >= 500
        )
        peak = max(samples, default=rss_after)
        alone_latencies = np.concatenate([np.array(lat) for lat, _ in alone if lat])
        health = health_attacked.get("health probe", {})
        report |= {
            "p99_ms_without_attackers": round(float(np.percentile(alone_latencies, 99)) * 1e3, 2),
            "health": health,
            "health_without_attackers": health_alone.get("health probe"),
            "health_p99_bound_ms": HEALTH_P99_BOUND_S * 1e3,
            "attacks": attack_report,
            "5xx": five,
            "rss_kib_peak": peak,
            "rss_kib_bound": int(args.max_rss_mb * 1024),
            "server_killed_at_rss_bound": bool(killed),
            "attacks_in_flight_when_killed": in_flight if killed else None,
        }
        slow_health = health.get("p99_ms") is None or health["p99_ms"] > HEALTH_P99_BOUND_S * 1e3
        failed = failed or five > 0 or peak > args.max_rss_mb * 1024 or bool(killed) or not attack_report or slow_health
    print(json.dumps(report, indent=2))
    for u in unexpected[:10]:
        print("unexpected:", u)
    if failed and args.attack:
        print("server log, last lines:", *log_tail, sep="\n  ")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
