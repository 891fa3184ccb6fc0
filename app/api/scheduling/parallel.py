"""Large IK batches shared with worker processes: the request's thread solves one part of the targets while
each of ``KINSERVE_IK_PROCESSES`` worker processes solves another.

The numpy solver holds the GIL (Pinocchio from Python: :mod:`app.api.scheduling.offload`), and the compiled core, which
releases it, takes one thread here while the workers compute (and each worker one), so processes are what
share a batch between the cores. A target's answer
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
import pickle
import threading
import time
import weakref
from collections import OrderedDict
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pinocchio as pin

from ...kinematics import core, ik
from ...kinematics.robot import Robot
from ...registry.catalog import catalog
from ...registry.registry import Registry
from .workers import WorkerProcesses

SPLIT_MIN = 128  # targets: below this a batch is solved in the thread (a part costs ~1 ms to send and collect)
MIN_PART = 2  # fewest targets in a part (one alone is solved in scalar code: see IKProcesses.solve)
WORKER_ROBOTS = 4  # robots a worker keeps rebuilt
BUSY_SHARE = 0.75  # the thread's own part got less of a core than this (CPU time / wall time): no core was idle
ALONE_SECONDS = 20.0  # then batches are solved in the thread alone for this long before sharing is tried again

log = logging.getLogger("kinserve")


class IKProcesses(WorkerProcesses):
    """A pool of IK worker processes (none when ``processes`` is 0); thread-safe. :meth:`shared` gives every app of a
    server process the same one, so however many apps a process makes (a test suite makes hundreds), it runs at
    most ``processes`` workers; they stop when the process exits (or within a second of its death)."""

    what = "IK worker processes"

    @classmethod
    def shared(cls, processes: int, deadline_seconds: float) -> IKProcesses:
        """The process-wide pool for these settings."""
        with _SHARED_LOCK:
            found = _SHARED.get((processes, deadline_seconds))
            if found is None:
                found = _SHARED[(processes, deadline_seconds)] = cls(processes, deadline_seconds)
            return found

    def __init__(self, processes: int, deadline_seconds: float) -> None:
        super().__init__(processes)
        self.deadline_seconds = deadline_seconds  # the longest a part may take: the request's compute limit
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
        # counted once more while the workers compute the other parts: the compiled core's call here takes one thread
        results = [core.computing(lambda: ik.solve(robot, ik.part(problem, 0, bounds[1])))]
        if time.thread_time() - cpu < BUSY_SHARE * (time.perf_counter() - began):  # the workers took this thread's core:
            with self._lock:  # no core was idle, so sharing only added a wait; solve alone for a while
                self._alone_until = time.monotonic() + ALONE_SECONDS
        for lo, hi, future in sent:
            results.append(self._collect(pool, future) or ik.solve(robot, ik.part(problem, lo, hi)))
        return ik.IKResult.joined(results)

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
        recipe = pickle.dumps(("model", (robot.model, robot.rebuild_args())))
        found = _RECIPES[robot] = (hashlib.sha256(recipe).hexdigest(), recipe)
    return found


# ----------------------------------------------------------------------------- in the worker processes
_ROBOTS: OrderedDict[str, Robot] = OrderedDict()


def _solve_part(key: str, recipe: bytes, problem: ik.IKProblem) -> ik.IKResult:
    if core.policy().shared:  # one thread a worker: the workers and the request's thread share the cores
        core.configure(core.policy().mode, 1)
    robot = _ROBOTS.pop(key, None)
    if robot is None:
        kind, what = pickle.loads(recipe)
        if kind == "builtin":
            robot = Registry.build_entry(catalog()[what])
        else:
            model, args = what  # what the model does not hold: the mimic joints' limits, joints held at 0…
            assert isinstance(model, pin.Model)
            robot = Robot(model, **args)
    _ROBOTS[key] = robot
    while len(_ROBOTS) > WORKER_ROBOTS:
        _ROBOTS.popitem(last=False)
    return ik.solve(robot, problem)
