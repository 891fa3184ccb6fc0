"""The Python client (`kinserve/`) against a live server: every endpoint, compared with the raw HTTP answers,
both transports (JSON and .npy batches), and typed errors carrying the server's status and detail."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from kinserve import AsyncClient, Client, InvalidInput, KinserveError, NotAcceptable, NotFound, Unauthorized
from kinserve.client import NPY

from ..live import LiveServer, live_server

ROOT = Path(__file__).resolve().parents[2]
Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
QS = np.random.default_rng(7).uniform(-2.5, 2.5, (5, 6))
TWO_LINK = ROOT / "robots/examples/two_link.urdf"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("client-data")) as s:
        yield s


@pytest.fixture(scope="module", params=["json", "npy"])
def client(request: pytest.FixtureRequest, server: LiveServer) -> Iterator[Client]:
    """The client with its default size rule, once with every batch as JSON and once with every batch as .npy."""
    with Client(server.url, npy_min_batch=10**9 if request.param == "json" else 1) as c:
        yield c


def raw(server: LiveServer, endpoint: str, body: dict[str, Any], robot: str = "ur5") -> Any:
    r = httpx.post(f"{server.url}/robots/{robot}/{endpoint}", json=body, timeout=30)
    assert r.status_code == 200, r.text
    return r.json()


def close(a: Any, b: Any) -> None:
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=0, atol=1e-12)


def test_fkine_single_batch_and_frames(client: Client, server: LiveServer) -> None:
    ur5 = client.robot("ur5")
    one = raw(server, "fk", {"q": Q})["poses"]["tool0"]["matrix"]
    close(ur5.fkine(Q), one)
    batch = raw(server, "fk", {"qs": QS.tolist(), "frames": ["tool0", "wrist_1_link"]})["poses"]
    poses = ur5.fkine(QS, frames=["tool0", "wrist_1_link"])
    assert isinstance(poses, dict) and list(poses) == ["tool0", "wrist_1_link"]
    close(poses["wrist_1_link"], [p["wrist_1_link"]["matrix"] for p in batch])
    close(ur5.fkine(QS, frames="wrist_1_link"), [p["wrist_1_link"]["matrix"] for p in batch])
    every = ur5.fkine(QS, frames="all")
    assert isinstance(every, dict) and set(every) == set(ur5.frames) and every["tool0"].shape == (5, 4, 4)
    close(ur5.fkine(dict(zip(ur5.joint_names, Q, strict=True))), one)


def test_jacobians_match_the_raw_answers(client: Client, server: LiveServer) -> None:
    ur5 = client.robot("ur5")
    close(ur5.jacob0(Q), raw(server, "jacobian", {"q": Q})["jacobian"])
    close(ur5.jacobe(QS), raw(server, "jacobian", {"qs": QS.tolist(), "reference": "local"})["jacobian"])
    body = {"qs": QS.tolist(), "reference": "spatial", "point": [0, 0, 0.1], "frame": "wrist_3_link"}
    close(ur5.jacobian(QS, frame="wrist_3_link", reference="spatial", point=[0, 0, 0.1]), raw(server, "jacobian", body)["jacobian"])
    close(ur5.jacobian(Q, expressed_in="base_link"), raw(server, "jacobian", {"q": Q, "expressed_in": "base_link"})["jacobian"])
    analytical = raw(server, "jacobian", {"q": Q, "kind": "analytical", "orientation": "euler_zyz"})["jacobian"]
    close(ur5.jacobian(Q, kind="analytical", orientation="euler_zyz"), analytical)
    qd = np.full(6, 0.2)
    close(ur5.jacob0_dot(Q, qd), raw(server, "jacobian", {"q": Q, "qdot": qd.tolist()})["jacobian_dot"])
    close(ur5.jacob0_dot(QS, QS), raw(server, "jacobian", {"qs": QS.tolist(), "qdots": QS.tolist()})["jacobian_dot"])
    assert ur5.jacob0(QS).shape == (5, 6, 6) and ur5.jacob0(Q).shape == (6, 6)


def test_velocities_torques_and_conditioning(client: Client, server: LiveServer) -> None:
    ur5 = client.robot("ur5")
    qd = [0.1, 0.2, -0.1, 0.0, 0.3, 0.1]
    close(ur5.velocity(QS, qd), raw(server, "velocity", {"qs": QS.tolist(), "qdot": qd})["twist"])
    close(ur5.velocity(QS, QS), raw(server, "velocity", {"qs": QS.tolist(), "qdots": QS.tolist()})["twist"])
    twist = [0, 0, 0.1, 0, 0, 0.2]
    body = {"q": Q, "twist": twist, "method": "dls", "damping": 0.05, "axes": [True, True, True, False, False, True]}
    close(ur5.inverse_velocity(Q, twist, method="dls", damping=0.05, axes=body["axes"]), raw(server, "inverse-velocity", body)["qdot"])
    close(ur5.inverse_velocity(QS, twist), raw(server, "inverse-velocity", {"qs": QS.tolist(), "twist": twist})["qdot"])
    wrench = [0, 0, -10, 0, 1, 0]
    tau = raw(server, "torques", {"qs": QS.tolist(), "wrench": wrench, "gravity": True, "reference": "local"})["tau"]
    close(ur5.torques(QS, wrench, reference="local", gravity=True), tau)
    close(ur5.torques(Q, wrench), raw(server, "torques", {"q": Q, "wrench": wrench})["tau"])
    expected = raw(server, "conditioning", {"qs": QS.tolist(), "rows": "translation"})
    got = ur5.conditioning(QS, rows="translation")
    for key in ("singular_values", "inverse_condition", "manipulability", "manipulability_gradient"):
        close(got[key], expected[key])
    assert got["rows"] == ["vx", "vy", "vz"] and got["ellipsoid"][0]["axes"].shape == (3, 3)
    assert isinstance(ur5.manipulability(Q), float)
    close(ur5.manipulability(QS, rows="translation"), expected["manipulability"])


def test_frame_transforms(client: Client, server: LiveServer) -> None:
    ur5 = client.robot("ur5")
    body = {"qs": QS.tolist(), "from_frame": "tool0", "to_frame": "base_link", "twist": [0, 0, 1, 0, 0, 1]}
    V, M = ur5.transform_twist(QS, [0, 0, 1, 0, 0, 1], "tool0", "base_link")
    expected = raw(server, "transforms/twist", body)
    close(V, expected["twist"])
    close(M, expected["matrix"])
    F, _ = ur5.transform_wrench(Q, [0, 0, 10, 0, 0, 0], "tool0", "base_link", mode="rotate")
    close(F, raw(server, "transforms/wrench", {"q": Q, "from_frame": "tool0", "to_frame": "base_link", "wrench": [0, 0, 10, 0, 0, 0], "mode": "rotate"})["wrench"])
    T = np.eye(4)
    T[:3, 3] = [1, 0, 0]
    V, M = client.transform_twist(T, [0, 0, 0, 0, 0, 1])
    close(V, [0, -1, 0, 0, 0, 1])  # ω about z at B (x = 1 m): A's origin, r = (−1, 0, 0) from B, moves at ω × r = (0, −1, 0)
    F, M = client.transform_wrench({"translation": [1, 0, 0]}, [0, 1, 0, 0, 0, 0])
    close(F, [0, 1, 0, 0, 0, 1])  # a force along y at x = 1 m makes a moment +z about A's origin


def test_robots_load_list_and_delete(client: Client, server: LiveServer, tmp_path: Path) -> None:
    names = {entry["name"] for entry in client.catalog()}
    assert {"ur5", "puma560", "panda"} <= names
    assert client.health()["status"] == "ok"
    text = TWO_LINK.read_text()
    from_file = client.load_urdf(TWO_LINK, tip_frame="tool")
    from_text = client.load_urdf(text, tip_frame="tool")
    assert from_file.id == from_text.id and from_file.dof == 2 and from_file.joint_names == ["shoulder", "elbow"]
    close(from_file.jacob0([0, 0])[1], [0.7, 0.3])  # the vy row of a 0.4 + 0.3 m planar arm stretched along x
    bent = client.load_urdf(TWO_LINK, tip_frame="tool", locked_joints={"elbow": np.pi / 2})
    assert bent.joint_names == ["shoulder"] and bent.id == client.load_urdf(text, tip_frame="tool", locked_joints={"elbow": np.pi / 2}).id
    close(bent.jacob0([0])[:2, 0], [-0.3, 0.4])  # the tip at (0.4, 0.3): ω = z moves it along (−0.3, 0.4)
    srdf = '<robot name="two_link"><group name="shoulder_only"><joint name="shoulder"/></group></robot>'
    (tmp_path / "two_link.srdf").write_text(srdf)
    grouped = client.load_urdf(TWO_LINK, tip_frame="tool", srdf=tmp_path / "two_link.srdf", group="shoulder_only")
    assert grouped.joint_names == ["shoulder"] and grouped.summary["groups"] == {"shoulder_only": ["shoulder"]}
    assert client.load_urdf(text, tip_frame="tool", srdf=srdf, group="shoulder_only").id == grouped.id
    close(grouped.jacob0([0])[:2, 0], [0.0, 0.7])  # the elbow locked at 0: the arm stretched 0.7 m along x
    table = {"name": "rr", "convention": "modified", "links": [{"a": 0, "alpha": 0}, {"a": 0.5, "alpha": 0}]}
    dh = client.load_dh(table)
    (tmp_path / "rr.json").write_text(json.dumps(table))
    assert client.load_dh(tmp_path / "rr.json").id == dh.id
    puma = client.load_builtin("puma560")
    assert puma.id == "puma560" and puma.summary["dof"] == 6
    listed = {r["id"] for r in client.robots()}
    assert {from_file.id, dh.id} <= listed
    assert listed == {r["id"] for r in httpx.get(f"{server.url}/robots").json()}
    dh.delete()
    client.delete(from_file)
    assert {from_file.id, dh.id}.isdisjoint(r["id"] for r in client.robots())
    with pytest.raises(NotFound) as err:
        client.delete(dh.id)
    assert err.value.status == 404 and dh.id in err.value.detail


def test_errors_are_typed_and_carry_the_servers_detail(client: Client, server: LiveServer) -> None:
    ur5 = client.robot("ur5")
    with pytest.raises(InvalidInput) as bad:
        ur5.jacob0([0.1, 0.2])
    assert bad.value.status == 422 and "q has 2 values; robot 'ur5' has 6 joints" in bad.value.detail
    with pytest.raises(InvalidInput) as batch:
        ur5.jacob0(np.zeros((3, 5)))
    assert "5" in str(batch.value.detail)
    with pytest.raises(NotFound) as unknown:
        client.robot("no-such-robot").jacob0(Q)
    assert unknown.value.status == 404 and "no-such-robot" in unknown.value.detail
    with pytest.raises(NotFound, match="frame"):
        ur5.jacob0(Q, frame="no_such_frame")
    with pytest.raises(InvalidInput) as fields:
        ur5.jacobian(Q, reference="sideways")
    assert isinstance(fields.value.detail, list) and fields.value.detail[0]["field"] == "reference"
    assert "reference" in str(fields.value)
    with pytest.raises(InvalidInput, match="DOCTYPE"):
        client.load_urdf('<!DOCTYPE robot><robot name="x"><link name="a"/></robot>')
    with pytest.raises(ValueError, match="expected"):
        ur5.jacob0(np.zeros((2, 3, 6)))
    r = httpx.post(f"{server.url}/robots/ur5/conditioning", json={"q": Q}, headers={"accept": NPY})
    assert r.status_code == 406  # the service's 406, which the client never provokes: conditioning asks for JSON
    assert issubclass(NotAcceptable, KinserveError)


def test_npy_batches_travel_as_npy_above_the_threshold(server: LiveServer) -> None:
    """The size rule: small batches as JSON, big ones as .npy both ways (seen in the requests the client sends)."""
    seen: list[tuple[str, str]] = []

    def record(request: httpx.Request) -> None:
        seen.append((request.headers.get("content-type", ""), request.headers.get("accept", "")))

    with Client(server.url) as c:
        c.http.event_hooks["request"] = [record]
        ur5 = c.robot("ur5")
        small, big = np.zeros((2, 6)), np.random.default_rng(3).uniform(-2, 2, (c.npy_min_batch, 6))
        ur5.jacob0(small)
        J = ur5.jacob0(big)
        ur5.conditioning(big)  # several fields: an .npy body, a JSON answer
    assert seen[0][0] == "application/json"
    assert seen[1] == (NPY, NPY) and J.shape == (len(big), 6, 6)
    assert seen[2][0] == NPY and seen[2][1] != NPY
    close(J, raw(server, "jacobian", {"qs": big.tolist()})["jacobian"])


def test_a_token_is_sent_and_a_missing_one_is_a_typed_401(tmp_path: Path) -> None:
    env = {"KINSERVE_API_TOKEN": "s3cret", "KINSERVE_PROTECT_COMPUTE": "true"}
    with live_server(tmp_path / "data", env=env) as s:
        with Client(s.url) as anonymous, pytest.raises(Unauthorized) as err:
            anonymous.robot("ur5").jacob0(Q)
        assert err.value.status == 401 and "Bearer" in err.value.detail
        with Client(s.url, token="s3cret") as c:
            assert c.robot("ur5").jacob0(Q).shape == (6, 6)
            assert c.load_dh({"name": "one", "convention": "standard", "links": [{"a": 1, "alpha": 0}]}).dof == 1


def test_the_async_client_gives_the_same_answers(server: LiveServer) -> None:
    async def main() -> None:
        async with AsyncClient(server.url, npy_min_batch=4) as c:
            ur5 = c.robot("ur5")
            summary = await ur5.describe()
            assert summary["dof"] == 6 and ur5.joint_names[0] == "shoulder_pan_joint"
            J, Js, T = await asyncio.gather(ur5.jacob0(Q), ur5.jacobe(QS), ur5.fkine(QS, frames="all"))
            close(J, raw(server, "jacobian", {"q": Q})["jacobian"])
            close(Js, raw(server, "jacobian", {"qs": QS.tolist(), "reference": "local"})["jacobian"])
            assert isinstance(T, dict)
            close(T["tool0"], [p["tool0"]["matrix"] for p in raw(server, "fk", {"qs": QS.tolist()})["poses"]])
            assert isinstance(await ur5.manipulability(Q), float)
            robot = await c.load_urdf(TWO_LINK, tip_frame="tool")
            assert robot.dof == 2 and robot.id in {r["id"] for r in await c.robots()}
            await robot.delete()
            with pytest.raises(InvalidInput) as bad:
                await ur5.torques(Q, [0, 0, 1])
            assert bad.value.status == 422 and "wrench" in str(bad.value.detail)
            with pytest.raises(NotFound):
                await c.delete(robot.id)

    asyncio.run(main())


def test_ik_and_dynamics_from_the_client_match_the_raw_answers(server) -> None:  # type: ignore[no-untyped-def]
    """The client's ik (toolbox: ikine_LM) and dynamics (rne, inertia, accel) equal the raw HTTP answers."""
    import httpx
    import numpy as np

    from kinserve import Client

    q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
    with Client(server.url) as client:
        ur5 = client.robot("ur5")
        T = ur5.fkine(q)
        answer = ur5.ik(T, seed=[0, -0.9, 0.9, 0.1, 0.2, 0])
        assert answer["success"] and np.allclose(ur5.fkine(answer["q"]), T, atol=1e-6)
        by_name = ur5.ik(T, seed=dict(zip(ur5.joint_names, [0, -0.9, 0.9, 0.1, 0.2, 0], strict=True)))  # as q may be
        np.testing.assert_array_equal(by_name["q"], answer["q"])
        batch = ur5.ik([T, ur5.fkine([0.2, -1.1, 1.2, 0.1, 0.4, 0.1])])
        assert len(batch["q"]) == 2 and all(batch["success"])
        raw = httpx.post(f"{server.url}/robots/ur5/inverse-dynamics", json={"q": q, "qdot": [0.1] * 6}).json()["tau"]
        np.testing.assert_allclose(ur5.rne(q, qdot=[0.1] * 6), raw, atol=1e-12)
        M = ur5.inertia(np.array([q, q]))
        assert M.shape == (2, 6, 6) and np.allclose(M[0], M[0].T)
        qddot = ur5.accel(q, tau=ur5.rne(q, qdot=[0.1] * 6, qddot=[1, 0, 0, 0, 0, 0]), qdot=[0.1] * 6)
        np.testing.assert_allclose(qddot, [1, 0, 0, 0, 0, 0], atol=1e-9)


