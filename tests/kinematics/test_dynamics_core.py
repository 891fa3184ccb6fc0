"""Dynamics batches in the compiled core (src/core.cpp) answer exactly what the numpy path answers.

``Core.inverse_dynamics`` (rnea), ``gravity_torques`` (computeGeneralizedGravity), ``mass_matrices`` (crba, its
upper triangle mirrored as Pinocchio's Python binding mirrors it), ``forward_dynamics`` (aba) and
``dynamics_terms`` (crba, computeCoriolisMatrix, computeGeneralizedGravity, rnea at q̈ = 0) against the same
Pinocchio calls from Python, bit for bit (``np.array_equal``), on the UR5, the panda (mimic fingers), the
panda's arm alone, the DH PUMA 560 and Stanford arm (prismatic), and hand-written URDFs with a continuous joint,
a prismatic one, a branch and (in one) a mimic joint, at batches of 1, 7 and 1000 on 1, 2 and 7 threads, with
the model's gravity and with a request's own. Then the service's functions (app/kinematics/queries.py) and
routes with ``KINSERVE_CORE=numpy`` against the compiled core: the same arrays, the same JSON and ``.npy``
bytes, the same errors; a payload, and M, q̈ and the terms of a model with mimic joints, stay on the numpy path.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.errors import ConfigurationError
from app.kinematics import core, queries
from app.kinematics.jacobians import FrameQuery
from app.kinematics.robot import Robot
from app.main import create_app
from app.registry.registry import Registry
from app.registry.urdf import build_urdf_robot

from ..conftest import builtin
from .conftest import need_core
from .test_core import assert_releases_the_gil

INERTIAL = (
    '<inertial><origin xyz="{x} 0.01 -0.02" rpy="0.1 -0.2 0.3"/><mass value="{m}"/>'
    '<inertia ixx="0.02" iyy="0.03" izz="0.015" ixy="0.001" ixz="-0.002" iyz="0.0005"/></inertial>'
)


def dynamic_urdf(mimic: bool) -> str:
    """A branching chain with a revolute, a continuous and a prismatic joint (and a mimic joint), every link with mass."""
    links = "".join(
        f'<link name="{name}">{INERTIAL.format(x=0.01 * k, m=0.5 + 0.25 * k)}</link>'
        for k, name in enumerate(["base", "l1", "l2", "l3", "tip", "finger_a", "finger_b"])
    )
    limit = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'
    follower = '<mimic joint="g" multiplier="-0.5" offset="0.1"/>' if mimic else ""
    return f"""<robot name="{"mimicking" if mimic else "branchy"}">{links}
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 0 1"/>{limit}</joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.1 0 0.3" rpy="0.3 0 0"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="t" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.05 0.02 0" rpy="0.1 0.2 0.3"/></joint>
  <joint name="g" type="revolute"><parent link="l1"/><child link="finger_a"/><origin xyz="0 0.1 0.3"/>
    <axis xyz="1 0 0"/>{limit}</joint>
  <joint name="gm" type="revolute"><parent link="l1"/><child link="finger_b"/><origin xyz="0 -0.1 0.3"/>
    <axis xyz="1 0 0"/>{limit}{follower}</joint>
</robot>"""


ROBOTS: dict[str, Callable[[], Robot]] = {
    "ur5": lambda: builtin("ur5"),
    "panda": lambda: builtin("panda"),
    "panda_arm": lambda: builtin("panda_arm"),
    "puma560": lambda: builtin("puma560"),
    "stanford": lambda: builtin("stanford"),
    "branchy": lambda: build_urdf_robot(dynamic_urdf(False), tip_frame="tip"),
    "mimicking": lambda: build_urdf_robot(dynamic_urdf(True), tip_frame="tip"),
}
BATCHES = (1, 7, 1000)
THREADS = (1, 2, 7)
GRAVITY = np.array([0.5, -0.25, -9.0])
DYNAMICS_METHODS = {"inverse_dynamics", "gravity_torques", "mass_matrices", "forward_dynamics", "dynamics_terms"}


def states(robot: Robot, B: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(joint values, Pinocchio configurations, rates, accelerations or torques) of B configurations."""
    rng = np.random.default_rng(seed)
    Q = rng.uniform(-3.0, 3.0, (B, robot.dof))
    V, A = rng.uniform(-2.0, 2.0, (2, B, robot.dof))
    return Q, robot.configurations(Q), V, A


