"""The compiled self-collision checker (src/collide.cpp, ``Checker`` in app/kinematics/collision.py) answers exactly
what the Python loop over Pinocchio's ``computeCollisions`` answers.

Both call the same library function per configuration on the same models (the collision model crosses over as
Boost's binary archive, bit for bit), each pair's check starting cold (not from the pair's previous check), so
flags are compared exactly: every pair's flag, at 1000 or more random
configurations of the panda (meshes, its SRDF's pairs), the UR5 (meshes), p8 (DH capsules) and a URDF of boxes,
spheres and cylinders, with and without a margin, with some pairs left out, stopping at the first pair or not, on
1, 2 and 5 threads and over several splits of the batch; and :func:`check`'s outcomes (what /collisions and
collision-aware IK read) with ``KINSERVE_CORE=numpy`` and compiled.

Where the extension is not built these tests skip, unless KINSERVE_REQUIRE_CORE=1 (as in .ci/run), which fails
them instead.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from app.kinematics import core
from app.kinematics.collision import (
    Checker,
    CollisionModel,
    Obstacle,
    Scene,
    check,
    checker_of,
    collision_model,
    geometry,
    geometry_data,
)
from app.kinematics.robot import Robot
from app.registry.urdf import build_urdf_robot

from ..api.test_collisions import PRIMITIVES_URDF
from ..conftest import builtin
from .conftest import need_core
from .test_core import assert_releases_the_gil

B = 1200  # configurations per robot
MARGIN = 0.02
SPLITS = ((1, 0), (2, 0), (5, 0), (2, 1), (5, 7), (5, B))  # (threads, chunk): chunk 0 is the checker's own share


def prims() -> Robot:
    return build_urdf_robot(PRIMITIVES_URDF)


ROBOTS: dict[str, Callable[[], Robot]] = {
    "panda": lambda: builtin("panda"),
    "ur5": lambda: builtin("ur5"),
    "p8": lambda: builtin("p8"),
    "prims": prims,
}
_built: dict[str, Robot] = {}


def robot_of(name: str) -> Robot:
    if name not in _built:
        _built[name] = ROBOTS[name]()
    return _built[name]


@pytest.fixture(autouse=True)
def compiled_policy() -> Iterator[None]:
    """The compiled core with 2 threads (whatever KINSERVE_CORE says: CI runs the suite with numpy), put back after."""
    need_core()
    kept = core._policy
    core.configure("auto", 2)
    yield
    core._policy = kept


def models(name: str) -> tuple[Robot, CollisionModel, Checker]:
    robot = robot_of(name)
    cm = collision_model(robot)
    assert isinstance(cm, CollisionModel), cm
    checker = checker_of(robot, cm)
    assert checker is not None, cm.checker
    return robot, cm, checker


def configurations(robot: Robot, count: int = B, seed: int = 0) -> np.ndarray:
    """Pinocchio configurations of joint values uniform in (−3, 3) (beyond the limits too: more of them collide)."""
    return robot.configurations(np.random.default_rng(seed).uniform(-3.0, 3.0, (count, robot.dof)))


def python_flags(robot: Robot, cm: CollisionModel, qs: np.ndarray, margin: float) -> np.ndarray:
    """Every pair's flag (B, P) at each configuration: computeCollisions in a Python loop, every pair checked."""
    geom = cm.geometry
    gdata = geometry_data(geom)  # cold checks, as the service's
    P = len(geom.collisionPairs)
    for k in range(P):
        gdata.collisionRequests[k].security_margin = margin
    flags = np.zeros((len(qs), P), dtype=bool)
    data = robot.model.createData()
    for b, q in enumerate(qs):
        pin.computeCollisions(robot.model, data, geom, gdata, q, False)
        flags[b] = [gdata.collisionResults[k].isCollision() for k in range(P)]
    return flags


def first_only(flags: np.ndarray) -> np.ndarray:
    """Each row's first flag alone."""
    out = np.zeros_like(flags)
    rows = np.flatnonzero(flags.any(axis=1))
    out[rows, flags[rows].argmax(axis=1)] = True
    return out


@pytest.mark.parametrize("name", list(ROBOTS))
@pytest.mark.parametrize("margin", [0.0, MARGIN])
def test_every_pairs_flag_is_the_python_loops_on_any_threads_and_splits(name: str, margin: float) -> None:
    robot, cm, checker = models(name)
    qs = configurations(robot)
    expected = python_flags(robot, cm, qs, margin)
    P = expected.shape[1]
    varies = expected.any(axis=0) & ~expected.all(axis=0)  # (ur5 with a margin: one pair is always within it)
    assert expected.any(axis=1).mean() > 0.02 and varies.any(), "too few configurations collide to tell"
    some = np.arange(P) % 3 != 1  # two pairs of three
    for active in (np.ones(P, dtype=bool), some):
        for first in (False, True):
            want = first_only(expected & active) if first else expected & active
            for threads, chunk in SPLITS:
                hit, flags = np.empty(len(qs), dtype=bool), np.empty((len(qs), P), dtype=bool)
                checker.collider.check(qs, active, margin, first, hit, flags, threads, chunk)
                assert np.array_equal(flags, want), (name, margin, active.all(), first, threads, chunk)
                assert np.array_equal(hit, want.any(axis=1))


