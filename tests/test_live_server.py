"""The real server: concurrency correctness from 8 threads, and worker processes sharing the data directory."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np

from .live import live_server

ROBOTS = ["ur5", "panda", "puma560", "pr2", "stanford", "kinova", "p8", "baxter"]


def _requests() -> list[tuple[str, dict]]:
    rng = np.random.default_rng(0)
    dofs = {"ur5": 6, "panda": 8, "puma560": 6, "pr2": 20, "stanford": 6, "kinova": 6, "p8": 8, "baxter": 17}
    out = []
    for i in range(32):
        name = ROBOTS[(i // 8) % 4]  # 8 requests in a row on one robot: threads share its model
        qs = rng.uniform(-0.5, 0.5, (1500, dofs[name])).tolist()
        endpoint = ["jacobian", "conditioning", "fk"][i % 3]
        out.append((f"/robots/{name}/{endpoint}", {"qs": qs}))
    return out


def test_eight_threads_get_the_same_answers_as_a_sequential_run(tmp_path: Path) -> None:
    with live_server(tmp_path) as server, httpx.Client(base_url=server.url, timeout=30) as client:
        requests = _requests()
        sequential = [client.post(path, json=body).json() for path, body in requests]

        def call(item: tuple[str, dict]) -> dict:
            with httpx.Client(base_url=server.url, timeout=30) as c:
                return c.post(item[0], json=item[1]).json()

        with ThreadPoolExecutor(max_workers=8) as pool:
            concurrent = list(pool.map(call, requests))
        assert concurrent == sequential


def test_two_workers_share_the_data_directory(tmp_path: Path) -> None:
    with live_server(tmp_path, workers=2) as server:
        url = server.url
        urdf = "<robot name='w'><link name='a'/><link name='b'/><joint name='j' type='continuous'><parent link='a'/><child link='b'/></joint></robot>"
        robot_id = httpx.post(f"{url}/robots", json={"urdf": urdf}).json()["id"]
        # fresh connections land on either worker: every one must know the robot
        for _ in range(20):
            with httpx.Client(base_url=url) as c:
                assert c.post(f"/robots/{robot_id}/fk", json={"q": [0.5]}).status_code == 200
                assert robot_id in [r["id"] for r in c.get("/robots").json()]
        assert httpx.delete(f"{url}/robots/{robot_id}").status_code == 204
        for _ in range(10):
            with httpx.Client(base_url=url) as c:
                assert c.post(f"/robots/{robot_id}/fk", json={"q": [0.5]}).status_code == 404
