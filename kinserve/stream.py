"""A robot's compute methods over one WebSocket (``GET /robots/{id}/stream``), for control loops.

    with Client(url) as client, client.robot("ur5").stream() as ur5:
        for q in trajectory:
            J = ur5.jacob0(q)        # one message and its answer on the open stream: no HTTP request per call

The methods are :class:`kinserve.client.Robot`'s (the same plans, the same arguments and return values); each
call sends one message ``{"op": <endpoint>, …the POST body}`` and waits for its answer. Batches travel as JSON
(a stream has no ``.npy`` form). Calls the stream does not serve (``describe``, frame transforms) go over the
client's HTTP connection. An error answer raises the same typed error as the POST route
(:mod:`kinserve.errors`); a refused stream (401, 404, 503) raises it when the stream opens. A call runs in the
caller's thread (:class:`_Socket`; websockets' own client where a proxy applies). Needs the ``websockets``
package (a dependency of the service, imported only here).
"""

from __future__ import annotations

import json
import select
import socket
import ssl
import threading
import time
from collections import deque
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


KEEPALIVE = 5.0  # s: how often an idle stream reads what the server sent meanwhile (its pings come every 20 s)


class _Socket:
    """A WebSocket on a blocking socket, driven in the calling thread by websockets' sans-I/O protocol.

    websockets' own synchronous client reads in a thread of its own and hands each message over: a thread switch
    per message (a UR5 ``jacob0`` on loopback: 0.29–0.33 ms a call through it, 0.25–0.31 ms here, p50s of the
    same runs).
    Here a call is one write and the reads of its answer, in the caller's thread. Between calls nothing reads, so a keepalive thread wakes every
    :data:`KEEPALIVE` s and, if no call ran meanwhile, reads what came (the server's pings) and answers it.
    The service's close frame is raised as websockets' ``ConnectionClosed`` (with the frame, as ``rcvd``), a
    refused handshake as its ``InvalidStatus``, as websockets' client raises them."""

    def __init__(self, url: str, headers: dict[str, str] | None, timeout: float | None) -> None:
        from websockets.client import ClientProtocol
        from websockets.http11 import USER_AGENT, Response
        from websockets.protocol import State
        from websockets.uri import parse_uri

        uri = parse_uri(url)
        sock = socket.create_connection((uri.host, uri.port), timeout=timeout)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if uri.secure:
                sock = ssl.create_default_context().wrap_socket(sock, server_hostname=uri.host)
            self.sock = sock
            self.timeout = timeout
            self.protocol = ClientProtocol(uri, max_size=None)  # answers are bounded by the service
            self.events: deque[Any] = deque()
            request = self.protocol.connect()
            request.headers.update(headers or {})
            request.headers.setdefault("User-Agent", USER_AGENT)
            self.protocol.send_request(request)
            self._flush()
            while self.protocol.state is State.CONNECTING and self.protocol.handshake_exc is None and self._read():
                pass
            if self.protocol.handshake_exc is not None:
                raise self.protocol.handshake_exc
            if self.protocol.state is State.CONNECTING:  # (a close frame may come with the answer: then CLOSING)
                raise ConnectionError(f"{url}: the connection ended before the handshake's answer")
        except BaseException:
            sock.close()
            raise
        self.events = deque(e for e in self.events if not isinstance(e, Response))
        self.lock = threading.Lock()  # the socket and the protocol: a call's, or the keepalive's
        self.used = time.monotonic()
        self.stopped = threading.Event()
        threading.Thread(target=self._keepalive, name="kinserve-stream-keepalive", daemon=True).start()

    def send(self, text: str) -> None:
        from websockets.exceptions import InvalidState

        with self.lock:
            self.used = time.monotonic()
            try:
                self.protocol.send_text(text.encode())
                self._flush()
            except (InvalidState, OSError):
                raise self._closed() from None

    def recv(self, timeout: float | None = None) -> str | bytes:
        """The next message (str for a text one), waiting at most ``timeout`` s for each read (TimeoutError)."""
        from websockets.frames import Opcode

        with self.lock:
            if timeout != self.timeout:
                self.sock.settimeout(timeout)
                self.timeout = timeout
            parts: list[bytes] = []
            text = False
            while True:
                while self.events:
                    frame = self.events.popleft()
                    if frame.opcode is Opcode.TEXT or frame.opcode is Opcode.BINARY or frame.opcode is Opcode.CONT:
                        if frame.opcode is not Opcode.CONT:
                            parts, text = [], frame.opcode is Opcode.TEXT
                        parts.append(bytes(frame.data))
                        if frame.fin:
                            self.used = time.monotonic()
                            data = parts[0] if len(parts) == 1 else b"".join(parts)
                            return data.decode() if text else data
                    elif frame.opcode is Opcode.CLOSE:
                        raise self._closed()
                    # a ping was answered as it was read (_read); a pong needs nothing
                try:
                    more = self._read()
                except TimeoutError:
                    raise
                except OSError:
                    raise self._closed() from None
                if not more:
                    raise self._closed()

    def close(self) -> None:
        """The closing handshake (a close frame, the server's, then the end of the connection), then the socket."""
        from websockets.protocol import State

        self.stopped.set()
        with self.lock:
            try:
                if self.protocol.state is State.OPEN:
                    self.protocol.send_close(1000)
                    self._flush()
                while self.protocol.state is not State.CLOSED and self._read():
                    pass
            except OSError:
                pass
            finally:
                self.sock.close()

    def _read(self) -> bool:
        """Read what came and let the protocol parse it; False at the end of the connection."""
        data = self.sock.recv(1 << 16)
        if data:
            self.protocol.receive_data(data)
        else:
            self.protocol.receive_eof()
        self._flush()  # a ping's pong, the answer to a close frame
        self.events.extend(self.protocol.events_received())
        return bool(data)

    def _flush(self) -> None:
        for data in self.protocol.data_to_send():
            if data:
                self.sock.sendall(data)
            else:  # the protocol's end of the stream
                self.sock.shutdown(socket.SHUT_WR)

    def _closed(self) -> Exception:
        """The ``ConnectionClosed`` to raise, with the service's close frame if it sent one (a write can fail
        before the close frame that came first is read: it is looked for, for a second)."""
        from websockets.exceptions import ConnectionClosedError

        self.stopped.set()
        if self.protocol.close_rcvd is None:
            try:
                self.timeout = 1.0
                self.sock.settimeout(self.timeout)
                while self.protocol.close_rcvd is None and self._read():
                    pass
            except OSError:
                pass
        return ConnectionClosedError(self.protocol.close_rcvd, self.protocol.close_sent, self.protocol.close_rcvd_then_sent)

    def _keepalive(self) -> None:
        while not self.stopped.wait(KEEPALIVE):
            if time.monotonic() - self.used < KEEPALIVE or not self.lock.acquire(blocking=False):
                continue  # in use: its calls read
            try:
                if select.select([self.sock], [], [], 0)[0]:
                    self._read()
            except (OSError, ValueError):  # closed meanwhile: the next call says so
                return
            finally:
                self.lock.release()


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

        http = self.client.http
        base = str(http.base_url).rstrip("/")
        url = "ws" + base.removeprefix("http") + self.prefix + "stream"
        token = http.headers.get("authorization")
        headers = {"authorization": token} if token else None
        timeout = http.timeout.read
        try:
            if _proxied(url):  # websockets' client knows proxies
                from websockets.sync.client import connect

                self.socket = connect(  # entered here, left by close(): the stream outlives this call
                    url,
                    additional_headers=headers,
                    max_size=None,  # answers are bounded by the service (KINSERVE_MAX_ANSWER_BYTES)
                    compression=None,
                    open_timeout=timeout,
                    close_timeout=timeout,
                ).__enter__()
            else:
                self.socket = _Socket(url, headers, timeout)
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


def _proxied(url: str) -> bool:
    """Whether the environment names a proxy for ``url`` (websockets' rule; websockets before 15 knew none)."""
    try:
        from websockets.proxy import get_proxy
        from websockets.uri import parse_uri
    except ImportError:
        return False
    return get_proxy(parse_uri(url)) is not None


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
