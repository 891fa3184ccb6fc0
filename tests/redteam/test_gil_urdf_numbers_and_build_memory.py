"""Big inverse-dynamics batches that must not hold the GIL for seconds, URDF numbers and inertials read as urdfdom
reads them, the reference's mimic multiplier of zero, working-memory limits, builds a few at a time, and the model
memory estimate with mimic joints: each test reproduces a defect found by probing as a hostile client or a careful
user, and asserts what shared/API.md asks for."""

from __future__ import annotations

import io
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from tests.redteam.test_ik_tolerances_paths_and_list_bounds import mimic_heavy_urdf

NPY = {"content-type": "application/x-npy", "accept": "application/x-npy"}


def client_with(tmp_path: Path, **settings: Any) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp_path / "data", **settings)))


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


# ----------------------------------------------------------------------------- F1: one rneaInParallel per batch
def test_inverse_dynamics_of_a_big_batch_does_not_hold_the_gil_for_seconds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """F1: /inverse-dynamics ran a batch of 16 or more configurations as ONE `pin.rneaInParallel` call, which
    holds the GIL from start to end (0.2 µs per configuration and joint). On the 999-joint chain (64 DoF, 935
    mimic joints) 10 000 configurations (KINSERVE_MAX_BATCH; estimated at 5 s, under the 30 s limit) held it
    for 2.0 s: a live server's /health took 1.9 s to answer (shared/API.md: never more than a second; 0.03 s
    with the batch in chunks). Expected: no single call over more than 50 000 configuration-joints (≈ 10 ms),
    and the answer the same, bit for bit, as Pinocchio's rnea one configuration at a time."""
    calls: list[int] = []
    parallel = pin.rneaInParallel

    def counted(threads: int, pool: Any, q: np.ndarray, *rest: Any) -> Any:
        calls.append(q.shape[1] * pool.getModel(0).njoints)
        return parallel(threads, pool, q, *rest)

    monkeypatch.setattr(pin, "rneaInParallel", counted)
    with client_with(tmp_path) as c:
        r = c.post("/robots", json={"urdf": mimic_heavy_urdf()})
        assert r.status_code == 201, r.text[:300]
        rid = r.json()["id"]
        Q = np.random.default_rng(0).uniform(-1, 1, (10_000, 64))
        answer = c.post(f"/robots/{rid}/inverse-dynamics", content=npy(Q), headers=NPY)
        assert answer.status_code == 200, answer.text[:300]
        tau = np.load(io.BytesIO(answer.content))
        robot = c.app.state.registry.get(rid)  # type: ignore[attr-defined]
    assert calls and max(calls) <= 50_000, f"{len(calls)} calls, the largest over {max(calls, default=0)} configuration-joints"
    data = robot.model.createData()
    zero = np.zeros(64)
    for b in (0, 1, 4999, 9999):
        np.testing.assert_array_equal(tau[b], pin.rnea(robot.model, data, robot.configurations(Q[b : b + 1])[0], zero, zero))


# ----------------------------------------------------------------------------- F2: inertials Pinocchio drops
def two_link(l1_inertial: str) -> str:
    """Two revolute joints (x, then y 0.3 m along x); link l1 carries ``l1_inertial``, l2 a unit mass."""
    unit = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
    limit = '<limit lower="-2" upper="2" effort="1" velocity="1"/>'
    return (
        f'<robot name="t"><link name="base"/><link name="l1">{l1_inertial}</link><link name="l2">{unit}</link>'
        f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.5"/><axis xyz="1 0 0"/>{limit}</joint>'
        f'<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{limit}</joint></robot>'
    )


def inertial(mass: str = "1", ixx: str = "0.2", com: str = "0 0 0.1", inertia: str | None = None) -> str:
    inertia = f'<inertia ixx="{ixx}" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/>' if inertia is None else inertia
    return f'<inertial><origin xyz="{com}"/><mass value="{mass}"/>{inertia}</inertial>'


