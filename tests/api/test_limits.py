"""Every request's cost is bounded before work starts (shared/API.md, "Limits"): oversized requests answer 413
naming the limit and its setting, fast, and numerically hostile ones answer 200 with finite numbers or a 4xx."""

from __future__ import annotations

import asyncio
import http.client
import io
import random
import threading
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import orjson
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from app.config import Settings
from app.kinematics.robot import DATA_POOL_SIZE
from app.main import create_app

from ..conftest import LIMIT, builtin, client_with, load_robot, mimic_heavy_urdf
from ..live import live_server

CHAIN64 = {"name": "chain64", "convention": "standard", "links": [{"a": 0.1, "alpha": 0.3}] * 64}


def timed(client: TestClient, path: str, **kwargs: object) -> tuple[int, str, float]:
    start = time.perf_counter()
    r = client.post(path, **kwargs)  # type: ignore[arg-type]
    return r.status_code, r.text, time.perf_counter() - start


def test_a_million_frame_names_are_refused_before_validation(client: TestClient) -> None:
    body = orjson.dumps({"q": [0] * 6, "frames": ["tool"] * 1_000_000})  # 8 MB
    status, text, seconds = timed(client, "/robots/puma560/fk", content=body, headers={"content-type": "application/json"})
    assert status == 413 and "KINSERVE_MAX_FRAMES" in text and "1000000" in text
    assert seconds < 1.0


def test_repeated_frames_are_named(client: TestClient) -> None:
    r = client.post("/robots/puma560/fk", json={"q": [0] * 6, "frames": ["tool", "link2", "tool"]})
    assert r.status_code == 422 and "'tool'" in r.json()["detail"] and "more than once" in r.json()["detail"]


def test_an_answer_too_big_for_json_is_refused_before_work(client: TestClient) -> None:
    n = builtin("pr2").dof
    qs = np.zeros((10_000, n)).tolist()
    status, text, seconds = timed(client, "/robots/pr2/fk", json={"qs": qs, "frames": "all"})
    assert status == 413 and "KINSERVE_MAX_ANSWER_BYTES" in text and "application/x-npy" in text
    assert seconds < 2.0  # parsing 10 000 rows, then the estimate: no pose is computed


def test_the_manipulability_gradient_of_a_long_chain_is_bounded(client: TestClient) -> None:
    robot_id = client.post("/robots", json={"dh": CHAIN64}).json()["id"]
    qs = np.zeros((10_000, 64)).tolist()
    status, text, _ = timed(client, f"/robots/{robot_id}/conditioning", json={"qs": qs})
    assert status == 413 and "KINSERVE_MAX_WORK_BYTES" in text
    ok = client.post(f"/robots/{robot_id}/conditioning", json={"qs": qs[:20]})  # a batch within the budget computes
    assert ok.status_code == 200 and len(ok.json()["manipulability_gradient"]) == 20
    no_gradient = client.post(f"/robots/{robot_id}/conditioning", json={"qs": qs, "gradient": False})
    assert no_gradient.status_code == 200


def test_a_tiny_npy_declaring_a_billion_rows_is_refused_before_allocation(client: TestClient) -> None:
    header = np.lib.format.header_data_from_array_1_0(np.zeros((1, 6)))
    header["shape"] = (1_000_000_000, 6)
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, header)
    body = buffer.getvalue() + np.zeros(6).tobytes()
    assert len(body) < 200
    status, text, seconds = timed(client, "/robots/ur5/jacobian", content=body, headers={"content-type": "application/x-npy"})
    assert status == 413 and "KINSERVE_MAX_BATCH" in text and seconds < 1.0
    header["shape"] = (100, 6)  # within the limit, but the data is not there
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, header)
    r = client.post("/robots/ur5/jacobian", content=buffer.getvalue() + np.zeros(6).tobytes(), headers={"content-type": "application/x-npy"})
    assert r.status_code == 422 and "4800 bytes" in r.json()["detail"] and "48 follow" in r.json()["detail"]


