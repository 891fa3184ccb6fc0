"""The answer budget: per worker process, the answer bytes of compute requests admitted and not yet sent.

A client that asks for big answers and never reads them made the process hold every one of them: 150 such
connections, each asking a 49 MB `/jacobian` answer, took a worker from 0.4 to 7.1 GB (43 answered 500 on a
MemoryError) and `/health` 12 s. So each compute request reserves its estimated answer size
(:attr:`app.api.scheduling.cost.Cost.answer_bytes`) at the door, before any work; once the body is built the
reservation is set to its exact size, and it is released once the last of the body is handed to the
connection (:class:`app.api.answers.responses.AnswerResponse`), or when the request fails or its connection closes
(the send deadline of :mod:`app.server` closes a connection whose answer does not drain). A request that
would take the pending total over ``KINSERVE_MAX_PENDING_ANSWER_BYTES`` answers 503 with ``Retry-After``
before any work, unless nothing is pending: one request alone is always admitted, its size being bounded by
``KINSERVE_MAX_ANSWER_BYTES``. A reservation costs a lock and two integer operations.

Memory given back: a big answer, once freed, leaves glibc's heaps holding the pages of its fragments (the
encoder's chunks, the parsed request); 20 such answers left a worker 200 MB above its idle size for good.
After an answer of ``TRIM_BYTES`` or more is released, ``malloc_trim(0)`` runs once, ``TRIM_DELAY`` s later
(answers released meanwhile share it), in a thread of its own, and returns the free pages to the system.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading
from collections.abc import Callable

from ...errors import Busy

TRIM_BYTES = 8 << 20  # a released answer at least this big (bytes) has its freed pages returned to the system
TRIM_DELAY = 1.0  # s after such a release: the body and the request's other buffers are freed by then


def _malloc_trim() -> Callable[[], object] | None:
    """glibc's ``malloc_trim(0)``, or None where the C library has none (musl, macOS)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None)
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return lambda: trim(0)  # ctypes releases the GIL for the call


class AnswerBudget:
    """Answer bytes reserved by the requests in flight in this process, at most ``limit`` unless one alone."""

    def __init__(self, limit: int) -> None:
        self.limit = limit  # bytes (KINSERVE_MAX_PENDING_ANSWER_BYTES)
        self.pending = 0  # bytes reserved and not yet released
        self._lock = threading.Lock()  # the app may be driven from several threads' event loops (TestClient)
        self._trim = _malloc_trim()
        self._trim_due: threading.Timer | None = None

    def reserve(self, answer_bytes: float, what: str) -> Reservation:
        """Reserve ``answer_bytes`` (an estimate, bytes) for ``what``; :class:`Busy` (503) if over the limit."""
        n = int(answer_bytes)
        with self._lock:
            pending = self.pending
            if pending and pending + n > self.limit:
                raise Busy(
                    f"answers of {_mb(pending)} wait to be sent to their clients; the answer to {what} would add "
                    f"about {_mb(n)}, over the limit (KINSERVE_MAX_PENDING_ANSWER_BYTES) of {_mb(self.limit)}: "
                    "retry in a second, or send fewer configurations per request"
                )
            self.pending = pending + n
        return Reservation(self, n)

    def _adjust(self, delta: int) -> None:
        with self._lock:
            self.pending += delta

    def _released(self, n: int) -> None:
        with self._lock:
            self.pending -= n
            if n < TRIM_BYTES or self._trim is None or self._trim_due is not None:
                return
            self._trim_due = timer = threading.Timer(TRIM_DELAY, self._trim_now)
        timer.daemon = True
        timer.start()

    def _trim_now(self) -> None:
        with self._lock:
            self._trim_due = None
        if self._trim is not None:
            self._trim()


class Reservation:
    """Bytes of one answer held in an :class:`AnswerBudget` until :meth:`release` (called once or more: the
    first call releases). One dropped unreleased, on a path that never sent its answer, is released then."""

    __slots__ = ("_budget", "nbytes")

    def __init__(self, budget: AnswerBudget, nbytes: int) -> None:
        self._budget: AnswerBudget | None = budget
        self.nbytes = nbytes

    def resize(self, nbytes: int) -> None:
        """Hold ``nbytes`` instead (the exact size of the body, once built)."""
        budget = self._budget
        if budget is not None:
            budget._adjust(nbytes - self.nbytes)
            self.nbytes = nbytes

    def release(self) -> None:
        budget, self._budget = self._budget, None
        if budget is not None:
            budget._released(self.nbytes)

    def __del__(self) -> None:
        self.release()


def _mb(n: float) -> str:
    return f"{n / 2**20:.1f} MiB"