def test_dynamics_terms_from_the_client_are_the_toolbox_quantities(server) -> None:  # type: ignore[no-untyped-def]
    """dynamics_terms, coriolis and gravload (the toolbox's names) against rne from the same client: g(q) is
    rne at rest, C(q, q̇)·q̇ + g is rne with q̈ = 0, and a batch answers row by row."""
    import numpy as np

    from kinserve import Client

    q, qdot = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0], [0.3, -0.2, 0.5, 0.1, -0.4, 0.2]
    with Client(server.url) as client:
        ur5 = client.robot("ur5")
        g = ur5.gravload(q)
        np.testing.assert_allclose(g, ur5.rne(q), atol=1e-10)
        assert np.abs(g).max() > 1  # a UR5 arm out of the vertical holds its weight
        C = ur5.coriolis(q, qdot)
        assert C.shape == (6, 6)
        np.testing.assert_allclose(C @ qdot + g, ur5.rne(q, qdot=qdot), atol=1e-10)
        terms = ur5.dynamics_terms(np.array([q, q]), qdot=np.array([qdot, [0.0] * 6]))
        assert terms["mass_matrix"].shape == (2, 6, 6)
        np.testing.assert_allclose(terms["coriolis_matrix"][0], C, atol=1e-12)
        np.testing.assert_allclose(terms["nonlinear_effects"][1], g, atol=1e-10)  # at rest: only gravity
        np.testing.assert_allclose(ur5.gravload(q, gravity_vector=[0, 0, 0]), 0, atol=1e-12)