def reference_mass_matrix(text: str, q: np.ndarray) -> np.ndarray:
    """M(q) of the document as yourdfpy (the service's validator) reads it, by the textbook algorithm."""
    import yourdfpy

    from app.reference import dynamics as rd
    from app.reference.urdf import chain_from_urdf_joints
    from tests.conftest import urdf_rows

    parsed = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False)
    return rd.mass_matrix(chain_from_urdf_joints(urdf_rows(parsed), ["j1", "j2"]), q)




@pytest.mark.parametrize(
    "l1",
    [
        pytest.param(inertial(mass="1 "), id="mass-space"),  # Python's float reads 1, urdfdom's stream refuses it
        pytest.param(inertial(ixx="0.2 "), id="ixx-space"),
        pytest.param(inertial(com="0 0 0.1 "), id="com-space"),  # a vector: urdfdom splits it at spaces
        pytest.param(inertial(mass="1_0"), id="mass-underscore"),  # Python's float reads 10
        pytest.param(inertial(mass="\u0662"), id="mass-arabic"),  # Arabic-Indic two: Python's float reads 2
        pytest.param(inertial(ixx="2e-1\u00a0"), id="ixx-nbsp"),
        pytest.param(inertial(inertia='<inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0"/>'), id="no-iyz"),
        pytest.param('<inertial><origin xyz="0 0 0.1"/><mass value="1"/></inertial>', id="no-inertia"),  # a point mass
        pytest.param(
            '<inertial><origin xyz="0 0 0.1"/><inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/></inertial>',
            id="no-mass",
        ),
        pytest.param(
            '<inertial><origin xyz="0 0 0.1"/><mass/><inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0" ixz="0" iyz="0"/></inertial>',
            id="mass-no-value",
        ),
    ],
)
def test_an_inertial_pinocchio_cannot_read_is_refused_or_read_as_written(client: TestClient, l1: str) -> None:
    """F2: the service validates a URDF with yourdfpy (Python's float) and computes with Pinocchio (urdfdom, a C++
    stream that must end at the number's end). Where urdfdom cannot read a link's <inertial> it prints an error
    and builds the model without it: with `<mass value="1 "/>` (a trailing space) link l1 had no mass and no
    inertia, and /mass-matrix answered M₁₁ = 0.1 where the document says 0.31 (l1: 0.2 + 1 kg·(0.1 m)², l2: 0.1); the
    same for `1_0` (10 to Python), Arabic digits, an <inertia> without iyz, an <inertial> without <mass>.
    Expected: a 422 naming the link, or the dynamics of the document as written."""
    text = two_link(l1)
    r = client.post("/robots", json={"urdf": text})
    if r.status_code == 422:
        assert "l1" in r.json()["detail"], r.text
        return
    assert r.status_code == 201, r.text[:300]
    q = np.array([0.3, -0.7])
    M = client.post(f"/robots/{r.json()['id']}/mass-matrix", json={"q": q.tolist()}).json()["mass_matrix"]
    np.testing.assert_allclose(M, reference_mass_matrix(text, q), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("attr", "value", "words"),
    [
        ("lower", "-1_0", ["joint 'j1'", "lower", "'-1_0'"]),
        ("upper", "\u0661", ["joint 'j1'", "upper", "number"]),
        ("effort", "1e999", ["joint 'j1'", "effort", "finite"]),
        ("velocity", "", ["joint 'j1'", "velocity", "number"]),
    ],
)
def test_a_joint_number_urdfdom_cannot_read_names_the_joint_and_attribute(client: TestClient, attr: str, value: str, words: list[str]) -> None:
    """F2 (the message): where urdfdom refused a number of a joint's <limit> (or <mimic>, <dynamics>…), the 422
    said only "The XML stream does not contain a valid URDF model." (urdfdom's reason went to the server's
    stderr). Expected: the joint and the attribute named, with the value."""
    text = two_link(inertial()).replace('<limit lower="-2" upper="2" effort="1" velocity="1"/>', "LIMIT", 1)
    limit = {"lower": "-2", "upper": "2", "effort": "1", "velocity": "1", attr: value}
    text = text.replace("LIMIT", "<limit " + " ".join(f'{k}="{v}"' for k, v in limit.items()) + "/>")
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 422, r.text[:300]
    assert all(w in r.json()["detail"] for w in words), r.json()["detail"]


