"""Bounded connections: a guard around uvicorn's httptools protocol.

uvicorn's httptools protocol (the fast one) has no limit on the size of a
request head and no deadline for it: four clients streaming one endless
header line kept the parser busy copying it (``/health`` took seconds) and
every such line grew the process by its length; idle half-sent requests held
a descriptor each until the process ran out. :class:`GuardedHttpToolsProtocol`
adds, per connection:

* a head size limit: the request line and headers together may be at most
  ``max_header_bytes``; beyond it the client gets 431 and the connection is
  closed (the parser never sees more than the limit);
* a head deadline: a request head must be complete within ``header_timeout``
  of the connection opening or of its first byte, else the connection is
  closed;
* a body deadline: a request body must be complete within ``body_timeout``
  of its head, else 408 and close;
* a connection cap, per process: when ``max_connections`` connections are
  open, a new one closes the connection that has waited longest on its
  client (idle keep-alive, or a head or body still arriving); only if every
  connection has a request being computed is the new one refused with 503.
  So a crowd of slow or idle connections cannot lock out a new client;
* a send deadline, as a minimum drain rate: while an answer waits in the
  connection's write buffer (the transport has paused writing, above its
  high-water mark), the bytes it drains are measured over windows of
  ``send_grace`` s; a window that drained less than ``min_send_rate`` bytes/s
  aborts the connection, which frees the buffered answer (``close()`` would
  wait for a client that never reads). A client that asks for a big answer
  and never reads it holds its memory for one window (plus a sweep tick), or
  two if it read fast enough during the first.

New connections and liveness probes do not wait for the event loop's next
turn; under load a turn is every callback ready meanwhile, tens of
milliseconds of other clients' requests. An accepted connection is set up in
the turn that accepted it (:func:`app.eager.serving_loop`), its first data is
read when it is made (a client sends its request with the connection, so it
is there by then), and a request read whole (head and body) by a
``data_received`` runs the app at once, up to its first wait
(:func:`app.eager.start_eagerly`), if it is ``/health`` or no other request is
in flight. So a fresh ``GET /health`` is answered in the second turn after its
connection arrives instead of the fifth (its p50 under ``bench/load.py
--attack`` ~110 → ~45–60 ms, p99 ~290–330 → ~170–220 ms, in alternating runs),
and a single request on an idle server ~30 µs sooner. Other requests under
load start as tasks, as in uvicorn: were they all to start at once, each turn
would hold every client's request instead of about half of them, and whatever
waits a turn (a worker thread's result) would wait twice as long.

Idle keep-alive connections are closed by uvicorn itself
(``timeout_keep_alive``). Deadlines are checked by one sweep per server every
``tick`` seconds, so a request costs no timer of its own.

A connection upgraded to a WebSocket (``GET /robots/{id}/stream``) leaves the
guard: it is handed to :class:`GuardedWebSocketProtocol`, no head or body
deadline applies to it any more and it is never evicted (the stream has its
own cap, ``KINSERVE_MAX_STREAMS``, at most half the connection cap, and its own
idle timeout). That protocol is uvicorn's, except that a stream whose client
stops reading is aborted rather than closed: a close frame, or a keepalive
ping left unanswered, would otherwise wait behind a write buffer that never
drains, holding the connection and its buffered answers; and that it offers
the app a direct path for messages (the scope's :data:`DIRECT` extension): a
handler the app attaches is called with each whole message as it is read, in
the protocol's own callback, while no earlier message waits for the app and
the connection can write. The handler answers there (``send``: the frame
written at once) or declines, and the message then goes the ASGI way (queued
for ``receive``, reading paused until the app takes it). A message answered so
costs no ASGI receive and send, no task switch and no pause and resumption of
reading (two ``epoll_ctl`` calls).
"""

from __future__ import annotations

