"""Inverse kinematics (a single selected axis, continuous joints never at −π, batches split over workers, success
meaning errors within tolerance): each test reproduces one wrong answer
(or a crash) of ``POST /robots/{id}/ik`` against shared/API.md "Inverse kinematics", verified by the textbook FK
of app/reference or by hand."""

from __future__ import annotations

from concurrent.futures import Future
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api import parallel
from app.kinematics import ik
from app.reference import chain as rc
from app.reference.rotations import quaternion_from_matrix
from tests.conftest import builtin, random_q, reference_chain
from tests.test_ik_processes import batch as parallel_batch

ONE_AXIS = [[i == k for i in range(6)] for k in range(6)]


def _reference_pose(name: str, q: list[float], frame: str | None = None) -> np.ndarray:
    return rc.forward_kinematics(reference_chain(name), np.asarray(q, dtype=float))[frame or builtin(name).tip_frame]


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """log(R) (angle·axis, angle in [0, π]) from the reference quaternion [x, y, z, w], w ≥ 0: 2·atan2(‖v‖, w)·v/‖v‖."""
    quat = quaternion_from_matrix(R)
    s = float(np.linalg.norm(quat[:3]))
    return np.zeros(3) if s == 0 else 2.0 * np.arctan2(s, quat[3]) * quat[:3] / s