def test_joint_numbers_with_surrounding_spaces_are_read_as_written(client: TestClient) -> None:
    """A trailing space after a limit or mimic number (which urdfdom's stream refused, answering the generic
    422) is read as the number it follows, by both parsers."""
    text = two_link(inertial()).replace('lower="-2" upper="2"', 'lower=" -1.5 " upper="1.25 "', 1)
    text = text.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1" multiplier="2 " offset=" 0.5"/>')
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 201, r.text[:300]
    assert [(j["name"], j["lower"], j["upper"]) for j in r.json()["joints"]] == [("j1", -1.5, 1.25)]
    pose = client.post(f"/robots/{r.json()['id']}/fk", json={"q": [0.25], "frames": ["l2"]}).json()["poses"]["l2"]
    # j1 turns 0.25 rad about x at (0, 0, 0.5); l2 sits 0.3 m along x (unmoved by Rx), turned 2·0.25 + 0.5 about y
    np.testing.assert_allclose(pose["translation"], [0.3, 0.0, 0.5], atol=1e-15)
    Rx = np.array([[1, 0, 0], [0, np.cos(0.25), -np.sin(0.25)], [0, np.sin(0.25), np.cos(0.25)]])
    c, s = np.cos(1.0), np.sin(1.0)
    np.testing.assert_allclose(pose["rotation"], Rx @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), atol=1e-15)


# ----------------------------------------------------------------------------- F3: the tests' own URDF reference
def test_the_reference_reads_a_mimic_multiplier_of_zero_as_zero() -> None:
    """F3 (tests only): ``tests.conftest.urdf_rows`` read `<mimic multiplier="0">` as 1 (``multiplier or 1.0``),
    so the textbook reference disagreed with the service by 0.32 m on such a joint and a test of it would have
    blamed the right answer. Expected: the mimic joint held at its offset."""
    import yourdfpy

    from tests.conftest import urdf_rows

    text = two_link(inertial()).replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1" multiplier="0" offset="0.5"/>')
    rows = urdf_rows(yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False))
    assert [r["mimic"] for r in rows] == [None, ("j1", 0.0, 0.5)]


# ----------------------------------------------------------------------------- F4: the answer's copies
def _peak_rss_mib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) // 1024
    raise AssertionError("no VmHWM")


@pytest.mark.parametrize("limit_mib", [200, 300])
def test_an_accepted_request_stays_within_the_working_memory_limit(tmp_path: Path, limit_mib: int) -> None:
    """F4: /fk of every PR2 frame (163) for 623 configurations (a 61 MiB answer, under the 64 MiB limit) was
    estimated at 171 MiB of working memory and accepted under KINSERVE_MAX_WORK_BYTES = 200 or 300 MiB, and the
    server's peak RSS grew by 354 MiB: the JSON answer was concatenated field by field and bracket by bracket,
    three or four copies of it at once, and the estimate counted one. Expected (shared/API.md, Limits): a request
    whose working memory would exceed the limit is refused with 413; one that is served stays within it."""
    import http.client

    import orjson

    from tests.live import live_server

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
        before = _peak_rss_mib(srv.pid)
        status, text = post({"qs": qs, "frames": "all"})
        grown = _peak_rss_mib(srv.pid) - before
        conn.close()
    if status == 413:
        assert b"KINSERVE_MAX_WORK_BYTES" in text, text[:300]
        return
    assert status == 200, text[:300]
    assert len(text) > 60 * 2**20
    assert grown <= limit_mib, f"served, and the peak RSS grew by {grown} MiB (limit {limit_mib} MiB)"


# ----------------------------------------------------------------------------- F5: unbounded concurrent builds
class _Overlap:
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


