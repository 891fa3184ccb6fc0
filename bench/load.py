"""Bounded load test on loopback: many clients, mixed endpoints and robots, some bad requests.

    python bench/load.py                      # 32 clients for 30 s against a fresh server
    python bench/load.py --clients 8 --seconds 5

Starts its own server (on 127.0.0.1 only), runs a fixed mix for a fixed time,
then stops. Reports requests/s, p50/p99 latency, unexpected answers (any 5xx,
or a status other than the one each request should get) and the server's
resident memory before, during (every 5 s) and after, and its growth over
the second half of the run. Exits non-zero on any unexpected answer.
"""

from __future__ import annotations

import argparse
import http.client
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import orjson

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.live import live_server, rss_kib  # noqa: E402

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
    latencies, unexpected = [], []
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clients", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--warmup", type=float, default=10.0, help="seconds of the same load before RSS is read")
    args = parser.parse_args()
    requests = mix(np.random.default_rng(0))
    with tempfile.TemporaryDirectory() as data, live_server(Path(data), workers=args.workers) as server:
        warm = http.client.HTTPConnection(*server.url.removeprefix("http://").split(":"))
        for path, body, _ in requests:  # build every model once before measuring memory
            warm.request("POST", path, body, {"content-type": "application/json"})
            warm.getresponse().read()
        run(server.url, requests, args.clients, args.warmup, [])  # every worker thread builds its pin.Data once
        samples: list[int] = []
        stop = threading.Event()

        def sample() -> None:  # RSS every second: a leak grows steadily, warm-up levels off
            while not stop.wait(1.0):
                samples.append(rss_kib(server.pid))

        sampler = threading.Thread(target=sample)
        rss_before = rss_kib(server.pid)
        sampler.start()
        sink: list = []
        elapsed = run(server.url, requests, args.clients, args.seconds, sink)
        stop.set()
        sampler.join()
        rss_after = rss_kib(server.pid)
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
        "rss_kib_every_5s": samples[4::5],
    }
    print(json.dumps(report, indent=2))
    for u in unexpected[:10]:
        print("unexpected:", u)
    sys.exit(1 if unexpected else 0)


if __name__ == "__main__":
    main()
