"""The one serialiser of compute answers: JSON (orjson, NumPy arrays written directly) or a NumPy ``.npy`` file.

Compute routes build an :class:`Answer` of arrays with the batch axis first;
:func:`respond` checks them finite, drops the batch axis for a single `q`,
and writes JSON, or with ``Accept: application/x-npy`` the answer's main array,
as an :class:`AnswerResponse`: sent in pieces, each handed to the connection once
the one before has drained, and releasing its reservation of the answer budget
(:mod:`app.api.answers.budget`) when the last has.
"""

from __future__ import annotations

import asyncio
import io
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import orjson
from fastapi.responses import Response
from starlette.types import Receive, Scope, Send

from ...errors import InvalidInput, NotAcceptable
from ...kinematics.queries import OVERFLOW
from .budget import Reservation

NPY = "application/x-npy"
SEND_PIECE = 1 << 20  # bytes of a big body handed to the connection at once
SENT_AT_ONCE = 1 << 16  # bytes: a body up to this size is sent in one message


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot serialise {type(obj).__name__}")


class NumpyJSONResponse(Response):
    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        return orjson.dumps(content, default=_default, option=orjson.OPT_SERIALIZE_NUMPY)


class AnswerResponse(Response):
    """A compute answer's response. A body over ``SENT_AT_ONCE`` is sent as views of ``SEND_PIECE`` bytes and
    an empty last message: uvicorn hands a message to the connection only while its write buffer is under the
    high-water mark (:data:`app.server.WRITE_BUFFER_HIGH`, 2 MiB), else once it has drained to a quarter of it,
    so when the last message returns, at most that much of the answer is still unsent, or the connection is gone. Then the
    answer's :attr:`reservation` is released, however the sending ended."""

    reservation: Reservation | None = None

    def hold(self, reservation: Reservation) -> None:
        """Hold ``reservation``, set to the body's exact size, until the body is sent."""
        reservation.resize(len(self.body))
        self.reservation = reservation

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            body = self.body
            if len(body) <= SENT_AT_ONCE:
                await super().__call__(scope, receive, send)
                return
            await send({"type": "http.response.start", "status": self.status_code, "headers": self.raw_headers})
            view = memoryview(body)
            for start in range(0, len(view), SEND_PIECE):
                await send({"type": "http.response.body", "body": view[start : start + SEND_PIECE], "more_body": True})
                # one loop turn a piece: other connections are served between them, and a connection reset meanwhile
                # is seen (uvicorn drops the rest) instead of the rest being written into the closed transport, a
                # warning each ("socket.send() raised exception.", once per MiB of a 49 MB answer)
                await asyncio.sleep(0)
            await send({"type": "http.response.body", "body": b"", "more_body": False})
        finally:
            if self.reservation is not None:
                self.reservation.release()


@dataclass(frozen=True)
class Answer:
    """A computed answer: ``per_configuration`` fields (batch axis first: arrays, or lists of one entry per
    configuration, or None for the whole request), ``common`` fields, and the field an ``.npy`` answer holds."""

    per_configuration: dict[str, Any]
    common: dict[str, Any] = field(default_factory=dict)
    npy: str | None = None  # None: this endpoint answers JSON only


def ensure_finite(values: Any) -> None:
    """The last check of every answer array (the kinematics layer checks its own results as it makes them)."""
    if isinstance(values, np.ndarray) and values.dtype.kind == "f" and not np.isfinite(values).all():
        raise InvalidInput(OVERFLOW)


def check_finite(answer: Answer) -> None:
    """422 if any array of ``answer`` holds a non-finite number."""
    for value in answer.per_configuration.values():
        ensure_finite(value)


def respond(answer: Answer, batched: bool, npy: bool, path: str) -> AnswerResponse:
    """``answer`` as the response: JSON, or the ``answer.npy`` array when the client prefers ``.npy``."""
    check_finite(answer)
    if npy:
        if answer.npy is None:
            raise NotAcceptable(f"{path} answers JSON only (it returns several fields); send Accept: application/json")
        array = answer.per_configuration[answer.npy]
        return npy_response(array if batched else array[0])
    return AnswerResponse(json_body(answer, batched), media_type="application/json")


