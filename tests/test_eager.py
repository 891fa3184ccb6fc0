"""Eager starts (app.eager): a coroutine runs up to its first wait in the caller's callback, then on as a task."""

from __future__ import annotations

import asyncio
import contextvars
import socket
from collections.abc import Callable, Coroutine
from typing import Any

import pytest

from app.eager import serving_loop, start_eagerly

STEP: contextvars.ContextVar[str] = contextvars.ContextVar("STEP", default="none")


async def _started(
    coro: Coroutine[Any, Any, None], after: Callable[[asyncio.Task[None]], object] = lambda task: None
) -> asyncio.Task[None]:
    """``start_eagerly(coro)`` from a plain callback, as the protocol calls it; ``after(task)`` right after it there."""
    loop = asyncio.get_running_loop()
    started: asyncio.Future[asyncio.Task[None]] = loop.create_future()

    def callback() -> None:
        task = start_eagerly(loop, coro, contextvars.copy_context())
        after(task)
        started.set_result(task)

    loop.call_soon(callback)
    return await started


def test_a_coroutine_that_never_waits_finishes_in_the_call_as_its_task() -> None:
    seen: list[object] = []

    async def answer() -> None:
        seen.append(asyncio.current_task())

    async def main() -> None:
        task = await _started(answer(), after=lambda task: seen.append("after the call"))
        assert seen == [task, "after the call"]  # ran in the call, with its own task current
        await task

    asyncio.run(main())


def test_a_coroutine_that_waits_goes_on_in_its_task_in_its_own_context() -> None:
    trace: list[object] = []

    async def request(gate: asyncio.Future[int]) -> None:
        STEP.set("first step")
        trace.append(await gate)
        await asyncio.sleep(0)  # a bare yield
        trace.append(STEP.get())
        trace.append(asyncio.current_task())

    async def main() -> None:
        gate: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        task = await _started(request(gate))
        assert not task.done() and STEP.get() == "none"  # the first step's context is the coroutine's
        gate.set_result(7)
        await task
        assert trace == [7, "first step", task]

    asyncio.run(main())


def test_an_error_and_a_cancellation_reach_the_coroutine_where_it_waits() -> None:
    seen: list[str] = []

    async def request(gate: asyncio.Future[int]) -> None:
        try:
            await gate
        except ValueError as exc:
            seen.append(f"caught {exc}")
        try:
            await asyncio.sleep(10)
        finally:
            seen.append("cleaned up")

    async def main() -> None:
        gate: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        task = await _started(request(gate))
        await asyncio.sleep(0)  # the task has taken over the wait
        gate.set_exception(ValueError("from the future"))
        await asyncio.sleep(0.01)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert seen == ["caught from the future", "cleaned up"]

    asyncio.run(main())


def test_a_cancellation_before_the_loop_turns_reaches_the_coroutine_where_it_waits() -> None:
    seen: list[str] = []

    async def request(gate: asyncio.Future[int]) -> None:
        try:
            await gate
        except asyncio.CancelledError:
            seen.append("cancelled where it waits")
            raise
        finally:
            seen.append(f"cleaned up in its task: {asyncio.current_task() is tasks[0]}")

    async def main() -> None:
        gate: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        task = await _started(request(gate), after=lambda task: (tasks.append(task), task.cancel()))
        with pytest.raises(asyncio.CancelledError):
            await task
        assert seen == ["cancelled where it waits", "cleaned up in its task: True"]

    tasks: list[asyncio.Task[None]] = []
    asyncio.run(main())


def test_an_error_in_the_first_step_is_raised_by_its_task() -> None:
    async def broken() -> None:
        raise LookupError("in the first step")

    async def main() -> None:
        task = await _started(broken())
        with pytest.raises(LookupError, match="in the first step"):
            await task

    asyncio.run(main())


def _turns_to_connection_made(new_loop: Callable[[], asyncio.AbstractEventLoop]) -> int:
    """Loop turns from the first that can accept a waiting connection to its protocol's ``connection_made``."""
    loop = new_loop()
    turn = 0
    made: asyncio.Future[int] = loop.create_future()

    def tick() -> None:  # one call a turn: each call_soon'd callback runs in the next one
        nonlocal turn
        turn += 1
        loop.call_soon(tick)

    class Recorder(asyncio.Protocol):
        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            made.set_result(turn)
            transport.close()

    async def main() -> int:
        server = await loop.create_server(Recorder, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        with socket.create_connection(("127.0.0.1", port)):  # the kernel completes it; it waits to be accepted
            loop.call_soon(tick)
            result = await made
        server.close()
        return result

    try:
        return loop.run_until_complete(main())
    finally:
        loop.close()


def test_the_serving_loop_sets_up_an_accepted_connection_in_the_turn_that_accepted_it() -> None:
    plain = _turns_to_connection_made(asyncio.SelectorEventLoop)
    assert _turns_to_connection_made(serving_loop) == plain - 1 >= 1


def test_the_serving_loop_makes_other_tasks_as_asyncio_does_with_every_option_a_python_version_passes() -> None:
    async def named() -> str:
        await asyncio.sleep(0)
        return "done"

    async def main() -> None:
        loop = asyncio.get_running_loop()
        factory = loop.get_task_factory()
        assert factory is not None
        task = factory(loop, named(), name="named", context=contextvars.copy_context())  # type: ignore[call-arg]
        assert isinstance(task, asyncio.Task) and task.get_name() == "named" and not task.done()
        assert await task == "done"

    runner = asyncio.Runner(loop_factory=serving_loop)
    with runner:
        runner.run(main())