@pytest.mark.parametrize(
    "robot,q",
    [("planar2", [0.3, 0.0]), ("puma560", [0, np.pi / 2, -np.pi / 2, 0, 0, 0])],  # straight arm; the PUMA's qr
)
@pytest.mark.parametrize("damping", [0.0, 1e-300, 1e-3, 1e155, 1e200, 1e308])
def test_dls_at_a_singularity_with_any_damping_is_finite(client: TestClient, robot: str, q: list[float], damping: float) -> None:
    twist = [0.1, 0.2, 0, 0, 0, 0.3]
    r = client.post(f"/robots/{robot}/inverse-velocity", json={"q": q, "twist": twist, "method": "dls", "damping": damping})
    assert r.status_code == 200, r.text
    qdot = np.array(r.json()["qdot"])
    assert np.isfinite(qdot).all()
    pinv = np.array(client.post(f"/robots/{robot}/inverse-velocity", json={"q": q, "twist": twist}).json()["qdot"])
    if damping == 0.0:  # the limit λ → 0 of damped least squares is the pseudo-inverse
        np.testing.assert_allclose(qdot, pinv, atol=1e-12)
    if damping >= 1e155:  # λ² overflows: the gain σ/(σ² + λ²) is 0
        np.testing.assert_array_equal(qdot, np.zeros_like(qdot))
    if 0 < damping <= 1e-3:
        assert np.linalg.norm(qdot) <= np.linalg.norm(pinv) + 1e-9  # damping never adds speed


