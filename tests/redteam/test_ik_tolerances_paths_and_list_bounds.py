"""IK tolerances, paths and restarts, mesh range lists, and the static bound of every list a compute body carries:
each test reproduces one defect found by probing as a hostile
client or a careful user, and asserts what shared/API.md asks for. Numbers come from an independent source
(app.reference's textbook chains, plain arithmetic) or from the served OpenAPI document."""

from __future__ import annotations

import io
import json
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.reference import dynamics as rd
from app.reference.chain import forward_kinematics
from app.registry.visual import mesh_files
from tests.conftest import builtin, reference_chain
from tests.seaweed import BUCKET, SeaweedFS, need_weed, seaweedfs

UR5_BASE = "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
POSITION_ONLY = [True, True, True, False, False, False]
NPY = {"content-type": "application/x-npy"}


def quiet(client: TestClient) -> TestClient:
    """The same app, answering a server error as the 500 a client sees instead of raising it into the test."""
    return TestClient(client.app, raise_server_exceptions=False)


def client_with(tmp_path: Path, **settings: Any) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp_path / "data", **settings)))


def load_dh(client: TestClient, table: dict[str, Any]) -> str:
    r = client.post("/robots", json={"dh": table})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def locations(r: Any) -> list[list[Any]]:
    detail = r.json()["detail"]
    assert isinstance(detail, list), detail
    return [e["loc"] for e in detail]


# ----------------------------------------------------------------------------- F1: a huge IK tolerance is a 500
@pytest.mark.parametrize("field", ["position", "orientation"])
def test_an_ik_tolerance_whose_square_overflows_is_a_422_naming_it(client: TestClient, field: str) -> None:
    """{"target": …, "tolerance": {"position": 1e300}} (finite and positive, so the schema accepted it): the single
    target's first attempt squares the tolerance as a Python float, ``1e300**2`` raises OverflowError: 500.
    Expected: 422 naming tolerance.<field> (or an answer); never a 500 (API.md, Errors)."""
    body = {"target": {"translation": [0.4, 0.1, 0.4]}, "tolerance": {field: 1e300}}
    r = quiet(client).post("/robots/ur5/ik", json=body)
    assert r.status_code == 422, r.text[:300]
    assert ["body", "tolerance", field] in locations(r)


