"""A Python client of the kinserve HTTP service: numpy arrays in and out, typed errors.

    from kinserve import Client
    with Client("http://127.0.0.1:8000") as client:
        ur5 = client.robot("ur5")
        J = ur5.jacob0([0.1, -1.0, 1.0, 0.2, 0.3, 0.0])      # (6, 6), world axes (Corke's jacob0)
        Js = ur5.jacob0(np.random.uniform(-3, 3, (1000, 6)))  # (1000, 6, 6): a batch, sent as .npy

A (dof,) array of joint values asks for one answer, a (B, dof) array for a batch of B (the service's `q` and
`qs`). Batches of at least :data:`NPY_MIN_BATCH` configurations travel as NumPy ``.npy`` both ways when the
method's answer is one array (it is faster from there on: ``bench/client_npy.py``). Units are SI (m, rad, N,
N·m, s); twists are [vx, vy, vz, wx, wy, wz], wrenches [fx, fy, fz, nx, ny, nz]. Poses go in as 4×4 arrays, pose
dicts or spatialmath ``SE3`` (:mod:`kinserve.poses`), and ``fkine(q, as_se3=True)`` answers ``SE3``. Every method
is typed: the answers' types are :mod:`kinserve.answers`, the options' :mod:`kinserve.inputs`.

:class:`AsyncClient` is the same on ``httpx.AsyncClient`` (``await ur5.jacob0(q)``): every method is written
once, as a plan that yields its requests and reads their answers (:class:`RobotPlans`, :class:`ClientPlans`),
and :func:`op` / :func:`aop` make the blocking and the awaitable method of it.
"""

from __future__ import annotations

import functools
import inspect
import io
import json
import os
import zipfile
from collections.abc import Awaitable, Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import (
    TYPE_CHECKING,
    Any,
    Concatenate,
    Generic,
    Literal,
    ParamSpec,
    SupportsFloat,
    SupportsInt,
    TypeVar,
    Unpack,
    overload,
)
from urllib.parse import quote

import httpx
import numpy as np
import numpy.typing as npt

from .answers import (
    Array,
    BoolArray,
    CatalogEntry,
    Collisions,
    CollisionsBatch,
    Conditioning,
    ConditioningBatch,
    DynamicsTerms,
    Health,
    IKAnswer,
    IKBatch,
    IKSolution,
    Reference,
    RobotSummary,
    read,
    read_answer,
)
from .errors import InvalidInput, error_for
from .expand import expand_xacro
from .inputs import (
    ConditioningOptions,
    DynamicsOptions,
    GravityOptions,
    IKOptions,
    ManyQ,
    Mode,
    Obstacle,
    OneQ,
    Payload,
    QLike,
    Rows,
)
from .npy import from_npy, to_npy
from .poses import SE3, PoseDict, PoseLike, PosesLike, is_batch, pose_field, targets_field, to_se3, with_pose

if TYPE_CHECKING:
    from .stream import RobotStream

NPY = "application/x-npy"
NPY_MIN_BATCH = 32  # batch size from which .npy is faster end to end (bench/client_npy.py: at 32, 3.0 vs 3.6 ms)
DEFAULT_URL = "http://127.0.0.1:8000"

S = TypeVar("S")
P = ParamSpec("P")
T = TypeVar("T")
ArrayLike = npt.ArrayLike  # a sequence of numbers, nested sequences, or a numpy array
SeveralFrames = Literal["all"] | list[str] | tuple[str, ...]
Frames = str | SeveralFrames | None


@dataclass
class Request:
    """One HTTP request of the client, built before it is sent (shared by :class:`Client` and :class:`AsyncClient`)."""

    method: str
    path: str
    json: Any = None
    content: bytes | None = None
    params: dict[str, str] = field(default_factory=dict)
    headers: dict[str, str] = field(default_factory=dict)
    files: dict[str, Any] | None = None
    data: dict[str, str] | None = None

    def send_args(self) -> dict[str, Any]:
        args: dict[str, Any] = {"params": self.params or None, "headers": self.headers or None}
        if self.content is not None:
            args["content"] = self.content
        elif self.files is not None:
            args["files"], args["data"] = self.files, self.data
        elif self.json is not None:
            args["json"] = self.json
        return args


def check(request: Request, response: httpx.Response) -> httpx.Response:
    """``response``, or the typed error its status and ``{"detail"}`` stand for."""
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail", response.text)
        except (ValueError, AttributeError):
            detail = response.text
        raise error_for(response.status_code, detail, request.method, request.path)
    return response


def npy_array(response: httpx.Response) -> Array:
    array: Array = from_npy(response.content)
    return array


def to_numpy(value: Any) -> Any:
    """A JSON answer with its numbers as numpy arrays: lists of numbers (nested: matrices, batches) become arrays
    (null inside a numeric list becomes NaN); names, objects and single numbers stay as they are."""
    if isinstance(value, dict):
        return {k: to_numpy(v) for k, v in value.items()}
    if isinstance(value, list):
        if value and all(isinstance(v, dict) for v in value):
            return [to_numpy(v) for v in value]
        if any(isinstance(v, str) for v in _leaves(value)):
            return value
        try:
            leaves = list(_leaves(value))
            array = np.asarray(value, dtype=float if None in leaves else None)
        except ValueError:  # ragged
            return [to_numpy(v) for v in value]
        return array if array.dtype != object else value
    return value


def _leaves(value: Any) -> Any:
    if isinstance(value, list):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


def query_value(value: Any) -> str:
    """A field for the query string of an ``.npy`` request: text as it is, anything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value.tolist() if isinstance(value, np.ndarray) else value)


def plain(value: Any) -> Any:
    """A body field as JSON-ready Python (arrays to lists, inside dicts and lists too)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


PLURAL = {"qdot": "qdots", "qddot": "qddots", "tau": "taus", "twist": "twists", "wrench": "wrenches", "q_end": "q_ends"}  # one row per configuration
PLURALS = set(PLURAL.values())  # too big for the query string of an .npy request


SKIPPED_FOLDERS = frozenset({".git", ".hg", ".svn", "__pycache__"})  # left out when a folder is zipped


def zip_folder(folder: str | os.PathLike[str]) -> bytes:
    """A folder's files as a zip archive, named relative to the folder's parent (``my_robot_description/urdf/…``,
    so ``package://my_robot_description/…`` resolves to it): what :meth:`Client.load_package` sends for a folder.
    Symbolic links are followed on this machine (the archive holds their files) and version-control folders
    left out."""
    root = Path(folder).resolve()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(root.rglob("*")):
            relative = path.relative_to(root)
            if path.is_file() and not SKIPPED_FOLDERS.intersection(relative.parts):
                archive.write(path, (Path(root.name) / relative).as_posix())
    return buffer.getvalue()


