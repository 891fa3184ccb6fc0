"""`/collisions` with `q_end`: is the straight joint-space segment q → q_end free, checked every `resolution`?

The independent check: the same grid of configurations q + (i/n)·(q_end − q), n = ⌈max |Δq| / resolution⌉, placed
by /fk and tested with the numpy reference (:mod:`app.reference.collision`) on the primitive URDF robot of
test_collisions: the first colliding grid point is the service's `collision_at`, its joint values `q_collision`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.reference import collision as ref

from .test_collisions import ORIGINS, PRIMITIVES_URDF, collisions, pose, world_shape

BALL = {"shape": "sphere", "size": 0.05, "pose": {"translation": [0.204, 0.14, 0.57]}, "name": "ball"}  # where the arm passes at yaw 0.6


@pytest.fixture
def prims(client: TestClient) -> str:
    return client.post("/robots", json={"urdf": PRIMITIVES_URDF}).json()["id"]  # type: ignore[no-any-return]


def grid(q: list[float], end: list[float], resolution: float) -> np.ndarray:
    n = max(1, math.ceil(np.abs(np.subtract(end, q)).max() / resolution))
    return np.array(q) + (np.arange(n + 1) / n)[:, None] * np.subtract(end, q)


def first_collision(client: TestClient, robot: str, Q: np.ndarray, obstacles: list[dict[str, Any]]) -> int | None:
    """The index of the first configuration of Q where the reference finds a checked pair in contact."""
    poses = client.post(f"/robots/{robot}/fk", json={"qs": Q.tolist(), "frames": list(ORIGINS)}).json()["poses"]
    extra = [world_shape(o["shape"], pose(o["pose"]["translation"]), o["size"]) for o in obstacles]
    for i, frames in enumerate(poses):
        shapes = {link: world_shape(kind, np.array(frames[link]["matrix"]) @ pose(xyz, rpy), size) for link, (kind, size, xyz, rpy) in ORIGINS.items()}
        hits = ref.in_collision(shapes["base"], shapes["arm"]) or any(ref.in_collision(s, o) for s in shapes.values() for o in extra)
        if hits:
            return i
    return None


@pytest.mark.parametrize(
    ("q", "end", "obstacles", "resolution", "valid"),
    [
        ([0.0, 0.0], [0.0, 1.6], [], 0.01, False),  # the arm pitches down into the base
        ([-1.2, -0.6], [1.2, -0.6], [BALL], 0.02, False),  # the arm sweeps through a ball
        ([0.0, 0.0], [1.0, -0.5], [], 0.01, True),  # free all the way
        ([0.0, 0.0], [1.0, 0.3], [BALL], 0.05, True),  # under the ball
    ],
    ids=["into-the-base", "through-a-ball", "free", "free-coarse"],
)
def test_the_first_collision_along_the_segment_is_the_references(
    client: TestClient, prims: str, q: list[float], end: list[float], obstacles: list[dict[str, Any]], resolution: float, valid: bool
) -> None:
    answer = collisions(client, prims, q=q, q_end=end, resolution=resolution, obstacles=obstacles)
    segment = answer["segment"]
    Q = grid(q, end, resolution)
    assert segment["steps"] == len(Q) - 1
    first = first_collision(client, prims, Q, obstacles)
    assert (first is None) == valid == segment["valid"]
    if first is None:
        assert segment == {"valid": True, "checked": len(Q), "steps": len(Q) - 1, "collision_at": None, "q_collision": None, "pairs": []}
        return
    assert not segment["valid"] and segment["checked"] == first + 1
    assert segment["collision_at"] == pytest.approx(first / (len(Q) - 1), abs=1e-15)
    np.testing.assert_allclose(segment["q_collision"], Q[first], atol=1e-15)
    assert segment["pairs"] == collisions(client, prims, q=Q[first].tolist(), obstacles=obstacles)["pairs"] != []
    assert answer["in_collision"] == (first == 0)  # in_collision and pairs stay about q itself


def test_a_batch_takes_one_end_per_configuration_or_one_for_all(client: TestClient, prims: str) -> None:
    qs, ends = [[0.0, 0.0], [0.0, 0.0], [0.5, -0.5]], [[0.0, 1.6], [1.0, -0.5], [0.5, 1.6]]
    batch = collisions(client, prims, qs=qs, q_ends=ends)
    assert [s["valid"] for s in batch["segment"]] == [False, True, False]
    for k, (q, end) in enumerate(zip(qs, ends, strict=True)):
        assert collisions(client, prims, q=q, q_end=end)["segment"] == batch["segment"][k]
    shared = collisions(client, prims, qs=qs, q_end=[0.0, 1.6])
    assert all(not s["valid"] for s in shared["segment"])
    plain = collisions(client, prims, qs=qs)
    assert "segment" not in plain or plain["segment"] is None


def test_bad_segments_are_refused_before_any_work(client: TestClient, prims: str) -> None:
    def status(**body: Any) -> tuple[int, str]:
        r = client.post(f"/robots/{prims}/collisions", json=body)
        return r.status_code, r.text

    code, text = status(q=[0.0, 0.0], q_end=[0.0, 1.0, 2.0])
    assert code == 422 and "q_end has 3 values" in text
    code, text = status(qs=[[0.0, 0.0]], q_ends=[[0.0, 1.0], [0.0, 1.0]])
    assert code == 422 and "q_ends has 2 entries" in text
    assert status(q=[0.0, 0.0], q_end=[0.0, 1.0], resolution=0)[0] == 422
    code, text = status(q=[0.0, 0.0], q_end=[3.0, 2.5], resolution=1e-7)  # 3·10⁷ configurations
    assert code == 413 and "KINSERVE_MAX_COMPUTE_SECONDS" in text
    r = client.post(f"/robots/{prims}/collisions", json={"q": [0.0, 0.0], "q_end": [0.0, 1.0]}, headers={"accept": "application/x-npy"})
    assert r.status_code == 422 and "q_end" in r.text