def test_the_largest_accepted_ik_tolerance_answers(client: TestClient) -> None:
    """At the bound (1e100 m) every pose is within tolerance: success at the seed, the answer schema-valid."""
    body = {"target": {"translation": [0.4, 0.1, 0.4]}, "tolerance": {"position": 1e100, "orientation": 1e100}}
    r = client.post("/robots/ur5/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    assert r.json()["success"] is True and r.json()["iterations"] == 0


# ----------------------------------------------------------------------------- F2: seed_from_previous costs B × one
SLIDE = {"name": "slide", "links": [{"type": "prismatic", "a": 0, "alpha": 0}]}


def test_an_ik_path_is_costed_as_targets_solved_one_after_another(tmp_path: Path) -> None:
    """seed_from_previous solves the targets one after another, each a single target whose first attempt runs in
    scalar code (IK_SCALAR_STEP_US = 80 µs a step), but the door costed it as one shared batch (3.6 µs per target
    and step for one joint, the 300 µs loop step paid once). A one-joint slide sent to z = 190 m and back, 40
    times (918 damped steps each, no stall): estimated 0.44 s, computed in 2.4 s; 4500 such targets were
    estimated at 16.5 s (under the 30 s limit) and would compute for about 4 minutes. Expected: 413 naming
    KINSERVE_MAX_COMPUTE_SECONDS before any work, as for every request whose cost is over the limit."""
    with client_with(tmp_path, max_compute_seconds=1.0) as c:
        rid = load_dh(c, SLIDE)
        targets = [{"translation": [0.0, 0.0, 190.0 * (i % 2)]} for i in range(1, 41)]
        body = {"targets": targets, "restarts": 0, "max_iterations": 1000, "axes": POSITION_ONLY, "seed_from_previous": True}
        start = time.perf_counter()
        r = c.post(f"/robots/{rid}/ik", json=body)
        elapsed = time.perf_counter() - start
    assert r.status_code == 413, f"{r.status_code} after {elapsed:.1f} s: {r.text[:200]}"
    assert "KINSERVE_MAX_COMPUTE_SECONDS" in r.json()["detail"]


def test_one_leg_of_the_same_path_is_served_and_lands_on_the_target(tmp_path: Path) -> None:
    """The same request with two targets (0.1 s of work) is under the limit and answers the textbook joint values
    (a slide along z: q = z)."""
    with client_with(tmp_path, max_compute_seconds=1.0) as c:
        rid = load_dh(c, SLIDE)
        targets = [{"translation": [0.0, 0.0, 190.0]}, {"translation": [0.0, 0.0, 0.0]}]
        body = {"targets": targets, "restarts": 0, "max_iterations": 1000, "axes": POSITION_ONLY, "seed_from_previous": True}
        r = c.post(f"/robots/{rid}/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    np.testing.assert_allclose(np.array(r.json()["q"])[:, 0], [190.0, 0.0], atol=1e-6)
    assert r.json()["success"] == [True, True]


# ----------------------------------------------------------------------------- F3: a batch's lanes are FANOUT 8 each
def test_an_ik_batch_without_restarts_is_not_refused_for_restarts_it_cannot_run(tmp_path: Path) -> None:
    """cost.ik counted B × FANOUT + MIN_LANES attempts in memory at once (FANOUT = 8, a single target's fan-out),
    whatever `restarts` says: with restarts = 0 exactly B attempts run (and a batch fans out BATCH_FANOUT = 3).
    At the defaults a batch of 10 000 targets (KINSERVE_MAX_BATCH) with restarts 0 was refused with 413 ("about
    380 MiB of working memory") for ~47 MiB of lanes. Here the same at a 16 MiB work limit: 1000 reachable UR5
    targets, restarts 0, estimated 38 MiB (refused) for 4.7 MiB of lanes. Expected: 200, and each answered pose
    that of its q (textbook UR5 chain)."""
    rng = np.random.default_rng(6)
    Q = rng.uniform(-0.5, 0.5, (1000, 6))
    chain, tip = reference_chain("ur5"), builtin("ur5").tip_frame
    targets = [{"matrix": forward_kinematics(chain, q)[tip].tolist()} for q in Q]
    with client_with(tmp_path, max_work_bytes=16 * 2**20) as c:
        r = c.post("/robots/ur5/ik", json={"targets": targets, "restarts": 0, "seed": Q[0].tolist()})
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    for k in (0, 1, 500, 999):
        T = forward_kinematics(chain, np.array(answer["q"][k]))[tip]
        np.testing.assert_allclose(np.array(answer["pose"][k]["matrix"]), T, atol=1e-9)
    assert sum(answer["success"]) > 900  # from one seed in ±0.5 rad of each target's q


# ----------------------------------------------------------------------------- F4: a multi-range with one past the end
@pytest.mark.parametrize("range_header", ["bytes=0-10, 99999999-", "bytes=99999999-, 0-10", "bytes=0-10, -0"])
def test_a_range_list_with_one_range_past_the_end_answers_json(client: TestClient, range_header: str) -> None:
    """_range_problem answers 416 (JSON) only when every range lies past the end; FileResponse refuses the header
    when any one does, with its own empty text/plain 416. API.md: "Every error answers JSON {"detail": …}"."""
    assert UR5_BASE in mesh_files("ur5")
    size = mesh_files("ur5")[UR5_BASE].stat().st_size
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": range_header})
    assert r.status_code == 416
    assert r.headers["content-type"].startswith("application/json"), (r.headers["content-type"], r.text)
    assert r.headers["content-range"] == f"bytes */{size}"
    assert "past the end" in r.json()["detail"]


def test_a_range_list_within_the_file_is_still_served(client: TestClient) -> None:
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": "bytes=0-9, 20-29"})
    assert r.status_code == 206 and r.headers["content-type"].startswith("multipart/byteranges")
    whole = mesh_files("ur5")[UR5_BASE].read_bytes()
    assert whole[:10] in r.content and whole[20:30] in r.content


# ----------------------------------------------------------------------------- F5/F6: lists validated before their bound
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
    be right". The dynamics bodies (qdot, qddot, tau and their per-configuration lists, wrenches) and IK's
    `targets` and list of `seed`s had none: a 14 MB body {"q": …, "qdot": [0, 0, … 7 million]} kept the event
    loop for 1.1 s validating it before the route said "qdot has 7000000 values" (a `qs` row of the same size: 0.26 s,
    stopped at 1024), over the contract's one second of /health."""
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


def test_a_list_of_ik_seeds_over_the_batch_limit_is_refused_before_validation(tmp_path: Path) -> None:
    """`targets` over KINSERVE_MAX_BATCH is refused with 413 at the door, before validation; a list of `seed`s
    was validated first (2 million one-number seeds: 1.7 s of the event loop) and only then counted. So a list
    over the limit with one bad entry answered the validation's 422 instead of the 413, after the full walk."""
    with client_with(tmp_path, max_batch=10) as c:
        seeds: list[Any] = [[0.0] * 6] * 11 + [["not a number"] * 6]
        r = c.post("/robots/ur5/ik", json={"targets": [{"translation": [0.4, 0.1, 0.4]}] * 10, "seed": seeds})
    assert r.status_code == 413, r.text[:300]
    assert "seed has 12 configurations" in r.json()["detail"] and "KINSERVE_MAX_BATCH" in r.json()["detail"]


# ----------------------------------------------------------------------------- F7: the .npy form skips the door
def test_frames_in_the_query_of_an_npy_body_have_the_json_limit(tmp_path: Path) -> None:
    """compute_call runs ``door`` (KINSERVE_MAX_FRAMES, KINSERVE_MAX_BATCH on lists) on a JSON body only: the same
    `frames` list in the query string of an ``.npy`` request was served whatever its length (JSON: 413)."""
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((2, 6)))
    frames = ["base_link", "tool0", "wrist_1_link"]
    with client_with(tmp_path, max_frames=2) as c:
        as_json = c.post("/robots/ur5/fk", json={"qs": [[0.0] * 6] * 2, "frames": frames})
        as_npy = c.post(
            "/robots/ur5/fk", content=buffer.getvalue(), headers=NPY, params={"frames": json.dumps(frames)}
        )
    assert as_json.status_code == 413
    assert as_npy.status_code == 413, as_npy.text[:200]
    assert "KINSERVE_MAX_FRAMES" in as_npy.json()["detail"]


# ----------------------------------------------------------------------------- F8: an overflow called a singular M
@pytest.mark.parametrize(
    "extra",
    [{"tau": [1e308] * 6}, {"tau": [0.0] * 6, "qdot": [1e200] * 6}, {"tau": [0.0] * 6, "qdot": [1e200] * 6, "payload": {"mass": 2.0}}],
    ids=["tau", "qdot", "qdot-payload"],
)
def test_forward_dynamics_that_overflows_does_not_blame_the_mass_matrix(client: TestClient, extra: dict) -> None:
    """Every non-finite q̈ was answered "the mass matrix of robot 'ur5' is singular here: some joint moves no
    inertia", including q̈ that overflowed from finite but huge inputs, where the UR5's M(q) (every link has mass)
    is positive definite: the client is sent looking for a massless link. Expected: the overflow 422 every other
    endpoint gives ("the result is not finite ..."); a truly singular M still says singular (tests/api)."""
    r = client.post("/robots/ur5/forward-dynamics", json={"q": [0.1] * 6, **extra})
    assert r.status_code == 422
    assert "not finite" in r.json()["detail"] and "singular" not in r.json()["detail"], r.json()["detail"]


# ----------------------------------------------------------------------------- F9: a reload after a delete elsewhere
@pytest.fixture(scope="module")
def weed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SeaweedFS]:
    binary = need_weed()
    with seaweedfs(tmp_path_factory.mktemp("seaweedfs"), binary) as store:
        yield store