def _text(document: str | os.PathLike[str]) -> str:
    """An XML document given as text (starting with ``<``) or as the path of a file holding it."""
    if isinstance(document, str) and document.lstrip().startswith("<"):
        return document
    return Path(document).read_text()


def robot_path(robot_id: str) -> str:
    return f"/robots/{quote(robot_id, safe='')}"


class Calls:
    """Builds the requests of one robot's endpoints and reads their answers (no I/O: both clients use it)."""

    def __init__(self, robot_id: str, npy_min_batch: int) -> None:
        self.robot_id = robot_id
        self.npy_min_batch = npy_min_batch

    def path(self, endpoint: str) -> str:
        return f"{robot_path(self.robot_id)}/{endpoint}"

    def compute(self, endpoint: str, q: QLike, fields: Mapping[str, Any], want_array: bool) -> tuple[Request, bool]:
        """The request for ``endpoint`` at ``q`` ((dof,), (B, dof) or {joint: value}), and whether it is a batch.

        Per-configuration fields (a (B, k) array for ``qdot``, ``twist`` or ``wrench``) go as their plural
        (``qdots``…). A batch of at least ``npy_min_batch`` configurations whose other fields are all plain goes
        as an ``.npy`` body with the fields in the query string, and asks for an ``.npy`` answer when
        ``want_array`` (the method returns the endpoint's main array only)."""
        body = {k: plain(v) for k, v in fields.items() if v is not None}
        path = self.path(endpoint)
        for key, value in body.items():
            finite(key, value, path)
        if isinstance(q, Mapping):
            finite("q", list(q.values()), path)
            return Request("POST", path, json={"q": dict(q), **body}), False
        Q = np.asarray(q, dtype=float)
        if Q.ndim not in (1, 2):
            raise ValueError(f"q has shape {Q.shape}; expected (dof,) for one configuration or (B, dof) for a batch")
        finite("q" if Q.ndim == 1 else "qs", Q, path)
        batched = Q.ndim == 2
        if batched and Q.shape[0] >= self.npy_min_batch and not PLURALS & body.keys():
            headers = {"content-type": NPY, **({"accept": NPY} if want_array else {})}
            params = {k: query_value(v) for k, v in body.items()}
            return Request("POST", self.path(endpoint), content=to_npy(Q), params=params, headers=headers), True
        key = "qs" if batched else "q"
        return Request("POST", self.path(endpoint), json={key: Q.tolist(), **body}), batched


def finite(field_name: str, value: Any, path: str) -> None:
    """:class:`InvalidInput` before sending when ``value`` (numbers, nested lists or an array) holds NaN or an
    infinity: the service refuses them (JSON has neither), so the request would only come back as a 422."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):  # not all numbers (names, objects): the service checks what they hold
        if isinstance(value, Mapping):
            for key, item in value.items():
                finite(f"{field_name}.{key}", item, path)
        elif isinstance(value, list):
            for k, item in enumerate(value):
                finite(f"{field_name}[{k}]", item, path)
        return
    wrong = ~np.isfinite(array)
    if wrong.any():
        index = tuple(int(i) for i in np.argwhere(wrong)[0]) if array.ndim else ()
        where = f"{field_name}{''.join(f'[{i}]' for i in index)}"
        raise InvalidInput(422, f"{where} is {array[index]}: NaN and infinities are not accepted (not sent)", "POST", path)


def per_configuration(name: str, value: ArrayLike | None) -> dict[str, Any]:
    """``{name: v}`` for one vector applied to every configuration, ``{plural: V}`` for a (B, k) array (the
    service checks the lengths and answers 422 naming the field)."""
    if value is None:
        return {}
    array = np.asarray(value, dtype=float)
    return {PLURAL[name] if array.ndim == 2 else name: array.tolist()}


def frames_field(frames: Frames) -> tuple[str | list[str] | None, bool]:
    """The `frames` field, and whether the caller asked for one frame (an array) rather than several (a dict)."""
    if frames is None:
        return None, True
    if isinstance(frames, str):
        return ("all", False) if frames == "all" else ([frames], True)
    return list(frames), False


F = TypeVar("F", bound=Frames)


def one_frame(frame: F, end: str | None) -> F | str:
    """The frame named by kinserve's ``frame`` (``frames``) or the toolbox's ``end``, the same argument: give one."""
    if end is None or frame == end:
        return frame
    if frame is not None:
        raise TypeError(f"frame={frame!r} and end={end!r}: end is the toolbox's name for frame; give one")
    return end


def poses_from(answer: Any, batched: bool, names: list[str] | None, one: bool) -> Array | dict[str, Array]:
    """4×4 matrices from an /fk answer: JSON (poses by name) or .npy ((B,) F × 4 × 4 in the requested order)."""
    if isinstance(answer, np.ndarray):
        if one:
            return answer[:, 0] if batched else answer[0]
        assert names is not None
        return {n: (answer[:, k] if batched else answer[k]) for k, n in enumerate(names)}
    poses = answer["poses"]
    order = list(poses[0] if batched else poses)
    if batched:
        stacked = {n: np.array([p[n]["matrix"] for p in poses], dtype=float) for n in order}
    else:
        stacked = {n: np.array(poses[n]["matrix"], dtype=float) for n in order}
    return stacked[order[0]] if one else stacked


Plan = Generator[Request, httpx.Response, T]  # the requests of one call, and what it makes of their answers


M = TypeVar("M", bound=Callable[..., Any])


def named(method: M, plan: Callable[..., Any]) -> M:
    """``method`` as help() should show it: the plan's public name, signature (without the Plan) and docstring."""
    method.__name__ = method.__qualname__ = plan.__name__.lstrip("_")
    method.__signature__ = inspect.signature(plan).replace(return_annotation=inspect.Signature.empty)  # type: ignore[attr-defined]
    return method


def op(plan: Callable[Concatenate[S, P], Plan[T]]) -> Callable[Concatenate[S, P], T]:
    """A blocking method from a plan: each request it yields is sent by the object's ``client``."""

    @functools.wraps(plan)
    def run(self: S, /, *args: P.args, **kwargs: P.kwargs) -> T:
        client: Client = getattr(self, "client", None) or self  # type: ignore[assignment]  # a robot's client, or the client
        steps = plan(self, *args, **kwargs)
        try:
            request = next(steps)
            while True:
                request = steps.send(client._send(request))
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]

    return named(run, plan)


def aop(plan: Callable[Concatenate[S, P], Plan[T]]) -> Callable[Concatenate[S, P], Awaitable[T]]:
    """The ``async`` twin of :func:`op`: the same plan, its requests sent by an :class:`AsyncClient`."""

    @functools.wraps(plan)
    async def run(self: S, /, *args: P.args, **kwargs: P.kwargs) -> T:
        client: AsyncClient = getattr(self, "client", None) or self  # type: ignore[assignment]
        steps = plan(self, *args, **kwargs)
        try:
            request = next(steps)
            while True:
                request = steps.send(await client._send(request))
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]

    return named(run, plan)