@pytest.mark.parametrize("name", list(ROBOTS))
def test_a_configurations_flags_depend_on_it_alone_not_on_the_checks_before(name: str) -> None:
    """Cold checks (``geometry_data``; the checker's the same): the Python loop gives the same flags over the
    configurations in any order, and the checker gives them in any order and on any threads. (Pinocchio's own
    GeometryData warm-starts each pair from its previous check: near contact, a flag can change with the order.)"""
    robot, cm, checker = models(name)
    qs = configurations(robot, seed=3)
    expected = python_flags(robot, cm, qs, 0.0)
    P = expected.shape[1]
    for seed in range(2):
        order = np.random.default_rng(seed).permutation(len(qs))
        assert np.array_equal(python_flags(robot, cm, qs[order], 0.0), expected[order])
        for threads in (1, 2):
            hit, flags = np.empty(len(qs), dtype=bool), np.empty((len(qs), P), dtype=bool)
            checker.collider.check(qs[order], np.ones(P, dtype=bool), 0.0, False, hit, flags, threads, 3)
            assert np.array_equal(flags, expected[order])


def scenes(cm: CollisionModel) -> list[Scene]:
    ignored = frozenset(frozenset(pair) for pair in cm.pair_links[1::3])  # (none of prims' one pair)
    return [Scene(), Scene(margin=MARGIN), Scene(ignore=ignored), Scene(ignore=ignored, margin=MARGIN)]


def outcomes(robot: Robot, cm: CollisionModel, qs: np.ndarray, scene: Scene, first: bool, mode: str, threads: int) -> list[tuple[bool, list[Any]]]:
    core.configure(mode, threads)
    return [(o.in_collision, o.pairs) for o in check(robot, cm, qs, scene, first=first)]


