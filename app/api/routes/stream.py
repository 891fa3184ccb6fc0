"""The stream: ``GET /robots/{id}/stream``, a WebSocket for control loops (``shared/API.md``, "Stream").

Each client message is a JSON object ``{"op": <route>, …that POST route's body}``; each server message is that
route's JSON answer, in the order the messages came, or ``{"status": 4xx, "detail": …}`` for one that failed,
and the stream stays open. A message goes through the POST route's own code: its body is validated by the
route's model (:func:`app.api.requests.bodies.read_data`), its work and cost are the route's ``*_work`` function
(:class:`app.api.routes.compute.Work`), its cost is checked against the same limits, its answer reserved in the
process's answer budget until sent, and computed inline or in the compute pool by the same rule as a request.
None of the HTTP machinery runs per message (no routing, dependencies, middlewares or response objects): a
small Jacobian costs a parse, a validation, the Pinocchio call and one send.

On kinserve's own server not even ASGI does: its WebSocket protocol offers each message to the stream as it
reads it (:data:`app.server.DIRECT`, :meth:`Stream.take`), and one that comes with nothing of its stream
unanswered, is small (``KINSERVE_INLINE_BODY_BYTES``) and names a robot whose model is built is read, checked
and computed right there, in the protocol's callback, and its answer written at once: no ASGI receive and
send, no task switch, no pause and resumption of reading. Work for the compute pool is queued as usual; any
other message (pipelined behind an unanswered one, big, or a robot to look up) goes the ASGI way, through the
same code. Without that server (Starlette's test client) every message goes the ASGI way.

Bounds, per stream and per worker process:

* at most :data:`MAX_IN_FLIGHT` (8) messages are received and not yet answered: the stream stops reading
  when 8 wait, so a client that sends faster than it reads is throttled by TCP, never buffered by the server;
* a message over ``KINSERVE_MAX_STREAM_MESSAGE_BYTES`` (1 MiB, within ``KINSERVE_MAX_BODY_BYTES``) answers 413 (the
  server reads messages up to :data:`app.server.MESSAGE_SLACK` (64 KiB) past it, then closes the stream with 1009;
  it holds at most one message queued beside the one it reads, so a stream's read buffers stay under 2 × 1.06 MiB); one over ``KINSERVE_INLINE_BODY_BYTES``
  is parsed in a thread and counted, until answered, in the bytes of big bodies a worker holds
  (``KINSERVE_MAX_PENDING_BODY_BYTES``, 503 beyond), and waits for the stream's earlier messages first;
* a stream that waits ``KINSERVE_STREAM_IDLE_SECONDS`` on its client (for a message with nothing unanswered,
  or for the client to take an answer) is closed with :data:`IDLE_CLOSE` (4408);
* a worker holds at most ``KINSERVE_MAX_STREAMS`` streams, and never more than half its connection cap.

Refusals come before the handshake completes, as an HTTP answer with the JSON ``{"detail"}`` of the POST
routes: 401 without the token (when ``KINSERVE_PROTECT_COMPUTE`` asks for it), 404 for an unknown robot, 503
(with ``Retry-After``) when the worker holds its most streams. A server without the ASGI WebSocket denial
response extension (uvicorn and Starlette's test client have it) closes instead: 1008 (policy) for 401/404,
1013 (try again later) for 503, the detail as the close reason.

A new op is one line in :data:`OPS`.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import anyio.to_thread
import orjson
from fastapi import APIRouter, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.websockets import WebSocketDisconnect

from ...config import Settings
from ...errors import Busy, ConfigurationError, InvalidInput, KinserveError, TooLarge, forget_tracebacks
from ...kinematics.robot import Robot
from ...metrics import STREAM_MESSAGES, STREAMS_IN_FLIGHT, STREAMS_OPEN
from ...registry.registry import Registry
from ...server import DIRECT, ConnectionLimits
from ..answers.budget import AnswerBudget, Reservation
from ..answers.responses import check_finite, json_body
from ..edge.limits import BodyBudget
from ..requests.bodies import Call, Door, from_json, parse_json, read_data
from ..requests.deps import check_token, lookup_robot
from ..requests.schemas import (
    CollisionsRequest,
    ConditioningRequest,
    DynamicsTermsRequest,
    FKRequest,
    ForwardDynamicsRequest,
    InverseDynamicsRequest,
    InverseVelocityRequest,
    JacobianRequest,
    MassMatrixRequest,
    TorquesRequest,
    VelocityRequest,
)
from ..requests.validation import validation_detail
from ..scheduling import cost
from ..scheduling.offload import INLINE_BUDGET_US, in_pool, parse_limiter
from . import collisions, compute, dynamics, ik
from .compute import Work

log = logging.getLogger("kinserve.stream")
router = APIRouter(prefix="/robots/{robot_id}")

MAX_IN_FLIGHT = 8  # messages received and not yet answered, per stream (shared/API.md)
IDLE_CLOSE = 4408  # close code of an idle stream (4000 + HTTP's 408 Request Timeout)
POLICY_CLOSE = 1008  # refused before the handshake by a server without the denial response extension: 401, 404
RETRY_CLOSE = 1013  # the same for 503: try again later
RETRY_AFTER = 1  # s, in a 503


# ----------------------------------------------------------------------------- the ops
@dataclass(frozen=True)
class StreamContext:
    """What an op's work may need beyond its body: the app's state and the robot id as the client gave it."""

    state: Any
    robot_id: str


@dataclass(frozen=True)
class Op:
    """A stream op: how to read its fields into a call (the route's validation) and the route's work."""

    read: Callable[[Any, Robot, Settings, str], Door]
    work: Callable[[Any, StreamContext], Work]


def configurations(model: type[BaseModel], work: Callable[[Call[Any]], Work]) -> Op:
    """The op of a compute route whose body is ``model`` (`q` or `qs`) and whose work is ``work``."""

    def read(data: Any, robot: Robot, settings: Settings, path: str) -> Call[Any]:
        body = read_data(data, model, settings)
        return Call(robot, settings, body, from_json(robot, getattr(body, "q", None), getattr(body, "qs", None)), False, path)

    return Op(read, lambda call, context: work(call))


def _ik_work(call: ik.IKCall, context: StreamContext) -> Work:
    return ik.ik_work(call, context.state.ik_processes, context.robot_id)


OPS: dict[str, Op] = {
    "fk": configurations(FKRequest, compute.fk_work),
    "jacobian": configurations(JacobianRequest, compute.jacobian_work),
    "velocity": configurations(VelocityRequest, compute.velocity_work),
    "inverse-velocity": configurations(InverseVelocityRequest, compute.inverse_velocity_work),
    "torques": configurations(TorquesRequest, compute.torques_work),
    "conditioning": configurations(ConditioningRequest, compute.conditioning_work),
    "ik": Op(ik.ik_call_of, _ik_work),
    "inverse-dynamics": configurations(InverseDynamicsRequest, dynamics.inverse_dynamics_work),
    "mass-matrix": configurations(MassMatrixRequest, dynamics.mass_matrix_work),
    "dynamics-terms": configurations(DynamicsTermsRequest, dynamics.dynamics_terms_work),
    "collisions": configurations(CollisionsRequest, collisions.collisions_work),
    "forward-dynamics": configurations(ForwardDynamicsRequest, dynamics.forward_dynamics_work),
}


def unknown_op(op: object) -> InvalidInput:
    given = f"; got {orjson.dumps(op).decode()[:100]}" if op is not None else "; the message has none"
    return InvalidInput(f"op must be one of {', '.join(OPS)}{given}")


# ----------------------------------------------------------------------------- per worker
@dataclass
class Streams:
    """This worker's streams: how many are open (at most ``limit``) and their messages in flight."""

    limit: int
    open: int = 0
    in_flight: int = 0  # messages received and not yet answered, over every stream
    peak_in_flight: int = 0  # the most one stream has held at once (tests read it)

    @classmethod
    def of(cls, settings: Settings) -> Streams:
        # the connection cap in force (the descriptor limit bounds it): streams hold at most half of it
        return cls(min(settings.max_streams, ConnectionLimits.from_settings(settings).max_connections // 2))

    def take(self) -> bool:
        if self.open >= self.limit:
            return False
        self.open += 1
        STREAMS_OPEN.inc()
        return True

    def give(self) -> None:
        self.open -= 1
        STREAMS_OPEN.dec()


# ----------------------------------------------------------------------------- one stream
_ANSWERED: dict[tuple[str, str], Any] = {}


def answered(op: str, status: str) -> Any:
    """The counter of messages of ``op`` answered with ``status``: looked up once (``labels()`` costs 1.5 µs a call)."""
    counter = _ANSWERED.get((op, status))
    if counter is None:
        counter = _ANSWERED[op, status] = STREAM_MESSAGES.labels(op, status)
    return counter


def error_message(exc: BaseException) -> bytes:
    """The ``{"status", "detail"}`` message of a failed message (the POST route's status and detail)."""
    if isinstance(exc, RequestValidationError | KinserveError):
        forget_tracebacks(exc)  # answered: its frames go now, not with the cyclic GC (app.errors)
    if isinstance(exc, RequestValidationError):
        return orjson.dumps({"status": 422, "detail": validation_detail(exc)})
    if isinstance(exc, KinserveError):
        extra = {"retry_after": exc.retry_after} if isinstance(exc, Busy) else {}
        return orjson.dumps({"status": exc.status_code, "detail": exc.message, **extra})
    log.exception("stream message failed", exc_info=exc)
    return orjson.dumps({"status": 500, "detail": "internal error (logged by the server)"})


@dataclass
class Outcome:
    """One answer ready to send, with what it holds until sent."""

    body: bytes
    status: int
    reservation: Reservation | None = None
    big: int = 0  # bytes counted in the body budget


@dataclass
class Stream:
    websocket: WebSocket
    robot_id: str
    settings: Settings
    streams: Streams
    context: StreamContext
    answers: AnswerBudget
    bodies: BodyBudget
    path_prefix: str
    registry: Registry
    queue: deque[asyncio.Future[Outcome] | Outcome] = field(default_factory=deque)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    room: asyncio.Event = field(default_factory=asyncio.Event)  # set while fewer than MAX_IN_FLIGHT are unanswered
    in_flight: int = 0
    writing: bool = False
    last_seen: float = field(default_factory=time.monotonic)  # the client's last message or answer taken
    send_since: float | None = None  # when a send began that has not returned (the client may not be reading)
    idle: bool = False
    binary: bool = False  # the client's last message was binary: answer in kind
    send_now: Callable[[bytes, bool], None] | None = None  # the server's direct write (app.server.DIRECT), if any
    small: int = 0  # the largest message the direct path takes: inline, and within the message limit

    def __post_init__(self) -> None:
        self.small = min(self.settings.inline_body_bytes, self.settings.stream_message_limit)

    # -- the direct path: a message as the server reads it
    def take(self, raw: str | bytes) -> bool:
        """A message the server offers as it reads it (:data:`app.server.DIRECT`), before any ASGI ``receive``:
        taken (True) when nothing of this stream is unanswered, it is small (inline) and its robot is in the
        model cache. It is then read, checked and computed (inline: answered here and now, one frame written; in
        the compute pool: queued for the writer) by the same code as a message received (:meth:`read`); any other
        is declined and goes the ASGI way. So a small message costs no task switch: one parse, one validation,
        the computation and one write."""
        if self.in_flight:
            return False  # earlier messages are unanswered: this one waits its turn, received in order
        if (len(raw) if isinstance(raw, bytes) or raw.isascii() else len(raw.encode())) > self.small:
            return False  # parsed in a thread, or answered 413: the ASGI way
        robot = self.registry.cached(self.robot_id)
        if robot is None:
            return False  # the store is asked in a thread: the ASGI way (a deleted robot answers 404 there)
        self.last_seen = time.monotonic()
        self.binary = binary = not isinstance(raw, str)
        op = "?"
        item: asyncio.Future[Outcome] | Outcome
        try:
            op, call = self.read_message(raw, robot)
        except Exception as exc:  # noqa: BLE001  every failure is an answer; the stream goes on
            item = self._failed(exc, op, None, 0)
        else:
            item = self.respond(op, call, 0)
        if isinstance(item, Outcome):
            if self.streams.peak_in_flight < 1:
                self.streams.peak_in_flight = 1
            assert self.send_now is not None
            try:
                self.send_now(item.body, binary)
            finally:
                self._forget(item.reservation, item.big)
                self.last_seen = time.monotonic()
        else:
            self._received()
            self.queue.append(item)
            self.wake.set()
        return True

    # -- reading
    async def read(self) -> None:
        receive = self.websocket.receive
        room = self.room
        while True:
            while self.in_flight >= MAX_IN_FLIGHT:  # at most MAX_IN_FLIGHT unanswered: beyond, the stream stops reading
                room.clear()
                await room.wait()
            message = await receive()
            if message["type"] == "websocket.disconnect":
                return
            self.last_seen = time.monotonic()
            self._received()
            text = message.get("text")
            self.binary = text is None
            item = await self.handle(message.get("bytes") or b"" if text is None else text)
            if isinstance(item, Outcome) and not self.queue and not self.writing:
                await self.send(item)  # nothing before it waits: no hop to the writer
            else:
                self.queue.append(item)
                self.wake.set()

    def _received(self) -> None:
        self.in_flight += 1
        self.streams.in_flight += 1
        STREAMS_IN_FLIGHT.inc()
        if self.in_flight > self.streams.peak_in_flight:
            self.streams.peak_in_flight = self.in_flight

    async def handle(self, raw: bytes | str) -> asyncio.Future[Outcome] | Outcome:
        """The answer to one message: ready (inline work, or an error), or a future (work in the compute pool)."""
        settings = self.settings
        big = 0
        op = "?"
        try:
            size = len(raw) if isinstance(raw, bytes) or raw.isascii() else len(raw.encode())
            if size > settings.stream_message_limit:
                which = "KINSERVE_MAX_STREAM_MESSAGE_BYTES" if settings.stream_message_limit < settings.max_body_bytes else "KINSERVE_MAX_BODY_BYTES"
                raise TooLarge(
                    f"the message is {size} bytes, over {settings.stream_message_limit}, the limit ({which}); "
                    "send big batches as POST requests"
                )
            if size > settings.inline_body_bytes:
                await self.drain()  # a big message waits for the stream's earlier ones: one at a time
                if not self.bodies.take(0, size):
                    raise Busy(
                        f"this worker holds {self.bodies.pending} bytes of request bodies over {settings.inline_body_bytes} "
                        f"bytes; the limit (KINSERVE_MAX_PENDING_BODY_BYTES) is {self.bodies.limit}: retry in {RETRY_AFTER} s",
                        retry_after=RETRY_AFTER,
                    )
                big = size
            robot = await lookup_robot(self.websocket, self.robot_id)  # each message: a deleted robot answers 404
            if big:  # parsed in a thread, KINSERVE_BODY_PARSERS at a time (as big request bodies)
                limiter = parse_limiter(self.websocket)
                op, call = await anyio.to_thread.run_sync(self.read_message, raw, robot, limiter=limiter)
            else:
                op, call = self.read_message(raw, robot)
        except BaseException as exc:  # noqa: BLE001  every failure is an answer; the stream goes on
            if isinstance(exc, asyncio.CancelledError):
                self._forget(None, big)
                raise
            return self._failed(exc, op, None, big)
        return self.respond(op, call, big)

    def read_message(self, raw: bytes | str, robot: Robot) -> tuple[str, Door]:
        """(op, call) of one message: parsed, its op looked up, its fields read as that route's body."""
        data = parse_json(raw)
        if not isinstance(data, dict):
            raise InvalidInput('a stream message is a JSON object: {"op": <route>, …that route\'s body}')
        op = data.pop("op", None)
        entry = OPS.get(op) if isinstance(op, str) else None
        if entry is None:
            raise unknown_op(op)
        return op, entry.read(data, robot, self.settings, self.path_prefix + op)

    def respond(self, op: str, call: Door, big: int) -> asyncio.Future[Outcome] | Outcome:
        """The answer to a message read as ``call``: its work's cost checked against the limits and its answer
        reserved in the answer budget, then computed here (inline) or a future of the compute pool's."""
        reservation: Reservation | None = None
        try:
            work = OPS[op].work(call, self.context)
            what = call.describe()
            cost.check(work.estimate, self.settings, what)
            reservation = self.answers.reserve(work.estimate.answer_bytes, what)
            if work.estimate.compute_us <= INLINE_BUDGET_US:
                body = _answer(work, call.batched)
                reservation.resize(len(body))
                answered(op, "200").inc()
                return Outcome(body, 200, reservation, big)
        except Exception as exc:  # noqa: BLE001  every failure is an answer; the stream goes on
            return self._failed(exc, op, reservation, big)
        return asyncio.ensure_future(self.in_pool(work, call.batched, reservation, big, op))

    async def in_pool(self, work: Work, batched: bool, reservation: Reservation, big: int, op: str) -> Outcome:
        try:
            body = await in_pool(self.websocket, lambda: _answer(work, batched))
        except BaseException as exc:  # noqa: BLE001
            if isinstance(exc, asyncio.CancelledError):
                self._forget(reservation, big)
                raise
            return self._failed(exc, op, reservation, big)
        reservation.resize(len(body))
        answered(op, "200").inc()
        return Outcome(body, 200, reservation, big)

    def _failed(self, exc: BaseException, op: str, reservation: Reservation | None, big: int) -> Outcome:
        self._forget(reservation, big)
        body = error_message(exc)
        status = exc.status_code if isinstance(exc, KinserveError) else 422 if isinstance(exc, RequestValidationError) else 500
        answered(op if op in OPS else "?", str(status)).inc()
        return Outcome(body, status)

    def _forget(self, reservation: Reservation | None, big: int) -> None:
        if reservation is not None:
            reservation.release()
        if big:
            self.bodies.give(big)

    async def drain(self) -> None:
        """Wait until every earlier message of this stream is answered."""
        while self.in_flight > 1:
            self.wake.set()
            await asyncio.sleep(0.001)

    # -- writing
    async def write(self) -> None:
        queue = self.queue
        while True:
            while not queue:
                self.wake.clear()
                await self.wake.wait()
            self.writing = True
            item = queue.popleft()
            outcome = await item if isinstance(item, asyncio.Future) else item
            await self.send(outcome)
            self.writing = False

    async def send(self, outcome: Outcome) -> None:
        self.send_since = time.monotonic()
        try:
            if self.binary:
                await self.websocket.send({"type": "websocket.send", "bytes": outcome.body})
            else:
                await self.websocket.send({"type": "websocket.send", "text": outcome.body.decode()})
        finally:
            self.send_since = None
            self._forget(outcome.reservation, outcome.big)
            self.last_seen = time.monotonic()
            self.in_flight -= 1
            self.streams.in_flight -= 1
            STREAMS_IN_FLIGHT.dec()
            self.room.set()

    # -- idleness
    async def watch(self) -> None:
        """Return once the stream has waited ``KINSERVE_STREAM_IDLE_SECONDS`` on its client: for a message with
        nothing unanswered, or for the client to take an answer. One timer a period, nothing per message."""
        limit = self.settings.stream_idle_seconds
        while True:
            now = time.monotonic()
            if self.send_since is not None:
                waited = now - self.send_since
            elif self.in_flight == 0:
                waited = now - self.last_seen
            else:
                waited = 0.0  # computing: not waiting on the client
            if waited >= limit:
                self.idle = True
                return
            await asyncio.sleep(limit - waited if waited else limit)


def _answer(work: Work, batched: bool) -> bytes:
    """The JSON answer of ``work`` (a failure at one configuration of a batch named as the POST route names it)."""
    try:
        answer = work.compute()
    except ConfigurationError as exc:
        raise InvalidInput(f"qs[{exc.index}]: {exc.message}" if batched else exc.message) from None
    check_finite(answer)
    return json_body(answer, batched)


# ----------------------------------------------------------------------------- the route
async def refuse(websocket: WebSocket, exc: KinserveError) -> None:
    """Refuse a stream before its handshake: an HTTP answer with the POST routes' JSON, or a close."""
    status = exc.status_code
    if "websocket.http.response" in websocket.scope.get("extensions", {}):
        headers = {"Retry-After": str(exc.retry_after)} if isinstance(exc, Busy) else None
        await websocket.send_denial_response(JSONResponse({"detail": exc.message}, status_code=status, headers=headers))
        return
    reason = exc.message.encode()[:123].decode(errors="ignore")  # a close reason is at most 123 bytes
    await websocket.close(RETRY_CLOSE if status == 503 else POLICY_CLOSE, reason)


@router.websocket("/stream", name="stream")
async def stream(websocket: WebSocket, robot_id: str) -> None:
    """The stream of one robot: see the module's docstring and docs/client.md, "Stream"."""
    state = websocket.app.state
    settings: Settings = state.settings
    streams: Streams = state.streams
    try:
        if settings.protect_compute:
            check_token(websocket, settings)
        if not streams.take():
            raise Busy(
                f"this worker holds {streams.open} streams, its most (KINSERVE_MAX_STREAMS, at most half of "
                f"KINSERVE_MAX_CONNECTIONS: {streams.limit}): retry in {RETRY_AFTER} s, or use the POST routes",
                retry_after=RETRY_AFTER,
            )
    except KinserveError as exc:
        await refuse(websocket, exc)
        return
    try:
        try:
            await lookup_robot(websocket, robot_id)  # 404 before the handshake
        except KinserveError as exc:
            await refuse(websocket, exc)
            return
        await websocket.accept()
        await serve(websocket, robot_id, settings, streams, state)
    finally:
        streams.give()


async def serve(websocket: WebSocket, robot_id: str, settings: Settings, streams: Streams, state: Any) -> None:
    one = Stream(
        websocket,
        robot_id,
        settings,
        streams,
        StreamContext(state, robot_id),
        state.answer_budget,
        state.body_budget,
        f"{websocket.url.path.rsplit('/', 1)[0]}/",
        state.registry,
    )
    direct = websocket.scope.get("extensions", {}).get(DIRECT)  # the server reads messages for the stream
    if direct is not None:
        one.send_now = direct["send"]
        direct["attach"](one.take)
    reader = asyncio.ensure_future(one.read())
    writer = asyncio.ensure_future(one.write())
    watcher = asyncio.ensure_future(one.watch())
    try:
        await asyncio.wait([reader, writer, watcher], return_when=asyncio.FIRST_COMPLETED)
    finally:
        if direct is not None:
            direct["attach"](None)
        for task in (reader, writer, watcher):
            task.cancel()
        for task in (reader, writer, watcher):
            try:
                await task
            except (asyncio.CancelledError, WebSocketDisconnect, Exception):  # noqa: BLE001  the stream is over
                pass
        for item in one.queue:  # answers never sent: their reservations go back
            if isinstance(item, asyncio.Future):
                item.cancel()
            else:
                one._forget(item.reservation, item.big)
        streams.in_flight -= one.in_flight
        STREAMS_IN_FLIGHT.dec(one.in_flight)
    if one.idle:
        limit = settings.stream_idle_seconds
        try:
            await websocket.close(IDLE_CLOSE, f"idle for {limit:g} s (KINSERVE_STREAM_IDLE_SECONDS)")
        except Exception:  # noqa: BLE001  the client went away meanwhile
            pass