class RobotPlans:
    """What a robot's methods send and how they read the answers, once for :class:`Robot` and :class:`AsyncRobot`.

    Where one configuration and a batch answer different types (``manipulability``: a float or an array), the
    methods are overloaded on ``q``: a list of numbers (or a {joint: value} dict) is one configuration, a list of
    lists a batch; a numpy array is either, so its answer is typed as the union."""

    client: Any  # a Client, an AsyncClient or a stream's connection: what sends the requests the plans yield

    def __init__(self, client: Any, robot_id: str, summary: RobotSummary | None = None) -> None:
        self.client = client
        self.id = robot_id
        self._summary = summary
        self._calls = Calls(robot_id, client.npy_min_batch)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.id!r})"

    # ------------------------------------------------------------------ description
    def _describe(self) -> Plan[RobotSummary]:
        """The robot's summary (GET /robots/{id}): joints in `q` order, frames, tip_frame, has_inertia, …"""
        if self._summary is None:
            self._summary = read(RobotSummary, (yield Request("GET", robot_path(self.id))).json())
        return self._summary

    @property
    def summary(self) -> RobotSummary:
        if self._summary is None:
            raise RuntimeError(f"the summary of {self.id!r} is not fetched yet: call describe() first")
        return self._summary

    @property
    def dof(self) -> int:
        return self.summary["dof"]

    @property
    def joint_names(self) -> list[str]:
        return [j["name"] for j in self.summary["joints"]]

    @property
    def frames(self) -> list[str]:
        return list(self.summary["frames"])

    @property
    def tip_frame(self) -> str:
        return self.summary["tip_frame"]

    # ------------------------------------------------------------------ any endpoint
    def _compute(self, /, endpoint: str, q: QLike, **fields: Any) -> Plan[dict[str, Any]]:
        """POST /robots/{id}/{endpoint} with ``q`` and ``fields``: the whole JSON answer, numbers as numpy arrays
        (untyped: the typed methods below know each endpoint's answer)."""
        request, _ = self._calls.compute(endpoint, q, fields, want_array=False)
        answer: dict[str, Any] = to_numpy((yield request).json())
        return answer

    def _array(self, endpoint: str, q: QLike, fields: Mapping[str, Any], key: str) -> Plan[Array]:
        request, _ = self._calls.compute(endpoint, q, fields, want_array=True)
        response = yield request
        if response.headers.get("content-type", "").startswith(NPY):
            return npy_array(response)
        return np.asarray(response.json()[key], dtype=float)

    # ------------------------------------------------------------------ kinematics (toolbox names)
    @overload  # "all" is a str too: this, the narrower overload, comes first
    def _fkine(self, q: QLike, frames: SeveralFrames, *, as_se3: Literal[False] = False) -> Plan[dict[str, Array]]: ...  # type: ignore[overload-overlap]
    @overload
    def _fkine(self, q: QLike, frames: SeveralFrames, *, as_se3: Literal[True]) -> Plan[dict[str, SE3]]: ...
    @overload
    def _fkine(self, q: QLike, frames: str | None = None, *, end: str | None = None, as_se3: Literal[False] = False) -> Plan[Array]: ...
    @overload
    def _fkine(self, q: QLike, frames: str | None = None, *, end: str | None = None, as_se3: Literal[True]) -> Plan[SE3]: ...
    def _fkine(
        self, q: QLike, frames: Frames = None, *, end: str | None = None, as_se3: bool = False
    ) -> Plan[Array | dict[str, Array] | SE3 | dict[str, SE3]]:
        """World poses ᵂT_F as 4×4 matrices (m): of the tip frame (``frames=None``) or one named frame (``end``, the
        toolbox's name, says the same), a (4, 4) array, (B, 4, 4) for a batch; with a list of names or ``"all"``,
        a dict {name: array}. With ``as_se3=True``, spatialmath ``SE3`` instead of each array (multi-valued for a
        batch, as the toolbox's ``fkine`` answers a trajectory); needs spatialmath-python. Toolbox: ``fkine``."""
        field, one = frames_field(one_frame(frames, end))
        request, batched = self._calls.compute("fk", q, {"frames": field}, want_array=True)
        response = yield request
        if response.headers.get("content-type", "").startswith(NPY):
            names = (yield from self._describe())["frames"] if field == "all" else field
            poses = poses_from(npy_array(response), batched, names if isinstance(names, list) else None, one)
        else:
            poses = poses_from(response.json(), batched, None, one)
        if not as_se3:
            return poses
        return {name: to_se3(T) for name, T in poses.items()} if isinstance(poses, dict) else to_se3(poses)

    def _jacobian(
        self,
        q: QLike,
        frame: str | None = None,
        reference: Reference = "world",
        point: ArrayLike | None = None,
        expressed_in: str | None = None,
        kind: Literal["geometric", "analytical"] = "geometric",
        orientation: Literal["rpy", "rpy_xyz", "euler_zyz"] | None = None,
    ) -> Plan[Array]:
        """The 6×dof Jacobian ((B, 6, dof) for a batch) of ``frame`` (default: the tip), of a ``point`` on it
        ([x, y, z] in its axes, m), in ``reference`` world | local | spatial, optionally ``expressed_in`` another
        frame's axes; ``kind="analytical"`` for angle rates of ``orientation`` rpy | rpy_xyz | euler_zyz."""
        fields = {
            "frame": frame,
            "reference": reference,
            "point": point,
            "expressed_in": expressed_in,
            "kind": kind,
            "orientation": orientation,
            "include_pose": False,
        }
        return (yield from self._array("jacobian", q, fields, "jacobian"))

    def _jacob0(self, q: QLike, frame: str | None = None, point: ArrayLike | None = None, *, end: str | None = None) -> Plan[Array]:
        """The Jacobian in world axes at the frame's origin (Corke's ``jacob0``, Craig's ⁰J); ``end``: the toolbox's
        name for ``frame``."""
        return (yield from self._jacobian(q, one_frame(frame, end), "world", point))

    def _jacobe(self, q: QLike, frame: str | None = None, point: ArrayLike | None = None, *, end: str | None = None) -> Plan[Array]:
        """The Jacobian in the frame's own axes (Corke's ``jacobe``, Craig's ᴺJ); ``end``: the toolbox's name for
        ``frame``."""
        return (yield from self._jacobian(q, one_frame(frame, end), "local", point))

    def _jacob0_dot(
        self, q: QLike, qd: ArrayLike, frame: str | None = None, reference: Reference = "world", point: ArrayLike | None = None
    ) -> Plan[Array]:
        """dJ/dt at (q, q̇), 6×dof ((B, 6, dof) for a batch), in ``reference`` (Corke's ``jacob0_dot``)."""
        fields = {"frame": frame, "reference": reference, "point": point, "include_pose": False, **per_configuration("qdot", qd)}
        return np.asarray((yield from self._compute("jacobian", q, **fields))["jacobian_dot"], dtype=float)

    def _velocity(
        self, q: QLike, qdot: ArrayLike, frame: str | None = None, reference: Reference = "world", point: ArrayLike | None = None
    ) -> Plan[Array]:
        """The twist J·q̇ = [v (m/s); ω (rad/s)], (6,) or (B, 6); ``qdot`` (dof,) for every configuration or (B, dof)."""
        fields = {"frame": frame, "reference": reference, "point": point, **per_configuration("qdot", qdot)}
        return (yield from self._array("velocity", q, fields, "twist"))

    def _inverse_velocity(
        self,
        q: QLike,
        twist: ArrayLike,
        frame: str | None = None,
        reference: Reference = "world",
        method: Literal["pinv", "dls"] = "pinv",
        damping: float | None = None,
        axes: Sequence[bool] | None = None,
        qdot_null: ArrayLike | None = None,
        point: ArrayLike | None = None,
        collision_margin: float | None = None,
        collision_gain: float | None = None,
        obstacles: Sequence[Obstacle] | None = None,
        ignore_pairs: Sequence[Sequence[str]] | None = None,
    ) -> Plan[Array]:
        """Joint rates q̇ (rad/s, m/s) for a ``twist`` [v; ω] ((6,) or (B, 6)): J⁺·V (``pinv``) or damped least
        squares (``dls``, λ = ``damping``), only the selected ``axes``, plus null-space motion ``qdot_null``; with
        ``collision_margin`` (m), null-space motion that keeps the nearest pair (self, ``obstacles``) separating at
        ``collision_gain``·(margin − d) m/s while it is within the margin."""
        fields = {
            "frame": frame,
            "reference": reference,
            "method": method,
            "damping": damping,
            "axes": None if axes is None else [bool(a) for a in axes],
            "qdot_null": qdot_null,
            "point": point,
            "collision_margin": collision_margin,
            "collision_gain": collision_gain,
            "obstacles": None if obstacles is None else [with_pose(o) for o in obstacles],
            "ignore_pairs": ignore_pairs,
            **per_configuration("twist", twist),
        }
        return (yield from self._array("inverse-velocity", q, fields, "qdot"))

    def _torques(
        self,
        q: QLike,
        wrench: ArrayLike,
        frame: str | None = None,
        reference: Reference = "world",
        point: ArrayLike | None = None,
        gravity: bool = False,
    ) -> Plan[Array]:
        """τ = Jᵀ·F (N·m, N) holding the ``wrench`` F = [f; n] the tool applies to its environment (+ g(q) with
        ``gravity``), (dof,) or (B, dof). Toolbox: ``pay`` has the opposite sign; ``gravload`` is g(q)."""
        fields = {"frame": frame, "reference": reference, "point": point, "gravity": gravity, **per_configuration("wrench", wrench)}
        return (yield from self._array("torques", q, fields, "tau"))

    @overload
    def _conditioning(
        self, /, q: OneQ, frame: str | None = None, reference: Reference = "world", rows: Rows = "all", **options: Unpack[ConditioningOptions]
    ) -> Plan[Conditioning]: ...
    @overload
    def _conditioning(
        self, /, q: ManyQ, frame: str | None = None, reference: Reference = "world", rows: Rows = "all", **options: Unpack[ConditioningOptions]
    ) -> Plan[ConditioningBatch]: ...
    @overload
    def _conditioning(
        self, /, q: QLike, frame: str | None = None, reference: Reference = "world", rows: Rows = "all", **options: Unpack[ConditioningOptions]
    ) -> Plan[Conditioning | ConditioningBatch]: ...
    def _conditioning(
        self, /, q: QLike, frame: str | None = None, reference: Reference = "world", rows: Rows = "all", **options: Unpack[ConditioningOptions]
    ) -> Plan[Conditioning | ConditioningBatch]:
        """Singular values, rank, condition number, manipulability, determinant, ellipsoid and ∂w/∂q of the
        selected ``rows`` (all | translation | rotation | row names) of the Jacobian, as numpy arrays."""
        fields = {"frame": frame, "reference": reference, "rows": rows if isinstance(rows, str) else list(rows), **options}
        request, _ = self._calls.compute("conditioning", q, fields, want_array=False)
        return read_answer(Conditioning, ConditioningBatch, (yield request).json())

    @overload
    def _manipulability(self, q: OneQ, frame: str | None = None, rows: Rows = "all", reference: Reference = "world") -> Plan[float]: ...
    @overload
    def _manipulability(self, q: ManyQ, frame: str | None = None, rows: Rows = "all", reference: Reference = "world") -> Plan[Array]: ...
    @overload
    def _manipulability(
        self, q: QLike, frame: str | None = None, rows: Rows = "all", reference: Reference = "world"
    ) -> Plan[float | Array]: ...
    def _manipulability(
        self, q: QLike, frame: str | None = None, rows: Rows = "all", reference: Reference = "world"
    ) -> Plan[float | Array]:
        """Yoshikawa's w = √det(J·Jᵀ) of the selected ``rows`` (Corke's ``manipulability``; its ``axes="trans"``
        is ``rows="translation"``): a number, or (B,) for a batch."""
        return (yield from self._conditioning(q, frame, reference, rows, gradient=False))["manipulability"]

    # ------------------------------------------------------------------ frame transforms at q
    def _transform_twist(
        self, q: QLike, twist: ArrayLike, from_frame: str, to_frame: str, mode: Mode = "rigid"
    ) -> Plan[tuple[Array, Array]]:
        """A twist given in ``from_frame`` B moved to ``to_frame`` A at q: (ᴬV, the 6×6 matrix), batched with q."""
        return (yield from self._moved("twist", q, twist, from_frame, to_frame, mode))

    def _transform_wrench(
        self, q: QLike, wrench: ArrayLike, from_frame: str, to_frame: str, mode: Mode = "rigid"
    ) -> Plan[tuple[Array, Array]]:
        """A wrench given in ``from_frame`` B moved to ``to_frame`` A at q: (ᴬF, the 6×6 matrix), batched with q."""
        return (yield from self._moved("wrench", q, wrench, from_frame, to_frame, mode))

    def _moved(self, kind: str, q: QLike, vector: ArrayLike, from_frame: str, to_frame: str, mode: Mode) -> Plan[tuple[Array, Array]]:
        fields = {kind: plain(np.asarray(vector, dtype=float)), "from_frame": from_frame, "to_frame": to_frame, "mode": mode}
        answer = yield from self._compute(f"transforms/{kind}", q, **fields)
        return np.asarray(answer[kind], dtype=float), np.asarray(answer["matrix"], dtype=float)

    # ------------------------------------------------------------------ collisions
    @overload
    def _collisions(
        self, q: OneQ, obstacles: Sequence[Obstacle] | None = None, distance: bool = False, margin: float = 0.0,
        ignore_pairs: Sequence[Sequence[str]] | None = None, self_collision: bool = True, q_end: ArrayLike | None = None,
        resolution: float | None = None,
    ) -> Plan[Collisions]: ...
    @overload
    def _collisions(
        self, q: ManyQ, obstacles: Sequence[Obstacle] | None = None, distance: bool = False, margin: float = 0.0,
        ignore_pairs: Sequence[Sequence[str]] | None = None, self_collision: bool = True, q_end: ArrayLike | None = None,
        resolution: float | None = None,
    ) -> Plan[CollisionsBatch]: ...
    @overload
    def _collisions(
        self, q: QLike, obstacles: Sequence[Obstacle] | None = None, distance: bool = False, margin: float = 0.0,
        ignore_pairs: Sequence[Sequence[str]] | None = None, self_collision: bool = True, q_end: ArrayLike | None = None,
        resolution: float | None = None,
    ) -> Plan[Collisions | CollisionsBatch]: ...
    def _collisions(
        self,
        q: QLike,
        obstacles: Sequence[Obstacle] | None = None,
        distance: bool = False,
        margin: float = 0.0,
        ignore_pairs: Sequence[Sequence[str]] | None = None,
        self_collision: bool = True,
        q_end: ArrayLike | None = None,
        resolution: float | None = None,
    ) -> Plan[Collisions | CollisionsBatch]:
        """Self-collision (``self_collision``) and ``obstacles`` checks at q (the contract's obstacle objects:
        ``{"shape": "box", "size": [x, y, z], "pose": …, "attach_to"?, "name"?}``, a pose in any form the client
        takes): the whole answer (in_collision, pairs, and with ``distance`` min_distance in m and closest with its
        points and normal), each a list for a batch. With ``q_end`` ((dof,) for every configuration or (B, dof)),
        also ``segment``: the straight joint-space segment q → q_end checked every ``resolution`` (rad or m, default
        0.01). MoveIt: ``/check_state_validity``; toolbox: ``iscollided``."""
        fields: dict[str, Any] = {
            "obstacles": None if obstacles is None else [with_pose(o) for o in obstacles],
            "distance": distance or None,
            "margin": margin or None,
            "ignore_pairs": ignore_pairs,
        }
        if q_end is not None:
            fields.update(per_configuration("q_end", q_end), resolution=resolution)
        if not self_collision:
            fields["self"] = False
        request, _ = self._calls.compute("collisions", q, fields, want_array=False)
        return read_answer(Collisions, CollisionsBatch, (yield request).json())

    @overload
    def _in_collision(self, q: OneQ, obstacles: Sequence[Obstacle] | None = None, margin: float = 0.0) -> Plan[bool]: ...
    @overload
    def _in_collision(self, q: ManyQ, obstacles: Sequence[Obstacle] | None = None, margin: float = 0.0) -> Plan[BoolArray]: ...
    @overload
    def _in_collision(self, q: QLike, obstacles: Sequence[Obstacle] | None = None, margin: float = 0.0) -> Plan[bool | BoolArray]: ...
    def _in_collision(self, q: QLike, obstacles: Sequence[Obstacle] | None = None, margin: float = 0.0) -> Plan[bool | BoolArray]:
        """Whether the robot at q touches itself or an obstacle (within ``margin``, m): a bool, or (B,) for a batch."""
        return (yield from self._collisions(q, obstacles, margin=margin))["in_collision"]

    # ------------------------------------------------------------------ inverse kinematics
    @overload  # a pose dict, a 4×4 of nested lists: one target
    def _ik(self, /, target: PoseDict | Sequence[Sequence[float]], seed: QLike | None = None, **options: Unpack[IKOptions]) -> Plan[IKAnswer]: ...
    @overload  # a list of poses
    def _ik(self, /, target: Sequence[PoseLike], seed: QLike | None = None, **options: Unpack[IKOptions]) -> Plan[IKBatch]: ...
    @overload  # an array, (4, 4) or (B, 4, 4), an SE3 of one or several values: its shape says at run time
    def _ik(self, /, target: PosesLike, seed: QLike | None = None, **options: Unpack[IKOptions]) -> Plan[IKAnswer | IKBatch]: ...
    def _ik(self, /, target: PoseLike | PosesLike, seed: QLike | None = None, **options: Unpack[IKOptions]) -> Plan[IKAnswer | IKBatch]:
        """Joint values that put ``frame`` (default the tip) at ``target``, a world pose (a 4×4 array, a pose dict
        of the contract, or spatialmath's SE3), or at each of several (a list of them, a (B, 4, 4) array or a
        multi-valued SE3: a batch). ``options``: frame, point, axes, tolerance, max_iterations, restarts,
        joint_limits, random_seed, seed_from_previous, and avoid_collisions with obstacles, ignore_pairs, margin.
        The whole answer (q, success, position_error, orientation_error, reason, pose…) with numbers as numpy
        arrays (:class:`kinserve.answers.IKAnswer`, or :class:`~kinserve.answers.IKBatch` for several targets).
        A single 4×4 array is typed as either answer: only its shape, at run time, says which. Toolbox:
        ``ikine_LM``."""
        body: dict[str, Any] = {k: plain(v) for k, v in options.items() if v is not None and k != "obstacles"}
        if "obstacles" in options:
            body["obstacles"] = [with_pose(o) for o in options["obstacles"]]
        body.update(targets_field(target))
        if isinstance(seed, Mapping):  # {joint_name: value}, as q may be
            body["seed"] = {name: float(value) for name, value in seed.items()}
        elif seed is not None:
            body["seed"] = plain(np.asarray(seed, dtype=float))
        path = self._calls.path("ik")
        for key, value in body.items():
            finite(key, value, path)
        return read_answer(IKAnswer, IKBatch, (yield Request("POST", path, json=body)).json())

    @overload
    def _ikine_LM(
        self, Tep: PoseLike, end: str | None = None, q0: QLike | None = None, ilimit: int = 30, slimit: int = 100, tol: float = 1e-6,
        mask: ArrayLike | None = None, joint_limits: bool = True, seed: int | None = None,
    ) -> Plan[IKSolution]: ...
    @overload
    def _ikine_LM(
        self, Tep: Sequence[PoseLike], end: str | None = None, q0: QLike | None = None, ilimit: int = 30, slimit: int = 100,
        tol: float = 1e-6, mask: ArrayLike | None = None, joint_limits: bool = True, seed: int | None = None,
    ) -> Plan[list[IKSolution]]: ...
    def _ikine_LM(
        self,
        Tep: PoseLike | Sequence[PoseLike],
        end: str | None = None,
        q0: QLike | None = None,
        ilimit: int = 30,
        slimit: int = 100,
        tol: float = 1e-6,
        mask: ArrayLike | None = None,
        joint_limits: bool = True,
        seed: int | None = None,
    ) -> Plan[IKSolution | list[IKSolution]]:
        """The Robotics Toolbox's ``robot.ikine_LM`` with its keyword names and meanings, solved by the service's
        ``ik``: ``Tep`` one pose (a 4×4 array, an SE3, a pose dict), as the toolbox's, or a list of them;
        ``end`` the frame, ``q0`` the first guess, ``ilimit`` steps per search, ``slimit`` searches (the first
        and ``slimit − 1`` restarts), ``mask`` six weights [x, y, z, rx, ry, rz] (the nonzero ones are solved for),
        ``seed`` the random seed. The toolbox's ``tol`` bounds E = ½·eᵀe; the service bounds the position and the
        orientation error norms, each set here to √(2·tol), which E ≤ tol implies for each part. Answers an
        :class:`IKSolution` (a list of them for a list of poses)."""
        many = not isinstance(Tep, Mapping | np.ndarray) and not hasattr(Tep, "A") and is_batch(Tep)
        if not many and is_batch(Tep):
            raise ValueError("ikine_LM takes one pose, as the toolbox's, or a list of poses: pass list(Tep) for several")
        bound = float(np.sqrt(2.0 * tol))
        options: IKOptions = {
            "frame": end,
            "max_iterations": ilimit,
            "restarts": max(slimit - 1, 0),
            "tolerance": {"position": bound, "orientation": bound},
            "joint_limits": joint_limits,
        }
        if seed is not None:
            options["random_seed"] = seed
        if mask is not None:
            options["axes"] = [bool(w) for w in np.asarray(mask, dtype=float).reshape(6)]
        answer = yield from self._ik(Tep, q0, **options)
        if answer["form"] == "single":
            return solution(answer["q"], answer["success"], answer["iterations"], answer["attempts"],
                            answer["position_error"], answer["orientation_error"], answer["reason"])
        rows = zip(answer["q"], answer["success"], answer["iterations"], answer["attempts"], answer["position_error"],
                   answer["orientation_error"], answer["reason"], strict=True)
        return [solution(*row) for row in rows]

    # ------------------------------------------------------------------ dynamics
    def _inverse_dynamics(
        self, /, q: QLike, qdot: ArrayLike | None = None, qddot: ArrayLike | None = None, **options: Unpack[DynamicsOptions]
    ) -> Plan[Array]:
        """τ = M·q̈ + C·q̇ + g (N·m, N), (dof,) or (B, dof); ``options``: wrench, gravity_vector, payload… Toolbox: ``rne``."""
        fields = {**options, **per_configuration("qdot", qdot), **per_configuration("qddot", qddot)}
        return (yield from self._array("inverse-dynamics", q, fields, "tau"))

    def _mass_matrix(self, q: QLike, payload: Payload | None = None) -> Plan[Array]:
        """M(q), (dof, dof) or (B, dof, dof). Toolbox: ``inertia``."""
        return (yield from self._array("mass-matrix", q, {"payload": payload}, "mass_matrix"))

    def _forward_dynamics(
        self, /, q: QLike, tau: ArrayLike, qdot: ArrayLike | None = None, **options: Unpack[DynamicsOptions]
    ) -> Plan[Array]:
        """q̈ for torques ``tau`` at (q, q̇), (dof,) or (B, dof). Toolbox: ``accel``."""
        fields = {**options, **per_configuration("tau", tau), **per_configuration("qdot", qdot)}
        return (yield from self._array("forward-dynamics", q, fields, "qddot"))

    def _dynamics_terms(self, /, q: QLike, qdot: ArrayLike | None = None, **options: Unpack[GravityOptions]) -> Plan[DynamicsTerms]:
        """M(q), C(q, q̇) (C·q̇ the Coriolis and centrifugal torques, Ṁ − 2C skew), g(q) and C·q̇ + g, as numpy
        arrays under ``mass_matrix``, ``coriolis_matrix``, ``gravity_torques``, ``nonlinear_effects``; ``options``:
        gravity_vector, payload."""
        request, _ = self._calls.compute("dynamics-terms", q, {**options, **per_configuration("qdot", qdot)}, want_array=False)
        return read(DynamicsTerms, (yield request).json())

    def _coriolis(self, /, q: QLike, qdot: ArrayLike, **options: Unpack[GravityOptions]) -> Plan[Array]:
        """C(q, q̇), (dof, dof) or (B, dof, dof). Toolbox: ``coriolis``."""
        return (yield from self._dynamics_terms(q, qdot, **options))["coriolis_matrix"]

    def _gravload(self, /, q: QLike, **options: Unpack[GravityOptions]) -> Plan[Array]:
        """g(q) (N·m, N), the torques that hold the links' weight, (dof,) or (B, dof); ``options``: gravity_vector,
        payload. Toolbox: ``gravload`` (its ``gravity=`` is ``gravity_vector=``)."""
        return (yield from self._dynamics_terms(q, **options))["gravity_torques"]

    def _delete(self) -> Plan[None]:
        """Forget this loaded robot (DELETE /robots/{id})."""
        yield Request("DELETE", robot_path(self.id))


