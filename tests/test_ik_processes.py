"""IK batches shared with worker processes (app.api.scheduling.parallel): the same answers as one thread, bit for bit;
failures fall back to the thread; workers never outlive their server."""

from __future__ import annotations

import os
import signal
import time
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from app.api.scheduling import parallel
from app.kinematics import ik
from app.kinematics.queries import frame_poses
from app.kinematics.robot import Robot
from app.reference.chain import forward_kinematics
from tests.conftest import builtin, random_q, reference_chain
from tests.live import LiveServer, live_server


def batch(robot: Robot, n: int, seed: int = 3) -> ik.IKProblem:
    fid = robot.frame_id(robot.tip_frame)
    rng = np.random.default_rng(seed)
    targets = frame_poses(robot, np.stack([random_q(robot, rng) for _ in range(n)]), [fid])[:, 0]
    seeds = np.tile(ik.Limits.of(robot).middle(), (n, 1))
    return ik.IKProblem(fid, None, targets, seeds, np.ones(6, bool), 1e-6, 1e-6, 30, 50, True, 11)


def started(processes: parallel.IKProcesses, robot: Robot, problem: ik.IKProblem) -> None:
    """Solve once (which starts the pool in the background) and wait until the workers are up."""
    processes.solve(robot, problem)
    assert processes._ready.wait(60), "the worker processes did not start"


def assert_same(a: ik.IKResult, b: ik.IKResult) -> None:
    for name in ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.reason == b.reason


@pytest.mark.parametrize(("name", "workers", "by_name"), [("z1", 1, False), ("z1", 2, False), ("panda", 1, True)])
def test_a_split_batch_answers_what_one_thread_answers(name: str, workers: int, by_name: bool) -> None:
    """z1 goes to the workers as its pickled model; panda (a mimic finger: its pickle would not restore) by its
    catalog name, rebuilt there from the same file."""
    robot = builtin(name)
    problem = batch(robot, 300)
    processes = parallel.IKProcesses(workers, 60)
    builtin_name = name if by_name else None
    try:
        processes.solve(robot, problem, builtin_name)  # starts the pool in the background
        assert processes._ready.wait(60), "the worker processes did not start"
        calls: list[int] = []
        real = parallel._solve_part  # the parts really go out: count them on the way (in this process)
        submitted = processes._pool.submit  # type: ignore[union-attr]

        def counting(fn: Any, *args: Any) -> Future[Any]:
            calls.append(len(args[2].targets))
            return submitted(fn, *args)

        processes._pool.submit = counting  # type: ignore[union-attr,method-assign]
        processes._alone_until = 0.0  # whatever this busy machine made of the first batch
        split = processes.solve(robot, problem, builtin_name)
        assert len(calls) == workers and sum(calls) < 300 and real is parallel._solve_part
        assert_same(split, ik.solve(robot, problem))
        chain = reference_chain(name)  # and the answers are right: the textbook FK of each q is its target
        for q, target, ok in zip(split.Q[:40], problem.targets[:40], split.success[:40], strict=True):
            if ok:
                np.testing.assert_allclose(forward_kinematics(chain, q)[robot.tip_frame][:3, 3], target[:3, 3], atol=1.01e-6)
        assert split.success.mean() >= 0.99
    finally:
        processes.shutdown()


def test_small_batches_mimic_joints_and_no_workers_stay_in_the_thread() -> None:
    robot = builtin("ur5")
    off = parallel.IKProcesses(0, 60)
    assert_same(off.solve(robot, batch(robot, 200)), ik.solve(robot, batch(robot, 200)))
    assert off._pool is None
    on = parallel.IKProcesses(1, 60)
    on.solve(robot, batch(robot, parallel.SPLIT_MIN - 1))
    assert on._pool is None  # too small to share: no pool was even started
    panda = builtin("panda")  # its fingers: one mimics the other; not a built-in by name here (a loaded copy)
    assert not parallel.splittable(panda) and parallel.splittable(robot)
    on.solve(panda, batch(panda, parallel.SPLIT_MIN))
    assert on._pool is None


class FailingPool:
    """Stands in for a pool whose workers died: every part fails, as a BrokenProcessPool would."""

    def __init__(self, error: Exception | None = None) -> None:
        self.shut = False
        self.error = error or BrokenProcessPool("a worker died")

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        future: Future[Any] = Future()
        future.set_exception(self.error)
        return future

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        self.shut = True


