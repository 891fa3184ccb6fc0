"""Which core computes a batch: the compiled one (:mod:`app.kinematics._core`, src/core.cpp) or the numpy path.

IK batches too: :func:`app.kinematics.ik.solve_compiled` runs the iterations of
:mod:`app.kinematics.ik` in the core (``Core.ik``), the same method target by target,
to rounding (Eigen's and Pinocchio's arithmetic instead of numpy's); its
results are checked against the numpy path in tests/kinematics/test_ik_core.py.

The compiled core runs the very Pinocchio algorithms the numpy path calls from
Python (the library's compiled instantiations), over the whole batch in C++,
with the GIL released and the batch split over threads; it writes the arrays the
per-configuration loop in :func:`app.kinematics.jacobians.frame_jacobians`
fills, and everything after that loop (points, references, axes) stays numpy.
So both paths answer the same numbers, bit for bit (tests/kinematics/test_core.py).

Dynamics batches too (:mod:`app.kinematics.queries`): τ (``rnea``), g (``computeGeneralizedGravity``), M
(``crba``, mirrored as Pinocchio's Python binding mirrors it), q̈ (``aba``) and the terms of /dynamics-terms,
the very calls the numpy path makes per configuration, for requests without a payload; M, q̈ and the terms
only for models without mimic joints (the numpy path computes those otherwise). A request's own gravity
vector is a copy of the model with it, in C++ as in Python. Bit for bit the numpy path's too
(tests/kinematics/test_dynamics_core.py).
The numpy path stays the reference and the fallback: where the extension is not
installed, with ``KINSERVE_CORE=numpy``, for a batch under :data:`MIN_BATCH`
configurations and for a model the core cannot take.

Each robot gets its core where its model is built (``Robot.core_cache``; else on first use): built from
``model.saveToString()`` and, before it computes anything, checked against the
numpy path on a few configurations; a model it cannot take (or that does not
check out) is computed by the numpy path from then on, said once in the log.

Threads: one call splits its batch over at most ``KINSERVE_THREADS`` threads
when that is set; by default over the worker's share of the cores (cores //
workers, :func:`app.config.kernel_threads`) less one for every other compute
request of this process computing at that moment (:func:`computing`), so a
batch alone takes the worker's cores and two at once take one each: the threads
started never exceed the cores when they start. And only when every thread gets
:data:`MIN_PER_THREAD` configurations (starting a thread costs ~30 µs, about 60
configurations' work).

Self-collision checks have a compiled checker of their own in the same module (``Collider``,
src/collide.cpp; :mod:`app.kinematics.collision` builds and uses it), with the same policy: none with
``KINSERVE_CORE=numpy`` or where it does not load (:func:`collider_problem`), the same threads, and a thread
for every :data:`COLLISION_THREAD_US` of checks (a check costs from ~1 µs for primitives to ~60 µs for the
panda's meshes: :func:`collision_threads`).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import coal
import numpy as np
import pinocchio as pin  # loads libpinocchio_default.so, which the compiled core links, first

from . import dynamics as dyn
from .jacobians import FrameQuery, frame_jacobians

if TYPE_CHECKING:
    from .robot import Robot

METHODS = (
    "frame_poses",
    "frame_jacobians",
    "joint_jacobians",
    "chain_jacobians",
    "placed_jacobians",
    "ik",
    "inverse_dynamics",
    "gravity_torques",
    "mass_matrices",
    "forward_dynamics",
    "dynamics_terms",
)
_core: Any = None  # the extension module, when it loads and fits
IMPORT_ERROR: str | None = None
try:
    from . import _core as _loaded

    if _loaded.PINOCCHIO_VERSION != pin.__version__:  # its headers must be the running library's (no SONAME version)
        IMPORT_ERROR = f"built against Pinocchio {_loaded.PINOCCHIO_VERSION}, running {pin.__version__}: reinstall kinserve"
    elif not all(hasattr(_loaded.Core, m) for m in METHODS):
        IMPORT_ERROR = "built from an older src/core.cpp: reinstall kinserve (pip install -e .)"
    else:
        _core = _loaded
except ImportError as exc:  # not built (a checkout without `pip install -e .`, or no C++ compiler)
    IMPORT_ERROR = f"{type(exc).__name__}: {exc}"

log = logging.getLogger("kinserve")
T = TypeVar("T")

MODES = ("auto", "compiled", "numpy")
# From this batch size the compiled core computes: one configuration already (a UR5's Jacobian at one q: the core's
# call and its shift to the frame origin against numpy's dozen small-array operations after Pinocchio's call).
MIN_BATCH = 1
MIN_PER_THREAD = 256  # configurations per thread before a call uses one more
# idle pinocchio::Data a robot's core keeps between calls (one costs 8 µs to make for a UR5, 3.6 ms for 64 joints),
# taken from the robot's own pool (Robot.cede_idle_data): the robot keeps as many idle Data in all
DATA_POOL_SIZE = 2
# the compiled collision checker: a thread for every this many µs of checks (starting one costs ~50 µs here)
COLLISION_THREAD_US = 200.0


@dataclass(frozen=True)
class Policy:
    """``mode``: ``KINSERVE_CORE``; ``threads``: the most threads one call may use; ``shared``: whether those are
    the worker's cores, shared with its other compute requests (the default), or ``KINSERVE_THREADS`` as given."""

    mode: str = "auto"
    threads: int = 1
    shared: bool = False


