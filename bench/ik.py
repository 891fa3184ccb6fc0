"""Inverse kinematics benchmark: the service over HTTP, its solver in process, and a plain Pinocchio CLIK loop.

    python bench/ik.py                      # 1000 targets per robot (~3 minutes), table + bench/results/ik-<date>.json
    python bench/ik.py --targets 10000      # TRAC-IK's count (much longer on this 2-core machine)
    python bench/ik.py --robots ur5,panda --quick

TRAC-IK's protocol: for each robot, targets = FK of configurations drawn uniformly within the joint limits
(continuous joints in ±π); every solve starts at the middle of the limits (the service's default seed); a
solve succeeds when the position error ≤ tol m and the rotation angle ≤ tol rad (tol 1e-6, and TRAC-IK's own
1e-5) with every joint within its limits. Reported per robot and tolerance: success %, mean and p99 time per
target. The service is measured end to end over loopback HTTP (a keep-alive raw-socket client; JSON encoded
and decoded with orjson): batches of 1000 targets per request (each sent three times: the median time),
and single-target requests (p50/p99).
The Robotics Toolbox's C++ ``ik_LM`` (Chan damping k = 0.1, ``joint_limits=True``, 30 steps per search and
51 searches like the service's 30 iterations and 50 restarts, its ``tol`` on E = ½eᵀe set to ½·tol² so that
E ≤ tol means ‖e‖ ≤ tol) runs in this process on the toolbox's ETS model of the same URDF (visuals stripped;
FK checked against ours to 1e-9 first) or its DH PUMA 560, when the toolbox is importable (``pip install
-e '.[bench]'``, or ``KINSERVE_RTB_PATH=/dir`` holding it); its answers are verified here by our FK.
The Pinocchio CLIK loop is the shape of Pinocchio's example (``log6`` error in the frame, ``Jlog6``, damped
pseudo-inverse, ``integrate``) with a unit step, random restarts within the limits and a solution outside the
limits rejected, timed in this process. Published figures are printed beside them, not measured here.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import orjson
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from peers import toolbox  # noqa: E402

from app.config import Settings  # noqa: E402
from app.kinematics import ik  # noqa: E402
from app.kinematics.queries import frame_poses  # noqa: E402
from app.registry.catalog import catalog  # noqa: E402
from app.registry.registry import Registry  # noqa: E402
from bench import Client  # noqa: E402  (bench/bench.py, next to this script)
from tests.live import live_server  # noqa: E402

ROBOTS = ("ur5", "panda", "xarm7", "kinova", "z1", "puma560")
TOLERANCES = (1e-6, 1e-5)
BATCH = 1000
REPEATS = 3  # each batch request sent this many times, its median time reported
PUBLISHED = [
    ("TRAC-IK (README, tol 1e-5, 5 ms timeout)", "panda", "99.70 %", "0.38 ms"),
    ("TRAC-IK (README, tol 1e-5, 5 ms timeout)", "iiwa14", "99.84 %", "0.31 ms"),
    ("KDL (TRAC-IK README)", "panda", "61.77 %", ""),
    ("Robotics Toolbox ik_LM (C++, random seeds; measured earlier on this machine kind)", "ur5", "100 %", "0.088 ms"),
    ("Robotics Toolbox ik_LM (C++, random seeds; measured earlier on this machine kind)", "panda", "100 %", "0.27 ms"),
]


def sample(robot: ik.Robot, n: int, rng: np.random.Generator) -> np.ndarray:
    limits = ik.Limits.of(robot)
    return limits.random(rng, np.zeros((n, robot.dof)))


def summary(ok: np.ndarray, seconds: np.ndarray) -> dict[str, float]:
    return {"success_pct": 100.0 * float(np.mean(ok)), "mean_ms": 1e3 * float(np.mean(seconds)), "p99_ms": 1e3 * float(np.percentile(seconds, 99))}


def verify(robot: ik.Robot, Q: np.ndarray, T: np.ndarray, tol: float) -> np.ndarray:
    """Success checked here, from the answered q: FK error within tol and joints within limits."""
    reached = frame_poses(robot, Q, [robot.frame_id(robot.tip_frame)])[:, 0]
    p = np.linalg.norm(reached[:, :3, 3] - T[:, :3, 3], axis=1)
    o = np.linalg.norm(ik.log3(T[:, :3, :3] @ np.swapaxes(reached[:, :3, :3], 1, 2)), axis=1)
    return (p <= tol * 1.0001) & (o <= tol * 1.0001) & ik.Limits.of(robot).within(Q)


def http_batches(client: Client, name: str, T: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, success, seconds per target) from batches of BATCH targets, each sent REPEATS times: its time the median
    (one request's time swings with whatever else the shared machine runs), its answers checked equal (IK is
    deterministic: the same request, the same answer)."""
    Qs, ok, per = [], [], []
    for start in range(0, len(T), BATCH):
        chunk = T[start : start + BATCH]
        body = orjson.dumps(
            {"targets": [{"matrix": m} for m in chunk.tolist()], "tolerance": {"position": tol, "orientation": tol}}
        )
        times, answers = [], []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            answers.append(client.post(f"/robots/{name}/ik", body))
            times.append(time.perf_counter() - t0)
        answer, dt = answers[0], sorted(times)[len(times) // 2]
        assert isinstance(answer, dict) and all(a == answer for a in answers), "the same request answered differently"
        Qs.append(np.array(answer["q"]))
        ok.append(np.array(answer["success"]))
        per += [dt / len(chunk)] * len(chunk)
    return np.concatenate(Qs), np.concatenate(ok), np.array(per)


def http_single(client: Client, name: str, T: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    ok, seconds = [], []
    for m in T.tolist():
        body = orjson.dumps({"target": {"matrix": m}, "tolerance": {"position": tol, "orientation": tol}})
        t0 = time.perf_counter()
        answer = client.post(f"/robots/{name}/ik", body)
        seconds.append(time.perf_counter() - t0)
        assert isinstance(answer, dict)
        ok.append(answer["success"])
    return np.array(ok), np.array(seconds)


def clik(robot: ik.Robot, T: np.ndarray, tol: float, rng: np.random.Generator, iterations: int = 30, restarts: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's CLIK example with a unit step and restarts: (success, seconds) per target."""
    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id(robot.tip_frame)
    limits = ik.Limits.of(robot)
    middle = limits.middle()
    ok = np.zeros(len(T), dtype=bool)
    seconds = np.zeros(len(T))
    for b, M in enumerate(T):
        target = pin.SE3(M[:3, :3], M[:3, 3])
        t0 = time.perf_counter()
        start = middle
        for _ in range(restarts + 1):
            q = robot.configurations(start[None])[0]
            for _ in range(iterations):
                pin.forwardKinematics(model, data, q)
                pin.updateFramePlacement(model, data, fid)
                dM = target.actInv(data.oMf[fid])
                err = pin.log6(dM).vector
                p_err = np.linalg.norm(data.oMf[fid].translation - M[:3, 3])
                if p_err <= tol and np.linalg.norm(pin.log3(M[:3, :3] @ data.oMf[fid].rotation.T)) <= tol:
                    break
                J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
                J = pin.Jlog6(dM) @ J.reshape(6, -1)
                v = -J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), err)
                q = pin.integrate(model, q, v)
            else:
                start = limits.random(rng, middle[None])[0]
                continue
            values = joint_values(robot, q)
            if limits.within(values[None])[0]:
                ok[b] = True
                break
            start = limits.random(rng, middle[None])[0]
        seconds[b] = time.perf_counter() - t0
    return ok, seconds


def toolbox_model(name: str, robot: ik.Robot) -> tuple[object, np.ndarray, np.ndarray] | None:
    """(the toolbox's ETS to our tip frame, indices of its joints among ours, our world in its base frame),
    or None without the toolbox (or a model of the robot in it)."""
    rtb = toolbox()
    if rtb is None:
        return None
    entry = catalog()[name]
    if entry.source == "dh":  # of the DH built-ins, the toolbox ships the PUMA 560
        if name != "puma560":
            return None
        ets = rtb.models.DH.Puma560().ets()  # its base is on the floor (d1 = 0.672 m), ours (mdl_puma560) at the shoulder
    else:
        tree = ET.parse(entry.path)  # the toolbox resolves package:// meshes through ROS: drop what is not kinematics
        for link in tree.getroot().iter("link"):
            for element in link.findall("visual") + link.findall("collision"):
                link.remove(element)
        stripped = Path(tempfile.mkdtemp(prefix="kinserve-ik-rtb-")) / f"{name}.urdf"
        tree.write(stripped)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            ets = rtb.Robot.URDF(str(stripped)).ets(end=robot.tip_frame)
    joints = np.arange(ets.n)  # the arm's joints come first in both orders; checked by FK below
    q = sample(robot, 3, np.random.default_rng(0))
    ours = frame_poses(robot, q, [robot.frame_id(robot.tip_frame)])[:, 0]
    theirs = np.array([ets.fkine(x[joints]).A for x in q])
    base = theirs[0] @ np.linalg.inv(ours[0])  # their world in ours: a constant transform, or the models differ
    if not np.allclose(base @ ours, theirs, atol=1e-9):
        raise SystemExit(f"the toolbox's model of {name} disagrees with ours by {np.abs(base @ ours - theirs).max():.3g}")
    return ets, joints, base


def toolbox_ik(model: tuple[object, np.ndarray, np.ndarray], robot: ik.Robot, T: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The toolbox's ik_LM on every target from the middle of the limits: (success verified by our FK, seconds)."""
    ets, joints, base = model
    middle = ik.Limits.of(robot).middle()
    q0 = middle[joints]
    Q = np.tile(middle, (len(T), 1))
    seconds = np.zeros(len(T))
    for b, M in enumerate(T):
        t0 = time.perf_counter()
        answer = ets.ik_LM(base @ M, q0=q0, ilimit=30, slimit=51, tol=0.5 * tol**2, joint_limits=True, k=0.1, method="chan")  # type: ignore[attr-defined]
        seconds[b] = time.perf_counter() - t0
        Q[b, joints] = answer.q
    return verify(robot, Q, T, tol), seconds


def joint_values(robot: ik.Robot, q: np.ndarray) -> np.ndarray:
    """Pinocchio q → joint values (continuous joints as angles); bounded angles are not wrapped (as the example)."""
    out = np.empty(robot.dof)
    for k, j in enumerate(robot.joints):
        out[k] = np.arctan2(q[j.idx_q + 1], q[j.idx_q]) if j.nq == 2 else q[j.idx_q]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--targets", type=int, default=1000, help="targets per robot (TRAC-IK uses 10 000)")
    parser.add_argument("--single", type=int, default=200, help="single-target requests per robot")
    parser.add_argument("--clik", type=int, default=300, help="targets per robot for the Pinocchio CLIK loop")
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--quick", action="store_true", help="200 targets, 50 single requests, 100 CLIK targets")
    args = parser.parse_args()
    if args.quick:
        args.targets, args.single, args.clik = 200, 50, 100
    registry = Registry(Path(tempfile.mkdtemp(prefix="kinserve-ik-bench-")))
    results: dict[str, dict[str, object]] = {}
    started = time.perf_counter()
    single_process = {"KINSERVE_IK_PROCESSES": "0"}  # the same service with its batches solved in the request's thread only
    with (
        live_server(Path(tempfile.mkdtemp(prefix="kinserve-ik-bench-data-"))) as server,
        live_server(Path(tempfile.mkdtemp(prefix="kinserve-ik-bench-data1-")), env=single_process) as one_process,
    ):
        for name in args.robots.split(","):
            robot = registry.builtin(name)
            rng = np.random.default_rng(20261214)
            T = frame_poses(robot, sample(robot, args.targets, rng), [robot.frame_id(robot.tip_frame)])[:, 0]
            for url in (server.url, one_process.url):  # build the model; start the default server's IK worker processes
                Client(url).post(f"/robots/{name}/ik", orjson.dumps({"targets": [{"matrix": m} for m in T[:BATCH].tolist()]}))
            time.sleep(2.0)  # the workers import Pinocchio in the background
            row: dict[str, object] = {"dof": robot.dof, "targets": args.targets}
            toolbox = toolbox_model(name, robot)
            for tol in TOLERANCES:
                Q, ok, per = http_batches(Client(server.url), name, T, tol)  # a fresh connection: the CLIK runs
                checked = verify(robot, Q, T, tol)  # outlast the keep-alive timeout
                Q1, ok1, per1 = http_batches(Client(one_process.url), name, T, tol)
                assert np.array_equal(Q1, Q), "the batch split across processes answered differently"
                single_ok, single_s = http_single(Client(server.url), name, T[: args.single], tol)
                clik_ok, clik_s = clik(robot, T[: args.clik], tol, np.random.default_rng(1))
                peer = toolbox_ik(toolbox, robot, T, tol) if toolbox is not None else None
                row[f"{tol:g}"] = {
                    "http_batch": {**summary(ok, per), "verified_pct": 100.0 * float(np.mean(checked)), "batch": BATCH},
                    "http_batch_one_process": {**summary(ok1, per1), "batch": BATCH, "KINSERVE_IK_PROCESSES": 0},
                    "http_single": {
                        **summary(single_ok, single_s),
                        "p50_ms": 1e3 * float(np.percentile(single_s, 50)),
                        "requests": len(single_s),
                    },
                    "pinocchio_clik": {**summary(clik_ok, clik_s), "targets": len(clik_s)},
                }
                if peer is not None:
                    row[f"{tol:g}"]["toolbox_ik_lm"] = {**summary(*peer), "targets": len(T)}  # type: ignore[index]
                print_row(name, tol, row[f"{tol:g}"])  # type: ignore[arg-type]
            results[name] = row
    print("\nPublished anchors (not measured here):")
    for who, robot_name, pct, ms in PUBLISHED:
        print(f"  {who:<86} {robot_name:<7} {pct:>8} {ms:>9}")
    elapsed = time.perf_counter() - started
    print(f"\n{elapsed:.0f} s in all")
    out = ROOT / "bench" / "results" / f"ik-{datetime.now(UTC):%Y%m%dT%H%M%SZ}.json"
    out.write_text(
        json.dumps(
            {
                "date": datetime.now(UTC).isoformat(),
                "machine": {
                    "python": platform.python_version(),
                    "pinocchio": pin.__version__,
                    "cpus": os.cpu_count(),
                    "load_average_at_end": os.getloadavg(),  # a shared machine: other work competes for both cores
                    "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),  # inherited by the server
                    "KINSERVE_IK_PROCESSES": Settings().ik_processes,  # the default server's (the other runs with 0)
                },
                "protocol": "TRAC-IK: FK of uniform random q within limits, seed = middle of limits, success = error <= tol "
                "(m, rad) within limits; HTTP end to end, batches of 1000 and single requests",
                "args": vars(args),
                "results": results,
                "published": PUBLISHED,
                "seconds": elapsed,
            },
            indent=2,
        )
    )
    print(f"wrote {out.relative_to(ROOT)}")


HEADER_PRINTED = False


def print_row(name: str, tol: float, row: dict[str, dict[str, float]]) -> None:
    global HEADER_PRINTED
    if not HEADER_PRINTED:
        print(f"{'robot':<8} {'tol':>6} | {'HTTP batch 1000: ok %':>21} {'mean ms':>8} {'1 proc':>7} | {'single: ok %':>12} {'p50 ms':>7} {'p99 ms':>7} | {'Pinocchio CLIK: ok %':>20} {'mean ms':>8} {'p99 ms':>7} | {'toolbox ik_LM: ok %':>19} {'mean ms':>8} {'p99 ms':>7}")
        HEADER_PRINTED = True
    b, b1, s, c = row["http_batch"], row["http_batch_one_process"], row["http_single"], row["pinocchio_clik"]
    print(
        f"{name:<8} {tol:>6g} | {b['success_pct']:>21.2f} {b['mean_ms']:>8.3f} {b1['mean_ms']:>7.3f} | {s['success_pct']:>12.2f} {s['p50_ms']:>7.2f} {s['p99_ms']:>7.2f} | "
        f"{c['success_pct']:>20.2f} {c['mean_ms']:>8.3f} {c['p99_ms']:>7.2f} | " + (
            f"{t['success_pct']:>19.2f} {t['mean_ms']:>8.3f} {t['p99_ms']:>7.2f}" if (t := row.get("toolbox_ik_lm")) else f"{'(no toolbox)':>37}"
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()
