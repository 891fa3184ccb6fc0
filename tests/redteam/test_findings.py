"""Red-team findings: each test reproduces one defect found by probing as a hostile client or a careful user,
and asserts the behaviour the contract (shared/API.md) asks for. Numbers come from an independent source
(the reference module, numpy, or plain arithmetic)."""

from __future__ import annotations

import asyncio
import struct
import time
from pathlib import Path

import httpx
import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

JSON_FINITE_MSG = "not finite"
HUGE = 1.7e308  # finite, inside every limit; two of them along one axis overflow to inf


def npy_bytes(header: str, data: bytes) -> bytes:
    """A version-1.0 .npy file with a hand-written header (numpy.save would refuse the odd ones)."""
    h = header.encode("latin1")
    h += b" " * (16 - (10 + len(h) + 1) % 16) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h + data


def load_dh(client: TestClient, name: str, links: list[dict]) -> str:
    r = client.post("/robots", json={"dh": {"name": name, "convention": "standard", "links": links}})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def two_prismatic_on_one_axis(client: TestClient) -> str:
    """Two prismatic joints sliding along the same z axis: the tool is at z = q1 + q2."""
    return load_dh(client, "slides", [{"type": "prismatic", "a": 0, "alpha": 0}] * 2)


def test_npy_header_with_negative_dimensions_is_a_422(client: TestClient) -> None:
    """shape (-1, -6): numpy's header reader accepts negative ints; their product (6) matches 48 data bytes, so the
    length check passes and reshape raises ValueError -> 500. Expected: 422 naming the shape."""
    body = npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (-1, -6), }", b"\0" * 48)
    r = client.post("/robots/ur5/jacobian", content=body, headers={"content-type": "application/x-npy"})
    assert r.status_code == 422, r.text
    assert "shape" in r.json()["detail"]


@pytest.mark.parametrize(
    "path,extra",
    [
        ("conditioning", {}),
        ("conditioning", {"reference": "spatial"}),
        ("inverse-velocity", {"twist": [1, 0, 0, 0, 0, 0]}),
        ("inverse-velocity", {"twist": [1, 0, 0, 0, 0, 0], "method": "dls", "damping": 0.1}),
    ],
)
def test_svd_of_an_overflowed_jacobian_is_a_422_not_500(client: TestClient, path: str, extra: dict) -> None:
    """Finite joint values (prismatic, unbounded) whose poses overflow: J holds inf/NaN and numpy's SVD raises
    LinAlgError ('SVD did not converge') -> 500. Expected: the same 422 the other endpoints give
    ('the result is not finite ...'). A 3-DoF chain: 2 slides on z, then a revolute joint whose column mixes in p."""
    rid = load_dh(client, "slides3", [{"type": "prismatic", "a": 0, "alpha": 0}] * 2 + [{"a": 0.1, "alpha": 0.2}])
    r = client.post(f"/robots/{rid}/{path}", json={"q": [HUGE, HUGE, 0.0], **extra})
    assert r.status_code == 422, r.text
    assert JSON_FINITE_MSG in r.text


@pytest.mark.parametrize(
    "path,extra", [("fk", {}), ("fk", {"frames": "all"}), ("jacobian", {}), ("jacobian", {"reference": "local"})]
)
def test_overflowed_pose_is_not_answered_as_null(client: TestClient, path: str, extra: dict) -> None:
    """At q = [1.7e308, 1.7e308] the tool is at z = inf. orjson writes inf as null, and ensure_finite only looks at
    ndarray fields, not at the pose dicts: the answer is 200 with "matrix": [..., null] (schema: numbers).
    The .npy form of the same request answers 422. Expected: 422 like every other overflow."""
    rid = two_prismatic_on_one_axis(client)
    assert HUGE + HUGE == np.inf  # the true z is not representable
    r = client.post(f"/robots/{rid}/{path}", json={"q": [HUGE, HUGE], **extra})
    assert r.status_code == 422, r.text[:300]
    assert JSON_FINITE_MSG in r.text


def test_a_big_fk_answer_is_not_serialised_on_the_event_loop(tmp_path: Path) -> None:
    """pr2, frames "all" (163 frames), 640 configurations: a 250 KB request that passes every door check (answer
    estimate 62.6 MiB < KINSERVE_MAX_ANSWER_BYTES). The compute runs in the pool, but `respond()` (orjson over 104 000
    small pose arrays: 0.6-1.2 s) runs on the event loop, where nothing else is served meanwhile. On a live server
    /health waited 0.6-0.8 s on a quiet machine and 1.1-3.3 s at load average 2.5 (contract, Limits: no request
    makes /health wait more than a second). Measured here as the longest gap of a 10 ms ticker on the app's loop;
    0.3 s leaves the 1 s budget a margin for a shared 2-core machine."""
    rng = np.random.default_rng(0)
    body = orjson.dumps({"qs": rng.uniform(-0.3, 0.3, (640, 20)).tolist(), "frames": "all"})
    app = create_app(Settings(data_dir=tmp_path / "data"))

    async def scenario() -> tuple[int, float]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test", timeout=120) as c:
            assert (await c.post("/robots/pr2/fk", json={"q": [0.0] * 20})).status_code == 200  # model built
            gaps: list[float] = []
            done = asyncio.Event()

            async def ticker() -> None:
                last = time.perf_counter()
                while not done.is_set():
                    await asyncio.sleep(0.01)
                    now = time.perf_counter()
                    gaps.append(now - last - 0.01)
                    last = now

            tick = asyncio.create_task(ticker())
            r = await c.post("/robots/pr2/fk", content=body, headers={"content-type": "application/json"})
            done.set()
            await tick
            return r.status_code, max(gaps)

    status, worst = asyncio.run(scenario())
    assert status == 200
    assert worst < 0.3, f"the event loop was blocked for {worst:.2f} s by one /fk request"


@pytest.mark.parametrize("path", ["/robots", "/robots/upload"])
def test_the_200_answer_of_loading_an_already_loaded_robot_is_documented(client: TestClient, path: str) -> None:
    """POST /robots and /robots/upload answer 200 with a robot summary when the robot was already loaded (API.md).
    The served document gives POST /robots's 200 a description but no schema, and /robots/upload no 200 at all:
    schemathesis' status-code and response-schema checks flag both."""
    urdf = (
        "<robot name='a'><link name='l'/><link name='m'/><joint name='j' type='revolute'><axis xyz='1 0 0'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/><parent link='l'/><child link='m'/></joint></robot>"
    )
    send = (
        (lambda: client.post(path, json={"urdf": urdf}))
        if path == "/robots"
        else (lambda: client.post(path, files={"file": ("a.urdf", urdf.encode())}))
    )
    assert send().status_code == 201
    assert send().status_code == 200
    responses = client.get("/openapi.json").json()["paths"][path]["post"]["responses"]
    assert "200" in responses
    schema = responses["200"].get("content", {}).get("application/json", {}).get("schema", {})
    assert schema.get("$ref", "").endswith("/RobotSummary"), responses["200"]


def test_accept_prefers_json_when_the_client_ranks_npy_lower(client: TestClient) -> None:
    """`Accept: application/json, application/x-npy;q=0.1` ranks JSON first (RFC 9110 §12.5.1), and `q=0` means
    "not acceptable"; the service tests for the substring and answers .npy to both."""
    for accept in ("application/json, application/x-npy;q=0.1", "application/x-npy;q=0, application/json"):
        r = client.post("/robots/ur5/jacobian", json={"q": [0.0] * 6}, headers={"accept": accept})
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("application/json"), accept
        assert len(r.json()["jacobian"]) == 6