@pytest.mark.parametrize("name", list(ROBOTS))
def test_check_answers_as_the_python_path_with_margins_ignored_pairs_and_first(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """What /collisions and collision-aware IK read: in_collision and the link pairs, in order."""
    robot, cm, _ = models(name)
    qs = configurations(robot, seed=1)
    runs: list[int] = []
    run = Checker.run

    def counted(self: Checker, *args: Any) -> tuple[np.ndarray, np.ndarray]:
        runs.append(len(args[0]))
        return run(self, *args)

    monkeypatch.setattr(Checker, "run", counted)
    for scene in scenes(cm):
        for first in (False, True):
            expected = outcomes(robot, cm, qs, scene, first, "numpy", 1)
            assert any(hit for hit, _ in expected)
            for threads in (1, 2, 5):
                assert outcomes(robot, cm, qs, scene, first, "auto", threads) == expected, (name, scene.margin, bool(scene.ignore), first, threads)
    assert runs == [len(qs)] * 3 * 2 * len(scenes(cm))  # the compiled runs only, each over the whole batch


@pytest.mark.parametrize("name", ["p8", "prims"])
def test_obstacles_and_distances_beside_the_compiled_self_checks_answer_as_the_python_path(name: str) -> None:
    """With obstacles (fixed and attached) and distances the self pairs are the checker's flags and the rest is the
    Python loop's: the same outcomes, closest pairs and distances included, exactly."""
    robot, cm, _ = models(name)
    qs = configurations(robot, 300, seed=2)
    ball = Obstacle("ball", geometry("sphere", [0.15]), _at([0.3, 0.1, 0.4]))
    held = Obstacle("held", geometry("box", [0.05, 0.05, 0.05]), _at([0.0, 0.0, 0.05]), robot.frame_ids[cm.links[-1]], None)
    for scene in (Scene(obstacles=(ball, held)), Scene(obstacles=(ball,), margin=MARGIN, distance=True)):
        for first in (False, True):
            core.configure("numpy", 1)
            expected = check(robot, cm, qs, replace(scene, fixed={}), first=first)
            core.configure("auto", 2)
            answers = check(robot, cm, qs, replace(scene, fixed={}), first=first)
            for got, want in zip(answers, expected, strict=True):
                assert (got.in_collision, got.pairs) == (want.in_collision, want.pairs)
                if want.closest is None:
                    assert got.closest is None
                else:
                    assert got.closest is not None
                    assert (got.closest.a, got.closest.b, got.closest.distance) == (want.closest.a, want.closest.b, want.closest.distance)
                    assert np.array_equal(got.closest.points, want.closest.points)


def _at(translation: list[float]) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = translation
    return X


def test_the_checker_is_built_with_the_collision_model_and_counted_in_its_bytes() -> None:
    robot = prims()
    cm = collision_model(robot)
    assert isinstance(cm, CollisionModel) and isinstance(cm.checker, Checker)
    assert cm.checker.nbytes > 0 and cm.nbytes > cm.checker.nbytes
    assert cm.checker.check_us > 0
    panda = models("panda")[2]
    assert panda.nbytes > 400 * 2_000  # its own copy of the meshes' BVHs


def test_numpy_mode_never_calls_the_checker() -> None:
    class Exploding:
        def __getattr__(self, name: str) -> Any:
            raise AssertionError("the compiled checker was used")

    robot, cm, checker = models("prims")
    qs = configurations(robot, 50)
    core.configure("auto", 1)
    expected = [(o.in_collision, o.pairs) for o in check(robot, cm, qs, Scene())]
    core.configure("numpy", 1)
    try:
        object.__setattr__(checker, "collider", Exploding())
        assert [(o.in_collision, o.pairs) for o in check(robot, cm, qs, Scene())] == expected
    finally:
        cm.checker = None  # built again on next use


def test_a_checker_that_disagrees_with_the_python_loop_is_not_used(monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    real = core._core.Collider

    class Off:
        def __init__(self, *args: Any) -> None:
            self.inner = real(*args)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

        def check(self, Q: np.ndarray, active: np.ndarray, margin: float, first: bool, hit: np.ndarray, flags: np.ndarray, *rest: int) -> None:
            self.inner.check(Q, active, margin, first, hit, flags, *rest)
            flags[0, 0] = not flags[0, 0]  # one flag off

    monkeypatch.setattr(core._core, "Collider", Off)
    robot = prims()
    with caplog.at_level(logging.WARNING, logger="kinserve"):
        cm = collision_model(robot)
    assert isinstance(cm, CollisionModel) and isinstance(cm.checker, core.Refused) and "differ" in cm.checker.reason
    assert "Python loop" in caplog.text
    assert checker_of(robot, cm) is None
    qs = configurations(robot, 100)
    answers = [(o.in_collision, o.pairs) for o in check(robot, cm, qs, Scene())]
    assert answers == [(bool(f.any()), [("base", "arm")] if f.any() else []) for f in python_flags(robot, cm, qs, 0.0)]


def test_a_checker_built_against_another_coal_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(core._core, "COAL_VERSION", "0.0.0")
    assert "coal 0.0.0" in (core.collider_problem() or "")
    robot = prims()
    cm = collision_model(robot)
    assert isinstance(cm, CollisionModel) and cm.checker is None and checker_of(robot, cm) is None


def test_threads_follow_the_policy_and_the_cost_of_a_check() -> None:
    core.configure("auto", 4)
    assert core.collision_threads(1000, 60.0) == 4  # the panda: a thread per 4 configurations' checks
    assert core.collision_threads(7, 60.0) == 1
    assert core.collision_threads(1000, 1.0) == 4 and core.collision_threads(300, 1.0) == 1  # primitives: 200 a thread
    core.configure("auto", 1)
    assert core.collision_threads(100_000, 60.0) == 1


def test_the_checker_releases_the_gil_while_it_checks() -> None:
    robot, cm, checker = models("panda")
    qs = configurations(robot, 3000, seed=5)
    P = len(cm.pair_links)
    hit, flags = np.empty(len(qs), dtype=bool), np.empty((len(qs), P), dtype=bool)
    assert_releases_the_gil(lambda: checker.collider.check(qs, np.ones(P, dtype=bool), 0.0, False, hit, flags, 1))


def test_the_checker_refuses_wrong_inputs() -> None:
    robot, cm, checker = models("prims")
    c, nq, P = checker.collider, robot.model.nq, len(cm.pair_links)
    ok = np.ones(P, dtype=bool)
    hit, flags = np.empty(3, dtype=bool), np.empty((3, P), dtype=bool)
    with pytest.raises(ValueError, match="shape"):
        c.check(np.zeros((3, nq + 1)), ok, 0.0, False, hit, flags)
    with pytest.raises(ValueError, match="active"):
        c.check(np.zeros((3, nq)), np.ones(P + 1, dtype=bool), 0.0, False, hit, flags)
    with pytest.raises(ValueError, match="wrong shape"):
        c.check(np.zeros((4, nq)), ok, 0.0, False, hit, flags)
    with pytest.raises(ValueError, match="finite"):
        c.check(np.zeros((3, nq)), ok, float("nan"), False, hit, flags)
    with pytest.raises(TypeError):  # an output it would have to convert (so write into a copy) is refused
        c.check(np.zeros((3, nq)), ok, 0.0, False, hit, np.empty((3, P), dtype=np.int8))
    with pytest.raises(ValueError, match="contiguous bytes"):
        core.collider(robot.model.saveToString(), np.zeros(4), 1)