def test_a_failed_worker_leaves_its_part_to_the_thread() -> None:
    robot = builtin("ur5")
    problem = batch(robot, 200)
    processes = parallel.IKProcesses(2, 60)
    pool = FailingPool()
    processes._pool = pool  # type: ignore[assignment]
    processes._ready.set()
    assert_same(processes.solve(robot, problem), ik.solve(robot, problem))
    assert pool.shut and processes._pool is None and not processes._ready.is_set()  # made again on a later batch


def test_a_part_that_raises_is_solved_again_in_the_thread_and_the_pool_kept() -> None:
    robot = builtin("ur5")
    problem = batch(robot, 200)
    processes = parallel.IKProcesses(1, 60)
    pool = FailingPool(ValueError("the part's own error"))
    processes._pool = pool  # type: ignore[assignment]
    processes._ready.set()
    assert_same(processes.solve(robot, problem), ik.solve(robot, problem))
    assert not pool.shut and processes._pool is pool


class InThread:
    """Stands in for the worker pool: each part is solved at once, in this process (as a worker would)."""

    def __init__(self) -> None:
        self.sizes: list[int] = []

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        self.sizes.append(len(args[2].targets))
        future: Future[Any] = Future()
        future.set_result(fn(*args))
        return future

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


@pytest.mark.parametrize("name", ["ur5", "kinova"])
def test_a_batch_split_over_many_workers_answers_what_one_thread_answers(name: str) -> None:
    """app/api/scheduling/parallel.py promises a split batch "answers exactly what one thread would, bit for bit", and
    KINSERVE_IK_PROCESSES takes up to 64. The split is linspace(0, B, processes + 2): 128 targets over 64 workers
    and the thread make 65 parts of 1 or 2 targets, and a part of one target solved by `ik.solve` in scalar code
    (its first attempt: "equal to rounding", not bit for bit) would differ from the one-thread answer (UR5: q of
    1 target in 128 by 2.2e-15 rad, kinova's by 3.1e-15)."""
    robot = builtin(name)
    problem = batch(robot, 128)
    processes = parallel.IKProcesses(64, 60)
    pool = InThread()
    processes._pool = pool  # type: ignore[assignment]
    processes._ready.set()
    split = processes.solve(robot, problem)
    assert pool.sizes, "the batch was not shared"
    assert_same(split, ik.solve(robot, problem))


def worker_pids(server_pid: int) -> set[int]:
    """The worker processes of a server (and their forkserver): its descendants whose command line is the
    forkserver's, read from /proc (``ps`` cuts its last column to $COLUMNS, 80 on some CI machines)."""
    parent: dict[int, int] = {}
    command: dict[int, bytes] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            parent[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            command[int(entry.name)] = (entry / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):  # exited while we looked
            continue
    found = set()
    for pid, cmdline in command.items():
        if b"multiprocessing.forkserver" not in cmdline:
            continue
        p, seen = pid, set()
        while p in parent and p not in seen and p > 1:
            seen.add(p)
            if p == server_pid:
                found.add(pid)
                break
            p = parent[p]
    return found


def wait_for_workers(server: LiveServer) -> set[int]:
    """The server's worker processes once at least one runs (60 s at most); the server's log if none does."""
    deadline = time.monotonic() + 60
    while not (workers := worker_pids(server.pid)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert workers, f"no worker process started; the server said: {server.stderr.read_text(errors='replace')[-2000:]}"
    return workers


def test_the_service_shares_big_batches_and_its_workers_die_with_it(tmp_path: Path) -> None:
    """Over HTTP with KINSERVE_IK_PROCESSES=1: a 300-target batch answers what the solver in this process
    answers; killing the server (SIGKILL: no shutdown) takes its worker processes with it within seconds."""
    robot = builtin("ur5")
    problem = batch(robot, 300)
    body = {"targets": [{"matrix": m} for m in problem.targets.tolist()], "random_seed": 11}
    expected = ik.solve(robot, problem)
    with live_server(tmp_path, env={"KINSERVE_IK_PROCESSES": "1"}) as server:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            first = client.post("/robots/ur5/ik", json=body)  # starts the pool; solved in the thread meanwhile
            assert first.status_code == 200, first.text
            wait_for_workers(server)
            time.sleep(2)  # the worker has imported Pinocchio and answered its warm-up
            answer = client.post("/robots/ur5/ik", json=body).json()
        np.testing.assert_array_equal(np.array(answer["q"]), ik.Limits.of(robot).wrapped(expected.Q))
        assert answer["success"] == expected.success.tolist() and answer["attempts"] == expected.attempts.tolist()
        np.testing.assert_array_equal(np.array(first.json()["q"]), np.array(answer["q"]))
        workers = worker_pids(server.pid)
        os.kill(server.pid, signal.SIGKILL)
        deadline = time.monotonic() + 15
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(pid) for pid in workers), "a worker process outlived its server"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] if Path(f"/proc/{pid}/stat").exists() else "X"
    return state not in ("Z", "X")