import asyncio
import contextvars
import logging
import resource
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from uvicorn._types import ASGI3Application
from uvicorn.config import Config
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol, RequestResponseCycle
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol
from uvicorn.server import ServerState
from websockets.exceptions import InvalidState
from websockets.http11 import Request

from .config import Settings, get_settings
from .eager import start_eagerly

PROTOCOL_PATH = "app.server:GuardedHttpToolsProtocol"  # by path, so worker processes import it too
WS_PROTOCOL_PATH = "app.server:GuardedWebSocketProtocol"
MESSAGE_SLACK = 64 << 10  # bytes past the stream message limit a message may have and still be read (to answer 413)
# The scope extension of a stream served by GuardedWebSocketProtocol: {"attach": f(handler | None), "send": f(body, binary)}
DIRECT = "kinserve.direct"
DirectHandler = Callable[[str | bytes], bool]  # a whole message (str: text, bytes: binary) -> whether it was taken

logger = logging.getLogger("kinserve.server")

COUNTED = (
    "431",
    "head_timeout",
    "body_timeout",
    "send_timeout",
    "evicted",
    "503",
)  # what the guard did, logged every REPORT_EVERY s
REPORT_EVERY = 10.0
WRITE_BUFFER_HIGH = 2 << 20  # bytes a connection buffers before writing pauses (asyncio: 64 KiB)
_IDLE, _HEAD, _BODY, _APP = range(4)  # what a connection is waiting for: nothing yet, its head, its body, the app


