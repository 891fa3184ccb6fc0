"""Large IK batches shared with worker processes: the request's thread solves one part of the targets while
each of ``KINSERVE_IK_PROCESSES`` worker processes solves another.

Pinocchio holds the GIL (:mod:`app.api.offload`), so only processes solve in parallel. A target's answer
depends on nothing but (``random_seed``, its number in the request, its own attempts)
(:mod:`app.kinematics.ik`), so a split batch answers exactly what one thread would, bit for bit. The pool
starts on the first batch big enough to share (``SPLIT_MIN`` targets), which the thread solves alone while
the workers start. Sharing pays only when a core is idle: when the thread's own part got less than
``BUSY_SHARE`` of a core (its CPU time against the time it took: the workers and other work competed for
it), batches are solved in the thread alone for ``ALONE_SECONDS`` before sharing is tried again. A worker
that fails, or takes longer than the request may, leaves its part to the thread and the pool is made again
on a later batch. Workers are forked from a clean forkserver process, never from
the threaded server; each part carries the robot as its pickled Pinocchio model (18–80 kB for the built-in arms),
and a worker keeps the last ``WORKER_ROBOTS`` it rebuilt; a built-in is rebuilt from its catalog entry instead.
A loaded model with mimic joints is always solved in the thread: Pinocchio 4.1 restores a pickled mimic joint
without its link to the joint it follows (a segfault).
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing
import os
import pickle
import threading
import time
import weakref
from collections import OrderedDict
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..kinematics import ik
from ..kinematics.robot import Robot
from ..registry.catalog import catalog
from ..registry.registry import Registry

SPLIT_MIN = 128  # targets: below this a batch is solved in the thread (a part costs ~1 ms to send and collect)
MIN_PART = 2  # fewest targets in a part (one alone is solved in scalar code: see IKProcesses.solve)
WORKER_ROBOTS = 4  # robots a worker keeps rebuilt
START_SECONDS = 60.0  # longest a worker may take to start (import Pinocchio) before the pool is given up
WATCH_SECONDS = 1.0  # how often a worker checks that its server is still there
BUSY_SHARE = 0.75  # the thread's own part got less of a core than this (CPU time / wall time): no core was idle
ALONE_SECONDS = 20.0  # then batches are solved in the thread alone for this long before sharing is tried again

log = logging.getLogger("kinserve")


class IKProcesses:
    """A pool of worker processes (none when ``processes`` is 0); thread-safe. :meth:`shared` gives every app of a
    server process the same one, so however many apps a process makes (a test suite makes hundreds), it runs at
    most ``processes`` workers; they stop when the process exits (or within a second of its death)."""

    @classmethod
    def shared(cls, processes: int, deadline_seconds: float) -> IKProcesses:
        """The process-wide pool for these settings."""
        with _SHARED_LOCK:
            found = _SHARED.get((processes, deadline_seconds))
            if found is None:
                found = _SHARED[(processes, deadline_seconds)] = cls(processes, deadline_seconds)
            return found

    def __init__(self, processes: int, deadline_seconds: float) -> None:
        self.processes = processes
        self.deadline_seconds = deadline_seconds  # the longest a part may take: the request's compute limit
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self._ready = threading.Event()
        self._alone_until = 0.0  # time.monotonic() before which batches are not shared (no idle core last time)

    def solve(self, robot: Robot, problem: ik.IKProblem, builtin: str | None = None) -> ik.IKResult:
        """:func:`app.kinematics.ik.solve`, its targets shared with the workers when there are enough of them;
        ``builtin`` names the catalog entry the robot is (a worker then builds it from the same file)."""
        B = len(problem.targets)
        if self.processes == 0 or B < SPLIT_MIN or time.monotonic() < self._alone_until:
            return ik.solve(robot, problem)
        recipe = _recipe(robot, builtin)
        pool = None if recipe is None else self._started()
        if pool is None or recipe is None:
            return ik.solve(robot, problem)
        key, recipe_bytes = recipe
        # at least MIN_PART targets a part: ik.solve runs a lone target's first attempt in scalar code (the same
        # to rounding only), so a part of one would answer otherwise than the whole batch in one thread
        parts = min(self.processes + 1, B // MIN_PART)
        bounds = np.linspace(0, B, parts + 1).round().astype(int)
        sent: list[tuple[int, int, Future[ik.IKResult] | None]] = []
        for lo, hi in zip(bounds[1:-1], bounds[2:], strict=True):
            try:
                sent.append((lo, hi, pool.submit(_solve_part, key, recipe_bytes, ik.part(problem, lo, hi))))
            except RuntimeError as exc:  # a broken or shut-down pool
                self._lost(pool, exc)
                sent.append((lo, hi, None))
        began, cpu = time.perf_counter(), time.thread_time()
        results = [ik.solve(robot, ik.part(problem, 0, bounds[1]))]
        if time.thread_time() - cpu < BUSY_SHARE * (time.perf_counter() - began):  # the workers took this thread's core:
            with self._lock:  # no core was idle, so sharing only added a wait; solve alone for a while
                self._alone_until = time.monotonic() + ALONE_SECONDS
        for lo, hi, future in sent:
            results.append(self._collect(pool, future) or ik.solve(robot, ik.part(problem, lo, hi)))
        return ik.IKResult.joined(results)

    def shutdown(self) -> None:
        """Stop the workers (tests; a server's shared pool stops when the process exits): parts not started are
        cancelled, a running one is finished."""
        with self._lock:
            pool, self._pool = self._pool, None
            self._ready.clear()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    def _started(self) -> ProcessPoolExecutor | None:
        """The pool once its workers have started; else start it (in the background) and answer None."""
        with self._lock:
            if self._pool is not None:
                return self._pool if self._ready.is_set() else None
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(["app.api.parallel"])
            self._pool = pool = ProcessPoolExecutor(self.processes, mp_context=context, initializer=_watch, initargs=(os.getpid(),))
        threading.Thread(target=self._start, args=(pool,), name="kinserve-ik-start", daemon=True).start()
        return None

    def _start(self, pool: ProcessPoolExecutor) -> None:
        """Start the workers (the forkserver first: about a second, Pinocchio's import) away from any request."""
        try:
            warm = [pool.submit(_ready) for _ in range(self.processes)]
            for future in warm:
                future.result(timeout=START_SECONDS)
        except Exception as exc:  # noqa: BLE001  (whatever stopped a worker: the thread solves alone)
            self._lost(pool, exc)
            return
        with self._lock:
            if self._pool is pool:
                self._ready.set()

    def _collect(self, pool: ProcessPoolExecutor, future: Future[ik.IKResult] | None) -> ik.IKResult | None:
        if future is None:
            return None
        try:
            return future.result(timeout=self.deadline_seconds)
        except (BrokenProcessPool, TimeoutError) as exc:  # a worker died or hung: give up the pool
            self._lost(pool, exc)
            return None
        except Exception:  # noqa: BLE001  (the part itself raised: the thread solves it again and says why)
            return None

    def _lost(self, pool: ProcessPoolExecutor, exc: BaseException) -> None:
        """Give up ``pool`` (a worker failed or hung): the thread solves alone until a later batch makes a new one."""
        log.warning("IK worker processes unavailable (%s: %s); solving in the request's thread", type(exc).__name__, exc)
        with self._lock:
            if self._pool is pool:
                self._pool = None
                self._ready.clear()
        for process in list(getattr(pool, "_processes", {}).values()):  # a hung worker would never exit by itself
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)


_SHARED: dict[tuple[int, float], IKProcesses] = {}
_SHARED_LOCK = threading.Lock()


def splittable(robot: Robot) -> bool:
    """Whether the robot's model survives pickling (no mimic joints: see the module docstring)."""
    return robot.model.nvExtended == robot.model.nv


_RECIPES: weakref.WeakKeyDictionary[Robot, tuple[str, bytes]] = weakref.WeakKeyDictionary()


def _recipe(robot: Robot, builtin: str | None) -> tuple[str, bytes] | None:
    """(key, pickle) of what a worker rebuilds the robot from, made once per robot: a built-in's catalog name,
    else the pickled model; None for a model that does not survive pickling."""
    if builtin is not None and builtin in catalog():
        return f"builtin:{builtin}", pickle.dumps(("builtin", builtin))
    found = _RECIPES.get(robot)
    if found is None:
        if not splittable(robot):
            return None
        recipe = pickle.dumps(("model", (robot.model, robot.name, robot.source, robot.tip_frame, robot.mimic_limits)))
        found = _RECIPES[robot] = (hashlib.sha256(recipe).hexdigest(), recipe)
    return found


# ----------------------------------------------------------------------------- in the worker processes
_ROBOTS: OrderedDict[str, Robot] = OrderedDict()


def _ready() -> bool:
    return True


def _watch(server: int) -> None:
    """Exit when the server process is gone (killed, so it could not stop its workers): a worker holds its own
    queue's write end, so no end of file would ever tell it."""

    def watch() -> None:
        while True:
            time.sleep(WATCH_SECONDS)
            if not _running(server):
                os._exit(0)

    threading.Thread(target=watch, name="kinserve-ik-watch", daemon=True).start()


def _running(pid: int) -> bool:
    """Whether process ``pid`` still runs (a killed one that its parent has not reaped yet does not)."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):  # gone, or the pid is now another user's
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):  # no /proc (not Linux): the signal test is all there is
        return True


def _solve_part(key: str, recipe: bytes, problem: ik.IKProblem) -> ik.IKResult:
    robot = _ROBOTS.pop(key, None)
    if robot is None:
        kind, what = pickle.loads(recipe)
        if kind == "builtin":
            robot = Registry.build_entry(catalog()[what])
        else:
            model, name, source, tip_frame, mimic_limits = what  # the mimic joints' limits: the model has none
            assert isinstance(model, pin.Model)
            robot = Robot(model, name=name, source=source, tip_frame=tip_frame, mimic_limits=mimic_limits)
    _ROBOTS[key] = robot
    while len(_ROBOTS) > WORKER_ROBOTS:
        _ROBOTS.popitem(last=False)
    return ik.solve(robot, problem)
