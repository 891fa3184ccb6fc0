"""Where a compute request runs: inline on the event loop when small, in a bounded compute pool when large.

Pinocchio holds the GIL, so threads buy no parallelism, only a responsive
event loop while a big batch computes: the loop gets the GIL back every
switch interval (5 ms). A hop to a worker thread costs 0.3–1 ms here (wake-ups
on both sides, cold caches on the other core), a third of a whole
1000-configuration Jacobian batch. So a request whose estimated compute
(:mod:`app.api.cost`) is below the switch interval runs inline: a small
request queued behind it waits no longer than it would behind a batch in the
pool. At most ``KINSERVE_COMPUTE_THREADS`` requests compute in the pool at
once (others wait their turn), which bounds the working memory and the
``pin.Data`` in use at any moment.
"""

from __future__ import annotations

import asyncio
import sys
import threading
import weakref
from collections.abc import Callable
from typing import TypeVar

import anyio
import anyio.to_thread
from starlette.requests import Request

T = TypeVar("T")

INLINE_BUDGET_US = sys.getswitchinterval() * 1e6
_MAKING = threading.Lock()  # the limiters of apps driven from several threads' event loops are made under it


def compute_limiter(request: Request) -> anyio.CapacityLimiter:
    """The app's compute pool limiter in the running event loop, made there on first use. Building a robot's
    model is compute too (0.3 s of CPU and ~115 MiB for the largest URDF accepted): it takes the same pool, so
    neither the number of builds at once nor their memory grows with the number of clients.

    One limiter per event loop: a server runs one loop per process, but an app driven from several (a
    ``TestClient`` used without ``with`` runs each request in a loop of its own) must not share one, whose
    waiters in one loop a release in another never wakes (they hung for good)."""
    state = request.app.state
    limiters: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, anyio.CapacityLimiter] | None = getattr(
        state, "compute_limiters", None
    )
    if limiters is None:
        with _MAKING:
            limiters = getattr(state, "compute_limiters", None)
            if limiters is None:
                limiters = state.compute_limiters = weakref.WeakKeyDictionary()
    loop = asyncio.get_running_loop()
    limiter = limiters.get(loop)
    if limiter is None:
        with _MAKING:
            limiter = limiters.get(loop)
            if limiter is None:
                limiter = limiters[loop] = anyio.CapacityLimiter(state.settings.compute_threads)
    return limiter


async def offload(request: Request, fn: Callable[[], T], compute_us: float) -> T:
    """``fn()``, inline when its estimated compute is under the switch interval, else in the compute pool."""
    if compute_us <= INLINE_BUDGET_US:
        return fn()
    return await in_pool(request, fn)


async def in_pool(request: Request, fn: Callable[[], T]) -> T:
    """``fn()`` in the compute pool, waiting for a free thread (KINSERVE_COMPUTE_THREADS at once)."""
    return await anyio.to_thread.run_sync(fn, limiter=compute_limiter(request))


def from_worker(request: Request) -> Callable[[Callable[[], T]], T]:
    """For code in a plain worker thread (``run_in_threadpool``): ``fn()`` run in the compute pool, waited for there.
    A robot lookup or load waits on the store in the plain pool and takes a compute thread only to build a model,
    so a slow store (an S3 call waits up to 2 × 10 s) never holds the threads every compute request needs."""

    def run(fn: Callable[[], T]) -> T:
        return anyio.from_thread.run(in_pool, request, fn)

    return run
