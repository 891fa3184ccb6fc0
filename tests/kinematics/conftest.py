"""The kinematics tests' fixtures: ``compiled`` for a test of the compiled core (skipped where it is not built, failed
instead with ``KINSERVE_REQUIRE_CORE=1``, as CI sets), and the process's core policy put back after every test."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from app.kinematics import core


def need_core() -> None:
    if core.available():
        return
    if os.environ.get("KINSERVE_REQUIRE_CORE") == "1":
        pytest.fail(f"the compiled core does not load ({core.IMPORT_ERROR}) and KINSERVE_REQUIRE_CORE=1")
    pytest.skip(f"the compiled core is not built ({core.IMPORT_ERROR}); KINSERVE_REQUIRE_CORE=1 fails instead")


@pytest.fixture
def compiled() -> None:
    need_core()


@pytest.fixture(autouse=True)
def restore_policy() -> Iterator[None]:
    """create_app sets the process's policy (KINSERVE_CORE): put back what it was."""
    kept = core._policy
    yield
    core._policy = kept