def raise_nofile_limit() -> int:
    """Raise this process's soft RLIMIT_NOFILE to its hard limit; return the soft limit now in force."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or soft < hard:
        target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            pass
    return soft


def connection_cap(max_connections: int, nofile_soft: int) -> int:
    """The cap in force: the setting, but at most half the descriptor limit (files, pipes and new clients need the rest)."""
    return max(1, min(max_connections, nofile_soft // 2))


@dataclass(frozen=True)
class ConnectionLimits:
    """The per-connection bounds, from settings."""

    max_header_bytes: int
    header_timeout: float
    body_timeout: float
    max_connections: int
    min_send_rate: float = 65_536.0  # bytes/s
    send_grace: float = 10.0  # s

    @classmethod
    def from_settings(cls, settings: Settings) -> ConnectionLimits:
        nofile = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
        return cls(
            max_header_bytes=settings.max_header_bytes,
            header_timeout=settings.header_timeout,
            body_timeout=settings.body_timeout,
            max_connections=connection_cap(settings.max_connections, nofile),
            min_send_rate=float(settings.min_send_rate),
            send_grace=settings.send_grace,
        )

    @property
    def tick(self) -> float:
        """How often deadlines are checked (s): a deadline is enforced at most this late."""
        return min(0.5, self.header_timeout / 4, self.body_timeout / 4, self.send_grace / 4)


def _response(status: int, phrase: str, detail: str) -> bytes:
    body = b'{"detail":"' + detail.encode() + b'"}'
    head = (
        f"HTTP/1.1 {status} {phrase}\r\ncontent-type: application/json\r\n"
        f"content-length: {len(body)}\r\nconnection: close\r\n\r\n"
    )
    return head.encode() + body


@dataclass
class _Watch:
    """Per server: the connections waiting on their client, oldest first, those whose answer waits to drain,
    the HTTP requests being answered, and the sweep that enforces the deadlines."""

    limits: ConnectionLimits
    waiting: dict[GuardedHttpToolsProtocol, None] = field(default_factory=dict)
    sending: dict[GuardedHttpToolsProtocol, None] = field(default_factory=dict)
    requests: set[asyncio.Task[None]] = field(default_factory=set)  # not streams, unlike uvicorn's own task set
    sweep: asyncio.TimerHandle | None = None
    next_report: float = 0.0
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COUNTED, 0))

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        if self.sweep is None:
            self.sweep = loop.call_later(self.limits.tick, self._sweep, loop)

    def _sweep(self, loop: asyncio.AbstractEventLoop) -> None:
        now = loop.time()
        for conn in [c for c in self.waiting if c._expires <= now]:
            conn.expire()
        if self.sending:
            grace = self.limits.send_grace
            for conn in [c for c in self.sending if now - c._send_since >= grace]:
                conn.check_drain(now)
        if now >= self.next_report and any(self.counts.values()):
            logger.warning("connections closed by the guard in the last %.0f s: %s", REPORT_EVERY, self.counts)
            self.counts = dict.fromkeys(COUNTED, 0)
            self.next_report = now + REPORT_EVERY
        self.sweep = loop.call_later(self.limits.tick, self._sweep, loop)


_WATCHES: weakref.WeakKeyDictionary[ServerState, _Watch] = weakref.WeakKeyDictionary()


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with a head size limit, head and body deadlines, a connection cap and a send
    deadline."""

    limits: ClassVar[ConnectionLimits | None] = None  # read from settings on the first connection of each process

    def __init__(self, config: Config, server_state: ServerState, app_state: dict[str, Any], _loop: Any = None) -> None:
        super().__init__(config, server_state, app_state, _loop)
        cls = type(self)
        if cls.limits is None:
            cls.limits = ConnectionLimits.from_settings(get_settings())
        self._limits = cls.limits
        watch = _WATCHES.get(server_state)
        if watch is None:
            watch = _WATCHES[server_state] = _Watch(self._limits)
        self._watch = watch
        self._phase = _IDLE
        self._expires = float("inf")
        self._head_bytes = 0  # bytes of the current head fed to the parser so far
        self._heads = 0  # heads completed on this connection
        self._refused = False
        self._send_since = 0.0  # loop time the current drain window began (while writing is paused)
        self._send_mark = 0  # bytes in the write buffer then
        self._reading = False  # in data_received: a request whose head it completes is started after it
        # that request (one at most: any behind it in the same data waits in uvicorn's pipeline until it is answered)
        self._started: tuple[RequestResponseCycle, ASGI3Application] | None = None

    # connection life
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        watch = self._watch
        watch.start(self.loop)
        if len(self.connections) >= self._limits.max_connections and not self._evict_one():
            self._refused = True
            self.transport = transport
            watch.counts["503"] += 1
            transport.write(_response(503, "Service Unavailable", "too many connections (KINSERVE_MAX_CONNECTIONS)"))
            transport.close()
            return
        super().connection_made(transport)
        transport.set_write_buffer_limits(high=WRITE_BUFFER_HIGH)
        self._phase = _HEAD
        self._expires = self.loop.time() + self._limits.header_timeout
        watch.waiting[self] = None
        read_now = getattr(transport, "_read_ready", None)  # asyncio's socket transport (uvloop's has none)
        if read_now is not None:
            read_now()  # the request usually came with the connection: read it now, not on the loop's next turn

    def connection_lost(self, exc: Exception | None) -> None:
        self._watch.waiting.pop(self, None)
        self._watch.sending.pop(self, None)
        super().connection_lost(exc)

    def handle_websocket_upgrade(self) -> None:
        """The connection becomes a stream: out of the guard's watch (no deadline, never evicted)."""
        self._watch.waiting.pop(self, None)
        self._watch.sending.pop(self, None)
        self._expires = float("inf")
        self._phase = _APP
        super().handle_websocket_upgrade()

    # bytes out
    def pause_writing(self) -> None:
        """The write buffer is over its high-water mark: measure how fast it drains from now on."""
        super().pause_writing()
        self._send_since = self.loop.time()
        self._send_mark = self.transport.get_write_buffer_size()
        self._watch.sending[self] = None

    def resume_writing(self) -> None:
        super().resume_writing()
        self._watch.sending.pop(self, None)

    def check_drain(self, now: float) -> None:
        """Called by the sweep ``send_grace`` s into a drain window: abort the connection if its write buffer drained
        slower than ``min_send_rate`` over the window, else start the next window."""
        left = self.transport.get_write_buffer_size()
        if self._send_mark - left < self._limits.min_send_rate * (now - self._send_since):
            self._watch.counts["send_timeout"] += 1
            self._watch.waiting.pop(self, None)
            self._watch.sending.pop(self, None)
            self._expires = float("inf")
            self.transport.abort()  # close() would wait for the buffer to drain, which it does not
        else:
            self._send_since, self._send_mark = now, left

    def _evict_one(self) -> bool:
        """Close the connection that has waited longest on its client; False if none is waiting."""
        waiting = self._watch.waiting
        for victim in waiting:
            waiting.pop(victim)
            self._watch.counts["evicted"] += 1
            victim._close()
            return True
        return False

    def _close(self) -> None:
        self._watch.waiting.pop(self, None)
        self._expires = float("inf")
        if not self.transport.is_closing():
            self.transport.close()

    def expire(self) -> None:
        """Called by the sweep when this connection's deadline has passed."""
        if self._phase == _BODY and self.cycle is not None and not self.cycle.response_started:
            self._watch.counts["body_timeout"] += 1
            self._answer_and_close(408, "Request Timeout", "request body not complete in time (KINSERVE_BODY_TIMEOUT)")
        else:
            self._watch.counts["head_timeout" if self._phase == _HEAD else "body_timeout"] += 1
            self._close()

    def _answer_and_close(self, status: int, phrase: str, detail: str) -> None:
        cycle = self.cycle
        if cycle is not None and not cycle.response_complete:
            if cycle.response_started:  # a response is under way: nothing more can be said
                self._close()
                return
            cycle.disconnected = True  # the app now sees http.disconnect and its answer goes nowhere
            cycle.message_event.set()
        if not self.transport.is_closing():
            self.transport.write(_response(status, phrase, detail))
        self._close()

    # bytes in
    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        self._reading = True
        try:
            self._receive(data)
        finally:
            self._reading = False
        if self._started is not None:
            cycle, app = self._started
            self._started = None
            self._start(cycle, app)

    def _start_asgi_task(self, cycle: RequestResponseCycle, app: ASGI3Application) -> None:
        if self._reading:  # once the data is parsed: a request read whole by then may start at once
            self._started = (cycle, app)
        else:  # the next of pipelined requests
            self._start(cycle, app, eager=False)

    def _start(self, cycle: RequestResponseCycle, app: ASGI3Application, eager: bool = True) -> None:
        """Run the app on a request, as its task (uvicorn's ``_start_asgi_task``), counted among the requests being
        answered. With ``eager``, a request whose head and body this data completed runs at once, up to its first
        wait, if it is ``/health`` (it never waits: answered here) or no other request is being answered: under
        load every request starting at once would make each loop turn all clients' requests instead of about half
        of them, so whatever waits a turn (a thread's result) would wait twice as long."""
        requests = self._watch.requests
        context = contextvars.Context() if self.config.reset_contextvars else contextvars.copy_context()
        eager = eager and (cycle.scope["path"] == "/health" or not requests)
        if eager and not cycle.more_body and not self.transport.is_closing() and asyncio.current_task(self.loop) is None:
            task = start_eagerly(self.loop, cycle.run_asgi(app), context)
        else:
            task = self.loop.create_task(cycle.run_asgi(app), context=context)
        for tasks in (self.tasks, requests):
            task.add_done_callback(tasks.discard)
            tasks.add(task)

    def _receive(self, data: bytes) -> None:
        if self._phase == _BODY or self._phase == _APP:
            super().data_received(data)
            return
        budget = self._limits.max_header_bytes - self._head_bytes
        if len(data) <= budget:
            self._head_bytes += len(data)
            super().data_received(data)
            return
        heads = self._heads
        if budget > 0:
            super().data_received(data[:budget])
        if self.transport.is_closing():
            return
        if self._heads == heads:  # the head is still incomplete at the limit
            self._watch.counts["431"] += 1
            self._answer_and_close(431, "Request Header Fields Too Large", "request head over KINSERVE_MAX_HEADER_BYTES")
            return
        self._receive(data[budget:])

    # parser callbacks
    def on_message_begin(self) -> None:
        super().on_message_begin()
        if self._phase == _IDLE:  # first byte of a keep-alive request: its head has header_timeout to arrive
            self._phase = _HEAD
            self._expires = self.loop.time() + self._limits.header_timeout

    def on_headers_complete(self) -> None:
        self._heads += 1
        self._head_bytes = 0
        self._phase = _BODY
        self._expires = self.loop.time() + self._limits.body_timeout
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._head_bytes = 0
        if self._phase == _BODY:
            self._expires = float("inf")
            if self.cycle is not None and self.cycle.response_complete:  # answered before its body ended
                self._phase = _IDLE
            else:
                self._phase = _APP
                self._watch.waiting.pop(self, None)  # the app has the request: not evictable

    def on_response_complete(self) -> None:
        pipelined = bool(self.pipeline)  # uvicorn starts the next pipelined request, if any: not idle then
        super().on_response_complete()
        if self._phase == _APP and not pipelined and not self.transport.is_closing():
            self._phase = _IDLE
            waiting = self._watch.waiting
            waiting.pop(self, None)
            waiting[self] = None  # waits on its client again, newest