def solution(
    q: ArrayLike, success: object, steps: SupportsInt, tries: SupportsInt, position: SupportsFloat, orientation: SupportsFloat, reason: str | None
) -> IKSolution:
    """An :class:`IKSolution` of one target's fields of an ``ik`` answer: E = ½·(‖e_p‖² + ‖e_o‖²)."""
    residual = 0.5 * (float(position) ** 2 + float(orientation) ** 2)
    return IKSolution(np.asarray(q, dtype=float), bool(success), int(steps), int(tries), residual, reason or "")


class BlockingOps(RobotPlans):
    """Every compute method of a robot, blocking (the plans run by ``self.client``): shared by :class:`Robot` and
    :class:`kinserve.stream.RobotStream`."""

    describe = op(RobotPlans._describe)
    compute = op(RobotPlans._compute)
    fkine = op(RobotPlans._fkine)
    jacobian = op(RobotPlans._jacobian)
    jacob0 = op(RobotPlans._jacob0)
    jacobe = op(RobotPlans._jacobe)
    jacob0_dot = op(RobotPlans._jacob0_dot)
    velocity = op(RobotPlans._velocity)
    inverse_velocity = op(RobotPlans._inverse_velocity)
    torques = op(RobotPlans._torques)
    conditioning = op(RobotPlans._conditioning)
    manipulability = op(RobotPlans._manipulability)
    transform_twist = op(RobotPlans._transform_twist)
    transform_wrench = op(RobotPlans._transform_wrench)
    ik = op(RobotPlans._ik)
    ikine_LM = op(RobotPlans._ikine_LM)
    collisions = op(RobotPlans._collisions)
    in_collision = op(RobotPlans._in_collision)
    iscollided = in_collision
    inverse_dynamics = op(RobotPlans._inverse_dynamics)
    rne = inverse_dynamics
    mass_matrix = op(RobotPlans._mass_matrix)
    inertia = mass_matrix
    forward_dynamics = op(RobotPlans._forward_dynamics)
    accel = forward_dynamics
    dynamics_terms = op(RobotPlans._dynamics_terms)
    coriolis = op(RobotPlans._coriolis)
    gravload = op(RobotPlans._gravload)


