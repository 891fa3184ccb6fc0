"""From which batch size the client's .npy transport beats JSON (sets kinserve.client.NPY_MIN_BATCH).

Runs a live server (1 worker) and times, per batch size B, the client's ``jacob0`` (answer B×6×6) and
``fkine`` (B×4×4) with JSON both ways and with .npy both ways: median of ``--repeat`` calls, end to end
(encode, HTTP over loopback, server, decode into numpy). ``python bench/client_npy.py``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from kinserve import Client  # noqa: E402
from tests.live import live_server  # noqa: E402

SIZES = [1, 2, 4, 8, 16, 32, 64, 128, 256, 1000]


def median_ms(call: object, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        call()  # type: ignore[operator]
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=40)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    with live_server(Path(tempfile.mkdtemp(prefix="kinserve-bench-"))) as server:
        json_client, npy_client = Client(server.url, npy_min_batch=10**9), Client(server.url, npy_min_batch=1)
        print(f"{'B':>5} {'jacob0 JSON':>12} {'jacob0 npy':>11} {'fkine JSON':>11} {'fkine npy':>10}  (ms, median of {args.repeat})")
        for B in SIZES:
            Q = rng.uniform(-3, 3, (B, 6))
            row = []
            for method in ("jacob0", "fkine"):
                for client in (json_client, npy_client):
                    robot = client.robot("ur5")
                    getattr(robot, method)(Q)  # warm: the model is built, the connection open
                    row.append(median_ms(lambda robot=robot, method=method, Q=Q: getattr(robot, method)(Q), args.repeat))
            print(f"{B:>5} {row[0]:>12.2f} {row[1]:>11.2f} {row[2]:>11.2f} {row[3]:>10.2f}")
        json_client.close()
        npy_client.close()


if __name__ == "__main__":
    main()
