"""A Python client of the kinserve HTTP service: numpy arrays in and out, typed errors.

    from kinserve import Client
    with Client("http://127.0.0.1:8000") as client:
        ur5 = client.robot("ur5")
        J = ur5.jacob0([0.1, -1.0, 1.0, 0.2, 0.3, 0.0])      # (6, 6), world axes (Corke's jacob0)
        Js = ur5.jacob0(np.random.uniform(-3, 3, (1000, 6)))  # (1000, 6, 6): a batch, sent as .npy

A (dof,) array of joint values asks for one answer, a (B, dof) array for a batch of B (the service's `q` and
`qs`). Batches of at least :data:`NPY_MIN_BATCH` configurations travel as NumPy ``.npy`` both ways when the
method's answer is one array (it is faster from there on: ``bench/client_npy.py``). Units are SI (m, rad, N,
N·m, s); twists are [vx, vy, vz, wx, wy, wz], wrenches [fx, fy, fz, nx, ny, nz].
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

import httpx
import numpy as np

from .errors import error_for

NPY = "application/x-npy"
NPY_MIN_BATCH = 32  # batch size from which .npy is faster end to end (bench/client_npy.py: at 32, 3.0 vs 3.6 ms)
DEFAULT_URL = "http://127.0.0.1:8000"

ArrayLike = Any  # a sequence of numbers, nested sequences, or a numpy array
Frames = str | Sequence[str] | None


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


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array, dtype=np.float64), allow_pickle=False)
    return buffer.getvalue()


def npy_array(response: httpx.Response) -> np.ndarray:
    return np.load(io.BytesIO(response.content), allow_pickle=False)  # type: ignore[no-any-return]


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
    """A body field as JSON-ready Python (arrays to lists)."""
    return value.tolist() if isinstance(value, np.ndarray) else value


PLURAL = {"qdot": "qdots", "twist": "twists", "wrench": "wrenches"}  # the fields with one row per configuration
PLURALS = set(PLURAL.values())  # too big for the query string of an .npy request


def robot_path(robot_id: str) -> str:
    return f"/robots/{quote(robot_id, safe='')}"


class Calls:
    """Builds the requests of one robot's endpoints and reads their answers (no I/O: both clients use it)."""

    def __init__(self, robot_id: str, npy_min_batch: int) -> None:
        self.robot_id = robot_id
        self.npy_min_batch = npy_min_batch

    def path(self, endpoint: str) -> str:
        return f"{robot_path(self.robot_id)}/{endpoint}"

    def compute(self, endpoint: str, q: ArrayLike | Mapping[str, float], fields: dict[str, Any], want_array: bool) -> tuple[Request, bool]:
        """The request for ``endpoint`` at ``q`` ((dof,), (B, dof) or {joint: value}), and whether it is a batch.

        Per-configuration fields (a (B, k) array for ``qdot``, ``twist`` or ``wrench``) go as their plural
        (``qdots``…). A batch of at least ``npy_min_batch`` configurations whose other fields are all plain goes
        as an ``.npy`` body with the fields in the query string, and asks for an ``.npy`` answer when
        ``want_array`` (the method returns the endpoint's main array only)."""
        body = {k: plain(v) for k, v in fields.items() if v is not None}
        if isinstance(q, Mapping):
            return Request("POST", self.path(endpoint), json={"q": dict(q), **body}), False
        Q = np.asarray(q, dtype=float)
        if Q.ndim not in (1, 2):
            raise ValueError(f"q has shape {Q.shape}; expected (dof,) for one configuration or (B, dof) for a batch")
        batched = Q.ndim == 2
        if batched and Q.shape[0] >= self.npy_min_batch and not PLURALS & body.keys():
            headers = {"content-type": NPY, **({"accept": NPY} if want_array else {})}
            params = {k: query_value(v) for k, v in body.items()}
            return Request("POST", self.path(endpoint), content=npy_bytes(Q), params=params, headers=headers), True
        key = "qs" if batched else "q"
        return Request("POST", self.path(endpoint), json={key: Q.tolist(), **body}), batched


def per_configuration(name: str, value: ArrayLike | None, width: int | None = None) -> dict[str, Any]:
    """``{name: v}`` for one vector applied to every configuration, ``{plural: V}`` for a (B, k) array."""
    if value is None:
        return {}
    array = np.asarray(value, dtype=float)
    if width is not None and array.shape[-1:] != (width,):
        raise ValueError(f"{name} has shape {array.shape}; expected ({width},) or (B, {width})")
    return {PLURAL[name] if array.ndim == 2 else name: array.tolist()}