def json_body(answer: Answer, batched: bool) -> bytes:
    """``answer`` as JSON bytes (its arrays checked finite by :func:`respond`, or by the caller)."""
    if not batched:  # one configuration: small, one encoder call
        single = {"form": "single", **answer.common}
        single.update((key, None if value is None else value[0]) for key, value in answer.per_configuration.items())
        return _dumps(single)
    # one list of fragments joined once: the body is the only copy of the answer beside them (concatenating
    # field by field held three or four copies of a 60 MiB answer at once)
    parts: list[bytes | memoryview] = [b'{"form":"batch"']
    for key, value in answer.common.items():
        parts += [b",", orjson.dumps(key), b":", _dumps(value)]
    for key, value in answer.per_configuration.items():
        parts += [b",", orjson.dumps(key), b":"]
        if value is None:
            parts.append(b"null")
        else:
            _sequence(value, parts)
    parts.append(b"}")
    body = b"".join(parts)
    del parts
    return body


CHUNK_SECONDS = 0.002  # longest one encoder call may hold the GIL while a big batch answer is written


def _dumps(value: Any) -> bytes:
    return orjson.dumps(value, default=_default, option=orjson.OPT_SERIALIZE_NUMPY)


def _sequence(items: Any, parts: list[bytes | memoryview]) -> None:
    """A per-configuration list or array (batch axis first) as a JSON array, written a chunk at a time onto
    ``parts`` (the fragments of the answer, joined once).

    orjson holds the GIL for a whole call: one call over 10⁵ poses would keep the
    event loop (and /health) waiting for a second. Chunks start at one entry and
    double while a chunk takes under ``CHUNK_SECONDS``, so the loop gets the GIL back
    within a few milliseconds and small answers still cost one or two calls.
    """
    start, size, n = 0, 1, len(items)
    parts.append(b"[")
    while start < n:
        began = time.perf_counter()
        chunk = _dumps(items[start : start + size])
        parts += [memoryview(chunk)[1:-1], b","]  # a view: no copy of the chunk without its brackets
        start += size
        if time.perf_counter() - began < CHUNK_SECONDS:
            size *= 2
    if n:
        parts.pop()
    parts.append(b"]")


@lru_cache(maxsize=256)  # clients send the same few Accept headers again and again
def prefers_npy(accept: str) -> bool:
    """Whether an ``Accept`` header ranks ``application/x-npy`` above JSON (RFC 9110 q-values; JSON wins ties)."""
    npy_q = json_q = 0.0
    for item in accept.split(","):
        media, *params = (p.strip() for p in item.split(";"))
        q = 1.0
        for param in params:
            name, _, value = param.partition("=")
            if name.strip().lower() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        media = media.lower()
        if media == NPY:
            npy_q = max(npy_q, q)
        elif media in ("application/json", "application/*", "*/*"):
            json_q = max(json_q, q)
    return npy_q > 0 and npy_q > json_q


def npy_response(array: np.ndarray) -> AnswerResponse:
    """An array as a NumPy ``.npy`` file (``Accept: application/x-npy``): float64, C order.

    The bytes ``numpy.save`` writes, put together directly: the header (made once per shape) and the array's
    memory, copied once (10 µs for 1000 6×6 matrices, against 26 µs through ``numpy.save``).
    """
    array = np.ascontiguousarray(array, dtype=np.float64)
    return AnswerResponse(b"".join((npy_header(array.shape), array.reshape(-1).data)), media_type=NPY)


@lru_cache(maxsize=256)
def npy_header(shape: tuple[int, ...]) -> bytes:
    """The ``.npy`` (format 1.0) magic string and header of a float64 C-order array of ``shape``."""
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buffer.getvalue()