def replica(weed: SeaweedFS, prefix: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> TestClient:
    """An in-process replica on s3://kinserve/<prefix> (its own store object and model cache), TTL 30 s."""
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_DEFAULT_REGION"):
        monkeypatch.setenv(name, weed.env[name])
    settings = Settings(
        data_dir=tmp_path, store=f"s3://{BUCKET}/{prefix}", s3_endpoint_url=weed.endpoint, store_timeout=10, store_ttl=30  # type: ignore[arg-type]
    )
    return TestClient(create_app(settings))


def test_reloading_a_robot_another_replica_deleted_stores_it_again(
    weed: SeaweedFS, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Replica A loads a robot, replica B deletes it, A loads it again: A answered 200 ("already loaded") and
    wrote nothing, because Registry._add and S3Store.write ask ``exists``, which trusts A's memory of having seen
    the record for KINSERVE_STORE_TTL. The robot is then gone from the bucket though its client was told it is
    stored: B (and A once the TTL is over) answer 404. docs/robots.md: loaded robots survive; a load answers 201 when new.
    Expected: the second load stores it again (201), and B finds it."""
    prefix = f"s6-{uuid.uuid4().hex[:10]}"
    with replica(weed, prefix, tmp_path / "a", monkeypatch) as a, replica(weed, prefix, tmp_path / "b", monkeypatch) as b:
        first = a.post("/robots", json={"dh": SLIDE})
        assert first.status_code == 201, first.text
        robot_id = first.json()["id"]
        assert b.delete(f"/robots/{robot_id}").status_code == 204
        again = a.post("/robots", json={"dh": SLIDE})
        assert again.status_code == 201, again.text
        assert b.get(f"/robots/{robot_id}").status_code == 200
        assert f"{prefix}/robots/{robot_id}.json" in weed.keys(prefix)


# ----------------------------------------------------------------------------- F10: single-target restarts overcosted
def test_a_single_target_with_a_thousand_restarts_is_served(client: TestClient) -> None:
    """cost.ik charged every attempt's steps the 300 µs loop step one after another (iterations × attempts × 300 µs),
    though a single target's restarts run MIN_LANES = 128 at once: {"target": …, "restarts": 1000,
    "max_iterations": 100} (restarts ≤ 10 000 documented) was refused with 413 ("about 30.7 s", the limit 30 s);
    it computes in 0.5 s. Expected: 200, and for a target 2 m away from a UR5 (reach about 0.95 m) an answer that
    says so, with the error of its own pose."""
    r = client.post("/robots/ur5/ik", json={"target": {"translation": [2.0, 0.0, 0.3]}, "restarts": 1000, "max_iterations": 100})
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    assert answer["success"] is False and answer["attempts"] == 1001
    assert answer["reason"].startswith("target out of reach")
    reached = np.array(answer["pose"]["translation"])
    assert answer["position_error"] == pytest.approx(float(np.linalg.norm(np.array([2.0, 0.0, 0.3]) - reached)), rel=1e-9)
    assert answer["position_error"] > 2.0 - 1.0  # the UR5's reach from its shoulder is under 1 m


# ----------------------------------------------------------------------------- F11: a continuous joint's huge seed
WHEEL = """<robot name="wheel"><link name="base"/><link name="l1"/><link name="tip"/>
<joint name="c1" type="continuous"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/></joint>
<joint name="f" type="fixed"><parent link="l1"/><child link="tip"/><origin xyz="1 0 0"/></joint></robot>"""


@pytest.mark.parametrize("seed", [1e12, 1e15, 1e300])
def test_the_ik_pose_is_the_pose_of_the_answered_q_from_a_huge_continuous_seed(client: TestClient, seed: float) -> None:
    """A continuous joint (a 1 m arm turning about z: tip = [cos q, sin q, 0]) seeded at 1e15 rad: the solver's
    steps are computed at q ≈ 1e15, the answer's q is then wrapped into (−π, π] by float64 arithmetic (off by the
    error of 2π times 1.6e14 turns), so `pose` and `position_error` are not those of `q`: pose x −0.0389, the
    answered q's tip x −0.0943; position_error 0.0389 m, the true 0.0944 m; at 1e12 rad success false for a
    reachable target. Expected: the pose of q, its true error, and success (the target [0, 1, 0] is reachable)."""
    rid = client.post("/robots", json={"urdf": WHEEL, "tip_frame": "tip"}).json()["id"]
    body = {"target": {"translation": [0.0, 1.0, 0.0]}, "seed": [seed], "restarts": 0, "axes": [True, True, False, False, False, False]}
    r = client.post(f"/robots/{rid}/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    (q,) = answer["q"]
    assert -np.pi < q <= np.pi
    tip = np.array([np.cos(q), np.sin(q), 0.0])
    np.testing.assert_allclose(answer["pose"]["translation"], tip, atol=1e-12)
    assert answer["position_error"] == pytest.approx(float(np.hypot(tip[0], tip[1] - 1.0)), rel=1e-6, abs=1e-15)
    assert answer["success"] is True


# ----------------------------------------------------------------------------- F12 (solver): squared errors underflow
def test_ik_errors_below_the_square_root_of_the_smallest_double_are_not_zero(client: TestClient) -> None:
    """A planar arm of two 1e-200 m links at q = 0 (tip [2e-200, 0, 0]), target [1e-200, 1e-200, 0], restarts 0,
    position tolerance 1e-210 m: the answer is success true, iterations 0, position_error 0.0, though its own pose
    is |[−1e-200, 1e-200]| = 1.414e-200 m from the target. Expected: the error of the answered pose (or a 422 for a
    tolerance or robot below the solver's range)."""
    rid = load_dh(client, {"name": "tiny", "links": [{"a": 1e-200, "alpha": 0}, {"a": 1e-200, "alpha": 0}]})
    body = {"target": {"translation": [1e-200, 1e-200, 0]}, "restarts": 0, "seed": [0.0, 0.0], "max_iterations": 1}
    body["tolerance"] = {"position": 1e-210, "orientation": 1e-6}
    r = client.post(f"/robots/{rid}/ik", json=body)
    assert r.status_code == 200, r.text[:300]
    answer = r.json()
    reached = np.array(answer["pose"]["translation"])
    true_error = float(np.hypot(*(reached[:2] / 1e-200 - [1.0, 1.0]))) * 1e-200
    assert answer["position_error"] == pytest.approx(true_error, rel=1e-9)
    assert answer["success"] is (true_error <= 1e-210)


# ----------------------------------------------------------------------------- F13/F14: millions of validation errors
def test_a_batch_of_bad_rows_answers_a_short_422_naming_the_first(client: TestClient) -> None:
    """{"qs": [["x"] * 1024] * 1500} (6 MB, inside every limit): pydantic reported every bad number of every row,
    twice (the list and the {name: value} form of the union): 1.5 million errors, 23.6 s of the event loop and a
    231 MB 422. Here 300 rows (4.7 s, 46 MB before). Expected: a 422 naming qs.0, a few items, a few kilobytes."""
    body = orjson.dumps({"qs": [["x"] * 1024] * 300})
    r = client.post("/robots/ur5/jacobian", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail[0]["loc"][:3] == ["body", "qs", 0], detail[0]
    assert len(detail) <= 51 and len(r.content) < 20_000, (len(detail), len(r.content))


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/robots/ur5/jacobian", {"q": [0.0] * 6}),
        ("/robots/ur5/ik", {"target": {"translation": [0.4, 0.1, 0.4]}}),
        ("/robots", {"builtin": "ur5"}),
        ("/transforms/twist", {"pose": {"translation": [0, 0, 1]}, "twist": [1, 0, 0, 0, 0, 0]}),
    ],
    ids=["compute", "ik", "load", "transform"],
)
def test_a_body_of_made_up_keys_answers_a_short_422(client: TestClient, path: str, body: dict) -> None:
    """100 000 keys no schema knows (1.1 MB): one `extra_forbidden` error each, built at 3 µs apiece on the event
    loop (400 000 keys: 4.4 s and a 48 MB 422 on /jacobian, 2.1 s on POST /robots). Expected: a 422 naming the
    first few and saying how many there are and which fields the body has; a few kilobytes."""
    raw = orjson.dumps({**body, **{f"k{i}": 0 for i in range(100_000)}})
    r = client.post(path, content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail[0]["loc"] == ["body", "k0"] and detail[0]["type"] == "extra_forbidden", detail[0]
    assert "100000 unknown fields" in detail[-1]["msg"], detail[-1]
    assert len(detail) <= 11 and len(r.content) < 5_000, (len(detail), len(r.content))


def test_a_made_up_key_is_echoed_within_bounds(client: TestClient) -> None:
    """A 300 000-character unknown key was echoed twice (loc and field): a 600 kB 422 for a 300 kB body."""
    r = client.post("/robots/ur5/jacobian", json={"q": [0.0] * 6, "z" * 300_000: 1})
    assert r.status_code == 422
    assert len(r.content) < 1_000 and r.json()["detail"][0]["field"].startswith("zzz"), len(r.content)


# ----------------------------------------------------------------------------- F15: an accepted inertia Pinocchio refuses
ROUNDED_I = [[0.02, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, -1e-12]]  # a thin rod's inertia, its zero printed as −1e-12


@pytest.mark.parametrize("path", ["mass-matrix", "inverse-dynamics", "dynamics-terms", "forward-dynamics"])
def test_a_payload_inertia_within_the_rounding_tolerance_answers(client: TestClient, path: str) -> None:
    """check_inertia accepts eigenvalues down to −1e-9 × the matrix's scale ("rounding in a printed table"), but
    Pinocchio's Inertia refuses any negative one (RuntimeError "The 3d inertia should be positive"): 500 for a
    payload inertia diag(0.02, 0.02, −1e-12), and for the same `I` in a DH link, at POST /robots. Expected: the
    answer for the nearest physical inertia, diag(0.02, 0.02, 0): the reference model's M with that payload."""
    q = np.array([0.1, -0.4, 0.7, 0.2, -0.3, 0.5])
    payload = {"mass": 1.5, "com": [0.0, 0.0, 0.1], "inertia": ROUNDED_I}
    extra = {"tau": [0.0] * 6} if path == "forward-dynamics" else {}
    r = quiet(client).post(f"/robots/ur5/{path}", json={"q": q.tolist(), "payload": payload, **extra})
    assert r.status_code == 200, r.text[:300]
    if path == "mass-matrix":
        loaded = rd.with_payload(reference_chain("ur5"), builtin("ur5").tip_frame, 1.5, np.array([0, 0, 0.1]), np.diag([0.02, 0.02, 0.0]))
        np.testing.assert_allclose(r.json()["mass_matrix"], rd.mass_matrix(loaded, q), atol=1e-9)


def test_a_dh_link_inertia_within_the_rounding_tolerance_loads(client: TestClient) -> None:
    table = {"name": "rod", "links": [{"a": 0.5, "alpha": 0, "m": 1.0, "r": [-0.25, 0, 0], "I": ROUNDED_I}]}
    r = quiet(client).post("/robots", json={"dh": table})
    assert r.status_code == 201, r.text[:300]
    # one revolute joint about z: M = I_zz + m·r² = 0 + 1·0.25² (the rod's own Izz rounds to 0)
    M = client.post(f"/robots/{r.json()['id']}/mass-matrix", json={"q": [0.3]}).json()["mass_matrix"]
    assert M[0][0] == pytest.approx(0.0625, abs=1e-12)


# ----------------------------------------------------------------------------- F16: dynamics of many mimic joints
def mimic_heavy_urdf(moving: int = 64, joints: int = 999) -> str:
    """A serial chain of ``joints`` revolute joints with mass, all but the first ``moving`` mimicking joint j0
    (inside KINSERVE_MAX_DOF = 64 and KINSERVE_MAX_JOINTS = 1000)."""
    limit = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'
    inertial = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    links = "".join(f'<link name="l{i}">{inertial}</link>' for i in range(joints + 1))
    chain = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/><origin xyz="0.001 0 0.001"/>'
        f'<axis xyz="0 1 0"/>{limit}' + ('<mimic joint="j0" multiplier="0.01"/>' if i >= moving else "") + "</joint>"
        for i in range(joints)
    )
    return f'<robot name="mimics">{links}{chain}</robot>'


