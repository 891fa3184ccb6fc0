"""Serial chains with mimic joints (every Jacobian endpoint, tip velocity), IK answers whose squared error
overflows, listing without rebuilding models, unknown frame names that must not block the event loop: each test
reproduces one defect found by probing as a hostile
client or a careful user, and asserts what shared/API.md asks for. Numbers come from an independent source
(app.reference's textbook chain built from the URDF with yourdfpy, or finite differences)."""

from __future__ import annotations

import asyncio
import random
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.reference.chain import Chain, forward_kinematics, geometric_jacobian, spatial_jacobian
from app.reference.urdf import chain_from_urdf_joints
from tests.conftest import urdf_rows

# A serial chain whose last moving joint mimics an earlier one (a parallel-jaw finger, a coupled knuckle):
# every joint supports the tip, so frame_jacobians takes its computeJointJacobians path.
LIMIT = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'
MIMIC_CHAIN = f"""<robot name="mimic_chain"><link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{LIMIT}</joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{LIMIT}</joint>
<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{LIMIT}
<mimic joint="j2" multiplier="2" offset="0.1"/></joint>
<joint name="t" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.2 0 0.05"/></joint>
</robot>"""
Q_MIMIC = [0.3, 0.5]


def reference_of(urdf: str, tmp_path: Path, joint_names: list[str]) -> Chain:
    path = tmp_path / "robot.urdf"
    path.write_text(urdf)
    parsed = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    return chain_from_urdf_joints(urdf_rows(parsed), joint_names)


def load_urdf(client: TestClient, urdf: str, tip: str) -> dict:
    r = client.post("/robots", json={"urdf": urdf, "tip_frame": tip})
    assert r.status_code == 201, r.text
    return r.json()


def quiet(client: TestClient) -> TestClient:
    """The same app, answering a server error as the 500 a client sees instead of raising it into the test."""
    return TestClient(client.app, raise_server_exceptions=False)


# ----------------------------------------------------------------------------- F1: mimic joint in a serial chain
@pytest.mark.parametrize(
    "extra",
    [{}, {"reference": "local"}, {"reference": "spatial"}, {"point": [0.05, -0.02, 0.1]}],
    ids=["world", "local", "spatial", "point"],
)
def test_jacobian_of_a_serial_chain_with_a_mimic_joint(client: TestClient, tmp_path: Path, extra: dict) -> None:
    """frame_jacobians' serial-chain path (1d7cc94) copies data.J into a (6, nv) array, but with a mimic joint
    Pinocchio's data.J has one column per joint including the mimic one (nvExtended = 3 here, nv = 2):
    ValueError 'could not broadcast (6,3) into (6,2)' -> 500 on /jacobian (and /velocity, /torques,
    /conditioning, /inverse-velocity, IK restarts and batches: see the next tests). `computeFrameJacobian`,
    the path before 1d7cc94, handles mimic joints. Expected: 200 and the textbook Jacobian, whose j2 column
    carries the mimic's 2x contribution."""
    robot = load_urdf(client, MIMIC_CHAIN, "tip")
    chain = reference_of(MIMIC_CHAIN, tmp_path, [j["name"] for j in robot["joints"]])
    r = quiet(client).post(f"/robots/{robot['id']}/jacobian", json={"q": Q_MIMIC, **extra})
    assert r.status_code == 200, r.text[:300]
    q = np.array(Q_MIMIC)
    point = np.array(extra["point"]) if "point" in extra else None
    J_world = geometric_jacobian(chain, q, "tip", point)
    if extra.get("reference") == "local":
        R = forward_kinematics(chain, q)["tip"][:3, :3]
        expected = np.vstack([R.T @ J_world[:3], R.T @ J_world[3:]])
    elif extra.get("reference") == "spatial":
        expected = spatial_jacobian(chain, q, "tip")
    else:
        expected = J_world
    np.testing.assert_allclose(np.array(r.json()["jacobian"]), expected, atol=1e-9)


@pytest.mark.parametrize(
    "path,body",
    [
        ("velocity", {"q": Q_MIMIC, "qdot": [1.0, 0.0]}),
        ("torques", {"q": Q_MIMIC, "wrench": [1.0, 0, 0, 0, 0, 0]}),
        ("conditioning", {"q": Q_MIMIC}),
        ("inverse-velocity", {"q": Q_MIMIC, "twist": [0.1, 0, 0, 0, 0, 0], "axes": [True, False, False, False, False, False]}),
        ("jacobian", {"qs": [Q_MIMIC, Q_MIMIC]}),
        ("ik", {"targets": [{"translation": [0.5, 0.0, 0.3]}] * 2, "axes": [True, False, True, False, False, False]}),
    ],
)
def test_every_jacobian_endpoint_answers_on_a_serial_chain_with_a_mimic_joint(client: TestClient, path: str, body: dict) -> None:
    """The same data.J shape error reaches every endpoint built on frame_jacobians: 500 for each of these.
    Expected 200 (the contract: never a 500 for a client's input)."""
    robot = load_urdf(client, MIMIC_CHAIN, "tip")
    r = quiet(client).post(f"/robots/{robot['id']}/{path}", json=body)
    assert r.status_code == 200, r.text[:300]