class GuardedWebSocketProtocol(WebSocketsSansIOProtocol):
    """uvicorn's WebSocket protocol, but a stream whose client does not read is aborted, not closed, and the app
    may take messages as they are read (:data:`DIRECT`, the module's docstring)."""

    handler: DirectHandler | None = None

    def handle_connect(self, event: Request) -> None:
        super().handle_connect(event)
        scope = getattr(self, "scope", None)  # none when the handshake was refused
        if scope is not None:
            scope["extensions"][DIRECT] = {"attach": self.attach, "send": self.send_now}

    def attach(self, handler: DirectHandler | None) -> None:
        """From now on offer each message read to ``handler`` first (None: no longer)."""
        self.handler = handler

    def connection_lost(self, exc: Exception | None) -> None:
        super().connection_lost(exc)
        self.handler = None  # the stream and the protocol no longer hold each other (the scope's extension, the handler)
        scope = getattr(self, "scope", None)
        if scope is not None:
            scope["extensions"].pop(DIRECT, None)

    def send_receive_event_to_app(self) -> None:
        handler = self.handler
        if (
            handler is not None
            and len(self.frames) == 1
            and not self.close_sent
            and self.queue.empty()  # no earlier message waits for the app: taking this one keeps the order
            and self.writable.is_set()
        ):
            data = self.frames[0]
            try:
                message = data.decode() if self.curr_msg_data_type == "text" else bytes(data)
            except UnicodeDecodeError:
                message = None  # uvicorn's own path closes the stream (1007)
            if message is not None and handler(message):
                self.frames = []
                return
        super().send_receive_event_to_app()

    def send_now(self, body: bytes, binary: bool) -> None:
        """One message to the client, written at once (the direct path's answer: the connection can write)."""
        try:
            if binary:
                self.conn.send_binary(body)
            else:
                self.conn.send_text(body)  # ``body`` is UTF-8 already: no decode and encode
        except InvalidState:  # closing meanwhile: the answer goes nowhere, as ASGI's send would fail
            return
        self.transport.write(b"".join(self.conn.data_to_send()))

    async def send(self, message: Any) -> None:
        if message["type"] == "websocket.close" and self.handshake_complete and not self.writable.is_set():
            # the write buffer is full and not draining: a close frame would wait behind it for good
            self.transport.abort()
            return
        await super().send(message)

    def keepalive_timeout(self) -> None:
        super().keepalive_timeout()  # its close frame and transport.close() wait for the buffer to drain
        if not self.transport.is_closing() or self.transport.get_write_buffer_size():
            self.transport.abort()
