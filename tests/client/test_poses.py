"""Poses in and out of the client: every method that takes a pose takes a 4×4 array, a pose dict or an SE3 (an
object with ``.A``, as spatialmath's), with the same answer; ``fkine(as_se3=True)`` answers spatialmath's SE3.

The SE3 inputs are checked twice: with a stand-in holding only ``.A`` (what the client reads, so these run
without spatialmath), and with spatialmath-python's own ``SE3`` (the test extra installs it)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from kinserve import Client, InvalidInput

from ..live import LiveServer, live_server

Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
QS = np.random.default_rng(27).uniform(-2.5, 2.5, (3, 6))


class FakeSE3:
    """What the client reads of spatialmath's SE3: ``.A``, a 4×4 array (a list of them for several values)."""

    def __init__(self, A: Any) -> None:
        self.A = A


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("poses-data"), env={"KINSERVE_IK_PROCESSES": "0"}) as s:
        yield s


@pytest.fixture(scope="module")
def client(server: LiveServer) -> Iterator[Client]:
    with Client(server.url) as c:
        yield c


def close(a: Any, b: Any, atol: float = 1e-12) -> None:
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=0, atol=atol)


def test_ik_takes_an_array_a_dict_and_an_se3_alike(client: Client) -> None:
    ur5 = client.robot("ur5")
    T = ur5.fkine(Q)
    as_dict = {"translation": T[:3, 3], "rotation": T[:3, :3]}  # numpy arrays inside a pose dict go too
    answers = [ur5.ik(target, seed=np.zeros(6)) for target in (T, T.tolist(), {"matrix": T}, as_dict, FakeSE3(T))]
    for answer in answers:
        assert answer["form"] == "single" and answer["success"]
        close(answer["q"], answers[0]["q"], atol=1e-9)
    for solution in (ur5.ikine_LM(T, q0=np.zeros(6), tol=1e-14), ur5.ikine_LM(FakeSE3(T), q0=np.zeros(6), tol=1e-14)):
        assert solution.success
        close(ur5.fkine(solution.q), T, atol=1e-6)


def test_several_ik_targets_are_a_list_a_stack_or_a_multi_valued_se3(client: Client) -> None:
    ur5 = client.robot("ur5")
    Ts = ur5.fkine(QS)  # (3, 4, 4)
    for targets in (list(Ts), Ts, FakeSE3(list(Ts)), [FakeSE3(T) for T in Ts]):
        batch = ur5.ik(targets)
        assert batch["form"] == "batch" and batch["q"].shape == (3, 6) and batch["success"].all()
        close(ur5.fkine(batch["q"]), Ts, atol=1e-5)
    assert [s.success for s in ur5.ikine_LM(list(Ts))] == [True] * 3
    with pytest.raises(ValueError, match="one pose"):
        ur5.ikine_LM(Ts)  # the toolbox's ikine_LM takes one pose: a stack is a list's job
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        ur5.ik(np.eye(3))  # refused before sending, naming the shape


def test_fkine_answers_se3_when_asked(client: Client) -> None:
    SE3 = pytest.importorskip("spatialmath").SE3
    ur5 = client.robot("ur5")
    T = ur5.fkine(Q, as_se3=True)
    assert isinstance(T, SE3) and len(T) == 1
    close(T.A, ur5.fkine(Q))
    Ts = ur5.fkine(QS, end="wrist_3_link", as_se3=True)
    assert isinstance(Ts, SE3) and len(Ts) == 3  # multi-valued, as the toolbox's fkine of a trajectory
    close(np.stack(Ts.A), ur5.fkine(QS, "wrist_3_link"))
    every = ur5.fkine(QS, ["tool0", "base_link"], as_se3=True)
    assert set(every) == {"tool0", "base_link"} and all(isinstance(v, SE3) and len(v) == 3 for v in every.values())