def test_velocity_on_a_serial_chain_with_a_mimic_joint_is_the_textbook_one(client: TestClient, tmp_path: Path) -> None:
    """/velocity = J·q̇ with the mimic's contribution (d/dt of the tip at q̇ = [0, 1] moves j3 at 2 rad/s)."""
    robot = load_urdf(client, MIMIC_CHAIN, "tip")
    chain = reference_of(MIMIC_CHAIN, tmp_path, [j["name"] for j in robot["joints"]])
    r = quiet(client).post(f"/robots/{robot['id']}/velocity", json={"q": Q_MIMIC, "qdot": [0.0, 1.0]})
    assert r.status_code == 200, r.text[:300]
    expected = geometric_jacobian(chain, np.array(Q_MIMIC), "tip") @ np.array([0.0, 1.0])
    np.testing.assert_allclose(r.json()["twist"], expected, atol=1e-9)


# ----------------------------------------------------------------------------- F2: IK target far enough to overflow ‖e‖²
@pytest.mark.parametrize("batched", [False, True], ids=["target", "targets"])
@pytest.mark.parametrize("restarts", [0, 1])
def test_ik_answer_for_a_target_whose_squared_error_overflows_is_consistent(
    client: TestClient, batched: bool, restarts: int
) -> None:
    """target translation [1e200, 0.2, 0.3] m (finite, so accepted): ‖e‖² overflows to inf, `score < best_score`
    (inf < inf) is never true, and the attempt's "best" stays the placeholder: the answer is 200 with
    position_error 0.0 and orientation_error 0.0 (the true error is 1e200 m), a reason saying "best position error
    0 m", and a pose that is not the pose of the answered q (the identity for `target`; for `targets` with a
    restart an all-zero 4×4 "matrix", rotation all zeros, quaternion [0, 0, 0, 1]). Reproduce:
    POST /robots/ur5/ik {"target": {"translation": [1e200, 0.2, 0.3]}, "restarts": 0}.
    Expected (API.md, IK): either a 422 naming the target, or an answer whose `pose` is the pose of its `q` and
    whose position_error is |p_target − p(q)|."""
    target = {"translation": [1e200, 0.2, 0.3]}
    body = {"targets": [target]} if batched else {"target": target}
    r = client.post("/robots/ur5/ik", json={**body, "restarts": restarts})
    if r.status_code == 422:
        assert "target" in r.text
        return
    assert r.status_code == 200, r.text[:300]
    a = r.json()
    q = a["q"][0] if batched else a["q"]
    pose = a["pose"][0] if batched else a["pose"]
    pe = a["position_error"][0] if batched else a["position_error"]
    fk = client.post("/robots/ur5/fk", json={"q": q}).json()["poses"]["tool0"]
    np.testing.assert_allclose(pose["matrix"], fk["matrix"], atol=1e-9)
    p = np.array(fk["translation"])
    assert pe == pytest.approx(float(np.linalg.norm(np.array(target["translation"]) - p)), rel=1e-9)


# ----------------------------------------------------------------------------- F3: GET /robots rebuilds every stored model
def big_urdf(tag: str, dof: int = 64, links: int = 1000) -> str:
    """A URDF inside every default limit (64 DoF, 1000 links, 235 kB): about 67 MiB of model memory by the
    registry's own estimate, 0.2-0.9 s to build."""
    inertial = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
    parts = [f'<robot name="big{tag}">'] + [f'<link name="l{i}">{inertial}</link>' for i in range(links)]
    for i in range(1, links):
        if i <= dof:
            parts.append(
                f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/><origin xyz="0 0 0.1"/>'
                f'<axis xyz="0 1 0"/>{LIMIT}</joint>'
            )
        else:
            parts.append(
                f'<joint name="f{i}" type="fixed"><parent link="l{dof}"/><child link="l{i}"/><origin xyz="0.01 0 0"/></joint>'
            )
    return "".join([*parts, "</robot>"])


