"""The object-store tests' SeaweedFS (one per test module), the distinct robots they store, and concurrent loads."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from ..seaweed import SeaweedFS, need_weed, seaweedfs


def dh(k: int) -> dict:
    """A distinct two-link planar arm per ``k`` (link lengths 1 + k/1000 and 0.5 m)."""
    return {"name": f"arm{k}", "links": [{"a": 1 + k / 1000, "alpha": 0}, {"a": 0.5, "alpha": 0}]}


@pytest.fixture(scope="module")
def weed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SeaweedFS]:
    binary = need_weed()
    with seaweedfs(tmp_path_factory.mktemp("seaweedfs"), binary) as store:
        yield store


def concurrent_loads(app: Any, n: int) -> list[tuple[int, float]]:
    """(status, seconds) of ``n`` concurrent POST /robots of distinct DH arms through ``app`` (sync routes: its
    thread pool)."""

    async def timed(c: httpx.AsyncClient, k: int) -> tuple[int, float]:
        start = time.perf_counter()
        r = await c.post("/robots", json={"dh": dh(k)})
        return r.status_code, time.perf_counter() - start

    async def all_at_once() -> list[tuple[int, float]]:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t", timeout=60) as c:
            return list(await asyncio.gather(*(timed(c, k) for k in range(n))))

    return asyncio.run(all_at_once())
