"""Start a coroutine now, not on the event loop's next turn: Python 3.12's eager tasks, for 3.11.

``loop.create_task(coro)`` runs nothing of ``coro`` until the loop's next
turn, and under load a turn is every callback that became ready meanwhile
(tens of milliseconds of other clients' requests). :func:`start_eagerly` runs
``coro`` up to its first real wait in the caller's own callback; only if it
waits does a task carry it on, from where it stopped, exactly as the task
would have. A request that needs no wait (``GET /health``) is answered in the
callback that read it.

:func:`serving_loop` is asyncio's event loop whose accepted connections are set
up at once, in the callback that accepted them, not a turn later.
"""

from __future__ import annotations

import asyncio
import contextvars
from collections.abc import Coroutine, Generator
from typing import Any, TypeVar, cast

T = TypeVar("T")

ACCEPT = "BaseSelectorEventLoop._accept_connection2"  # asyncio's coroutine that makes an accepted connection's transport


def start_eagerly(
    loop: asyncio.AbstractEventLoop, coro: Coroutine[Any, Any, Any], context: contextvars.Context
) -> asyncio.Task[None]:
    """Run ``coro`` in ``context`` up to its first wait, as the task it returns: the task is the current task
    during that step (``asyncio.current_task()``, anyio's cancel scopes), and carries the coroutine on from where it
    stopped (or just ends, on the next turn, if it had finished). Called from a plain callback, not a task."""
    started = _Started()
    task = loop.create_task(_carry_on(coro, started), context=context)
    asyncio.tasks._enter_task(loop, task)  # what Python 3.12's eager start does around the first step
    try:
        started.waiting = context.run(coro.send, None)
    except StopIteration:
        started.finished = True
    except BaseException as exc:  # noqa: BLE001 - it is the task's to raise, as if it had run there
        started.error = exc
    finally:
        asyncio.tasks._leave_task(loop, task)
    return task


class _Started:
    """How a coroutine's eager first step ended: what it waits on, or that it finished, or its error."""

    waiting: Any = None
    finished = False
    error: BaseException | None = None


async def _carry_on(coro: Coroutine[Any, Any, None], started: _Started) -> None:
    if started.error is not None:
        raise started.error
    if not started.finished:
        await _Resumed(coro, started.waiting)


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


def serving_loop() -> asyncio.AbstractEventLoop:
    """uvicorn's ``loop`` (``app.eager:serving_loop``): asyncio's selector event loop, whose task factory starts the coroutine that sets up an accepted connection
    eagerly: asyncio runs it as a task, a turn after the accept, then the protocol's ``connection_made`` a turn
    after that; so the connection's request is read (``GuardedHttpToolsProtocol.connection_made`` reads it at once)
    one turn sooner. Every other task starts as asyncio's would."""
    loop = asyncio.SelectorEventLoop()
    loop.set_task_factory(_task_factory)
    return loop


def _task_factory(
    loop: asyncio.AbstractEventLoop,
    coro: Coroutine[Any, Any, T] | Generator[Any, None, T],
    /,
    context: contextvars.Context | None = None,
) -> asyncio.Future[T]:
    if isinstance(coro, Coroutine) and getattr(coro, "__qualname__", None) == ACCEPT:
        task = start_eagerly(loop, coro, contextvars.copy_context() if context is None else context)
        return cast("asyncio.Future[T]", task)
    return asyncio.Task(coro, loop=loop, context=context)