class Robot(BlockingOps):
    """A robot of the service (a loaded id or a built-in name); methods block. q is (dof,) or (B, dof)."""

    client: Client
    delete = op(RobotPlans._delete)

    @property
    def summary(self) -> RobotSummary:
        """The robot's summary, fetched on first use."""
        return self.describe()

    def stream(self) -> RobotStream:
        """The robot's compute methods over one WebSocket (``GET /robots/{id}/stream``), for control loops:
        ``with robot.stream() as s: J = s.jacob0(q)`` sends one message per call, no HTTP request. Needs the
        ``websockets`` package."""
        from .stream import RobotStream

        return RobotStream(self.client, self.id, self._summary)


class AsyncRobot(RobotPlans):
    """:class:`Robot` for an :class:`AsyncClient`: the same methods, awaited (``await robot.describe()`` before
    reading ``dof``, ``joint_names``… of a robot from :meth:`AsyncClient.robot`)."""

    client: AsyncClient
    describe = aop(RobotPlans._describe)
    compute = aop(RobotPlans._compute)
    fkine = aop(RobotPlans._fkine)
    jacobian = aop(RobotPlans._jacobian)
    jacob0 = aop(RobotPlans._jacob0)
    jacobe = aop(RobotPlans._jacobe)
    jacob0_dot = aop(RobotPlans._jacob0_dot)
    velocity = aop(RobotPlans._velocity)
    inverse_velocity = aop(RobotPlans._inverse_velocity)
    torques = aop(RobotPlans._torques)
    conditioning = aop(RobotPlans._conditioning)
    manipulability = aop(RobotPlans._manipulability)
    transform_twist = aop(RobotPlans._transform_twist)
    transform_wrench = aop(RobotPlans._transform_wrench)
    ik = aop(RobotPlans._ik)
    ikine_LM = aop(RobotPlans._ikine_LM)
    collisions = aop(RobotPlans._collisions)
    in_collision = aop(RobotPlans._in_collision)
    iscollided = in_collision
    inverse_dynamics = aop(RobotPlans._inverse_dynamics)
    rne = inverse_dynamics
    mass_matrix = aop(RobotPlans._mass_matrix)
    inertia = mass_matrix
    forward_dynamics = aop(RobotPlans._forward_dynamics)
    accel = forward_dynamics
    dynamics_terms = aop(RobotPlans._dynamics_terms)
    coriolis = aop(RobotPlans._coriolis)
    gravload = aop(RobotPlans._gravload)
    delete = aop(RobotPlans._delete)


