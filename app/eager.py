"""Start a coroutine now, not on the event loop's next turn: Python 3.12's eager tasks, for 3.11.

``loop.create_task(coro)`` runs nothing of ``coro`` until the loop's next
turn, and under load a turn is every callback that became ready meanwhile
(tens of milliseconds of other clients' requests). :func:`start_eagerly` runs
``coro`` up to its first real wait in the caller's own callback, as its task,
which carries it on from where it stopped. A request that needs no wait
(``GET /health``) is answered in the callback that read it.

:func:`serving_loop` is asyncio's event loop whose accepted connections are set
up at once, in the callback that accepted them, not a turn later.
"""

from __future__ import annotations

import asyncio
import contextvars
import sys
from collections.abc import Coroutine, Generator
from typing import Any, TypeVar

T = TypeVar("T")

ACCEPT = "BaseSelectorEventLoop._accept_connection2"  # asyncio's coroutine that makes an accepted connection's transport


def start_eagerly(
    loop: asyncio.AbstractEventLoop, coro: Coroutine[Any, Any, T], context: contextvars.Context
) -> asyncio.Task[T]:
    """Run ``coro`` in ``context`` up to its first wait, as the task it returns: the task is the current task
    during that step (``asyncio.current_task()``, anyio's cancel scopes) and carries the coroutine on from where it
    stopped; cancelled before the loop turns, the coroutine gets the cancellation where it waits, as with any task.
    Called from a plain callback, not from a task."""
    if sys.version_info >= (3, 12):
        return asyncio.Task(coro, loop=loop, context=context, eager_start=True)
    started = _Started(coro)
    task = asyncio.Task(started, loop=loop, context=context)  # not the task factory: no second eager start
    asyncio.tasks._enter_task(loop, task)  # what Python 3.12's eager start does around the first step
    try:
        context.run(started.first_step)
    finally:
        asyncio.tasks._leave_task(loop, task)
    return task


class _Started(Coroutine[Any, Any, T]):
    """A coroutine whose first step already ran (:meth:`first_step`), as its task sees it: the task's first
    ``send`` gets what that step waits on (or its end, or its error), and everything else (later sends, a
    cancellation thrown in, ``close``) goes to the coroutine itself."""

    def __init__(self, coro: Coroutine[Any, Any, T]) -> None:
        self._coro = coro
        self._waiting: Any = None
        self._end: BaseException | None = None  # StopIteration, or the error of the first step
        self._first = True

    def first_step(self) -> None:
        try:
            self._waiting = self._coro.send(None)
        except BaseException as exc:  # noqa: BLE001 - its end or its error: the task's to see, as if it had run there
            self._end = exc
            if not isinstance(exc, Exception):  # StopIteration is one
                raise  # KeyboardInterrupt, SystemExit: now

    def send(self, value: Any) -> Any:
        if self._first:
            self._first = False
            if self._end is not None:
                raise self._end
            return self._waiting
        return self._coro.send(value)

    def throw(self, typ: Any, val: Any = None, tb: Any = None) -> Any:
        self._first = False
        exc = typ if val is None else val
        return self._coro.throw(exc)

    def close(self) -> None:
        self._coro.close()

    def __await__(self) -> Generator[Any, None, T]:
        raise TypeError("an eagerly started coroutine is driven by its task")


def serving_loop() -> asyncio.AbstractEventLoop:
    """uvicorn's ``loop`` (``app.eager:serving_loop``): asyncio's selector event loop, whose task factory starts
    the coroutine that sets up an accepted connection eagerly: asyncio runs it as a task, a turn after the accept,
    then the protocol's ``connection_made`` a turn after that; so the connection's request is read
    (``GuardedHttpToolsProtocol.connection_made`` reads it at once) one turn sooner. Every other task starts as
    asyncio's would."""
    loop = asyncio.SelectorEventLoop()
    loop.set_task_factory(_task_factory)
    return loop


def _task_factory(
    loop: asyncio.AbstractEventLoop,
    coro: Coroutine[Any, Any, T] | Generator[Any, None, T],
    /,
    **options: Any,  # context; and name, eager_start where the Python version passes them
) -> asyncio.Future[T]:
    if isinstance(coro, Coroutine) and getattr(coro, "__qualname__", None) == ACCEPT:
        context = options.get("context") or contextvars.copy_context()
        return start_eagerly(loop, coro, context)
    return asyncio.Task(coro, loop=loop, **options)