def test_sharing_pauses_when_no_core_is_idle(monkeypatch: pytest.MonkeyPatch) -> None:
    """When the thread's own part got less than BUSY_SHARE of a core, batches stay in the thread for ALONE_SECONDS
    (the same answers either way)."""
    robot = builtin("ur5")
    problem = batch(robot, 200)
    processes = parallel.IKProcesses(1, 60)
    pool = FailingPool()
    processes._pool = pool  # type: ignore[assignment]
    processes._ready.set()
    monkeypatch.setattr(parallel.time, "thread_time", lambda: 0.0)  # as if the thread never got the CPU
    assert_same(processes.solve(robot, problem), ik.solve(robot, problem))
    assert processes._alone_until > time.monotonic() + parallel.ALONE_SECONDS - 5
    submitted: list[object] = []
    processes._pool = pool  # type: ignore[assignment]
    processes._ready.set()
    pool.submit = lambda *args: submitted.append(args)  # type: ignore[method-assign,assignment,return-value]
    processes.solve(robot, problem)
    assert submitted == []  # paused: nothing was sent


def test_a_stopped_server_takes_its_workers_with_it(tmp_path: Path) -> None:
    """SIGTERM (uvicorn's graceful stop, as `docker stop` sends): the server exits and its workers with it."""
    robot = builtin("ur5")
    body = {"targets": [{"matrix": m} for m in batch(robot, 200).targets.tolist()]}
    with live_server(tmp_path, env={"KINSERVE_IK_PROCESSES": "1"}) as server:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            assert client.post("/robots/ur5/ik", json=body).status_code == 200
            workers = wait_for_workers(server)
    # live_server has sent SIGTERM and waited for the server to exit
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(pid) for pid in workers), "a worker process outlived its stopped server"


def test_every_app_of_a_process_shares_one_pool(tmp_path: Path) -> None:
    from app.config import Settings
    from app.main import create_app

    a, b = (create_app(Settings(ik_processes=1, data_dir=tmp_path / name)) for name in "ab")
    assert a.state.ik_processes is b.state.ik_processes  # a test suite's hundreds of apps: one pool of workers
    assert create_app(Settings(ik_processes=0, data_dir=tmp_path / "c")).state.ik_processes is not a.state.ik_processes


def test_a_worker_rebuilds_a_loaded_robot_with_what_its_model_does_not_hold() -> None:
    """A loaded URDF travels to a worker as its pickled model and the rest: a joint whose <limit> has no bounds
    stays held at 0 there (its model says [0, 0], which alone reads as no limits), so IK answers alike."""
    from app.registry.urdf import build_urdf_robot
    from tests.registry.test_urdf_real_files import NO_BOUNDS

    robot = build_urdf_robot(NO_BOUNDS, tip_frame="head")
    key, recipe = parallel._recipe(robot, None)  # type: ignore[misc]
    problem = batch(robot, 8)
    answer = parallel._solve_part(key, recipe, problem)
    rebuilt = parallel._ROBOTS[key]
    assert [(j.name, j.lower, j.upper) for j in rebuilt.joints] == [(j.name, j.lower, j.upper) for j in robot.joints]
    assert rebuilt.warnings == robot.warnings and rebuilt.joints[1].lower == rebuilt.joints[1].upper == 0.0
    np.testing.assert_array_equal(answer.Q, ik.solve(robot, problem).Q)
    assert np.all(answer.Q[:, 1] == 0.0)
