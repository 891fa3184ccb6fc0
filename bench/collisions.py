"""Collision benchmark: the service's /collisions over HTTP against Pinocchio's computeCollisions in a Python loop,
mesh distances against convex hulls, and collision-aware IK against plain IK.

    python bench/collisions.py            # ~1 minute; a table and bench/results/collisions-<date>.json
    python bench/collisions.py --quick    # fewer repeats and IK targets (the /collisions rows' batch stays 1000)

Rows (all measured in this one run, on this machine):

* ``/collisions`` on panda (its SRDF's 44 pairs, meshes), a batch of 1000 configurations drawn within the limits,
  `.npy` both ways and JSON both ways, against ``pin.computeCollisions(model, data, geom, geom_data, q)`` over the
  same configurations in a Python loop in this process: configurations per second and the ratio, on a server whose
  compiled core checks on one thread (``KINSERVE_THREADS=1``; target ≥ 0.8×) and on one with the default settings,
  where a batch alone takes the worker's cores (or ``--threads`` threads; target ≥ 1.5×).
* Distances on panda: the service's mesh distances (``distance: true``) per configuration, against coal's
  distances between the meshes' convex hulls, and how far apart they are (a hull contains its mesh, so its
  distance is never larger).
* Collision-aware IK on ur5 and panda over a table top (a box under the base's plane): targets from random
  collision-free configurations (so a collision-free solution exists), success % (a success that is also
  collision-free, checked by /collisions) and ms per target, with and without ``avoid_collisions``; on all such
  targets and on those whose tip is within 20 cm of the table top ("low": the elbow often ends in the table), with
  the default 50 restarts and with 3 (the page's gizmo).

    python bench/collisions.py --ik-only --port 34123   # the IK rows alone, the server on that port
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import coal
import httpx
import numpy as np
import orjson
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.kinematics import ik  # noqa: E402
from app.kinematics.collision import collision_model, transform  # noqa: E402
from app.registry.registry import Registry  # noqa: E402
from bench import Client  # noqa: E402  (bench/bench.py, next to this script)
from kinserve.npy import to_npy  # noqa: E402
from tests.live import live_server  # noqa: E402

TABLE = [{"shape": "box", "size": [2.0, 2.0, 0.05], "pose": {"translation": [0.0, 0.0, -0.03]}, "name": "table"}]
BATCH = 1000  # configurations of the /collisions rows
BATCH_REPEAT = 15  # rounds of them (~50 ms each), the best of each row kept: on a shared machine the least disturbed
TARGET, THREADED_TARGET = 0.8, 1.5  # /collisions over HTTP against the raw loop: on one thread, with the core's threads


def best_of(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def collision_rates(client: Client, registry: Registry, batch: int, repeat: int) -> dict[str, float]:
    robot = registry.builtin("panda")
    cm = collision_model(robot)
    assert not isinstance(cm, Exception)
    Q = ik.Limits.of(robot).random(np.random.default_rng(0), np.zeros((batch, robot.dof)))
    qs = robot.configurations(Q)
    data, gdata = robot.model.createData(), pin.GeometryData(cm.geometry)

    def raw() -> None:
        for q in qs:
            pin.computeCollisions(robot.model, data, cm.geometry, gdata, q, False)

    npy_body, json_body = to_npy(Q), orjson.dumps({"qs": Q.tolist()})
    served = client.post("/robots/panda/collisions", npy_body, "application/x-npy", npy=True)
    raw()
    expected = [any(gdata.collisionResults[k].isCollision() for k in range(len(cm.pair_links)))]  # the last q
    assert bool(np.asarray(served)[-1]) == expected[0], "the service and the raw loop disagree"
    # in alternating rounds, the best of each: on a shared machine every row gets the same chance at a quiet moment
    rounds = [
        (best_of(raw, 1), best_of(lambda: client.post("/robots/panda/collisions", npy_body, "application/x-npy", npy=True), 1),
         best_of(lambda: client.post("/robots/panda/collisions", json_body), 1))
        for _ in range(repeat)
    ]
    t_raw, t_npy, t_json = (min(column) for column in zip(*rounds, strict=True))
    return {
        "batch": batch,
        "raw_per_s": batch / t_raw,
        "npy_per_s": batch / t_npy,
        "json_per_s": batch / t_json,
        "npy_ratio": t_raw / t_npy,
        "json_ratio": t_raw / t_json,
        "colliding_pct": 100.0 * float(np.mean(np.asarray(served))),
    }


def hull_distances(client: Client, registry: Registry, count: int) -> dict[str, float]:
    """Mesh distances from the service against coal's distances between the meshes' convex hulls."""
    robot = registry.builtin("panda")
    cm = collision_model(robot)
    assert not isinstance(cm, Exception)
    rng = np.random.default_rng(1)
    Q = ik.Limits.of(robot).random(rng, np.zeros((count, robot.dof)))
    t0 = time.perf_counter()
    answer = client.post("/robots/panda/collisions", orjson.dumps({"qs": Q.tolist(), "distance": True}))
    t_mesh = (time.perf_counter() - t0) / count
    assert isinstance(answer, dict)
    hulls = []
    for obj in cm.geometry.geometryObjects:
        shape = obj.geometry.clone()  # the meshes are shared by every robot that names them: never change them
        if isinstance(shape, coal.BVHModelBase):
            shape.buildConvexRepresentation(False)
            shape = shape.convex
        hulls.append(shape)
    data, gdata = robot.model.createData(), pin.GeometryData(cm.geometry)
    gaps, t_hull = [], 0.0
    for b, q in enumerate(robot.configurations(Q)):
        pin.updateGeometryPlacements(robot.model, data, cm.geometry, gdata, q)
        placed = [transform(X) for X in gdata.oMg]
        t1 = time.perf_counter()
        best = np.inf
        for pair in cm.geometry.collisionPairs:
            res = coal.DistanceResult()
            best = min(best, coal.distance(hulls[pair.first], placed[pair.first], hulls[pair.second], placed[pair.second], coal.DistanceRequest(), res))
        t_hull += time.perf_counter() - t1
        mesh = answer["min_distance"][b]
        if mesh > 0:
            gaps.append(mesh - max(best, 0.0))
    return {
        "configurations": count,
        "mesh_ms": 1e3 * t_mesh,
        "hull_ms": 1e3 * t_hull / count,
        "mesh_minus_hull_mean_mm": 1e3 * float(np.mean(gaps)),
        "mesh_minus_hull_min_mm": 1e3 * float(np.min(gaps)),
    }


LOW = 0.2  # m: a "low" target's tip is at most this far above the table top


def free_targets(client: Client, registry: Registry, name: str, count: int, low: bool = False) -> list[dict[str, object]]:
    """Tip poses of random configurations that are collision-free over the table (``low``: tips below LOW)."""
    robot = registry.builtin(name)
    rng = np.random.default_rng(2)
    Q = ik.Limits.of(robot).random(rng, np.zeros(((40 if low else 4) * count, robot.dof)))
    answer = client.post(f"/robots/{name}/collisions", orjson.dumps({"qs": Q.tolist(), "obstacles": TABLE}))
    assert isinstance(answer, dict)
    free = Q[~np.array(answer["in_collision"])]
    poses = client.post(f"/robots/{name}/fk", orjson.dumps({"qs": free.tolist()}))
    assert isinstance(poses, dict)
    matrices = [next(iter(p.values()))["matrix"] for p in poses["poses"]]
    return [{"matrix": m} for m in matrices if not low or m[2][3] < LOW][:count]


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system, every thread) the process ``pid`` has used so far, s: on a machine shared with other
    work the server's CPU time per target moves far less than the wall time does."""
    pids = [pid, *map(int, Path(f"/proc/{pid}/task/{pid}/children").read_text().split())]  # and its workers, if any
    total = 0
    for p in pids:
        fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def ik_rows(client: Client, registry: Registry, count: int, repeat: int, pid: int) -> dict[str, dict[str, float]]:
    """Success %, ms per target (the best of ``repeat`` runs: the answers are deterministic) and the server's CPU ms
    per target (over the ``repeat`` runs) of each IK row."""
    rows: dict[str, dict[str, float]] = {}
    for name in ("ur5", "panda"):
        for where in ("any", "low"):
            targets = free_targets(client, registry, name, count, where == "low")
            for restarts in (50, 3):
                for label, extra in (("plain", {}), ("avoid_collisions", {"avoid_collisions": True, "obstacles": TABLE})):
                    body = orjson.dumps({"targets": targets, "restarts": restarts, **extra})
                    answer = client.post(f"/robots/{name}/ik", body)
                    cpu = cpu_seconds(pid)
                    dt = best_of(lambda: client.post(f"/robots/{name}/ik", body), repeat)  # noqa: B023  (called at once)
                    cpu = cpu_seconds(pid) - cpu
                    assert isinstance(answer, dict)
                    flags = client.post(f"/robots/{name}/collisions", orjson.dumps({"qs": answer["q"], "obstacles": TABLE}))
                    assert isinstance(flags, dict)
                    ok = np.array(answer["success"]) & ~np.array(flags["in_collision"])
                    rows[f"{name} {where} r={restarts} {label}"] = {
                        "targets": len(targets),
                        "success_pct": 100.0 * float(ok.mean()),
                        "ms_per_target": 1e3 * dt / len(targets),
                        "cpu_ms_per_target": 1e3 * cpu / (repeat * len(targets)),
                        "attempts": float(np.mean(answer["attempts"])),
                    }
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--ik-only", action="store_true", help="only the collision-aware IK rows")
    parser.add_argument("--port", type=int, default=None, help="the server's port (default: any free one)")
    parser.add_argument("--threads", type=int, default=None, help="KINSERVE_THREADS of the server (default: unset, the worker's cores)")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    args = parser.parse_args()
    repeat, count = (3, 20) if args.quick else (5, 100)
    registry = Registry(Path(tempfile.mkdtemp(prefix="kinserve-collision-bench-")))
    env = {} if args.threads is None else {"KINSERVE_THREADS": str(args.threads)}
    with live_server(Path(tempfile.mkdtemp(prefix="kinserve-collision-bench-data-")), env=env, port=args.port) as server:
        client = Client(server.url)
        iks = ik_rows(client, registry, count, repeat, server.pid)
        if args.ik_only:
            print_ik(iks)
            write(args.out, {"ik": iks})
            return
        health = orjson.loads(httpx.get(f"{server.url}/health").content)
        threaded = collision_rates(client, registry, BATCH, BATCH_REPEAT)
        hulls = hull_distances(client, registry, max(count // 5, 5))
    with live_server(Path(tempfile.mkdtemp(prefix="kinserve-collision-bench-data-")), env={"KINSERVE_THREADS": "1"}) as server:
        rates = collision_rates(Client(server.url), registry, BATCH, BATCH_REPEAT)
    threads = f"KINSERVE_THREADS={args.threads}" if args.threads else f"default settings, {len(os.sched_getaffinity(0))} cores"
    print(f"/collisions, panda (44 SRDF pairs, meshes), batch {rates['batch']}: {rates['colliding_pct']:.0f} % of the configurations collide "
          f"(the server's core: {health.get('core', '?')})")
    for label, row, target in (("one thread (KINSERVE_THREADS=1)", rates, TARGET), (f"the core's threads ({threads})", threaded, THREADED_TARGET)):
        print(f"  {label}: raw pin.computeCollisions loop in process {row['raw_per_s']:10.0f} /s")
        for kind in ("npy", "json"):
            ratio = row[f"{kind}_ratio"]
            verdict = f"{'meets' if ratio >= target else 'misses'} the target ≥ {target}×"
            print(f"    HTTP {'.npy' if kind == 'npy' else 'JSON'} both ways {row[f'{kind}_per_s']:10.0f} /s   {ratio:.2f}× raw  ({verdict})")
    print(f"distances, panda, {hulls['configurations']} configurations: meshes {hulls['mesh_ms']:.1f} ms a configuration (HTTP), convex hulls "
          f"{hulls['hull_ms']:.2f} ms (in process); mesh − hull distance {hulls['mesh_minus_hull_mean_mm']:.1f} mm on average, "
          f"{hulls['mesh_minus_hull_min_mm']:.2f} mm at least")
    print_ik(iks)
    write(args.out, {"collisions": {**rates, "core": health.get("core")}, "collisions_threaded": {**threaded, "threads": threads}, "distances": hulls, "ik": iks})


def print_ik(iks: dict[str, dict[str, float]]) -> None:
    print("IK over a table top (targets from collision-free configurations; success = on target and collision-free):")
    for label, row in iks.items():
        print(
            f"  {label:34s} {row['success_pct']:6.1f} %   {row['ms_per_target']:7.2f} ms a target "
            f"({row['cpu_ms_per_target']:5.2f} ms of server CPU)   "
            f"{row['attempts']:5.2f} attempts   ({row['targets']:.0f} targets)"
        )


def write(folder: Path, results: dict[str, object]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"collisions-{datetime.now(UTC):%Y%m%d-%H%M%S}.json"
    path.write_text(json.dumps(results, indent=2))
    print(f"written {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")


if __name__ == "__main__":
    main()