def test_the_batch_limit_applies_to_every_per_configuration_list(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with TestClient(create_app(Settings(data_dir=tmp_path, max_batch=10))) as small:
        for body in ({"qs": [[0] * 6] * 11}, {"q": [0] * 6, "qdots": [[0] * 6] * 11}, {"q": [0] * 6, "twists": [[0] * 6] * 11}):
            r = small.post("/robots/ur5/jacobian", json=body)
            assert r.status_code == 413 and "KINSERVE_MAX_BATCH" in r.json()["detail"], r.text


def test_pin_data_pool_is_bounded_however_many_threads_compute(client: TestClient) -> None:
    robot = builtin("ur5")
    barrier = threading.Barrier(16)

    def borrow() -> None:
        with robot.data():
            barrier.wait(timeout=10)

    threads = [threading.Thread(target=borrow) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(robot._idle) <= DATA_POOL_SIZE


@pytest.mark.parametrize(
    "path,body",
    [
        ("/robots/ur5/jacobian", {"qs": [[0] * 7_000_000]}),
        ("/robots/ur5/jacobian", {"q": [0] * 7_000_000}),
        ("/robots/ur5/jacobian", {"q": [0] * 6, "qdot": [0] * 7_000_000}),
        ("/robots/ur5/jacobian", {"q": [0] * 6, "point": [0] * 7_000_000}),
        ("/transforms/twist", {"pose": {"matrix": [[0] * 7_000_000]}, "twist": [0] * 6}),
        ("/robots", {"dh": {"name": "x", "links": [{"a": 0, "alpha": 0, "qlim": [0] * 7_000_000}]}}),
    ],
)
def test_a_list_too_long_to_be_right_fails_at_once(client: TestClient, path: str, body: dict) -> None:
    """Static bounds on every list, and a bounded echo of the offending value: a 14 MB list costs the parse only."""
    client.post("/robots/ur5/jacobian", json={"q": [0] * 6})  # the model is built: time the request alone
    raw = orjson.dumps(body)
    start = time.perf_counter()
    orjson.loads(raw)  # the parse every request pays, timed now: a loaded machine slows both alike
    parse = time.perf_counter() - start
    status, text, seconds = timed(client, path, content=raw, headers={"content-type": "application/json"})
    assert status == 422 and "at most" in text and len(text) < 2000
    assert seconds < max(1.0, 3 * parse), (seconds, parse)  # validating 7 million floats costs ~4 parses more


def test_json_bodies_are_typed_strictly(client: TestClient) -> None:
    """JSON has booleans and numbers: "false" or 0 is not a boolean, true is not a number (query strings of an
    .npy request are text and convert)."""
    for bad in ({"include_pose": "false"}, {"include_pose": 0}, {"q": [True, 0, 0, 0, 0, 0]}, {"point": [0, 0, False]}):
        r = client.post("/robots/ur5/jacobian", json={"q": [0] * 6, **bad})
        assert r.status_code == 422, (bad, r.text)
    buffer = io.BytesIO()
    np.save(buffer, np.zeros(6))
    r = client.post("/robots/ur5/jacobian?include_pose=false", content=buffer.getvalue(), headers={"content-type": "application/x-npy"})
    assert r.status_code == 200 and r.json()["pose"] is None


def test_small_refusals_say_what_is_wrong(client: TestClient) -> None:
    r = client.post("/robots/ur5/fk", json={"q": [0] * 6, "frames": []})
    assert r.status_code == 422 and "frames" in r.text
    r = client.delete("/robots/catalog")
    assert r.status_code == 404 and "known: " not in r.json()["detail"]
    urdf = (
        '<robot name="m"><link name="a"/><link name="b"><inertial><mass value="-1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    r = client.post("/robots", json={"urdf": urdf})
    assert r.status_code == 422 and "mass -1" in r.json()["detail"]


# ----------------------------------------------------------------------------- overflows answer 422, never 500 or null
HUGE = 1.7e308  # finite, inside every limit; two of them along one axis overflow to inf
SLIDE = {"type": "prismatic", "a": 0, "alpha": 0}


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
    """Finite joint values (prismatic, unbounded) whose poses overflow: J holds inf/NaN, on which numpy's SVD
    raises LinAlgError ('SVD did not converge'). Expected: the 422 the other endpoints give ('the result is not
    finite ...'). A 3-DoF chain: 2 slides on z, then a revolute joint whose column mixes in p."""
    rid = load_robot(client, dh={"name": "slides3", "convention": "standard", "links": [SLIDE] * 2 + [{"a": 0.1, "alpha": 0.2}]})["id"]
    r = client.post(f"/robots/{rid}/{path}", json={"q": [HUGE, HUGE, 0.0], **extra})
    assert r.status_code == 422, r.text
    assert "not finite" in r.text


@pytest.mark.parametrize(
    "path,extra", [("fk", {}), ("fk", {"frames": "all"}), ("jacobian", {}), ("jacobian", {"reference": "local"})]
)
def test_overflowed_pose_is_not_answered_as_null(client: TestClient, path: str, extra: dict) -> None:
    """Two prismatic joints sliding along z at q = [1.7e308, 1.7e308]: the tool is at z = inf, which orjson would
    write as null in the pose dicts (the schema says numbers), while the .npy form of the same request answers
    422. Expected: 422 like every other overflow."""
    rid = load_robot(client, dh={"name": "slides", "convention": "standard", "links": [SLIDE] * 2})["id"]
    assert HUGE + HUGE == np.inf  # the true z is not representable
    r = client.post(f"/robots/{rid}/{path}", json={"q": [HUGE, HUGE], **extra})
    assert r.status_code == 422, r.text[:300]
    assert "not finite" in r.text


# ----------------------------------------------------------------------------- the event loop stays free
def event_loop_stall(
    app: FastAPI,
    prepare: Callable[[httpx.AsyncClient], Awaitable[httpx.Response]],
    request: Callable[[httpx.AsyncClient, httpx.Response], Awaitable[httpx.Response]],
) -> tuple[httpx.Response, httpx.Response, float]:
    """(the answer to ``prepare``, the answer to ``request``, the longest time ``request`` kept ``app``'s event loop
    from serving anything else, s), measured as the longest gap of a 10 ms ticker on that loop. ``request`` gets the
    answer to ``prepare``, which runs first, unmeasured."""

    async def scenario() -> tuple[httpx.Response, httpx.Response, float]:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://test", timeout=300) as c:
            prepared = await prepare(c)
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
            await asyncio.sleep(0.05)
            r = await request(c, prepared)
            done.set()
            await tick
            return prepared, r, max(gaps)

    return asyncio.run(scenario())


def test_a_big_fk_answer_is_not_serialised_on_the_event_loop(tmp_path: Path) -> None:
    """pr2, frames "all" (163 frames), 640 configurations: a 250 KB request that passes every door check (answer
    estimate 62.6 MiB < KINSERVE_MAX_ANSWER_BYTES), whose answer takes orjson 0.6-1.2 s (104 000 small pose arrays).
    Serialised on the event loop, it would keep /health waiting as long (contract, Limits: no request makes /health
    wait more than a second). 0.3 s leaves the 1 s budget a margin for a shared 2-core machine."""
    rng = np.random.default_rng(0)
    body = orjson.dumps({"qs": rng.uniform(-0.3, 0.3, (640, 20)).tolist(), "frames": "all"})
    warm, r, worst = event_loop_stall(
        create_app(Settings(data_dir=tmp_path / "data")),
        lambda c: c.post("/robots/pr2/fk", json={"q": [0.0] * 20}),  # the model built
        lambda c, _: c.post("/robots/pr2/fk", content=body, headers={"content-type": "application/json"}),
    )
    assert warm.status_code == 200 and r.status_code == 200
    assert worst < 0.3, f"the event loop was blocked for {worst:.2f} s by one /fk request"


def ab_name(rng: random.Random, length: int = 199) -> str:
    """A name over a two-letter alphabet, just under difflib's autojunk threshold (200): the worst case of
    SequenceMatcher.ratio(), O(len²) in pure Python, and quick_ratio() lets nearly every pair through."""
    return "".join(rng.choice("ab") for _ in range(length))


def many_long_names_urdf(rng: random.Random, links: int) -> str:
    """A 6-DoF chain with ``links`` links and as many joints, every name 199 characters (under
    KINSERVE_MAX_NAME_CHARS = 256): 2·links frames."""
    names = [ab_name(rng) for _ in range(links)]
    parts = ['<robot name="names">'] + [f'<link name="{n}"/>' for n in names]
    for i in range(1, links):
        kind = "revolute" if i <= 6 else "fixed"
        parent = names[i - 1] if i <= 6 else names[6]
        moving = f'<axis xyz="0 1 0"/>{LIMIT}' if i <= 6 else ""
        parts.append(
            f'<joint name="{ab_name(rng)}" type="{kind}"><parent link="{parent}"/><child link="{names[i]}"/>'
            f'<origin xyz="0 0 0.1"/>{moving}</joint>'
        )
    return "".join([*parts, "</robot>"])


def test_an_unknown_frame_name_does_not_block_the_event_loop(tmp_path: Path) -> None:
    """The 404 for an unknown frame lists close matches (difflib over every frame name), before any offload. With
    a URDF of 1000 links and 1000 joints whose names are 199 characters of 'a'/'b' (880 kB, inside every limit,
    loads in 0.2 s), one such request kept a live server's /health waiting 18.6 s. Here 250 links (500 frames),
    which would block the loop for seconds. Expected: a 404 listing close matches in bounded time (candidates and
    name length capped), never blocking other clients (contract, Limits)."""
    rng = random.Random(1)
    loaded, r, worst = event_loop_stall(
        create_app(Settings(data_dir=tmp_path / "data")),
        lambda c: c.post("/robots", json={"urdf": many_long_names_urdf(rng, 250)}),
        lambda c, loaded: c.post(f"/robots/{loaded.json()['id']}/fk", json={"q": [0.0] * 6, "frames": [ab_name(rng)]}),
    )
    assert loaded.status_code == 201, loaded.text[:300]
    assert r.status_code == 404
    assert worst < 0.3, f"the event loop was blocked for {worst:.2f} s by one 404"


# ----------------------------------------------------------------------------- working memory
def peak_rss_mib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) // 1024
    raise AssertionError("no VmHWM")


@pytest.mark.slow  # a real server, and a 61 MiB answer
@pytest.mark.parametrize("limit_mib", [200, 300])
def test_an_accepted_request_stays_within_the_working_memory_limit(tmp_path: Path, limit_mib: int) -> None:
    """/fk of every PR2 frame (163) for 623 configurations (a 61 MiB answer, under the 64 MiB limit) under
    KINSERVE_MAX_WORK_BYTES = 200 or 300 MiB. Concatenating the JSON answer field by field and bracket by bracket
    would hold three or four copies of it at once (the server's peak RSS grew by 354 MiB so) where the estimate
    counts one. Expected (shared/API.md, Limits): a request whose working memory would exceed the limit is
    refused with 413; one that is served stays within it."""
    env = {"KINSERVE_MAX_WORK_BYTES": str(limit_mib * 2**20)}
    with live_server(tmp_path / "data", env=env) as srv:
        port = int(srv.url.rsplit(":", 1)[1])
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)

        def post(body: dict[str, Any]) -> tuple[int, bytes]:
            conn.request("POST", "/robots/pr2/fk", orjson.dumps(body), {"content-type": "application/json"})
            response = conn.getresponse()
            return response.status, response.read()

        assert post({"q": [0.0] * 20})[0] == 200  # PR2 built, its data made: what stays
        qs = np.random.default_rng(0).uniform(-0.1, 0.1, (623, 20)).tolist()
        before = peak_rss_mib(srv.pid)
        status, text = post({"qs": qs, "frames": "all"})
        grown = peak_rss_mib(srv.pid) - before
        conn.close()
    if status == 413:
        assert b"KINSERVE_MAX_WORK_BYTES" in text, text[:300]
        return
    assert status == 200, text[:300]
    assert len(text) > 60 * 2**20
    assert grown <= limit_mib, f"served, and the peak RSS grew by {grown} MiB (limit {limit_mib} MiB)"


# ----------------------------------------------------------------------------- lists bounded by the schema
def unbounded_arrays(doc: dict[str, Any], schema: Any, where: str, seen: frozenset[str] = frozenset()) -> set[str]:
    """Paths of the arrays without maxItems in a request body schema (following $refs once)."""
    found: set[str] = set()
    if isinstance(schema, dict):
        if "$ref" in schema:
            name = schema["$ref"].rsplit("/", 1)[-1]
            return set() if name in seen else unbounded_arrays(doc, doc["components"]["schemas"][name], name, seen | {name})
        if schema.get("type") == "array" and "maxItems" not in schema:
            found.add(where)
        for key, value in schema.items():
            if key not in ("examples", "example", "default"):
                found |= unbounded_arrays(doc, value, f"{where}.{key}", seen)
    elif isinstance(schema, list):
        for i, value in enumerate(schema):
            found |= unbounded_arrays(doc, value, f"{where}[{i}]", seen)
    return found


def test_every_list_a_compute_body_carries_has_a_static_bound(client: TestClient) -> None:
    """schemas.py: "Static bounds on every list a body may carry, so validation fails at once on a list too long to
    be right". Without one on the dynamics bodies (qdot, qddot, tau and their per-configuration lists, wrenches) and
    on IK's `targets` and list of `seed`s, a 14 MB body {"q": …, "qdot": [0, 0, … 7 million]} kept the event loop
    for 1.1 s validating it before the route said "qdot has 7000000 values", over the contract's one second of
    /health."""
    doc = client.get("/openapi.json").json()
    found: set[str] = set()
    for template, operations in doc["paths"].items():
        for method, op in operations.items():
            schema = op.get("requestBody", {}).get("content", {}).get("application/json", {}).get("schema")
            if schema is not None and template.startswith("/robots/{robot_id}/"):
                found |= unbounded_arrays(doc, schema, f"{method.upper()} {template}")
    assert not found, sorted(found)


@pytest.mark.parametrize(
    ("path", "field", "extra"),
    [
        ("inverse-dynamics", "qdot", {}),
        ("inverse-dynamics", "qddot", {}),
        ("dynamics-terms", "qdot", {}),
        ("forward-dynamics", "tau", {}),
        ("forward-dynamics", "qdot", {"tau": [0.0] * 6}),
    ],
)
def test_a_dynamics_vector_over_the_joint_bound_is_refused_by_the_schema(client: TestClient, path: str, field: str, extra: dict) -> None:
    """The bound the kinematics bodies give a joint vector (1024 numbers, refused at the 1025th as `too_long`)."""
    r = client.post(f"/robots/ur5/{path}", json={"q": [0.0] * 6, field: [0.0] * 1025, **extra})
    assert r.status_code == 422
    errors = r.json()["detail"]
    assert any(e["loc"] == ["body", field] and e["type"] == "too_long" for e in errors), errors


# ----------------------------------------------------------------------------- the cost of many mimic joints
@pytest.mark.slow  # builds the 999-joint chain
@pytest.mark.parametrize(
    ("path", "extra"), [("mass-matrix", {}), ("dynamics-terms", {"qdot": [0.1] * 64}), ("forward-dynamics", {"tau": [0.0] * 64})]
)
def test_dynamics_of_a_robot_with_many_mimic_joints_is_costed_by_all_its_joints(tmp_path: Path, path: str, extra: dict) -> None:
    """Pinocchio's CRBA (and the Cholesky solve of forward dynamics, and the per-body Coriolis sum) runs over all
    999 joints of this chain, 935 of them mimic joints, on nvExtended² matrices: 90 ms (M, q̈) to 190–370 ms (C) a
    configuration, where counting the 64 degrees of freedom estimates 0.03–2 ms, and 10 000 configurations
    (KINSERVE_MAX_BATCH), estimated so at 0.3–21 s, would compute for 15 minutes to an hour. Here 20 configurations
    against a 1 s limit (2–7 s of work): expected 413 before any work."""
    with client_with(tmp_path, max_compute_seconds=1.0) as c:
        summary = load_robot(c, urdf=mimic_heavy_urdf())
        assert summary["dof"] == 64
        body = {"qs": np.random.default_rng(0).uniform(-1, 1, (20, 64)).tolist(), **extra}
        start = time.perf_counter()
        answer = c.post(f"/robots/{summary['id']}/{path}", json=body)
        elapsed = time.perf_counter() - start
    assert answer.status_code == 413, f"{answer.status_code} after {elapsed:.1f} s"
    assert "KINSERVE_MAX_COMPUTE_SECONDS" in answer.json()["detail"]


@pytest.mark.slow  # builds the 999-joint chain
@pytest.mark.parametrize(
    ("path", "extra"),
    [
        ("fk", {}),
        ("jacobian", {}),
        ("velocity", {"qdot": [0.1] * 64}),
        ("torques", {"wrench": [1, 0, 0, 0, 0, 0]}),
    ],
)
def test_kinematics_of_a_robot_with_many_mimic_joints_is_costed_by_all_its_joints(tmp_path: Path, path: str, extra: dict) -> None:
    """Pinocchio's passes visit all 999 joints, not the 64 DoF: /fk takes 12.6 times what the DoF alone would
    estimate, /jacobian, /velocity and /torques 5–6 times (0.2–0.4 ms a configuration here), so 3000
    configurations estimated by the DoF at 0.1–0.2 s take 0.5–1.2 s: against a 0.4 s limit, a 413 before any work.
    The same batch of the 64-DoF chain with no mimic joint still passes (the estimate did not just grow)."""
    qs = np.random.default_rng(0).uniform(-1, 1, (3000, 64)).tolist()
    with client_with(tmp_path, max_compute_seconds=0.4) as c:
        heavy = c.post("/robots", json={"urdf": mimic_heavy_urdf()}).json()["id"]
        light = c.post("/robots", json={"urdf": mimic_heavy_urdf(joints=64)}).json()["id"]
        answer = c.post(f"/robots/{heavy}/{path}", json={"qs": qs, **extra})
        assert answer.status_code == 413, answer.text[:300]
        assert "KINSERVE_MAX_COMPUTE_SECONDS" in answer.json()["detail"]
        assert c.post(f"/robots/{light}/{path}", json={"qs": qs, **extra}).status_code == 200
