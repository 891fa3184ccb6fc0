"""Every request's cost is bounded before work starts (shared/API.md, "Limits"): oversized requests answer 413
naming the limit and its setting, fast, and numerically hostile ones answer 200 with finite numbers or a 4xx."""

from __future__ import annotations

import io
import threading
import time

import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient

from app.kinematics.robot import DATA_POOL_SIZE

from ..conftest import builtin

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
    from app.config import Settings
    from app.main import create_app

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