def built_core(robot: Robot) -> Any:
    built = core.core_of(robot)
    assert not isinstance(built, core.Refused), built
    return built


def with_gravity(model: pin.Model, gravity: np.ndarray | None) -> pin.Model:
    if gravity is None:
        return model
    copy = pin.Model(model)
    copy.gravity = pin.Motion(gravity, np.zeros(3))
    return copy


def test_the_robots_cover_mimic_continuous_prismatic_and_dh_joints() -> None:
    branchy, mimicking = ROBOTS["branchy"](), ROBOTS["mimicking"]()
    assert {j.type for j in branchy.joints} == {"revolute", "continuous", "prismatic"}
    assert any(j.nq == 2 for j in branchy.joints)  # (cos θ, sin θ)
    assert branchy.model.nvExtended == branchy.model.nv and mimicking.model.nvExtended == mimicking.model.nv + 1
    assert builtin("panda").model.nvExtended > builtin("panda").model.nv
    assert "prismatic" in {j.type for j in builtin("stanford").joints}


@pytest.mark.usefixtures("compiled")
@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("B", BATCHES)
def test_each_dynamics_method_is_pinocchios_python_call_bit_for_bit(name: str, B: int) -> None:
    robot = ROBOTS[name]()
    _, Q_pin, V, A = states(robot, B)
    built, n = built_core(robot), robot.model.nv
    mimic = robot.model.nvExtended != robot.model.nv
    for gravity in (None, GRAVITY):
        model = with_gravity(robot.model, gravity)
        data = model.createData()
        tau = np.array([pin.rnea(model, data, q, v, a) for q, v, a in zip(Q_pin, V, A, strict=True)])
        g = np.array([pin.computeGeneralizedGravity(model, data, q) for q in Q_pin])
        if not mimic:
            M = np.array([pin.crba(model, data, q) for q in Q_pin])
            ddq = np.array([pin.aba(model, data, q, v, a) for q, v, a in zip(Q_pin, V, A, strict=True)])
            terms = [
                (pin.crba(model, data, q).copy(), pin.computeCoriolisMatrix(model, data, q, v).copy(),
                 pin.computeGeneralizedGravity(model, data, q).copy(), pin.rnea(model, data, q, v, np.zeros(n)).copy())
                for q, v in zip(Q_pin, V, strict=True)
            ]  # fmt: skip
        for threads in THREADS:
            where = f"{name}, B={B}, {threads} thread(s), gravity {gravity}"
            got = np.empty((B, n))
            built.inverse_dynamics(Q_pin, V, A, got, gravity, threads)
            assert np.array_equal(got, tau), where
            built.gravity_torques(Q_pin, got, gravity, threads)
            assert np.array_equal(got, g), where
            if mimic:
                continue
            got_M = np.empty((B, n, n))
            built.mass_matrices(Q_pin, got_M, threads)
            assert np.array_equal(got_M, M) and np.array_equal(got_M, got_M.transpose(0, 2, 1)), where
            built.forward_dynamics(Q_pin, V, A, got, gravity, threads)
            assert np.array_equal(got, ddq), where
            out = np.empty((B, n, n)), np.empty((B, n, n)), np.empty((B, n)), np.empty((B, n))
            built.dynamics_terms(Q_pin, V, *out, gravity, threads)
            for k, part in enumerate(out):
                assert np.array_equal(part, np.array([t[k] for t in terms])), (where, k)


@pytest.mark.usefixtures("compiled")
def test_a_batch_split_over_any_number_of_threads_gives_the_same_dynamics() -> None:
    robot = builtin("panda_arm")
    _, Q_pin, V, A = states(robot, 1001, seed=3)
    built, n = built_core(robot), robot.dof
    answers = []
    for threads in (1, 2, 3, 7, 64):
        tau, M, ddq = np.empty((1001, n)), np.empty((1001, n, n)), np.empty((1001, n))
        built.inverse_dynamics(Q_pin, V, A, tau, None, threads)
        built.mass_matrices(Q_pin, M, threads)
        built.forward_dynamics(Q_pin, V, A, ddq, GRAVITY, threads)
        answers.append((tau, M, ddq))
    for answer in answers[1:]:
        assert all(np.array_equal(a, b) for a, b in zip(answer, answers[0], strict=True))


