"""Compute request bodies, read at the door: JSON, or the configurations as a NumPy ``.npy`` body.

One seam. :func:`compute_call` makes the FastAPI dependency of a compute
route: it reads the body itself, refuses oversized lists (batch, frames)
before any validation runs over them, validates the route's request model
(the same model, and the same error format, for both forms; a big JSON body
in a worker process, :mod:`app.api.requests.parsing`), and yields a
:class:`Call` whose :class:`Configurations` hold the joint values as one
(B, dof) array. The routes document their body with
:func:`app.api.requests.schemas.compute_request_docs`.

An ``.npy`` body (``Content-Type: application/x-npy``) is a (dof,) array for
`q` or (B, dof) for `qs`; every other field goes in the query string, a value
starting with ``[`` or ``{`` decoded as JSON (``point``, ``wrench``, ``rows``
lists) and anything else passed as the string it is, which the field's type
converts (``include_pose=false``, ``damping=0.05``) or keeps (``frame=tool0``).
Its header is read, and its shape checked against the batch limit, before
any array is allocated.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Generic, Protocol, TypeVar

import numpy as np
import orjson
from fastapi import Path, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ValidationError

from ...config import Settings
from ...errors import InvalidInput, TooLarge
from ...kinematics.robot import Robot
from ..answers.responses import NPY, prefers_npy
from ..scheduling.offload import read_body
from .deps import check_token, lookup_robot
from .examples import ROBOT_ID, ROBOT_ID_DOC
from .fields import unknown_fields
from .schemas import NPY_BODY

M = TypeVar("M", bound=BaseModel)
NPY_MAGIC = b"\x93NUMPY"
# One entry per configuration (or IK target): bounded by KINSERVE_MAX_BATCH.
BATCH_FIELDS = ("qs", "qdots", "qddots", "taus", "twists", "wrenches", "targets")


class Door(Protocol):
    """What :func:`app.api.routes.compute.run` needs of a request read at the door."""

    @property
    def settings(self) -> Settings: ...
    @property
    def batched(self) -> bool: ...
    @property
    def npy(self) -> bool: ...
    @property
    def path(self) -> str: ...
    @property
    def size(self) -> int: ...  # configurations (or targets) computed
    def describe(self) -> str: ...


@dataclass(frozen=True)
class Configurations:
    """The joint values of a request: Q (B, dof), one row per configuration; ``batched`` when given as `qs`."""

    Q: np.ndarray
    batched: bool


@dataclass(frozen=True)
class Joints:
    """What reading joint values needs of a robot: its name and joints (a :class:`Robot` has them too)."""

    name: str
    dof: int
    joint_names: list[str]
    joint_set: frozenset[str]

    @classmethod
    def of(cls, robot: Robot) -> Joints:
        return cls(robot.name, robot.dof, robot.joint_names, robot.joint_set)


@dataclass(frozen=True)
class Call(Generic[M]):
    """One compute request after the door: the robot, the validated body, the configurations, the answer format."""

    robot: Robot
    settings: Settings
    body: M
    configs: Configurations
    npy: bool  # the client asked for a NumPy array (Accept: application/x-npy) instead of JSON
    path: str

    @property
    def Q(self) -> np.ndarray:
        return self.configs.Q

    @property
    def batched(self) -> bool:
        return self.configs.batched

    @property
    def size(self) -> int:
        return int(self.configs.Q.shape[0])

    def describe(self) -> str:
        return f"{self.size} configuration{'s' if self.size != 1 else ''} of robot {self.robot.name!r}"


def compute_call(model: type[M]) -> Callable[..., Awaitable[Call[M]]]:
    """The dependency that reads a compute request whose body is ``model`` (JSON) or an ``.npy`` array."""

    async def dependency(request: Request, robot_id: Annotated[str, Path(description=ROBOT_ID_DOC, openapi_examples=ROBOT_ID)]) -> Call[M]:
        settings, robot = await compute_robot(request, robot_id)
        raw = await request.body()
        if is_npy_body(request):  # a copy and a finiteness check at memory speed: inline whatever its size
            array = read_npy(raw, settings.max_batch)
            fields = query_fields(request.query_params)
            door(fields, settings)  # the query's lists (frames, qdots…) have the limits of a JSON body's
            body = validate(model, fields, "query", {NPY_BODY: True})
            configs = from_array(robot, array)
        else:
            parsed = None
            if len(raw) > settings.inline_body_bytes:  # in a parse worker process, when its pool is ready
                parsed = await request.app.state.parse_processes.parse(raw, model, settings, robot)
            if parsed is None:

                def read() -> tuple[M, Configurations]:
                    body = read_json(raw, model, settings)
                    return body, from_json(robot, getattr(body, "q", None), getattr(body, "qs", None))

                parsed = await read_body(request, len(raw), read)
            body, configs = parsed
        return Call(robot, settings, body, configs, accepts_npy(request), request.scope["path"])

    return dependency


async def compute_robot(request: Request, robot_id: str) -> tuple[Settings, Robot]:
    """The settings and the robot of a compute request, after the token check (when compute is protected)."""
    settings: Settings = request.app.state.settings
    if settings.protect_compute:
        check_token(request, settings)
    return settings, await lookup_robot(request, robot_id)


def header(request: Request, name: bytes) -> str:
    """The request's first header ``name`` (lower case), read from the scope (Starlette's ``Headers`` decodes
    every header for each lookup), or ""."""
    for key, value in request.scope["headers"]:
        if key == name:
            return value.decode("latin-1")
    return ""


def is_npy_body(request: Request) -> bool:
    return header(request, b"content-type").split(";")[0].strip().lower() == NPY


def accepts_npy(request: Request) -> bool:
    return prefers_npy(header(request, b"accept"))


def read_json(raw: bytes, model: type[M], settings: Settings, at_door: Callable[[dict[str, Any]], None] | None = None) -> M:
    """A JSON body: parsed, its lists checked against their limits (413) and by ``at_door`` (a route's cost check
    from the raw counts), then validated strictly as ``model`` (422; JSON has types: "false" and 0 are not booleans)."""
    return read_data(parse_json(raw), model, settings, at_door)


def read_data(data: Any, model: type[M], settings: Settings, at_door: Callable[[dict[str, Any]], None] | None = None) -> M:
    """:func:`read_json` of a body already parsed (a stream message's fields)."""
    if isinstance(data, dict):
        door(data, settings)
        if at_door is not None:
            at_door(data)
    return validate(model, data, "body", strict=True)


# ----------------------------------------------------------------------------- JSON
def parse_json(raw: bytes | str) -> Any:
    """orjson's parse (6× the standard library's on a big `qs`; it refuses NaN and Infinity, as the contract does)."""
    try:
        return orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise RequestValidationError(
            [{"type": "json_invalid", "loc": ("body", exc.pos), "msg": f"JSON decode error: {exc.msg}", "input": {}}]
        ) from None


def door(data: dict[str, Any], settings: Settings) -> None:
    """413 for lists over their limits, before validation iterates over them."""
    for name in BATCH_FIELDS:
        value = data.get(name)
        if isinstance(value, list) and len(value) > settings.max_batch:
            raise TooLarge(f"{name} has {len(value)} entries; the limit (KINSERVE_MAX_BATCH) is {settings.max_batch}")
    seed = data.get("seed")  # IK: a list of configurations is a batch (one number per joint is not)
    if isinstance(seed, list) and len(seed) > settings.max_batch and seed and isinstance(seed[0], list | dict):
        raise TooLarge(f"seed has {len(seed)} configurations; the limit (KINSERVE_MAX_BATCH) is {settings.max_batch}")
    frames = data.get("frames")
    if isinstance(frames, list) and len(frames) > settings.max_frames:
        raise TooLarge(f"frames names {len(frames)} frames; the limit (KINSERVE_MAX_FRAMES) is {settings.max_frames}")


def validate(model: type[M], data: Any, where: str, context: dict[str, Any] | None = None, strict: bool = False) -> M:
    """``model`` from ``data``, or the 422 FastAPI gives for a body that does not fit (locations under ``where``).

    JSON bodies validate strictly; query-string fields (an ``.npy`` request) are text, converted by their types.
    """
    unknown = unknown_fields(model, data)
    if unknown:  # before pydantic, which would report every one of them (seconds for a body of made-up keys)
        raise RequestValidationError([{**e, "loc": (where, *e["loc"])} for e in unknown])
    try:
        return model.model_validate(data, context=context, strict=strict)
    except ValidationError as exc:
        errors = [{**e, "loc": (where, *e["loc"])} for e in exc.errors(include_url=False)]
        raise RequestValidationError(errors) from None


def from_json(robot: Robot | Joints, q: Any, qs: Sequence[Any] | None) -> Configurations:
    """(B, dof) joint values from `q` or `qs` (lists in joint order, or {name: value} objects)."""
    if q is not None:
        return Configurations(joint_values(robot, q, "q")[None, :], False)
    assert qs is not None
    if len(qs) == 0:
        raise InvalidInput("qs is empty; give at least one configuration")
    try:  # the common case, lists of the right length, in one pass
        Q = np.asarray(qs, dtype=float)
    except (TypeError, ValueError):  # ragged, or {name: value} objects
        Q = None
    if Q is None or Q.shape != (len(qs), robot.dof):
        Q = np.stack([joint_values(robot, v, f"qs[{i}]") for i, v in enumerate(qs)])
    return Configurations(Q, True)


def joint_values(robot: Robot | Joints, value: Sequence[float] | Mapping[str, float], field: str) -> np.ndarray:
    """One configuration as a (dof,) array, from a list in joint order or a {name: value} object."""
    if isinstance(value, Mapping):
        missing = [n for n in robot.joint_names if n not in value]
        extra = [n for n in value if n not in robot.joint_set]
        if missing or extra:
            parts = [f"missing {', '.join(missing)}"] if missing else []
            parts += [f"unknown {_some(extra)}"] if extra else []
            raise InvalidInput(
                f"{field} names joints of robot {robot.name!r}: {'; '.join(parts)}; its joints are {', '.join(robot.joint_names)}"
            )
        return np.array([value[n] for n in robot.joint_names], dtype=float)
    if len(value) != robot.dof:
        raise InvalidInput(count_message(robot, field, len(value)))
    return np.asarray(value, dtype=float)


def _some(names: list[str], shown: int = 10, chars: int = 64) -> str:
    """Names for a message, bounded: the first ``shown`` (each cut at ``chars``) and how many more."""
    listed = ", ".join(repr(n if len(n) <= chars else n[:chars] + "…") for n in names[:shown])
    return listed + (f" and {len(names) - shown} more" if len(names) > shown else "")


def count_message(robot: Robot | Joints, field: str, n: int) -> str:
    return f"{field} has {n} values; robot {robot.name!r} has {robot.dof} joints: {', '.join(robot.joint_names)}"


# ----------------------------------------------------------------------------- .npy
# What numpy.save writes for a float64 C-order (dof,) or (B, dof) array (format 1.0): parsed here in 1 µs,
# where numpy's header reader (ast.literal_eval) takes 25 µs. Anything else goes to numpy's reader.
F8_HEADER = re.compile(rb"\{'descr': '<f8', 'fortran_order': False, 'shape': \((\d{1,18})(?:, (\d{1,18}))?,?\), \} *\n")


def parse_npy_header(raw: bytes) -> tuple[tuple[int, ...], bool, np.dtype[Any], int]:
    """(shape, Fortran order, dtype, data offset) of an ``.npy`` body that starts with the magic string."""
    if raw[6:8] == b"\x01\x00":
        end = 10 + int.from_bytes(raw[8:10], "little")
        match = F8_HEADER.fullmatch(raw, 10, end)
        if match is not None:
            shape = tuple(int(d) for d in match.groups() if d is not None)
            return shape, False, np.dtype(np.float64), end
    stream = io.BytesIO(raw)
    try:
        version = np.lib.format.read_magic(stream)
        read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = read_header(stream, max_header_size=10_000)
    except Exception as exc:  # noqa: BLE001  numpy's reader parses client bytes: any failure (tokenize too) is theirs
        raise InvalidInput(f"the application/x-npy body is not a .npy array ({str(exc)[:200]}); send the output of numpy.save") from None
    if not all(type(d) is int for d in shape):  # bool is an int to numpy's reader: (True, 6) passes it
        raise InvalidInput(f"the .npy body has shape {str(shape)[:200]}; its dimensions must be integers")
    return shape, fortran, dtype, stream.tell()


def read_npy(raw: bytes, max_batch: int) -> np.ndarray:
    """The array of an ``.npy`` body, its header checked (dtype, shape, batch limit, length) before allocation."""
    if not raw.startswith(NPY_MAGIC):
        raise InvalidInput("the application/x-npy body is not a .npy file (no \\x93NUMPY header); send the output of numpy.save")
    shape, fortran, dtype, offset = parse_npy_header(raw)
    if dtype.hasobject or dtype.kind not in "fiu":
        raise InvalidInput(f"the .npy body holds {dtype}; expected real numbers (float64)")
    if len(shape) not in (1, 2) or any(d < 0 for d in shape):
        raise InvalidInput(f"the .npy body has shape {shape}; expected (dof,) for q or (B, dof) for qs")
    if len(shape) == 2 and shape[0] > max_batch:
        raise TooLarge(f"qs (the .npy body) has {shape[0]} configurations; the limit (KINSERVE_MAX_BATCH) is {max_batch}")
    count = math.prod(shape)
    data_bytes = len(raw) - offset
    if data_bytes != count * dtype.itemsize:
        raise InvalidInput(
            f"the application/x-npy body is not a .npy array (its header declares shape {shape} of {dtype}, "
            f"{count * dtype.itemsize} bytes, and {data_bytes} follow); send the output of numpy.save"
        )
    array = np.frombuffer(raw, dtype=dtype, count=count, offset=offset)
    return array.reshape(shape, order="F" if fortran else "C").astype(float)


def query_fields(query: Mapping[str, str]) -> dict[str, Any]:
    """The JSON body an ``.npy`` request's query string stands for (its configurations are the body)."""
    fields: dict[str, Any] = {}
    for name, value in query.items():
        if name in ("q", "qs"):
            raise InvalidInput(f"with an application/x-npy body the body is the configurations; drop {name} from the query")
        if value[:1] in ("[", "{"):
            try:
                fields[name] = orjson.loads(value)
            except orjson.JSONDecodeError as exc:
                raise InvalidInput(f"query parameter {name} is not valid JSON ({exc}): {value[:200]!r}") from None
        else:
            fields[name] = value
    return fields


def from_array(robot: Robot, array: np.ndarray) -> Configurations:
    """Configurations from an ``.npy`` array: (dof,) is `q`, (B, dof) is `qs`; every value finite."""
    batched = array.ndim == 2
    field = "qs (the .npy body)" if batched else "q (the .npy body)"
    Q = array if batched else array[None, :]
    if batched and Q.shape[0] == 0:
        raise InvalidInput("qs (the .npy body) is empty; give at least one configuration")
    if Q.shape[1] != robot.dof:
        raise InvalidInput(count_message(robot, f"{field} row" if batched else field, Q.shape[1]))
    bad = np.argwhere(~np.isfinite(Q))
    if bad.size:
        where = tuple(int(i) for i in bad[0]) if batched else (int(bad[0][1]),)
        raise InvalidInput(f"{field} holds a non-finite value at {where}")
    return Configurations(Q, batched)