def frames_field(frames: Frames) -> tuple[Any, bool]:
    """The `frames` field, and whether the caller asked for one frame (an array) rather than several (a dict)."""
    if frames is None:
        return None, True
    if isinstance(frames, str):
        return ("all", False) if frames == "all" else ([frames], True)
    return list(frames), False


def poses_from(answer: Any, batched: bool, names: list[str] | None, one: bool) -> np.ndarray | dict[str, np.ndarray]:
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


class Robot:
    """A robot of the service: a loaded id or a built-in name. Methods take q as (dof,) or (B, dof) arrays."""

    def __init__(self, client: Client, robot_id: str, summary: dict[str, Any] | None = None) -> None:
        self.client = client
        self.id = robot_id
        self._summary = summary
        self._calls = Calls(robot_id, client.npy_min_batch)

    def __repr__(self) -> str:
        return f"Robot({self.id!r})"

    # ------------------------------------------------------------------ description
    @property
    def summary(self) -> dict[str, Any]:
        """The robot's summary (GET /robots/{id}): joints, frames, tip_frame, … (fetched once)."""
        if self._summary is None:
            self._summary = self.client._send(Request("GET", robot_path(self.id))).json()
        return self._summary

    @property
    def dof(self) -> int:
        return int(self.summary["dof"])

    @property
    def joint_names(self) -> list[str]:
        return [j["name"] for j in self.summary["joints"]]

    @property
    def frames(self) -> list[str]:
        return list(self.summary["frames"])

    @property
    def tip_frame(self) -> str:
        return str(self.summary["tip_frame"])

    # ------------------------------------------------------------------ any endpoint
    def compute(self, endpoint: str, q: ArrayLike | Mapping[str, float], **fields: Any) -> dict[str, Any]:
        """POST /robots/{id}/{endpoint} with ``q`` and ``fields``: the whole JSON answer, numbers as numpy arrays."""
        request, _ = self._calls.compute(endpoint, q, fields, want_array=False)
        return to_numpy(self.client._send(request).json())  # type: ignore[no-any-return]

    def _array(self, endpoint: str, q: ArrayLike | Mapping[str, float], fields: dict[str, Any], key: str) -> np.ndarray:
        request, _ = self._calls.compute(endpoint, q, fields, want_array=True)
        response = self.client._send(request)
        if response.headers.get("content-type", "").startswith(NPY):
            return npy_array(response)
        return np.asarray(response.json()[key], dtype=float)

    # ------------------------------------------------------------------ kinematics (toolbox names)
    def fkine(self, q: ArrayLike | Mapping[str, float], frames: Frames = None) -> np.ndarray | dict[str, np.ndarray]:
        """World poses ᵂT_F as 4×4 matrices (m): of the tip frame (``frames=None``) or one named frame, a (4, 4)
        array, (B, 4, 4) for a batch; with a list of names or ``"all"``, a dict {name: array}. Toolbox: ``fkine``."""
        field, one = frames_field(frames)
        request, batched = self._calls.compute("fk", q, {"frames": field}, want_array=True)
        response = self.client._send(request)
        if response.headers.get("content-type", "").startswith(NPY):
            names = self.frames if field == "all" else field
            return poses_from(npy_array(response), batched, names, one)
        return poses_from(response.json(), batched, None, one)

    def jacobian(
        self,
        q: ArrayLike | Mapping[str, float],
        frame: str | None = None,
        reference: str = "world",
        point: ArrayLike | None = None,
        expressed_in: str | None = None,
        kind: str = "geometric",
        orientation: str | None = None,
    ) -> np.ndarray:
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
        return self._array("jacobian", q, fields, "jacobian")

    def jacob0(self, q: ArrayLike | Mapping[str, float], frame: str | None = None, point: ArrayLike | None = None) -> np.ndarray:
        """The Jacobian in world axes at the frame's origin (Corke's ``jacob0``, Craig's ⁰J)."""
        return self.jacobian(q, frame, "world", point)

    def jacobe(self, q: ArrayLike | Mapping[str, float], frame: str | None = None, point: ArrayLike | None = None) -> np.ndarray:
        """The Jacobian in the frame's own axes (Corke's ``jacobe``, Craig's ᴺJ)."""
        return self.jacobian(q, frame, "local", point)

    def jacob0_dot(
        self, q: ArrayLike, qd: ArrayLike, frame: str | None = None, reference: str = "world", point: ArrayLike | None = None
    ) -> np.ndarray:
        """dJ/dt at (q, q̇), 6×dof ((B, 6, dof) for a batch), in ``reference`` (Corke's ``jacob0_dot``)."""
        fields = {"frame": frame, "reference": reference, "point": point, "include_pose": False, **per_configuration("qdot", qd)}
        return np.asarray(self.compute("jacobian", q, **fields)["jacobian_dot"], dtype=float)

    def velocity(
        self,
        q: ArrayLike | Mapping[str, float],
        qdot: ArrayLike,
        frame: str | None = None,
        reference: str = "world",
        point: ArrayLike | None = None,
    ) -> np.ndarray:
        """The twist J·q̇ = [v (m/s); ω (rad/s)], (6,) or (B, 6); ``qdot`` (dof,) for every configuration or (B, dof)."""
        fields = {"frame": frame, "reference": reference, "point": point, **per_configuration("qdot", qdot)}
        return self._array("velocity", q, fields, "twist")

    def inverse_velocity(
        self,
        q: ArrayLike | Mapping[str, float],
        twist: ArrayLike,
        frame: str | None = None,
        reference: str = "world",
        method: str = "pinv",
        damping: float | None = None,
        axes: Sequence[bool] | None = None,
        qdot_null: ArrayLike | None = None,
        point: ArrayLike | None = None,
    ) -> np.ndarray:
        """Joint rates q̇ (rad/s, m/s) for a ``twist`` [v; ω] ((6,) or (B, 6)): J⁺·V (``pinv``) or damped least
        squares (``dls``, λ = ``damping``), only the selected ``axes``, plus null-space motion ``qdot_null``."""
        fields = {
            "frame": frame,
            "reference": reference,
            "method": method,
            "damping": damping,
            "axes": None if axes is None else [bool(a) for a in axes],
            "qdot_null": qdot_null,
            "point": point,
            **per_configuration("twist", twist, 6),
        }
        return self._array("inverse-velocity", q, fields, "qdot")

    def torques(
        self,
        q: ArrayLike | Mapping[str, float],
        wrench: ArrayLike,
        frame: str | None = None,
        reference: str = "world",
        point: ArrayLike | None = None,
        gravity: bool = False,
    ) -> np.ndarray:
        """τ = Jᵀ·F (N·m, N) holding the ``wrench`` F = [f; n] the tool applies to its environment (+ g(q) with
        ``gravity``), (dof,) or (B, dof). Toolbox: ``pay`` has the opposite sign; ``gravload`` is g(q)."""
        fields = {"frame": frame, "reference": reference, "point": point, "gravity": gravity, **per_configuration("wrench", wrench, 6)}
        return self._array("torques", q, fields, "tau")

    def conditioning(
        self, q: ArrayLike | Mapping[str, float], frame: str | None = None, reference: str = "world", rows: str | Sequence[str] = "all", **fields: Any
    ) -> dict[str, Any]:
        """Singular values, rank, condition number, manipulability, determinant, ellipsoid and ∂w/∂q of the
        selected ``rows`` (all | translation | rotation | row names) of the Jacobian, as numpy arrays."""
        return self.compute("conditioning", q, frame=frame, reference=reference, rows=rows if isinstance(rows, str) else list(rows), **fields)

    def manipulability(
        self, q: ArrayLike | Mapping[str, float], frame: str | None = None, rows: str | Sequence[str] = "all", reference: str = "world"
    ) -> float | np.ndarray:
        """Yoshikawa's w = √det(J·Jᵀ) of the selected ``rows`` (Corke's ``manipulability``; its ``axes="trans"``
        is ``rows="translation"``): a number, or (B,) for a batch."""
        w = self.conditioning(q, frame, reference, rows, gradient=False)["manipulability"]
        return w if isinstance(w, np.ndarray) else float(w)

    # ------------------------------------------------------------------ frame transforms at q
    def transform_twist(
        self, q: ArrayLike | Mapping[str, float], twist: ArrayLike, from_frame: str, to_frame: str, mode: str = "rigid"
    ) -> tuple[np.ndarray, np.ndarray]:
        """A twist given in ``from_frame`` B moved to ``to_frame`` A at q: (ᴬV, the 6×6 matrix), batched with q."""
        answer = self.compute("transforms/twist", q, twist=plain(np.asarray(twist, dtype=float)), from_frame=from_frame, to_frame=to_frame, mode=mode)
        return answer["twist"], answer["matrix"]

    def transform_wrench(
        self, q: ArrayLike | Mapping[str, float], wrench: ArrayLike, from_frame: str, to_frame: str, mode: str = "rigid"
    ) -> tuple[np.ndarray, np.ndarray]:
        """A wrench given in ``from_frame`` B moved to ``to_frame`` A at q: (ᴬF, the 6×6 matrix), batched with q."""
        answer = self.compute("transforms/wrench", q, wrench=plain(np.asarray(wrench, dtype=float)), from_frame=from_frame, to_frame=to_frame, mode=mode)
        return answer["wrench"], answer["matrix"]

    def delete(self) -> None:
        """Forget this loaded robot (DELETE /robots/{id})."""
        self.client.delete(self.id)


