"""The object-store tests' SeaweedFS (one per test module) and the distinct robots they store."""

from __future__ import annotations

from collections.abc import Iterator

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
