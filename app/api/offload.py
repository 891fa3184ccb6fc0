"""Where a compute request runs: inline on the event loop when small, in the thread pool when large.

Pinocchio holds the GIL, so the thread pool buys no parallelism, only a
responsive event loop while a big batch computes: the loop gets the GIL back
every switch interval (5 ms). A hop to a worker thread costs 0.3–1 ms here
(wake-ups on both sides, cold caches on the other core), a third of a whole
1000-configuration Jacobian batch. So a request whose estimated compute is
below the switch interval runs inline: a small request queued behind it waits
no longer than it would behind a batch in the pool.

The estimate is configurations × DoF × a per-path cost, measured at batch 1000
on UR5 (2-core machine, µs per configuration and joint).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TypeVar

from starlette.concurrency import run_in_threadpool

from .deps import Compute
from .schemas import Configurations

T = TypeVar("T")

INLINE_BUDGET_US = sys.getswitchinterval() * 1e6
ONE_CALL = 0.6  # one Pinocchio call per configuration: jacobian, velocity, torques (0.55–0.93 measured)
WITH_POSES = 1.4  # the same with a pose per configuration in a JSON answer: fk, jacobian (1.23–1.37)
PER_CONFIGURATION = 10.0  # numpy work per configuration: analytical J, dJ/dt, inverse velocity, joint wrenches,
#                           frame transforms, conditioning (2.3–9.4)


def estimated_us(body: Configurations, ctx: Compute, cost: float) -> float:
    configurations = len(body.qs) if body.qs is not None else 1
    return configurations * max(ctx.robot.dof, 1) * cost


async def offload(fn: Callable[..., T], body: Configurations, ctx: Compute, *args: Any, cost: float) -> T:
    """``fn(body, ctx, *args)``, inline or in the thread pool; ``cost``: µs per configuration and joint."""
    if estimated_us(body, ctx, cost) <= INLINE_BUDGET_US:
        return fn(body, ctx, *args)
    return await run_in_threadpool(fn, body, ctx, *args)