def numpy_and_compiled(threads: int, compute: Callable[[], Any]) -> tuple[Any, Any]:
    """``compute()`` with KINSERVE_CORE=numpy, then with the compiled core on at most ``threads`` threads."""
    core.configure("numpy", threads)
    numpy_answer = compute()
    core.configure("auto", threads)
    return numpy_answer, compute()


class Spy:
    """A robot's compiled core that records which of its methods are called."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.calls: list[str] = []

    def __getattr__(self, name: str) -> Any:
        self.calls.append(name)
        return getattr(self.inner, name)


def fresh(name: str, tmp_path: Path) -> Robot:
    """A robot of its own (not the tests' shared one), so that its core can be spied on."""
    if name in ("branchy", "mimicking"):
        return ROBOTS[name]()
    (tmp_path / name).mkdir()
    return Registry(tmp_path / name).builtin(name)


@pytest.mark.usefixtures("compiled")
@pytest.mark.parametrize("name", ["ur5", "panda", "stanford", "branchy", "mimicking"])
@pytest.mark.parametrize("B", [7, 1100])  # 1100: two threads
def test_the_dynamics_queries_answer_as_the_numpy_path(name: str, B: int, tmp_path: Path) -> None:
    robot = fresh(name, tmp_path)
    spy = Spy(built_core(robot))
    robot.core_cache = spy
    Q, Q_pin, V, A = states(robot, B, seed=7)
    mimic = robot.model.nvExtended != robot.model.nv
    query = FrameQuery(robot.frame_id(robot.tip_frame), "local", point=np.array([0.0, 0.01, 0.05]))
    W = np.random.default_rng(8).uniform(-5.0, 5.0, (B, 6))
    cases: list[tuple[str, Callable[[], Any], str | None]] = [
        ("tau", lambda: queries.inverse_dynamics(robot, Q, V, A), "inverse_dynamics"),
        ("tau, gravity, wrench", lambda: queries.inverse_dynamics(robot, Q, V, A, GRAVITY, None, query, W), "inverse_dynamics"),
        ("g", lambda: queries.gravity_torques(robot, Q_pin, None, None), "gravity_torques"),
        ("g, gravity", lambda: queries.gravity_torques(robot, Q_pin, GRAVITY, None), "gravity_torques"),
        ("M", lambda: queries.mass_matrices(robot, Q), None if mimic else "mass_matrices"),
        ("qddot", lambda: queries.forward_dynamics(robot, Q, V, A), None if mimic else "forward_dynamics"),
        ("qddot, gravity, wrench", lambda: queries.forward_dynamics(robot, Q, V, A, GRAVITY, None, query, W), None if mimic else "forward_dynamics"),
        ("terms", lambda: queries.dynamics_terms(robot, Q, V, GRAVITY), None if mimic else "dynamics_terms"),
    ]  # fmt: skip
    for label, compute, method in cases:
        spy.calls.clear()
        numpy_answer, compiled_answer = numpy_and_compiled(2, compute)
        if isinstance(numpy_answer, queries.DynamicsTerms):
            numpy_answer = (numpy_answer.M, numpy_answer.C, numpy_answer.g, numpy_answer.nle)
            compiled_answer = (compiled_answer.M, compiled_answer.C, compiled_answer.g, compiled_answer.nle)
        else:
            numpy_answer, compiled_answer = (numpy_answer,), (compiled_answer,)
        for a, b in zip(numpy_answer, compiled_answer, strict=True):
            assert a.shape == b.shape and np.array_equal(a, b), (name, B, label)
        dynamics_calls = [c for c in spy.calls if c in DYNAMICS_METHODS]
        assert dynamics_calls == ([] if method is None else [method]), (name, label, spy.calls)


@pytest.mark.usefixtures("compiled")
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_a_payload_stays_on_the_numpy_path_and_answers_the_same(name: str, tmp_path: Path) -> None:
    robot = fresh(name, tmp_path)
    spy = Spy(built_core(robot))
    robot.core_cache = spy
    Q, Q_pin, V, A = states(robot, 50, seed=9)
    payload = queries.PayloadIn(robot.frame_id(robot.tip_frame), 1.5, np.array([0.0, 0.01, 0.03]), np.diag([0.01, 0.02, 0.03]))
    for compute in (
        lambda: queries.inverse_dynamics(robot, Q, V, A, None, payload),
        lambda: queries.gravity_torques(robot, Q_pin, GRAVITY, payload),
        lambda: queries.mass_matrices(robot, Q, payload),
        lambda: queries.forward_dynamics(robot, Q, V, A, None, payload),
        lambda: queries.dynamics_terms(robot, Q, V, None, payload).M,
    ):
        numpy_answer, compiled_answer = numpy_and_compiled(1, compute)
        assert np.array_equal(numpy_answer, compiled_answer)
    assert not [c for c in spy.calls if c in DYNAMICS_METHODS], spy.calls


SINGULAR = """<robot name="half_massless">
  <link name="base"/>
  <link name="l1"><inertial><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""


@pytest.mark.usefixtures("compiled")
def test_forward_dynamics_fails_at_the_same_configuration_with_the_same_error() -> None:
    """A massless last link (M singular) and overflowing rates: the numpy path's error and index, from the core's
    batch too."""
    singular = build_urdf_robot(SINGULAR)
    Q = np.zeros((20, 2))
    errors = []
    for mode in ("numpy", "auto"):
        core.configure(mode, 1)
        with pytest.raises(ConfigurationError) as raised:
            queries.forward_dynamics(singular, Q, np.zeros((20, 2)), np.ones((20, 2)))
        errors.append((str(raised.value), raised.value.index))
    assert errors[0] == errors[1] and "singular" in errors[0][0]
    robot = builtin("ur5")
    Q, _, V, A = states(robot, 20, seed=10)
    V[13] = 1e200
    errors = []
    for mode in ("numpy", "auto"):
        core.configure(mode, 1)
        with pytest.raises(ConfigurationError) as raised:
            queries.forward_dynamics(robot, Q, V, A)
        errors.append((str(raised.value), raised.value.index))
    assert errors[0] == errors[1] and errors[0][1] == 13


NPY = {"accept": "application/x-npy"}


def route_answers(tmp_path: Path, mode: str) -> list[bytes]:
    """Every dynamics route's answer bytes (JSON and .npy, batches and a single q, JSON and .npy bodies)."""
    robot = builtin("ur5")
    Q, _, V, A = states(robot, 40, seed=11)
    body: dict[str, Any] = {"qs": Q.tolist()}
    rates = {"qdots": V.tolist()}
    requests: list[tuple[str, dict[str, Any]]] = [
        ("inverse-dynamics", {**body, **rates, "qddots": A.tolist()}),
        ("inverse-dynamics", {**body, "qdot": V[0].tolist(), "gravity_vector": GRAVITY.tolist(), "wrench": [1, 2, 3, 0.1, 0.2, 0.3]}),
        ("inverse-dynamics", {"q": Q[0].tolist(), "qdot": V[0].tolist()}),
        ("mass-matrix", body),
        ("dynamics-terms", {**body, **rates}),
        ("dynamics-terms", {**body, **rates, "gravity_vector": GRAVITY.tolist()}),
        ("forward-dynamics", {**body, **rates, "taus": A.tolist()}),
        ("forward-dynamics", {**body, "tau": A[0].tolist(), "gravity_vector": GRAVITY.tolist(), "wrench": [0, 0, 5, 0, 0, 0]}),
        ("torques", {**body, "wrench": [0, 0, 10, 0, 0, 0], "gravity": True}),
        ("torques", {**body, "wrench": [0, 0, 10, 0, 0, 0], "gravity": True, "gravity_vector": GRAVITY.tolist()}),
        ("mass-matrix", {**body, "payload": {"mass": 1.0, "com": [0, 0, 0.05]}}),
        ("inverse-dynamics", {**body, **rates, "payload": {"mass": 1.0}}),
    ]
    buffer = io.BytesIO()
    np.save(buffer, Q)
    answers = []
    with TestClient(create_app(Settings(data_dir=tmp_path / mode, core=mode))) as client:
        assert client.get("/health").json()["core"] == ("numpy" if mode == "numpy" else "compiled")
        for path, request in requests:
            for headers in ({}, NPY):
                r = client.post(f"/robots/ur5/{path}", json=request, headers=headers)
                assert r.status_code == 200, (path, r.text)
                answers.append(r.content)
        for path, query in (("inverse-dynamics", "?qdot=[0.1,0.2,0.3,0.1,0.2,0.3]&qddot=[1,0,1,0,1,0]"), ("mass-matrix", "")):
            r = client.post(
                f"/robots/ur5/{path}{query}", content=buffer.getvalue(), headers={"content-type": "application/x-npy", **NPY}
            )
            assert r.status_code == 200, (path, r.text)
            answers.append(r.content)
    return answers


@pytest.mark.usefixtures("compiled")
def test_the_dynamics_routes_answer_the_same_bytes_with_either_core(tmp_path: Path) -> None:
    numpy_answers = route_answers(tmp_path, "numpy")
    compiled_answers = route_answers(tmp_path, "auto")
    assert len(numpy_answers) == len(compiled_answers) == 26
    for k, (a, b) in enumerate(zip(numpy_answers, compiled_answers, strict=True)):
        assert a == b, k


def test_kinserve_core_numpy_keeps_the_dynamics_routes_off_the_core(tmp_path: Path) -> None:
    class Exploding:
        def __getattr__(self, name: str) -> Any:
            raise AssertionError("the compiled core was used")

    with TestClient(create_app(Settings(data_dir=tmp_path / "data", core="numpy"))) as client:
        client.app.state.registry.builtin("ur5").core_cache = Exploding()  # type: ignore[attr-defined]
        qs = states(builtin("ur5"), 20)[0].tolist()
        for path, extra in (
            ("inverse-dynamics", {}),
            ("mass-matrix", {}),
            ("forward-dynamics", {"tau": [0.0] * 6}),
            ("dynamics-terms", {}),
            ("torques", {"wrench": [0.0] * 6, "gravity": True}),
        ):
            assert client.post(f"/robots/ur5/{path}", json={"qs": qs, **extra}).status_code == 200, path


@pytest.mark.usefixtures("compiled")
def test_the_core_refuses_mimic_models_and_wrong_inputs_for_dynamics() -> None:
    panda, ur5 = built_core(builtin("panda")), built_core(builtin("ur5"))
    Q8 = builtin("panda").configurations(np.zeros((3, 8)))
    with pytest.raises(ValueError, match="mimic"):
        panda.mass_matrices(Q8, np.empty((3, 8, 8)))
    with pytest.raises(ValueError, match="mimic"):
        panda.forward_dynamics(Q8, np.zeros((3, 8)), np.zeros((3, 8)), np.empty((3, 8)))
    with pytest.raises(ValueError, match="mimic"):
        panda.dynamics_terms(Q8, np.zeros((3, 8)), np.empty((3, 8, 8)), np.empty((3, 8, 8)), np.empty((3, 8)), np.empty((3, 8)))
    Q = np.zeros((3, 6))
    with pytest.raises(ValueError, match="V has the wrong shape"):
        ur5.inverse_dynamics(Q, np.zeros((3, 5)), np.zeros((3, 6)), np.empty((3, 6)))
    with pytest.raises(ValueError, match="wrong shape"):
        ur5.mass_matrices(Q, np.empty((3, 6, 5)))
    with pytest.raises(TypeError):  # an output it would have to convert (so write into a copy) is refused
        ur5.gravity_torques(Q, np.empty((3, 6), dtype=np.float32))
    with pytest.raises(TypeError):
        ur5.inverse_dynamics(Q, Q, Q, np.empty((3, 6)), np.zeros(2))  # gravity: 3 numbers


def test_a_core_whose_dynamics_disagree_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    need_core()
    real = core._core.Core

    class Off:
        def __init__(self, archive: str, max_idle: int) -> None:
            self.inner = real(archive, max_idle)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

        def mass_matrices(self, Q: np.ndarray, M: np.ndarray, threads: int) -> None:
            self.inner.mass_matrices(Q, M, threads)
            M[..., 0, 0] += 1e-15  # one rounding off

    monkeypatch.setattr(core._core, "Core", Off)
    robot = ROBOTS["branchy"]()
    built = core.core_of(robot)
    assert isinstance(built, core.Refused) and "mass matrix" in built.reason


@pytest.mark.usefixtures("compiled")
def test_dynamics_batches_release_the_gil() -> None:
    robot = builtin("ur5")
    _, Q_pin, V, A = states(robot, 100_000, seed=12)
    built, tau = built_core(robot), np.empty((100_000, 6))
    assert_releases_the_gil(
        lambda: (built.inverse_dynamics(Q_pin, V, A, tau, None, 1), built.mass_matrices(Q_pin[:50_000], np.empty((50_000, 6, 6)), 1))
    )
