"""A robot's compute methods over one WebSocket (``GET /robots/{id}/stream``), for control loops.

    with Client(url) as client, client.robot("ur5").stream() as ur5:
        for q in trajectory:
            J = ur5.jacob0(q)        # one message and its answer on the open stream: no HTTP request per call

The methods are :class:`kinserve.client.Robot`'s (the same plans, the same arguments and return values); each
call sends one message ``{"op": <endpoint>, …the POST body}`` and waits for its answer. Batches travel as JSON
(a stream has no ``.npy`` form). Calls the stream does not serve (``describe``, frame transforms) go over the
client's HTTP connection. An error answer raises the same typed error as the POST route
(:mod:`kinserve.errors`); a refused stream (401, 404, 503) raises it when the stream opens. Needs the
``websockets`` package (a dependency of the service, imported only here).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from .client import BlockingOps, Request, robot_path
from .errors import KinserveError, error_for

if TYPE_CHECKING:
    from .answers import RobotSummary
    from .client import Client

# What the stream answers (its "op"s): the robot's compute endpoints (shared/API.md, "Stream").
STREAM_OPS = frozenset(
    {
        "fk",
        "jacobian",
        "velocity",
        "inverse-velocity",
        "torques",
        "conditioning",
        "ik",
        "inverse-dynamics",
        "mass-matrix",
        "dynamics-terms",
        "forward-dynamics",
        "collisions",
    }
)
ERROR_PREFIX = '{"status":'  # how the service's error messages begin (an answer never does)


class StreamClosed(KinserveError):
    """The service closed the stream: ``status`` is the close code (4408: idle for KINSERVE_STREAM_IDLE_SECONDS)."""


class _Answer:
    """What a plan reads of an answer (``json()``, ``headers``), without building an ``httpx.Response``."""

    headers: dict[str, str] = {"content-type": "application/json"}
    status_code = 200

    def __init__(self, text: str | bytes) -> None:
        self.text = text

    def json(self) -> Any:
        return json.loads(self.text)


class _Connection:
    """The WebSocket of one stream, and the HTTP client for what the stream does not serve."""

    npy_min_batch = 1 << 62  # never .npy: a stream message is JSON

    def __init__(self, client: Client, robot_id: str) -> None:
        self.client = client
        self.robot_id = robot_id
        self.prefix = f"{robot_path(robot_id)}/"
        self.socket: Any = None

    def open(self) -> None:
        if self.socket is not None:
            return
        from websockets.exceptions import InvalidStatus
        from websockets.sync.client import connect

        http = self.client.http
        base = str(http.base_url).rstrip("/")
        url = "ws" + base.removeprefix("http") + self.prefix + "stream"
        token = http.headers.get("authorization")
        timeout = http.timeout.read
        try:
            self.socket = connect(  # entered here, left by close(): the stream outlives this call
                url,
                additional_headers={"authorization": token} if token else None,
                max_size=None,  # answers are bounded by the service (KINSERVE_MAX_ANSWER_BYTES)
                compression=None,
                open_timeout=timeout,
                close_timeout=timeout,
            ).__enter__()
        except InvalidStatus as exc:
            response = exc.response
            try:
                detail = json.loads(response.body or b"{}").get("detail", "")
            except ValueError:
                detail = (response.body or b"").decode(errors="replace")
            raise error_for(response.status_code, detail, "GET", self.prefix + "stream") from None

    def close(self) -> None:
        if self.socket is not None:
            self.socket.close()
            self.socket = None

    def _send(self, request: Request) -> Any:
        """A compute request as one message on the stream; anything else over HTTP."""
        endpoint = request.path.removeprefix(self.prefix)
        if request.method != "POST" or endpoint == request.path or endpoint not in STREAM_OPS or request.json is None:
            return self.client._send(request)
        return _Answer(self.call(endpoint, request.json, raw=True))

    def call(self, endpoint: str, body: dict[str, Any], raw: bool = False) -> Any:
        """Send ``{"op": endpoint, **body}`` and return its answer (decoded JSON, or its text with ``raw``)."""
        from websockets.exceptions import ConnectionClosed

        self.open()
        try:
            self.socket.send(json.dumps({"op": endpoint, **body}))
            text = self.socket.recv(timeout=self.client.http.timeout.read)
        except ConnectionClosed as exc:
            self.socket = None
            code, reason = (exc.rcvd.code, exc.rcvd.reason) if exc.rcvd is not None else (1006, "connection lost")
            raise StreamClosed(code, reason or "the stream was closed", "STREAM", self.prefix + endpoint) from None
        if text.startswith(ERROR_PREFIX if isinstance(text, str) else ERROR_PREFIX.encode()):
            error = json.loads(text)
            raise error_for(error["status"], error.get("detail"), "STREAM", self.prefix + endpoint)
        return text if raw else json.loads(text)


class RobotStream(BlockingOps):
    """:class:`kinserve.client.Robot`'s compute methods over one WebSocket; a context manager (or call
    :meth:`close`). The stream opens on entry, or on the first call."""

    client: Any  # the stream's connection, which sends what the plans yield

    def __init__(self, client: Client, robot_id: str, summary: RobotSummary | None = None) -> None:
        super().__init__(_Connection(client, robot_id), robot_id, summary)

    def __enter__(self) -> RobotStream:
        self.client.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.client.close()

    def call(self, op_name: str, **body: Any) -> Any:
        """One raw message: ``{"op": op_name, **body}`` (the POST route's body, as JSON-ready values) and the
        route's JSON answer as it came (lists, not arrays)."""
        return self.client.call(op_name, body)