@dataclass(frozen=True)
class Kernel:
    """The compiled core of one robot, and how many threads this call may split its batch over."""

    core: Any  # app.kinematics._core.Core
    threads: int


@dataclass(frozen=True)
class Refused:
    """A model the compiled core does not compute, and why."""

    reason: str


_policy: Policy | None = None
_building = threading.Lock()


def available() -> bool:
    """Whether the compiled core is installed and loads."""
    return _core is not None


def configure(mode: str, threads: int, shared: bool = False) -> None:
    """Set this process's policy (the service does, from its settings, when it creates the app)."""
    if mode not in MODES:
        raise ValueError(f"KINSERVE_CORE must be one of {', '.join(MODES)}; got {mode!r}")
    if mode == "compiled" and _core is None:
        raise RuntimeError(f"KINSERVE_CORE=compiled, but the compiled core does not load ({IMPORT_ERROR}); reinstall kinserve")
    global _policy
    _policy = Policy(mode, max(1, threads), shared)


_computing = 0  # compute requests of this process computing now (:func:`computing`)
_counting = threading.Lock()


def computing(fn: Callable[[], T]) -> T:
    """``fn()``, a compute request's work, counted while it runs: the threads a call of the core may take are the
    worker's cores less one for each other request counted (:func:`kernel`)."""
    global _computing
    with _counting:
        _computing += 1
    try:
        return fn()
    finally:
        with _counting:
            _computing -= 1


def policy() -> Policy:
    """The policy :func:`configure` set, else the one the environment's settings give."""
    if _policy is None:
        from ..config import get_settings, kernel_threads  # only here: the kinematics layer takes no settings otherwise

        settings = get_settings()
        return Policy(settings.core, kernel_threads(settings), settings.threads is None)
    return _policy


def in_use() -> str:
    """``"compiled"`` when batches go to the compiled core (models it cannot take aside), else ``"numpy"``."""
    return "compiled" if _core is not None and policy().mode != "numpy" else "numpy"


def kernel(robot: Robot, batch: int, per_thread: int = MIN_PER_THREAD) -> Kernel | None:
    """The compiled core for a batch of ``batch`` configurations (or IK targets) of ``robot``, split over threads
    of at least ``per_thread`` each, or None for the numpy path."""
    if _core is None or batch < MIN_BATCH:
        return None
    current = policy()
    if current.mode == "numpy":
        return None
    built = core_of(robot)
    if isinstance(built, Refused):
        return None
    return Kernel(built, split(threads_now(current), batch, per_thread))


def threads_now(current: Policy) -> int:
    """The most threads a call may take now: ``current.threads``, or where those are shared, the cores the other
    requests computing now leave (this one counted, when it is)."""
    if current.shared:
        return min(current.threads, max(1, current.threads + 1 - max(1, _computing)))
    return current.threads


