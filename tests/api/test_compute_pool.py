"""The compute pool (KINSERVE_COMPUTE_THREADS): robot builds take it a few at a time, a slow store's waits never hold
it, and an app driven from several event loops (one limiter per loop) answers every request."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ..conftest import MIMIC_CHAIN, client_with


class Overlap:
    """Wraps a build function: counts how many run at once (each lingers 0.2 s, the GIL released)."""

    def __init__(self, build: Callable[..., Any]) -> None:
        self.build, self.now, self.most = build, 0, 0
        self.lock = threading.Lock()

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        with self.lock:
            self.now += 1
            self.most = max(self.most, self.now)
        try:
            time.sleep(0.2)
            return self.build(*args, **kwargs)
        finally:
            with self.lock:
                self.now -= 1


def distinct_urdfs(n: int) -> list[str]:
    """``n`` copies of the two-DoF mimic chain, each of its own name (so of its own id)."""
    return [MIMIC_CHAIN.replace('<robot name="mimic_chain">', f'<robot name="t{i}">') for i in range(n)]


@pytest.mark.slow  # 8 builds of 0.2 s each, a few at a time
@pytest.mark.parametrize("how", ["upload", "post", "evicted"])
def test_robots_are_built_a_few_at_a_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str) -> None:
    """Loading a robot (POST /robots, /robots/upload) and rebuilding an evicted one on its next request take the
    compute pool (KINSERVE_COMPUTE_THREADS = 2 at once), which bounds their memory and leaves the event loop the
    GIL. In the thread pool of plain routes (40 threads) as many would build at once as requests came: 30 clients
    uploading the 999-joint mimic chain at once (0.3 s of CPU and ~115 MiB each to build) took a live server's
    peak RSS from 205 MiB to 1.8 GiB and its /health to 4.6 s; 30 requests on 30 such robots evicted from the
    512 MiB model cache, 2.0 GiB and 3.8 s."""
    import app.registry.registry as registry_module

    overlap = Overlap(registry_module.build_urdf_robot)
    monkeypatch.setattr(registry_module, "build_urdf_robot", overlap)
    texts = distinct_urdfs(8)
    with client_with(tmp_path, model_cache_bytes=1 << 20) as c:  # 1 MiB: about one such robot stays built
        if how == "evicted":
            ids = [c.post("/robots", json={"urdf": t}).json()["id"] for t in texts]
            overlap.most = 0

        def one(k: int) -> int:
            if how == "upload":
                return c.post("/robots/upload", files={"file": ("r.urdf", texts[k].encode())}).status_code
            if how == "post":
                return c.post("/robots", json={"urdf": texts[k]}).status_code
            return c.post(f"/robots/{ids[k]}/fk", json={"q": [0.1, 0.2]}).status_code

        with ThreadPoolExecutor(8) as pool:
            statuses = list(pool.map(one, range(8)))
        threads = c.app.state.settings.compute_threads  # type: ignore[attr-defined]
    assert set(statuses) <= {200, 201}, statuses
    assert overlap.most <= threads, f"{overlap.most} robots were built at once (KINSERVE_COMPUTE_THREADS = {threads})"


def test_a_slow_store_does_not_hold_the_compute_pool(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Robot lookups and loads run in the plain thread pool and hand only the model build to the compute pool
    (offload.from_worker): the store's own calls (reading an evicted or unknown robot's record, an S3 GET of up to
    2 attempts × 5 s connect + 5 s read; for POST /robots the existence check and the locked write) never hold a
    compute thread. With KINSERVE_COMPUTE_THREADS = 2 and two requests waiting on a slow store, a /fk on a cached
    built-in, which never touches the store, is served at once (1.25 s late with both threads held)."""
    with client_with(tmp_path, compute_threads=2) as client:
        registry = client.app.state.registry  # type: ignore[attr-defined]
        assert client.post("/robots", json={"builtin": "ur5"}).status_code in (200, 201)
        real_read = registry.store.read

        def slow_read(robot_id: str) -> Any:
            if robot_id.startswith("urdf-0000"):
                time.sleep(1.5)  # a slow object store
            return real_read(robot_id)

        monkeypatch.setattr(registry.store, "read", slow_read)
        rng = np.random.default_rng(0)
        qs = rng.uniform(-3, 3, (3000, 6)).tolist()  # estimated well over the switch interval: offloaded
        waiting = [
            threading.Thread(target=client.post, args=(f"/robots/urdf-0000{k}/fk",), kwargs={"json": {"q": [0] * 6}})
            for k in range(2)
        ]
        for t in waiting:
            t.start()
        time.sleep(0.3)  # both lookups are in the store now
        began = time.perf_counter()
        r = client.post("/robots/ur5/fk", json={"qs": qs})
        took = time.perf_counter() - began
        for t in waiting:
            t.join()
        assert r.status_code == 200, r.text
        assert took < 0.8, f"/fk of a cached built-in waited {took:.2f} s for two store reads"


SEVERAL_LOOPS = """
import sys, tempfile, pathlib
sys.path.insert(0, sys.argv[1])
from concurrent.futures import ThreadPoolExecutor
import numpy as np
from fastapi.testclient import TestClient
from app.config import Settings
from app.main import create_app
c = TestClient(create_app(Settings(data_dir=pathlib.Path(tempfile.mkdtemp()))))  # not entered: a loop per request
Q = np.random.default_rng(0).uniform(-1, 1, (3000, 6)).tolist()
def one(k):
    if k % 2:
        return c.post("/robots/ur5/jacobian", json={"qs": Q}).status_code
    return c.post("/robots", json={"dh": {"name": f"a{k}", "links": [{"a": 1 + k / 1000, "alpha": 0}, {"a": 0.5, "alpha": 0}]}}).status_code
with ThreadPoolExecutor(16) as pool:
    print(sorted(set(pool.map(one, range(16)))))
"""


@pytest.mark.slow  # a fresh interpreter, 16 requests at once
def test_an_app_driven_from_several_event_loops_answers_concurrent_requests() -> None:
    """The compute pool's limiter is one per event loop (a server runs one loop per process). A `TestClient` used
    without `with` (as in-process replicas are) runs each request in its own loop: with one `anyio.CapacityLimiter`
    made in whichever loop came first and awaited from every loop, 16 threads posting offloaded /jacobian batches
    and POST /robots to one such client hang for good (a waiter in one loop is never woken by a release in
    another). Expected: every request answers."""
    root = str(Path(__file__).resolve().parents[2])
    try:
        out = subprocess.run([sys.executable, "-c", SEVERAL_LOOPS, root], capture_output=True, text=True, timeout=90, cwd=root)
    except subprocess.TimeoutExpired:
        pytest.fail("16 concurrent requests through one app from several event loops did not answer in 90 s")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[200, 201]", out.stdout