def test_collisions_from_the_client_match_the_raw_answers(server) -> None:  # type: ignore[no-untyped-def]
    """The client's collisions, in_collision (toolbox: iscollided) and collision-aware ik against raw HTTP."""
    import httpx
    import numpy as np

    from kinserve import Client

    table = [{"shape": "box", "size": [2.0, 2.0, 0.05], "pose": {"translation": [0.0, 0.0, -0.03]}, "name": "table"}]
    up, down = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0], [0.0, 0.9, 0.5, 0.0, 0.0, 0.0]  # the second reaches through the table
    with Client(server.url) as client:
        ur5 = client.robot("ur5")
        answer = ur5.collisions([up, down], obstacles=table, distance=True)
        raw = httpx.post(f"{server.url}/robots/ur5/collisions", json={"qs": [up, down], "obstacles": table, "distance": True}).json()
        assert answer["in_collision"].tolist() == raw["in_collision"] == [False, True]
        np.testing.assert_array_equal(answer["min_distance"], raw["min_distance"])
        assert ur5.in_collision(up, table) is False and ur5.iscollided(down, table) is True
        np.testing.assert_array_equal(ur5.in_collision(np.array([up, down]), table), [False, True])
        alone = ur5.collisions(down, obstacles=table, self_collision=False)
        assert all(p["b"] == "table" for p in alone["pairs"])
        T = ur5.fkine(up)
        solved = ur5.ik(T, avoid_collisions=True, obstacles=table)
        assert solved["success"] and solved["collision_free"] and not ur5.in_collision(solved["q"], table)


