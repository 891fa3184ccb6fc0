"""Start a coroutine now, not on the event loop's next turn: Python 3.12's eager tasks, for 3.11.

``loop.create_task(coro)`` runs nothing of ``coro`` until the loop's next
turn, and under load a turn is every callback that became ready meanwhile
(tens of milliseconds of other clients' requests). :func:`start_eagerly` runs
``coro`` up to its first real wait in the caller's own callback; only if it
waits does a task carry it on, from where it stopped, exactly as the task
would have. A request that needs no wait (``GET /health``) is answered in the
callback that read it.
"""

from __future__ import annotations

import asyncio
import contextvars
from collections.abc import Coroutine, Generator
from typing import Any


def start_eagerly(
    loop: asyncio.AbstractEventLoop, coro: Coroutine[Any, Any, None], context: contextvars.Context
) -> asyncio.Task[None] | None:
    """Run ``coro`` in ``context`` up to its first wait; the task that carries it on from there (in the same
    context), or None when it finished without waiting. An exception it raises in that first step propagates."""
    try:
        waiting = context.run(coro.send, None)
    except StopIteration:
        return None
    return loop.create_task(_carry_on(coro, waiting), context=context)


async def _carry_on(coro: Coroutine[Any, Any, None], waiting: Any) -> None:
    await _Resumed(coro, waiting)


class _Resumed:
    """Awaiting it drives a coroutine that already ran up to ``waiting`` (what it yielded: a future, or None for a
    bare yield): the task awaiting it waits on what the coroutine waits on, and what the task is sent or thrown
    (a result, a cancellation) goes on to the coroutine."""

    def __init__(self, coro: Coroutine[Any, Any, None], waiting: Any) -> None:
        self._coro = coro
        self._waiting = waiting

    def __await__(self) -> Generator[Any, Any, None]:
        coro, waiting = self._coro, self._waiting
        while True:
            try:
                sent = yield waiting
            except BaseException as exc:  # noqa: BLE001 - a cancellation or a thrown error: the coroutine's to handle
                try:
                    waiting = coro.throw(exc)
                except StopIteration:
                    return
                continue
            try:
                waiting = coro.send(sent)
            except StopIteration:
                return