R = TypeVar("R", bound=RobotPlans)


class ClientPlans(Generic[R]):
    """What the client's own methods send and how they read the answers, once for both clients (``R``: the robot
    handle the client's load_* answer)."""

    npy_min_batch: int
    robot_class: type[R]

    def _health(self) -> Plan[Health]:
        """GET /health: status, versions, robots loaded, the data directory's state."""
        return read(Health, (yield Request("GET", "/health")).json())

    def _catalog(self) -> Plan[list[CatalogEntry]]:
        """The built-in robots: name, source (dh | urdf), dof, description, tip_frame."""
        return read(list[CatalogEntry], (yield Request("GET", "/robots/catalog")).json())

    def _robots(self) -> Plan[list[RobotSummary]]:
        """The summaries of the loaded robots, in id order: every page of ``GET /robots``, following each
        answer's ``Link: <…>; rel="next"`` until the last page."""
        out: list[RobotSummary] = []
        params: dict[str, str] = {}
        while True:
            response = yield Request("GET", "/robots", params=params)
            out.extend(read(list[RobotSummary], response.json()))
            cursor = response.links.get("next", {}).get("url")
            if cursor is None:
                return out
            params = dict(httpx.URL(cursor).params)

    def _loaded(self, request: Request) -> Plan[R]:
        summary = read(RobotSummary, (yield request).json())
        return self.robot_class(self, summary["id"], summary)

    def _load_builtin(self, name: str) -> Plan[R]:
        """Load a built-in robot by its catalog name (built-ins also answer by name without loading)."""
        return (yield from self._loaded(Request("POST", "/robots", json={"builtin": name})))

    def _load_urdf(
        self,
        urdf: str | os.PathLike[str],
        name: str | None = None,
        tip_frame: str | None = None,
        locked_joints: Mapping[str, float] | None = None,
        srdf: str | os.PathLike[str] | None = None,
        group: str | None = None,
    ) -> Plan[Any]:
        """Load a URDF: a document (text starting with ``<``) or a path to a file, which is uploaded as it is
        (the service reads its encoding). ``locked_joints``: joints fixed at these values (rad or m), which leave
        ``q`` and the Jacobians' columns; ``srdf`` (a document or a path): its groups and named poses, and with
        ``group`` only that group's joints free."""
        locks = None if locked_joints is None else {k: float(v) for k, v in locked_joints.items()}
        semantic = None if srdf is None else _text(srdf)
        if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
            fields = {"urdf": urdf, "name": name, "tip_frame": tip_frame, "locked_joints": locks, "srdf": semantic, "group": group}
            request = Request("POST", "/robots", json={k: v for k, v in fields.items() if v is not None})
        else:
            path = Path(urdf)
            given = {
                "name": name,
                "tip_frame": tip_frame,
                "locked_joints": None if locks is None else json.dumps(locks),
                "srdf": semantic,
                "group": group,
            }
            form = {k: v for k, v in given.items() if v is not None}
            request = Request("POST", "/robots/upload", files={"file": (path.name, path.read_bytes(), "application/xml")}, data=form)
        return (yield from self._loaded(request))

    def _load_xacro(
        self,
        path: str | os.PathLike[str],
        mappings: Mapping[str, str] | None = None,
        package_dirs: Mapping[str, str | os.PathLike[str]] | None = None,
        name: str | None = None,
        tip_frame: str | None = None,
        locked_joints: Mapping[str, float] | None = None,
        srdf: str | os.PathLike[str] | None = None,
        group: str | None = None,
    ) -> Plan[Any]:
        """Expand a xacro file here (:func:`kinserve.expand.expand_xacro`: ``mappings`` are its ``name:=value``
        arguments, ``package_dirs`` where each ``$(find pkg)`` is), then load the URDF it makes (the other
        arguments as :meth:`load_urdf`'s)."""
        urdf = expand_xacro(path, mappings, package_dirs)
        return (yield from self._load_urdf(urdf, name, tip_frame, locked_joints, srdf, group))

    def _load_package(
        self,
        package: bytes | str | os.PathLike[str],
        urdf: str | None = None,
        srdf: str | None = None,
        name: str | None = None,
        tip_frame: str | None = None,
        locked_joints: Mapping[str, float] | None = None,
        group: str | None = None,
    ) -> Plan[Any]:
        """Load a robot package (``POST /robots/package``): a folder (zipped here: :func:`zip_folder`), a ``.zip``
        or ``.tar.gz`` file, or an archive's bytes, holding the URDF, the meshes it names and optionally an SRDF.
        ``urdf`` and ``srdf`` are their paths in the archive (a zipped folder's names start with the folder's
        name: ``my_robot_description/urdf/robot.urdf``); ``urdf`` may be left out when the archive holds one
        ``.urdf``, and the archive's only ``.srdf`` is used unless ``srdf`` names another. The other arguments are
        :meth:`load_urdf`'s."""
        if isinstance(package, bytes):
            data, filename = package, "package"
        elif Path(package).is_dir():
            data, filename = zip_folder(package), f"{Path(package).resolve().name}.zip"
        else:
            data, filename = Path(package).read_bytes(), Path(package).name
        given = {
            "urdf": urdf,
            "srdf": srdf,
            "name": name,
            "tip_frame": tip_frame,
            "locked_joints": None if locked_joints is None else json.dumps({k: float(v) for k, v in locked_joints.items()}),
            "group": group,
        }
        form = {k: v for k, v in given.items() if v is not None}
        request = Request("POST", "/robots/package", files={"file": (filename, data, "application/octet-stream")}, data=form)
        return (yield from self._loaded(request))

    def _load_dh(self, table: Mapping[str, object] | str | os.PathLike[str]) -> Plan[R]:
        """Load a DH table: a dict ({"name", "convention", "links", "base"?, "tool"?}: ``base`` and ``tool`` poses in
        any form the client takes, an SE3 too) or a path to its JSON file."""
        data = plain(with_pose(table)) if isinstance(table, Mapping) else json.loads(Path(table).read_text())
        return (yield from self._loaded(Request("POST", "/robots", json={"dh": data})))

    def _delete(self, robot: str | RobotPlans) -> Plan[None]:
        """Forget a loaded robot (by id or handle)."""
        yield Request("DELETE", robot_path(robot.id if isinstance(robot, RobotPlans) else robot))

    def _transform_twist(self, pose: PoseLike, twist: ArrayLike, mode: Mode = "rigid") -> Plan[tuple[Array, Array]]:
        """ᴬV for a twist ᴮV and a pose ᴬT_B (a 4×4 array, a pose dict or an SE3): (ᴬV, the 6×6 matrix)."""
        return (yield from self._moved("twist", pose, twist, mode))

    def _transform_wrench(self, pose: PoseLike, wrench: ArrayLike, mode: Mode = "rigid") -> Plan[tuple[Array, Array]]:
        """ᴬF for a wrench ᴮF and a pose ᴬT_B (a 4×4 array, a pose dict or an SE3): (ᴬF, the 6×6 matrix)."""
        return (yield from self._moved("wrench", pose, wrench, mode))

    def _moved(self, kind: str, pose: PoseLike, vector: ArrayLike, mode: Mode) -> Plan[tuple[Array, Array]]:
        body = {"pose": pose_field(pose), kind: plain(np.asarray(vector, dtype=float)), "mode": mode}
        path = f"/transforms/{kind}"
        for key, value in body.items():
            finite(key, value, path)
        answer = (yield Request("POST", path, json=body)).json()
        return np.asarray(answer[kind], dtype=float), np.asarray(answer["matrix"], dtype=float)