def test_spatialmath_se3_goes_in_wherever_a_pose_does(client: Client) -> None:
    sm = pytest.importorskip("spatialmath")
    ur5 = client.robot("ur5")
    T = ur5.fkine(Q, as_se3=True)
    solution = ur5.ikine_LM(T, q0=np.zeros(6), tol=1e-12)
    assert solution.success
    close(ur5.fkine(solution.q), T.A, atol=1e-5)
    batch = ur5.ik(ur5.fkine(QS, as_se3=True))  # a multi-valued SE3: a batch
    assert batch["form"] == "batch" and len(batch["q"]) == 3
    X_AB = sm.SE3.Trans(1, 0, 0) * sm.SE3.Rz(0.3)
    for pose in (X_AB, X_AB.A, {"translation": [1, 0, 0], "rpy": [0, 0, 0.3]}):
        V, _ = client.transform_twist(pose, [0, 0, 0, 0, 0, 1])
        close(V, [0, -1, 0, 0, 0, 1], atol=1e-12)  # ω about z at B (x = 1 m) moves A's origin at ω × r = (0, −1, 0)


def test_obstacle_and_dh_poses_take_arrays_and_se3_alike(client: Client) -> None:
    ur5 = client.robot("ur5")
    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.0, 0.0, -0.03]
    down = [0.0, 0.9, 0.5, 0.0, 0.0, 0.0]  # reaches through a table at z = 0
    answers = [
        ur5.collisions(down, obstacles=[{"shape": "box", "size": [2, 2, 0.05], "pose": pose, "name": "table"}], distance=True)
        for pose in (X_WO, FakeSE3(X_WO), {"translation": [0.0, 0.0, -0.03]})
    ]
    assert all(a["in_collision"] for a in answers)
    assert len({a.get("min_distance") for a in answers}) == 1
    X_WS = np.eye(4)
    X_WS[:3, 3] = [0.0, 0.0, 3.0]  # a ball 3 m above the base: out of reach
    assert ur5.in_collision(Q, [{"shape": "sphere", "size": 0.1, "pose": FakeSE3(X_WS)}]) is False
    X_WS[:3, 3] = ur5.fkine(Q)[:3, 3]  # around the tool
    assert ur5.in_collision(Q, [{"shape": "sphere", "size": 0.1, "pose": FakeSE3(X_WS)}], margin=0.0) is True
    X_base = np.eye(4)
    X_base[:3, 3] = [0.0, 0.0, 0.5]
    table = {"name": "rr", "convention": "standard", "links": [{"a": 0.5, "alpha": 0}, {"a": 0.5, "alpha": 0}]}
    raised = [client.load_dh({**table, "base": base}) for base in (X_base, FakeSE3(X_base), {"translation": [0, 0, 0.5]})]
    for robot in raised:
        close(robot.fkine([0.0, 0.0])[:3, 3], [1.0, 0.0, 0.5])


def test_end_is_the_toolboxs_name_for_the_frame(client: Client) -> None:
    ur5 = client.robot("ur5")
    close(ur5.fkine(Q, end="wrist_2_link"), ur5.fkine(Q, "wrist_2_link"))
    close(ur5.jacob0(Q, end="wrist_2_link"), ur5.jacob0(Q, "wrist_2_link"))
    close(ur5.jacobe(QS, end="wrist_2_link"), ur5.jacobe(QS, frame="wrist_2_link"))
    with pytest.raises(TypeError, match="end is the toolbox's name"):
        ur5.jacob0(Q, "tool0", end="wrist_2_link")


def test_non_finite_poses_are_refused_before_sending() -> None:
    with Client("http://127.0.0.1:9", timeout=1) as client:  # nothing listens on port 9
        T = np.eye(4)
        T[1, 3] = np.inf
        with pytest.raises(InvalidInput, match=r"pose.matrix\[1\]\[3\] is inf"):
            client.transform_wrench(FakeSE3(T), [0, 0, 1, 0, 0, 0])
        with pytest.raises(InvalidInput, match="obstacles"):
            client.robot("ur5").collisions(Q, obstacles=[{"shape": "box", "size": [1, 1, 1], "pose": T}])


def test_as_se3_without_spatialmath_says_what_to_install(client: Client, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "spatialmath", None)  # as if it were not installed
    with pytest.raises(ImportError, match="pip install spatialmath-python"):
        client.robot("ur5").fkine(Q, as_se3=True)