@pytest.mark.parametrize(
    ("path", "extra"), [("mass-matrix", {}), ("dynamics-terms", {"qdot": [0.1] * 64}), ("forward-dynamics", {"tau": [0.0] * 64})]
)
def test_dynamics_of_a_robot_with_many_mimic_joints_is_costed_by_all_its_joints(tmp_path: Path, path: str, extra: dict) -> None:
    """cost.dynamics counted the 64 degrees of freedom, but Pinocchio's CRBA (and the Cholesky solve of forward
    dynamics, and the per-body Coriolis sum) runs over all 999 joints of this chain, 935 of them mimic joints,
    on nvExtended² matrices: 90 ms (M, q̈) to 190–370 ms (C) a configuration, estimated at 0.03–2 ms. So 10 000
    configurations (KINSERVE_MAX_BATCH) were estimated at 0.3–21 s, under the 30 s limit, for 15 minutes to an hour
    of compute. Here 20 configurations against a 1 s limit (2–7 s of work): expected 413 before any work."""
    with client_with(tmp_path, max_compute_seconds=1.0) as c:
        r = c.post("/robots", json={"urdf": mimic_heavy_urdf()})
        assert r.status_code == 201, r.text[:300]
        assert r.json()["dof"] == 64
        body = {"qs": np.random.default_rng(0).uniform(-1, 1, (20, 64)).tolist(), **extra}
        start = time.perf_counter()
        answer = c.post(f"/robots/{r.json()['id']}/{path}", json=body)
        elapsed = time.perf_counter() - start
    assert answer.status_code == 413, f"{answer.status_code} after {elapsed:.1f} s"
    assert "KINSERVE_MAX_COMPUTE_SECONDS" in answer.json()["detail"]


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
    """The kinematics routes counted only the 64 DoF too; Pinocchio's passes visit all 999 joints: /fk took 12.6
    times its estimate, /jacobian, /velocity and /torques 5–6 times (0.2–0.4 ms a configuration here). 3000
    configurations were estimated at 0.1–0.2 s and took 0.5–1.2 s: against a 0.4 s limit, now a 413 before any
    work. The same batch of the 64-DoF chain with no mimic joint still passes (the estimate did not just grow)."""
    qs = np.random.default_rng(0).uniform(-1, 1, (3000, 64)).tolist()
    with client_with(tmp_path, max_compute_seconds=0.4) as c:
        heavy = c.post("/robots", json={"urdf": mimic_heavy_urdf()}).json()["id"]
        light = c.post("/robots", json={"urdf": mimic_heavy_urdf(joints=64)}).json()["id"]
        answer = c.post(f"/robots/{heavy}/{path}", json={"qs": qs, **extra})
        assert answer.status_code == 413, answer.text[:300]
        assert "KINSERVE_MAX_COMPUTE_SECONDS" in answer.json()["detail"]
        assert c.post(f"/robots/{light}/{path}", json={"qs": qs, **extra}).status_code == 200
