"""Where a compute request runs: inline on the event loop when small, in the thread pool when large.

Pinocchio holds the GIL, so the thread pool buys no parallelism, only a
responsive event loop while a big batch computes. A hop to a worker thread
costs ~0.5 ms on these machines — ten times a single Jacobian — so requests
below ``INLINE_WORK`` (configurations × DoF) run inline.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from starlette.concurrency import run_in_threadpool

from .deps import Compute
from .schemas import Configurations

T = TypeVar("T")
INLINE_WORK = 400


def work(body: Configurations, ctx: Compute) -> int:
    return (len(body.qs) if body.qs is not None else 1) * max(ctx.robot.dof, 1)


async def offload(fn: Callable[..., T], body: Configurations, ctx: Compute, *args: Any) -> T:
    if work(body, ctx) <= INLINE_WORK:
        return fn(body, ctx, *args)
    return await run_in_threadpool(fn, body, ctx, *args)