def test_ikine_lm_takes_the_toolbox_keywords_and_answers_its_solution_fields(server) -> None:  # type: ignore[no-untyped-def]
    """ikine_LM(Tep, end, q0, ilimit, slimit, tol, mask, joint_limits, seed) as the Robotics Toolbox names them:
    tol bounds E = ½·eᵀe, so a solution's residual is within it and its pose within √(2·tol) of the target."""
    import numpy as np

    from kinserve import Client, IKSolution

    q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
    with Client(server.url) as client:
        ur5 = client.robot("ur5")
        T = ur5.fkine(q)
        sol = ur5.ikine_LM(T, q0=[0, -0.9, 0.9, 0.1, 0.2, 0], tol=1e-14)
        assert isinstance(sol, IKSolution) and sol.success and sol.reason == "" and sol.searches >= 1 and sol.iterations >= 1
        assert sol.residual <= 1e-14
        np.testing.assert_allclose(ur5.fkine(sol.q), T, atol=np.sqrt(2e-14) * 2)
        position = ur5.ikine_LM(T, end="tool0", mask=[1, 1, 1, 0, 0, 0], ilimit=50, slimit=5, seed=3)  # tol 1e-6: E ≤ 1e-6
        assert position.success and position.residual <= 1e-6
        assert np.linalg.norm(ur5.fkine(position.q)[:3, 3] - T[:3, 3]) <= np.sqrt(2e-6)  # ‖e‖ ≤ √(2·tol) m
        far = np.eye(4)
        far[:3, 3] = [5.0, 0.0, 0.0]  # beyond the UR5's reach
        both = ur5.ikine_LM([T, far], slimit=2)
        assert [s.success for s in both] == [True, False] and "out of reach" in both[1].reason