def split(threads: int, batch: int, per_thread: int) -> int:
    """How many of at most ``threads`` threads a batch uses: as many as get ``per_thread`` items each, at least one."""
    return max(1, min(threads, batch // per_thread))


def collider_problem() -> str | None:
    """Why self-collision checks cannot go to the compiled checker (None when they can): not installed, built from an
    older src/, or against another coal than the one running (its library carries no version in its SONAME)."""
    if _core is None:
        return f"the compiled core is not installed ({IMPORT_ERROR})"
    if not hasattr(_core, "Collider"):
        return "the compiled core was built without src/collide.cpp: reinstall kinserve"
    if _core.COAL_VERSION != coal.__version__:
        return f"the compiled checker was built against coal {_core.COAL_VERSION}, running {coal.__version__}: reinstall kinserve"
    return None


def collisions_compiled() -> bool:
    """Whether self-collision batches go to the compiled checker (models it cannot take aside)."""
    return in_use() == "compiled" and collider_problem() is None


def collider(model: str, geometry: Any, max_idle: int) -> Any:
    """A compiled collision checker (``_core.Collider``) from ``model.saveToString()`` and the bytes of
    ``GeometryModel.saveToBinary``; only where :func:`collider_problem` is None."""
    return _core.Collider(model, geometry, max_idle)


def collision_threads(batch: int, check_us: float) -> int:
    """How many threads a batch of ``batch`` self-collision checks of ``check_us`` µs each uses."""
    per_thread = max(1, math.ceil(COLLISION_THREAD_US / max(check_us, 1e-3)))
    return split(threads_now(policy()), batch, per_thread)


def ik_options(**fields: Any) -> Any:
    """The compiled core's ``IKOptions`` with these fields (see src/core.cpp); only where the core loads."""
    options = _core.IKOptions()
    for name, value in fields.items():
        setattr(options, name, value)
    return options


def prepare(robot: Robot) -> None:
    """Build ``robot``'s compiled core now if batches would use it (where the robot is built: the compute pool)."""
    if in_use() == "compiled":
        core_of(robot)


def core_of(robot: Robot) -> Any:
    """``robot``'s compiled core (built and checked on first use), or :class:`Refused`."""
    built = robot.core_cache
    if built is None:
        with _building:
            built = robot.core_cache
            if built is None:
                built = robot.core_cache = _build(robot)
    return built


def _build(robot: Robot) -> Any:
    if _core is None:
        return Refused(f"the compiled core is not installed ({IMPORT_ERROR})")
    try:
        built = _core.Core(robot.model.saveToString(), DATA_POOL_SIZE)
        problem = _self_check(robot, built)
    except Exception as exc:  # whatever the core raises for this model, the numpy path computes it
        problem = f"{type(exc).__name__}: {exc}"
    if problem:
        log.warning("robot %r: computed by the numpy path, not the compiled core: %s", robot.name, problem)
        return Refused(problem)
    robot.cede_idle_data(DATA_POOL_SIZE)
    return built


def _self_check(robot: Robot, built: Any) -> str | None:
    """Why ``built`` does not compute what the numpy path does for ``robot`` (None when it does), on three
    configurations: every frame's pose, the tip frame's Jacobians and the dynamics, bit for bit."""
    model = robot.model
    if (built.nq, built.nv, built.nv_extended, built.nframes) != (model.nq, model.nv, model.nvExtended, model.nframes):
        return "its model's sizes differ from the Python model's"
    rng = np.random.default_rng(0)
    Q = robot.configurations(np.vstack([np.zeros(robot.dof), rng.uniform(-1.0, 1.0, (2, robot.dof))]))
    frames = list(range(model.nframes))
    tip = robot.frame_ids.get(robot.tip_frame, model.nframes - 1)
    poses = np.empty((len(Q), len(frames), 4, 4))
    built.frame_poses(Q, frames, poses, 1)
    J, X = np.empty((len(Q), 6, model.nv)), np.empty((len(Q), 4, 4))
    built.frame_jacobians(Q, tip, "LOCAL_WORLD_ALIGNED", J, X, 1)
    with robot.data() as data:
        for b, q in enumerate(Q):
            pin.forwardKinematics(model, data, q)
            expected = np.array([pin.updateFramePlacement(model, data, f).homogeneous for f in frames])
            if not np.array_equal(poses[b], expected.reshape(poses[b].shape)):
                return "its frame poses differ from Pinocchio's in Python"
            J_b = pin.computeFrameJacobian(model, data, q, tip, pin.LOCAL_WORLD_ALIGNED).reshape(6, model.nv)
            if not (np.array_equal(J[b], J_b) and np.array_equal(X[b], data.oMf[tip].homogeneous)):
                return "its Jacobians differ from Pinocchio's in Python"
        for fid in {tip, model.nframes - 1}:  # the serial-chain path (chain_jacobians) where the frame is on one
            ours = frame_jacobians(model, data, Q, FrameQuery(fid), True, Kernel(built, 1))
            theirs = frame_jacobians(model, data, Q, FrameQuery(fid), True)
            if not (np.array_equal(ours.J, theirs.J) and np.array_equal(ours.X_WP, theirs.X_WP)):  # type: ignore[arg-type]
                return "its Jacobians differ from the numpy path's"
    return _dynamics_check(robot, built, Q)


def _dynamics_check(robot: Robot, built: Any, Q: np.ndarray) -> str | None:
    """Why ``built``'s dynamics differ from Pinocchio's in Python at the configurations ``Q`` (None when they do
    not): τ and g, and without mimic joints M and q̈ (NaN where Pinocchio's is NaN: a massless robot's q̈)."""
    model, n = robot.model, robot.model.nv
    rng = np.random.default_rng(1)
    V, A = rng.uniform(-1.0, 1.0, (2, len(Q), n))
    tau, g = np.empty((len(Q), n)), np.empty((len(Q), n))
    built.inverse_dynamics(Q, V, A, tau, None, 1)
    built.gravity_torques(Q, g, None, 1)
    mimic = dyn.has_mimic(model)
    M, ddq = np.empty((len(Q), n, n)), np.empty((len(Q), n))
    if not mimic:
        built.mass_matrices(Q, M, 1)
        built.forward_dynamics(Q, V, A, ddq, None, 1)
    with robot.data() as data:
        for b, q in enumerate(Q):
            if not (np.array_equal(tau[b], pin.rnea(model, data, q, V[b], A[b])) and np.array_equal(g[b], pin.computeGeneralizedGravity(model, data, q))):
                return "its inverse dynamics differ from Pinocchio's in Python"
            if mimic:
                continue
            if not (np.array_equal(M[b], pin.crba(model, data, q)) and np.array_equal(ddq[b], pin.aba(model, data, q, V[b], A[b]), equal_nan=True)):
                return "its mass matrix or forward dynamics differ from Pinocchio's in Python"
    return None