def _distinct_urdfs(n: int) -> list[str]:
    return [two_link(inertial()).replace('<robot name="t">', f'<robot name="t{i}">') for i in range(n)]


@pytest.mark.parametrize("how", ["upload", "post", "evicted"])
def test_robots_are_built_a_few_at_a_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str) -> None:
    """F5: loading a robot (POST /robots, /robots/upload) and rebuilding an evicted one on its next request ran
    in the thread pool of plain routes (40 threads), as many at once as requests came. 30 clients uploading
    the 999-joint mimic chain at once (0.3 s of CPU and ~115 MiB each to build) took a live server's peak RSS
    from 205 MiB to 1.8 GiB and its /health to 4.6 s; 30 requests on 30 such robots evicted from the 512 MiB
    model cache: 2.0 GiB and 3.8 s. Expected: builds share the compute pool (KINSERVE_COMPUTE_THREADS = 2 at
    once), which bounds their memory and leaves the event loop the GIL."""
    import app.registry.registry as registry_module

    overlap = _Overlap(registry_module.build_urdf_robot)
    monkeypatch.setattr(registry_module, "build_urdf_robot", overlap)
    texts = _distinct_urdfs(8)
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

        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(8) as pool:
            statuses = list(pool.map(one, range(8)))
        threads = c.app.state.settings.compute_threads  # type: ignore[attr-defined]
    assert set(statuses) <= {200, 201}, statuses
    assert overlap.most <= threads, f"{overlap.most} robots were built at once (KINSERVE_COMPUTE_THREADS = {threads})"


# ----------------------------------------------------------------------------- F6: the Data of mimic joints
MEASURE_MIMIC_DATA = """
import sys
sys.path.insert(0, sys.argv[3])
from tests.redteam.test_ik_tolerances_paths_and_list_bounds import mimic_heavy_urdf
from app.registry.urdf import build_urdf_robot
def rss():
    return next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmRSS:"))
model = build_urdf_robot(mimic_heavy_urdf(int(sys.argv[1]), int(sys.argv[2]))).model
before = rss()
datas = [model.createData() for _ in range(5)]
print((rss() - before) / 5)
"""


@pytest.mark.parametrize(("moving", "joints"), [(64, 999), (20, 999)])
def test_the_model_memory_estimate_counts_mimic_joints(moving: int, joints: int) -> None:
    """F6: the model cache (KINSERVE_MODEL_CACHE_BYTES) counts each robot by `model_bytes`, whose `pin.Data`
    term is fitted to chains without mimic joints (32·nv³ + 400·nv² + 16 KiB per joint). A Data of the
    999-joint chain with 935 mimic joints measured 45 MiB for an estimate of 25 (20 DoF and 979 mimic joints:
    30 for 16): Pinocchio sizes part of it by nvExtended (999), so the cache held about twice its budget."""
    import subprocess
    import sys

    from app.registry.registry import model_bytes
    from app.registry.urdf import build_urdf_robot

    root = str(Path(__file__).resolve().parents[2])
    out = subprocess.run(
        [sys.executable, "-c", MEASURE_MIMIC_DATA, str(moving), str(joints), root], capture_output=True, text=True, timeout=120, cwd=root
    )
    measured = float(out.stdout.strip() or "nan")
    model = build_urdf_robot(mimic_heavy_urdf(moving, joints)).model
    estimate = model_bytes(model, 1) - model_bytes(model, 0)
    assert 0.7 < measured / estimate < 1.4, (measured / 2**20, estimate / 2**20)


