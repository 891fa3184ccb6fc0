"""Red-team findings, session 8 (main at 1cd64e4): each test reproduces one defect found by probing as a hostile
client or a careful user, and asserts what shared/API.md asks for."""

from __future__ import annotations

import io
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from tests.redteam.test_findings_s6 import mimic_heavy_urdf

NPY = {"content-type": "application/x-npy", "accept": "application/x-npy"}


def client_with(tmp_path: Path, **settings: Any) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp_path / "data", **settings)))


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


@contextmanager
def longest_gil_hold() -> Iterator[Callable[[], float]]:
    """The longest a 1 ms sleeper thread waited for the GIL while the block ran (what an event loop waits, s)."""
    gaps: list[float] = []
    stop = threading.Event()

    def tick() -> None:
        last = time.perf_counter()
        while not stop.is_set():
            time.sleep(0.001)
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    thread = threading.Thread(target=tick)
    thread.start()
    try:
        yield lambda: max(gaps, default=0.0)
    finally:
        stop.set()
        thread.join()


# ----------------------------------------------------------------------------- F1: one rneaInParallel per batch
def test_f1_inverse_dynamics_of_a_big_batch_does_not_hold_the_gil_for_seconds(tmp_path: Path) -> None:
    """F1: /inverse-dynamics ran a batch of 16 or more configurations as ONE `pin.rneaInParallel` call, which
    holds the GIL from start to end. On the 999-joint chain (64 DoF, 935 mimic joints) 10 000 configurations
    (KINSERVE_MAX_BATCH; estimated at 5 s, under the 30 s limit) held it for 2.0 s: a live server's /health took
    1.9 s to answer (shared/API.md: never more than a second). Expected: the event loop gets the GIL back within
    a fraction of a second, and the answer is the same, bit for bit, as Pinocchio's rnea one configuration at a
    time."""
    with client_with(tmp_path) as c:
        r = c.post("/robots", json={"urdf": mimic_heavy_urdf()})
        assert r.status_code == 201, r.text[:300]
        rid = r.json()["id"]
        Q = np.random.default_rng(0).uniform(-1, 1, (10_000, 64))
        with longest_gil_hold() as longest:
            answer = c.post(f"/robots/{rid}/inverse-dynamics", content=npy(Q), headers=NPY)
            held = longest()
        assert answer.status_code == 200, answer.text[:300]
        tau = np.load(io.BytesIO(answer.content))
        robot = c.app.state.registry.get(rid)  # type: ignore[attr-defined]
    assert held < 0.3, f"the GIL was held for {held:.2f} s in one call"
    data = robot.model.createData()
    zero = np.zeros(64)
    for b in (0, 1, 4999, 9999):
        np.testing.assert_array_equal(tau[b], pin.rnea(robot.model, data, robot.configurations(Q[b : b + 1])[0], zero, zero))
