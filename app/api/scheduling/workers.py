"""Worker processes for work that would hold the server's GIL too long: IK batches (:mod:`app.api.scheduling.parallel`) and
big JSON bodies (:mod:`app.api.requests.parsing`).

A :class:`WorkerProcesses` pool starts on first use, in the background (the request that asked, and any while
it starts, do the work in their own thread), or when :meth:`~WorkerProcesses.start` asks, from a clean forkserver process, never forked from the threaded
server. A worker exits within ``WATCH_SECONDS`` of its server's death. A pool whose worker fails or hangs is
given up and made again on a later use.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import forkserver
from pathlib import Path

START_SECONDS = 60.0  # longest a worker may take to start (import Pinocchio) before the pool is given up
WATCH_SECONDS = 1.0  # how often a worker checks that its server is still there
PRELOAD = ["app.api.scheduling.parallel", "app.api.requests.parsing"]  # what the forkserver imports once, for every worker it forks

log = logging.getLogger("kinserve")


def start_forkserver() -> None:
    """Start this process's forkserver now, importing ``PRELOAD`` in the background, so that a pool made later
    (the server's, while it starts) forks its workers at once."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(PRELOAD)
    forkserver.ensure_running()


class WorkerProcesses:
    """A pool of ``processes`` worker processes (none when 0), started on first use; thread-safe."""

    what = "worker processes"  # for the log: what the pool is for

    def __init__(self, processes: int) -> None:
        self.processes = processes
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self._ready = threading.Event()

    def start(self, wait_seconds: float = 0.0) -> bool:
        """Start the workers now rather than on first use, and wait up to ``wait_seconds`` for them; whether they
        are ready (False at once when there are none, or once starting them has failed)."""
        self._started()
        deadline = time.monotonic() + wait_seconds
        while not self._ready.wait(0.05):
            if self._pool is None or time.monotonic() >= deadline:
                return False
        return True

    def shutdown(self) -> None:
        """Stop the workers (tests; a server's shared pool stops when the process exits): work not started is
        cancelled, running work is finished."""
        with self._lock:
            pool, self._pool = self._pool, None
            self._ready.clear()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    def _started(self) -> ProcessPoolExecutor | None:
        """The pool once its workers have started; else start it (in the background) and answer None."""
        if self.processes == 0:
            return None
        with self._lock:
            if self._pool is not None:
                return self._pool if self._ready.is_set() else None
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(PRELOAD)
            self._pool = pool = ProcessPoolExecutor(self.processes, mp_context=context, initializer=_watch, initargs=(os.getpid(),))
        threading.Thread(target=self._start, args=(pool,), name="kinserve-workers-start", daemon=True).start()
        return None

    def _start(self, pool: ProcessPoolExecutor) -> None:
        """Start the workers (the forkserver first: about a second, Pinocchio's import) away from any request."""
        try:
            warm = [pool.submit(_ready) for _ in range(self.processes)]
            for future in warm:
                future.result(timeout=START_SECONDS)
        except Exception as exc:  # noqa: BLE001  (whatever stopped a worker: the work stays in the threads)
            self._lost(pool, exc)
            return
        with self._lock:
            if self._pool is pool:
                self._ready.set()

    def _lost(self, pool: ProcessPoolExecutor, exc: BaseException) -> None:
        """Give up ``pool`` (a worker failed or hung): the work stays in the request's thread until a later use
        makes a new one."""
        log.warning("%s unavailable (%s: %s); working in the request's thread", self.what, type(exc).__name__, exc)
        with self._lock:
            if self._pool is pool:
                self._pool = None
                self._ready.clear()
        for process in list(getattr(pool, "_processes", {}).values()):  # a hung worker would never exit by itself
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)


# ----------------------------------------------------------------------------- in the worker processes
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

    threading.Thread(target=watch, name="kinserve-worker-watch", daemon=True).start()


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