def _http_args(url: str, token: str | None, timeout: float) -> dict[str, Any]:
    return {"base_url": url, "headers": {"authorization": f"Bearer {token}"} if token else {}, "timeout": timeout}


class Client(ClientPlans[Robot]):
    """A client of one kinserve service. ``token`` is sent as ``Authorization: Bearer`` (KINSERVE_API_TOKEN);
    ``timeout`` is seconds per request. Use it as a context manager, or call :meth:`close`."""

    robot_class = Robot

    def __init__(
        self,
        url: str = DEFAULT_URL,
        token: str | None = None,
        timeout: float = 30.0,
        npy_min_batch: int = NPY_MIN_BATCH,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.npy_min_batch = npy_min_batch
        self.http = httpx.Client(transport=transport, **_http_args(url, token, timeout))

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def _send(self, request: Request) -> httpx.Response:
        return check(request, self.http.request(request.method, request.path, **request.send_args()))

    def robot(self, robot_id: str) -> Robot:
        """A handle on a loaded robot's id or a built-in's name (no request until it is used)."""
        return Robot(self, robot_id)

    health = op(ClientPlans._health)
    catalog = op(ClientPlans._catalog)
    robots = op(ClientPlans._robots)
    load_builtin = op(ClientPlans._load_builtin)
    load_urdf = op(ClientPlans._load_urdf)
    load_xacro = op(ClientPlans._load_xacro)
    load_package = op(ClientPlans._load_package)
    load_dh = op(ClientPlans._load_dh)
    delete = op(ClientPlans._delete)
    transform_twist = op(ClientPlans._transform_twist)
    transform_wrench = op(ClientPlans._transform_wrench)


class AsyncClient(ClientPlans[AsyncRobot]):
    """:class:`Client` on ``httpx.AsyncClient``: the same methods, awaited; ``async with AsyncClient(url) as c``."""

    robot_class = AsyncRobot

    def __init__(
        self,
        url: str = DEFAULT_URL,
        token: str | None = None,
        timeout: float = 30.0,
        npy_min_batch: int = NPY_MIN_BATCH,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.npy_min_batch = npy_min_batch
        self.http = httpx.AsyncClient(transport=transport, **_http_args(url, token, timeout))

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self.http.aclose()

    async def _send(self, request: Request) -> httpx.Response:
        return check(request, await self.http.request(request.method, request.path, **request.send_args()))

    def robot(self, robot_id: str) -> AsyncRobot:
        """A handle on a loaded robot's id or a built-in's name (no request until it is used)."""
        return AsyncRobot(self, robot_id)

    health = aop(ClientPlans._health)
    catalog = aop(ClientPlans._catalog)
    robots = aop(ClientPlans._robots)
    load_builtin = aop(ClientPlans._load_builtin)
    load_urdf = aop(ClientPlans._load_urdf)
    load_xacro = aop(ClientPlans._load_xacro)
    load_package = aop(ClientPlans._load_package)
    load_dh = aop(ClientPlans._load_dh)
    delete = aop(ClientPlans._delete)
    transform_twist = aop(ClientPlans._transform_twist)
    transform_wrench = aop(ClientPlans._transform_wrench)