def test_nan_and_infinite_inputs_raise_invalid_input_before_anything_is_sent() -> None:
    """No server at all: the client refuses NaN and infinities itself, naming where they are."""
    import numpy as np
    import pytest

    from kinserve import Client, InvalidInput

    with Client("http://127.0.0.1:9", timeout=1) as client:  # nothing listens on port 9: a request would fail otherwise
        ur5 = client.robot("ur5")
        with pytest.raises(InvalidInput) as bad:
            ur5.jacob0([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])
        assert "q[1] is nan" in str(bad.value.detail)
        Q = np.zeros((300, 6))
        Q[7, 2] = np.inf
        with pytest.raises(InvalidInput) as bad:
            ur5.fkine(Q)  # a batch big enough to go as .npy
        assert "qs[7][2] is inf" in str(bad.value.detail)
        with pytest.raises(InvalidInput) as bad:
            ur5.torques([0.0] * 6, [0, 0, float("-inf"), 0, 0, 0])
        assert "wrench[2] is -inf" in str(bad.value.detail)
        with pytest.raises(InvalidInput) as bad:
            ur5.collisions([0.0] * 6, obstacles=[{"shape": "sphere", "size": float("nan")}])
        assert "obstacles[0].size is nan" in str(bad.value.detail)
        T = np.eye(4)
        T[0, 3] = np.nan
        with pytest.raises(InvalidInput):
            ur5.ik(T)