def test_listing_robots_does_not_rebuild_every_stored_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """GET /robots calls registry.loaded(), which builds (parses, validates, runs Pinocchio's URDF parser, makes a
    pin.Data) every stored robot whose model is not in the byte-bounded cache. Robots that do not all fit the cache
    are evicted in LRU order by the listing itself, so *every* GET /robots rebuilds *every* one: cost
    O(stored robots × build), up to KINSERVE_MAX_ROBOTS = 1000 × ~0.5 s, with no estimate or limit at the door,
    in Starlette's 40-thread pool (not the compute limiter). Measured on a live server (cache 80 MiB,
    4 big robots stored): one GET /robots 3.8 s; 12 concurrent ones starved /health for 3.1 s (6 stored, 4
    concurrent: 0.8 s). Here: 3 big robots, a cache that holds one; the second listing builds 3 models again.
    Expected: listing reads the summaries (kept with the records, or cached apart from the models) without
    building models, or its cost is bounded (pagination) and refused with 413 at the door."""
    from app.registry import registry as registry_module

    app = create_app(Settings(data_dir=tmp_path / "data", model_cache_bytes=80 << 20))
    with TestClient(app) as client:
        for i in range(3):
            assert client.post("/robots", json={"urdf": big_urdf(str(i))}).status_code == 201
        assert client.get("/robots").status_code == 200
        builds = []
        real = registry_module.build_urdf_robot
        monkeypatch.setattr(registry_module, "build_urdf_robot", lambda *a, **k: builds.append(1) or real(*a, **k))
        r = client.get("/robots")
        assert r.status_code == 200 and len(r.json()) == 3
        assert not builds, f"GET /robots rebuilt {len(builds)} robot models"


# ----------------------------------------------------------------------------- F4: the 404's close matches block the loop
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
    """Robot.frame_id -> errors.unknown() runs difflib.get_close_matches(name, every frame) on the event loop (the
    async route calls frame_query before any offload). With a URDF of 1000 links and 1000 joints whose names are
    199 characters of 'a'/'b' (880 kB, inside every limit, loads in 0.2 s), ONE request naming an unknown frame
    of the same kind answered its 404 after 18.6 s on a live server, and /health waited 18.6 s meanwhile
    (in process: 21.5 s). Reproduce: POST /robots {"urdf": many_long_names_urdf(rng, 1000)}, then
    POST /robots/{id}/fk {"q": [0]*6, "frames": [ab_name(rng)]}. Here 250 links (500 frames): the loop is
    blocked for seconds. Expected: a 404 listing close matches in bounded time (candidates and name length capped,
    e.g. compare at most the first 64 characters and at most a few hundred names, or a cheaper similarity),
    never blocking other clients (contract, Limits)."""
    rng = random.Random(1)
    app = create_app(Settings(data_dir=tmp_path / "data"))

    async def scenario() -> tuple[int, float]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test", timeout=300) as c:
            r = await c.post("/robots", json={"urdf": many_long_names_urdf(rng, 250)})
            assert r.status_code == 201, r.text[:300]
            rid = r.json()["id"]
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
            r = await c.post(f"/robots/{rid}/fk", json={"q": [0.0] * 6, "frames": [ab_name(rng)]})
            done.set()
            await tick
            return r.status_code, max(gaps)

    status, worst = asyncio.run(scenario())
    assert status == 404
    assert worst < 0.3, f"the event loop was blocked for {worst:.2f} s by one 404"


def test_ik_answer_from_a_seed_whose_squared_error_overflows_is_consistent(client: TestClient) -> None:
    """The same placeholder answer from the other side: a DH robot with two unbounded prismatic joints (then a
    revolute one), seed [1e200, 0, 0] (finite, the right length), position-only target [0.1, 0, 0.3]:
    200 with q = [1e200, 0, 0] (the seed), position_error 0.0, and pose = the identity, while FK of that q puts
    the tool at z = 1e200. Expected: 422 (the result is not finite / the seed is out of any physical range) or a
    pose that is FK(q) with position_error = |p_target − p(q)|."""
    links = [{"type": "prismatic", "a": 0, "alpha": 0}] * 2 + [{"a": 0.1, "alpha": 0.2}]
    r = client.post("/robots", json={"dh": {"name": "slides3", "convention": "standard", "links": links}})
    assert r.status_code == 201, r.text
    rid = r.json()["id"]
    target = [0.1, 0.0, 0.3]
    body = {
        "target": {"translation": target},
        "seed": [1e200, 0, 0],
        "restarts": 0,
        "axes": [True, True, True, False, False, False],
    }
    r = client.post(f"/robots/{rid}/ik", json=body)
    if r.status_code == 422:
        return
    assert r.status_code == 200, r.text[:300]
    a = r.json()
    fk = client.post(f"/robots/{rid}/fk", json={"q": a["q"]}).json()["poses"]["tool"]
    np.testing.assert_allclose(a["pose"]["matrix"], fk["matrix"], rtol=1e-12, atol=1e-9)
    # the distance, scaled (np.linalg.norm squares: |1e200|² overflows to inf although the distance is 1e200 m)
    assert a["position_error"] == pytest.approx(float(np.hypot.reduce(np.array(target) - fk["translation"])), rel=1e-9)
