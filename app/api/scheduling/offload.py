"""Where a compute request runs: inline on the event loop when small, in a bounded compute pool when large.

Pinocchio holds the GIL, so threads buy no parallelism, only a responsive
event loop while a big batch computes: the loop gets the GIL back every
switch interval (5 ms). A hop to a worker thread costs 0.3–1 ms here (wake-ups
on both sides, cold caches on the other core), a third of a whole
1000-configuration Jacobian batch. So a request whose estimated compute
(:mod:`app.api.scheduling.cost`) is below the switch interval runs inline: a small
request queued behind it waits no longer than it would behind a batch in the
pool. At most ``KINSERVE_COMPUTE_THREADS`` requests compute in the pool at
once (others wait their turn), which bounds the working memory and the
``pin.Data`` in use at any moment.

Big JSON bodies are parsed the same way (:func:`read_body`): inline when small,
else in a thread, a bounded number at a time.
"""

from __future__ import annotations

import asyncio
import sys
import threading
import weakref
from collections.abc import Callable
from typing import TypeVar, cast

import anyio
import anyio.to_thread
from starlette.requests import HTTPConnection

from ...errors import KinserveError
from ...kinematics import core

T = TypeVar("T")

INLINE_BUDGET_US = sys.getswitchinterval() * 1e6
_MAKING = threading.Lock()  # the limiters of apps driven from several threads' event loops are made under it


def compute_limiter(request: HTTPConnection) -> anyio.CapacityLimiter:
    """The app's compute pool limiter in the running event loop, made there on first use. Building a robot's
    model is compute too (0.3 s of CPU and ~115 MiB for the largest URDF accepted): it takes the same pool, so
    neither the number of builds at once nor their memory grows with the number of clients."""
    return loop_limiter(request, "compute_limiters", request.app.state.settings.compute_threads)


def parse_limiter(request: HTTPConnection) -> anyio.CapacityLimiter:
    """The limiter of big-body parses in threads in the running event loop (``KINSERVE_BODY_PARSERS`` at once, at
    least one: the parse processes' pool is not ready, or there is none)."""
    return loop_limiter(request, "parse_limiters", max(1, request.app.state.settings.body_parsers))


def loop_limiter(request: HTTPConnection, name: str, size: int) -> anyio.CapacityLimiter:
    """The app's limiter ``name`` of ``size`` threads in the running event loop, made there on first use.

    One limiter per event loop: a server runs one loop per process, but an app driven from several (a
    ``TestClient`` used without ``with`` runs each request in a loop of its own) must not share one, whose
    waiters in one loop a release in another never wakes (they hung for good)."""
    state = request.app.state
    limiters: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, anyio.CapacityLimiter] | None = getattr(state, name, None)
    if limiters is None:
        with _MAKING:
            limiters = getattr(state, name, None)
            if limiters is None:
                limiters = weakref.WeakKeyDictionary()
                setattr(state, name, limiters)
    loop = asyncio.get_running_loop()
    limiter = limiters.get(loop)
    if limiter is None:
        with _MAKING:
            limiter = limiters.get(loop)
            if limiter is None:
                limiter = limiters[loop] = anyio.CapacityLimiter(size)
    return limiter


async def read_body(request: HTTPConnection, size: int, fn: Callable[[], T]) -> T:
    """``fn()``, the parse and validation of a JSON body of ``size`` bytes: inline up to ``KINSERVE_INLINE_BODY_BYTES``
    (a thread hop costs more than such a parse), else in a thread, ``KINSERVE_BODY_PARSERS`` at a time. orjson and
    pydantic hold the GIL while they run, so each parse in a thread still delays the loop: the bound keeps that to
    one parse's pieces (≈ 70 ms for the 13 MB of 10 000 configurations of 64 joints), not one per client."""
    if size <= request.app.state.settings.inline_body_bytes:
        return fn()
    return await anyio.to_thread.run_sync(fn, limiter=parse_limiter(request))


async def offload(request: HTTPConnection, fn: Callable[[], T], compute_us: float) -> T:
    """``fn()``, inline when its estimated compute is under the switch interval, else in the compute pool; counted
    while it computes, for the compiled core's share of the cores (:func:`app.kinematics.core.computing`)."""
    if compute_us <= INLINE_BUDGET_US:
        return core.computing(fn)
    return await in_pool(request, fn)


async def in_pool(request: HTTPConnection, fn: Callable[[], T]) -> T:
    """``fn()`` in the compute pool, waiting for a free thread (KINSERVE_COMPUTE_THREADS at once), counted while it
    computes (:func:`app.kinematics.core.computing`)."""
    return await anyio.to_thread.run_sync(core.computing, fn, limiter=compute_limiter(request))


def from_worker(request: HTTPConnection) -> Callable[[Callable[[], T]], T]:
    """For code in a plain worker thread (``run_in_threadpool``): ``fn()`` run in the compute pool, waited for there.
    A robot lookup or load waits on the store in the plain pool and takes a compute thread only to build a model,
    so a slow store (an S3 call waits up to 2 × 10 s) never holds the threads every compute request needs."""

    def run(fn: Callable[[], T]) -> T:
        value, error = anyio.from_thread.run(_outcome, request, fn)
        if error is not None:
            raise error
        return cast(T, value)  # no error: the value

    return run


async def _outcome(request: HTTPConnection, fn: Callable[[], T]) -> tuple[T | None, KinserveError | None]:
    """(``fn()`` in the compute pool, None), or (None, the KinserveError it raised): a refusal goes back to the worker
    as a value, not through the event loop's task, which would keep the error's frames (a URDF's parsed tree) with
    the task in a reference cycle until the cyclic GC."""
    try:
        return await in_pool(request, fn), None
    except KinserveError as exc:
        return None, exc