def test_inverse_velocity_with_a_collision_margin_from_the_client_matches_the_raw_answer(server) -> None:  # type: ignore[no-untyped-def]
    import httpx
    import numpy as np

    from kinserve import Client

    ball = [{"shape": "sphere", "size": 0.2, "pose": {"translation": [1.2, 1.2, 0.0]}}]
    body = {"q": [0.3, 0.9, -1.2], "twist": [0.1, 0, 0, 0, 0, 0], "axes": [True, True, False, False, False, False]}
    with Client(server.url) as client:
        qdot = client.robot("planar3").inverse_velocity(**body, collision_margin=0.5, collision_gain=2.0, obstacles=ball)
    raw = httpx.post(f"{server.url}/robots/planar3/inverse-velocity", json={**body, "collision_margin": 0.5, "collision_gain": 2.0, "obstacles": ball}).json()
    assert raw["nearest"]["pushed"]
    np.testing.assert_array_equal(qdot, raw["qdot"])


def test_a_segment_from_the_client_matches_the_raw_answer(server) -> None:  # type: ignore[no-untyped-def]
    import httpx

    from kinserve import Client

    table = [{"shape": "box", "size": [2.0, 2.0, 0.05], "pose": {"translation": [0.0, 0.0, -0.03]}, "name": "table"}]
    up, down = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0], [0.0, 0.9, 0.5, 0.0, 0.0, 0.0]
    with Client(server.url) as client:
        answer = client.robot("ur5").collisions(up, obstacles=table, q_end=down, resolution=0.02)
    raw = httpx.post(f"{server.url}/robots/ur5/collisions", json={"q": up, "obstacles": table, "q_end": down, "resolution": 0.02}).json()
    assert not raw["segment"]["valid"] and answer["segment"]["checked"] == raw["segment"]["checked"]
    assert answer["segment"]["collision_at"] == raw["segment"]["collision_at"]
    with Client(server.url) as client:
        both = client.robot("ur5").collisions([up, up], obstacles=table, q_end=[down, up])  # one end per configuration
    assert [s["valid"] for s in both["segment"]] == [False, True]
