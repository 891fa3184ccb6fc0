"""Eager starts (app.eager): a coroutine runs up to its first wait in the caller's callback, then on as a task."""

from __future__ import annotations

import asyncio
import contextvars

import pytest

from app.eager import start_eagerly

STEP: contextvars.ContextVar[str] = contextvars.ContextVar("STEP", default="none")


def test_a_coroutine_that_never_waits_finishes_in_the_call_and_needs_no_task() -> None:
    done: list[str] = []

    async def answer() -> None:
        done.append("answered")

    async def main() -> None:
        assert start_eagerly(asyncio.get_running_loop(), answer(), contextvars.copy_context()) is None
        assert done == ["answered"]  # before the loop turned

    asyncio.run(main())


def test_a_coroutine_that_waits_goes_on_in_a_task_in_its_own_context() -> None:
    trace: list[object] = []

    async def request(gate: asyncio.Future[int]) -> None:
        STEP.set("first step")
        trace.append(await gate)
        await asyncio.sleep(0)  # a bare yield
        trace.append(STEP.get())

    async def main() -> None:
        loop = asyncio.get_running_loop()
        gate: asyncio.Future[int] = loop.create_future()
        task = start_eagerly(loop, request(gate), contextvars.copy_context())
        assert task is not None and not task.done()
        assert STEP.get() == "none"  # the first step's context is the coroutine's, not the caller's
        loop.call_soon(gate.set_result, 7)
        await task
        assert trace == [7, "first step"]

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
        loop = asyncio.get_running_loop()
        gate: asyncio.Future[int] = loop.create_future()
        task = start_eagerly(loop, request(gate), contextvars.copy_context())
        assert task is not None
        gate.set_exception(ValueError("from the future"))
        await asyncio.sleep(0.01)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert seen == ["caught from the future", "cleaned up"]

    asyncio.run(main())