def pose_error(T: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The contract's e = [p_T − p; log(R_T·Rᵀ)] (world axes) of pose T against ``target``."""
    return np.concatenate([target[:3, 3] - T[:3, 3], rotation_vector(target[:3, :3] @ T[:3, :3].T)])


@pytest.fixture
def lenient(settings: Any) -> Any:
    """A client that answers a server error as a 500 instead of raising it in the test."""
    from app.main import create_app

    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        yield c


# ----------------------------------------------------------------------------- K1: one selected axis
@pytest.mark.parametrize("axes", ONE_AXIS, ids=[f"axis{k}" for k in range(6)])
@pytest.mark.parametrize("path", [False, True], ids=["single", "seed_from_previous"])
def test_a_single_selected_axis_is_solved_not_a_500(lenient: TestClient, axes: list[bool], path: bool) -> None:
    """K1: `axes` selecting one component (say `[false, false, true, false, false, false]`: only the height) is a
    valid request (API.md: 422 only when all are false), and a batch of two answers it, but a single target (and
    every target of a `seed_from_previous` path, solved one at a time) answered 500: the scalar first attempt
    solves the 1×1 damped system with eigenpy's LLT, whose `solve` returns a (1, 1) array for a length-1
    vector, so the step Aᵀ·x became (n, 1), q + δq an (n, n) matrix, and Pinocchio refused it."""
    q = random_q(builtin("ur5"), np.random.default_rng(31))
    T = _reference_pose("ur5", q.tolist())
    target = {"matrix": T.tolist()}
    body: dict[str, Any] = {"axes": axes}
    body.update({"targets": [target, target], "seed_from_previous": True} if path else {"target": target})
    r = lenient.post("/robots/ur5/ik", json=body)
    assert r.status_code == 200, r.text[:200]
    answers = r.json()
    for k in range(2 if path else 1):
        q_k = answers["q"][k] if path else answers["q"]
        ok = answers["success"][k] if path else answers["success"]
        assert ok
        assert abs(pose_error(_reference_pose("ur5", q_k), T)[axes.index(True)]) <= 1e-6


# ----------------------------------------------------------------------------- K2: a continuous joint at −π
def test_a_continuous_joint_never_answers_minus_pi(client: TestClient) -> None:
    """K2: API.md: "Continuous joints answer angles in (−π, π]". `Limits.wrapped` computes π − mod(π − q, 2π), and
    for q a rounding above π (the last steps of a solve converging onto π from the seed side) mod(−4.4e-16, 2π)
    rounds to 2π exactly: the answer was −3.141592653589793, the one angle the contract excludes. Found on
    double_pendulum_continuous with targets at joint1 = π and tolerance 1e-12 (about 1 target in 400)."""
    cases = [  # (seed, joint values of the target): found by a sweep of seeds near π
        ([3.141308244429158, -1.6168209007776948], [np.pi, -1.6161467460375154]),
        ([3.1410107902054394, 2.110526213851832], [np.pi, 2.111255473405542]),
        ([3.1411216179260153, -0.9502703601632962], [np.pi, -0.9495440987631882]),
    ]
    tight = {"position": 1e-12, "orientation": 1e-12}
    for seed, q_target in cases:
        target = {"matrix": _reference_pose("double_pendulum_continuous", q_target).tolist()}
        for body in ({"target": target}, {"targets": [target, target]}):
            answer = client.post("/robots/double_pendulum_continuous/ik", json={**body, "seed": seed, "tolerance": tight}).json()
            q = answer["q"] if "target" in body else answer["q"][0]
            assert answer["success"] if "target" in body else answer["success"][0]
            assert all(-np.pi < v <= np.pi for v in q), q


# ----------------------------------------------------------------------------- K3: parts of one target
class _InThread:
    """Stands in for the worker pool: each part is solved at once, in this process (as a worker would)."""

    def __init__(self) -> None:
        self.sizes: list[int] = []

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        self.sizes.append(len(args[2].targets))
        future: Future[Any] = Future()
        future.set_result(fn(*args))
        return future

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


@pytest.mark.parametrize("name", ["ur5", "kinova"])
def test_a_batch_split_over_many_workers_answers_what_one_thread_answers(name: str) -> None:
    """K3: app/api/parallel.py promises a split batch "answers exactly what one thread would, bit for bit", and
    KINSERVE_IK_PROCESSES takes up to 64. The split is linspace(0, B, processes + 2): 128 targets over 64 workers
    and the thread make 65 parts of 1 or 2 targets, and a part of one target is solved by `ik.solve` in scalar
    code (its first attempt: "equal to rounding", not bit for bit). UR5: q of 1 target in 128 differed by
    2.2e-15 rad from the one-thread answer, kinova's by 3.1e-15 (z1: 2 targets)."""
    robot = builtin(name)
    problem = parallel_batch(robot, 128)
    processes = parallel.IKProcesses(64, 60)
    pool = _InThread()
    processes._pool = pool  # type: ignore[assignment]
    processes._ready.set()
    split = processes.solve(robot, problem)
    assert pool.sizes, "the batch was not shared"
    whole = ik.solve(robot, problem)
    for field in ("Q", "success", "position_error", "orientation_error", "iterations", "attempts", "poses"):
        np.testing.assert_array_equal(getattr(split, field), getattr(whole, field), err_msg=field)
    assert split.reason == whole.reason


# ----------------------------------------------------------------------------- K4: success against the answered error
_DISAGREE = [  # planar2's tool is at exactly (2, 0, 0) at the default seed q = 0; e = target − (2, 0, 0) exactly
    [2.000065540518764, -1.8160172726167745e-05, 9.918737534611899e-06],
    [1.9999906995778962, -7.319166055056706e-05, -1.9377402710574155e-05],
    [2.0000693996741266, -7.510793349690404e-05, 4.671809221474068e-05],
]


@pytest.mark.parametrize("translation", _DISAGREE)
def test_success_means_the_answered_errors_are_within_tolerance(client: TestClient, translation: list[float]) -> None:
    """K4: API.md: success means both errors are within `tolerance`. A single target's first attempt judged
    convergence with `math.hypot(*e)` (CPython's own vector norm) and the answer reported
    `np.hypot.reduce(e)` (libm's hypot, nested), which differ in the last bit for about 1 error vector in 6: with
    the tolerance between the two, `success: true` came with `position_error` 1 ulp above `tolerance.position`
    (planar2 from q = 0, tolerance 6.872941748335804e-05, position_error 6.872941748335805e-05). A batch judges
    with the norm it reports (no contradiction there)."""
    import math

    e = np.asarray(translation) - [2.0, 0.0, 0.0]
    tolerance = math.hypot(*e)
    assert tolerance < float(np.hypot.reduce(e))  # the case: the two norms straddle the tolerance
    answer = client.post(
        "/robots/planar2/ik",
        json={"target": {"translation": translation}, "axes": [True, True, True, False, False, False], "tolerance": {"position": tolerance}},
    ).json()
    # planar2 has no joint limits: success is exactly "the answered position error is within the tolerance"
    assert answer["success"] == (answer["position_error"] <= tolerance), (answer["success"], answer["position_error"], tolerance)
