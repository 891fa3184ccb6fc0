"""Benchmark of the dynamics endpoints: /inverse-dynamics and /mass-matrix over loopback HTTP against raw Pinocchio
(and the Robotics Toolbox's DH PUMA 560 ``rne``/``inertia``, when importable) in-process, in one run.

    python bench/dynamics.py            # ~1 minute, table + bench/results/dynamics-<date>.json
    python bench/dynamics.py --quick
    KINSERVE_RTB_PATH=/dir python bench/dynamics.py   # a folder holding roboticstoolbox (appended to sys.path)

UR5, configurations/s end to end (the client encodes with orjson from numpy and decodes with orjson or
``numpy.load``), batch sizes 1 to 10 000: JSON answers, ``.npy`` answers, and ``.npy`` in and out. The
inverse-dynamics requests carry q, q̇ and q̈ per configuration (``qs``, ``qdots``, ``qddots``; an ``.npy`` body
carries the qs, with one q̇ and q̈ in the query). Measured, not asserted.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import orjson
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.registry.registry import Registry  # noqa: E402
from bench import Client, per_call_us  # noqa: E402  (bench/bench.py: this folder is sys.path[0])
from tests.live import live_server  # noqa: E402

BATCHES = (1, 100, 1000, 10_000)
ENDPOINTS = ("inverse-dynamics", "mass-matrix")
VARIANTS = {"json": (False, False), "npy": (True, False), "npy in+out": (True, True)}  # (npy answer, npy body)


def in_process_us(quick: bool) -> dict[str, float | None]:
    """µs per configuration, UR5, batch 1000: Pinocchio's rnea / crba from a Python loop, rneaInParallel (1 thread)."""
    robot = Registry(Path(tempfile.mkdtemp())).builtin("ur5")
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    Q = robot.configurations(rng.uniform(-3, 3, (1000, 6)))
    V, A = rng.uniform(-1, 1, (1000, 6)), rng.uniform(-1, 1, (1000, 6))
    pool = pin.ModelPool(model, 1)
    Qt, Vt, At = Q.T.copy(), V.T.copy(), A.T.copy()
    reps = 3 if quick else 10

    def rnea() -> None:
        for q, v, a in zip(Q, V, A, strict=True):
            pin.rnea(model, data, q, v, a)

    def crba() -> None:
        for q in Q:
            pin.crba(model, data, q)

    out: dict[str, float | None] = {
        "pinocchio_rnea_us": per_call_us(rnea, reps) / len(Q),
        "pinocchio_rnea_parallel_us": per_call_us(lambda: pin.rneaInParallel(1, pool, Qt, Vt, At), reps) / len(Q),
        "pinocchio_crba_us": per_call_us(crba, reps) / len(Q),
        "rtb_puma_rne_us": None,
        "rtb_puma_inertia_us": None,
    }
    path = os.environ.get("KINSERVE_RTB_PATH")
    if path and path not in sys.path:
        sys.path.append(path)
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return out
    puma = rtb.models.DH.Puma560()
    q, z = puma.qn, np.full(6, 0.1)
    out["rtb_puma_rne_us"] = per_call_us(lambda: puma.rne(q, z, z), 20 if quick else 200)
    out["rtb_puma_inertia_us"] = per_call_us(lambda: puma.inertia(q), 20 if quick else 200)
    return out


def request_for(endpoint: str, Q: np.ndarray, npy_body: bool) -> tuple[str, bytes, str]:
    path = f"/robots/ur5/{endpoint}"
    rng = np.random.default_rng(len(Q))
    if npy_body:
        buffer = io.BytesIO()
        np.save(buffer, Q[0] if len(Q) == 1 else Q)
        query = "?qdot=[0.1,0.2,0.3,0.1,0.2,0.3]&qddot=[1,0,1,0,1,0]" if endpoint == "inverse-dynamics" else ""
        return path + query, buffer.getvalue(), "application/x-npy"
    if len(Q) == 1:
        body: dict[str, object] = {"q": Q[0]}
        if endpoint == "inverse-dynamics":
            body |= {"qdot": rng.uniform(-1, 1, 6), "qddot": rng.uniform(-1, 1, 6)}
    else:
        body = {"qs": Q}
        if endpoint == "inverse-dynamics":
            body |= {"qdots": rng.uniform(-1, 1, Q.shape), "qddots": rng.uniform(-1, 1, Q.shape)}
    return path, orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY), "application/json"


def batch_rate(url: str, endpoint: str, size: int, min_seconds: float, npy: bool, npy_body: bool) -> float:
    """Configurations/s end to end: encoding the request, the round trip, decoding the answer."""
    client = Client(url)
    Q = np.random.default_rng(size).uniform(-3, 3, (size, 6))
    client.post(*request_for(endpoint, Q, npy_body), npy=npy)
    n, elapsed = 0, 0.0
    while elapsed < min_seconds or n < 3:
        t = time.perf_counter()
        client.post(*request_for(endpoint, Q, npy_body), npy=npy)
        elapsed += time.perf_counter() - t
        n += 1
    return n * size / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    peers = in_process_us(args.quick)
    span = 0.3 if args.quick else 1.0
    rates: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as data, live_server(Path(data), workers=1) as server:
        for endpoint in ENDPOINTS:
            for variant, (npy, npy_body) in VARIANTS.items():
                rates[f"{endpoint} ({variant})"] = {str(n): batch_rate(server.url, endpoint, n, span, npy, npy_body) for n in BATCHES}
    raw = {"inverse-dynamics": peers["pinocchio_rnea_us"], "mass-matrix": peers["pinocchio_crba_us"]}
    print("in-process, µs per configuration (UR5, batch 1000):")
    for key, value in peers.items():
        print(f"  {key:28s} {'n/a' if value is None else f'{value:8.2f}'}")
    print(f"\nservice, configurations/s (1 worker)   {''.join(f'{n:>11}' for n in BATCHES)}   ×raw@1000")
    for row, values in rates.items():
        base = raw[row.split(" (")[0]]
        ratio = values["1000"] * (base or 0) / 1e6
        print(f"  {row:36s} {''.join(f'{values[str(n)]:11.0f}' for n in BATCHES)}   {ratio:8.2f}")
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    out = ROOT / "bench" / "results" / f"dynamics-{stamp}.json"
    record = {"when": stamp, "machine": platform.platform(), "cpus": os.cpu_count(), "in_process_us": peers, "configs_per_s": rates}
    out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"\nwrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