def pose_field(pose: Any) -> Any:
    """A pose input: a 4×4 array as {"matrix"}, or a dict as it is (translation + rotation | quaternion | rpy)."""
    return pose if isinstance(pose, Mapping) else {"matrix": np.asarray(pose, dtype=float).tolist()}


class Client:
    """A client of one kinserve service. ``token`` is sent as ``Authorization: Bearer`` (KINSERVE_API_TOKEN);
    ``timeout`` is seconds per request. Use it as a context manager, or call :meth:`close`."""

    def __init__(
        self,
        url: str = DEFAULT_URL,
        token: str | None = None,
        timeout: float = 30.0,
        npy_min_batch: int = NPY_MIN_BATCH,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        headers = {"authorization": f"Bearer {token}"} if token else {}
        self.npy_min_batch = npy_min_batch
        self.http = httpx.Client(base_url=url, headers=headers, timeout=timeout, transport=transport)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def _send(self, request: Request) -> httpx.Response:
        return check(request, self.http.request(request.method, request.path, **request.send_args()))

    # ------------------------------------------------------------------ service and robots
    def health(self) -> dict[str, Any]:
        return self._send(Request("GET", "/health")).json()  # type: ignore[no-any-return]

    def catalog(self) -> list[dict[str, Any]]:
        """The built-in robots: name, source (dh | urdf), dof, description, tip_frame."""
        return self._send(Request("GET", "/robots/catalog")).json()  # type: ignore[no-any-return]

    def robots(self) -> list[dict[str, Any]]:
        """The summaries of the loaded robots."""
        return self._send(Request("GET", "/robots")).json()  # type: ignore[no-any-return]

    def robot(self, robot_id: str) -> Robot:
        """A handle on a loaded robot's id or a built-in's name (no request until it is used)."""
        return Robot(self, robot_id)

    def load_builtin(self, name: str) -> Robot:
        return self._loaded(Request("POST", "/robots", json={"builtin": name}))

    def load_urdf(self, urdf: str | os.PathLike[str], name: str | None = None, tip_frame: str | None = None) -> Robot:
        """Load a URDF: a document (text starting with ``<``) or a path to a file, which is uploaded as it is
        (the service reads its encoding)."""
        if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
            fields = {"urdf": urdf, "name": name, "tip_frame": tip_frame}
            return self._loaded(Request("POST", "/robots", json={k: v for k, v in fields.items() if v is not None}))
        path = Path(urdf)
        form = {k: v for k, v in {"name": name, "tip_frame": tip_frame}.items() if v is not None}
        files = {"file": (path.name, path.read_bytes(), "application/xml")}
        return self._loaded(Request("POST", "/robots/upload", files=files, data=form))

    def load_dh(self, table: Mapping[str, Any] | str | os.PathLike[str]) -> Robot:
        """Load a DH table: a dict ({"name", "convention", "links", "base"?, "tool"?}) or a path to its JSON file."""
        data = dict(table) if isinstance(table, Mapping) else json.loads(Path(table).read_text())
        return self._loaded(Request("POST", "/robots", json={"dh": data}))

    def delete(self, robot: str | Robot) -> None:
        """Forget a loaded robot."""
        robot_id = robot.id if isinstance(robot, Robot) else robot
        self._send(Request("DELETE", robot_path(robot_id)))

    def _loaded(self, request: Request) -> Robot:
        summary = self._send(request).json()
        return Robot(self, summary["id"], summary)

    # ------------------------------------------------------------------ transforms without a robot
    def transform_twist(self, pose: Any, twist: ArrayLike, mode: str = "rigid") -> tuple[np.ndarray, np.ndarray]:
        """ᴬV for a twist ᴮV and a pose ᴬT_B (a 4×4 array or a pose dict): (ᴬV, the 6×6 matrix)."""
        body = {"pose": pose_field(pose), "twist": plain(np.asarray(twist, dtype=float)), "mode": mode}
        answer = to_numpy(self._send(Request("POST", "/transforms/twist", json=body)).json())
        return answer["twist"], answer["matrix"]

    def transform_wrench(self, pose: Any, wrench: ArrayLike, mode: str = "rigid") -> tuple[np.ndarray, np.ndarray]:
        """ᴬF for a wrench ᴮF and a pose ᴬT_B (a 4×4 array or a pose dict): (ᴬF, the 6×6 matrix)."""
        body = {"pose": pose_field(pose), "wrench": plain(np.asarray(wrench, dtype=float)), "mode": mode}
        answer = to_numpy(self._send(Request("POST", "/transforms/wrench", json=body)).json())
        return answer["wrench"], answer["matrix"]