# ----------------------------------------------------------------------------- F7: the IK seed tables' bookkeeping
def test_seed_tables_built_for_several_frames_at_once_never_raise(monkeypatch: pytest.MonkeyPatch) -> None:
    """F7: `SeedTable.of` keeps TABLE_FRAMES tables per robot in a plain dict and evicts the oldest with
    `del tables[next(iter(tables))]`, unguarded: two threads evicting at once pick the same key and the second
    raises KeyError (or RuntimeError: the dict changed while another thread iterated it), a 500 to an IK request
    with restarts while another solves the same robot for another frame (the compute pool runs two at once).
    Here 6 threads build tables of 12 frames (4 entries each, so the bookkeeping is most of the time; the GIL
    switched every microsecond): 1–7 errors in 18 000 calls on main (none in one run of six), 11–18 in 60 000; 36 000 here. Expected: none, and each table the same."""
    import sys
    from collections import Counter

    from app.kinematics import ik
    from tests.conftest import shared_registry

    monkeypatch.setattr(ik, "TABLE_SIZE", 4)
    robot = shared_registry().builtin("ur5")
    frames = [robot.frame_id(f) for f in robot.frames[:12]]
    errors: Counter[str] = Counter()
    tables: dict[int, np.ndarray] = {}

    def work(k: int) -> None:
        for i in range(6000):
            frame = frames[(i * 7 + k) % len(frames)]
            try:
                table = ik.SeedTable.of(robot, frame)
            except Exception as exc:  # noqa: BLE001  what a request would have answered 500 for
                errors[type(exc).__name__] += 1
                continue
            first = tables.setdefault(frame, table.p)
            if not np.array_equal(first, table.p):
                errors["different table"] += 1

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors, dict(errors)


# ----------------------------------------------------------------------------- F8: an <axis> without xyz
def test_an_axis_element_without_xyz_is_refused_or_read_as_the_reference_reads_it(client: TestClient) -> None:
    """F8: for `<axis/>` (the element, no `xyz`) yourdfpy and the tests' reference read URDF's default (1, 0, 0),
    but urdfdom only applies that default when the element is absent and otherwise leaves (0, 0, 0): Pinocchio
    built a joint that moves nothing, the summary listed its axis as [0, 0, 0] and /fk answered poses 0.27 m
    and 0.27 rad from the reference's (j2 at −0.3 rad). The service refuses a zero axis written out
    (`xyz="0 0 0"`) with a 422; this is the same joint. Expected: a 422 naming the joint and its axis, or the
    reference's pose."""
    import yourdfpy

    from app.reference.chain import forward_kinematics
    from app.reference.urdf import chain_from_urdf_joints
    from tests.conftest import urdf_rows

    text = two_link(inertial()).replace('<axis xyz="0 1 0"/>', "<axis/>", 1)
    r = client.post("/robots", json={"urdf": text})
    if r.status_code == 422:
        assert "j2" in r.json()["detail"] and "axis" in r.json()["detail"], r.text
        return
    assert r.status_code == 201, r.text[:300]
    q = np.array([0.4, -0.3])
    got = client.post(f"/robots/{r.json()['id']}/fk", json={"q": q.tolist(), "frames": ["l2"]}).json()["poses"]["l2"]["matrix"]
    parsed = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False)
    expected = forward_kinematics(chain_from_urdf_joints(urdf_rows(parsed), ["j1", "j2"]), q)["l2"]
    np.testing.assert_allclose(got, expected, atol=1e-12)


# ----------------------------------------------------------------------------- F9: one limiter, several event loops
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


def test_an_app_driven_from_several_event_loops_answers_concurrent_requests() -> None:
    """F9: the compute pool's `anyio.CapacityLimiter` was made once per app, in whichever event loop came
    first, and awaited from every loop the app runs in. A `TestClient` used without `with` (as the suite's own
    in-process replicas are) runs each request in its own loop: 16 threads posting offloaded /jacobian batches
    to one such client hung for good (a waiter in one loop is never woken by a release in another), and
    POST /robots, now in the same pool, hung the suite's test_max_robots_holds_across_two_replicas.
    Expected: every request answers (a limiter per event loop; a server runs one loop per process)."""
    import subprocess
    import sys

    root = str(Path(__file__).resolve().parents[2])
    try:
        out = subprocess.run([sys.executable, "-c", SEVERAL_LOOPS, root], capture_output=True, text=True, timeout=90, cwd=root)
    except subprocess.TimeoutExpired:
        pytest.fail("16 concurrent requests through one app from several event loops did not answer in 90 s")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[200, 201]", out.stdout
