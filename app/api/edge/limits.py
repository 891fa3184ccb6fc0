"""Request body limits, enforced while the body streams in (also for chunked uploads).

The body is read up to the limit before the application sees any of it: a
declared Content-Length over the limit is refused at once, and a chunked
body is refused as soon as the running count passes the limit, so no route
ever parses an oversized body.

Big bodies (over ``KINSERVE_INLINE_BODY_BYTES``) are also counted against a
per-process budget, ``KINSERVE_MAX_PENDING_BODY_BYTES``, from their first
byte until their request ends: one that would pass it answers 503 with
``Retry-After`` (before any of it is read when it declares its length), so
many clients sending big bodies at once cannot pile up gigabytes of buffers
and parsed lists behind the compute pool. Small bodies are never counted.
"""

from __future__ import annotations

import orjson
from starlette.types import Message, Receive, Scope, Send

from ...errors import Busy

RETRY_AFTER = 1  # s: a big body in flight takes about this long to parse and compute


class BodyBudget:
    """The bytes of big bodies (over ``KINSERVE_INLINE_BODY_BYTES``) held at once by this process: request bodies
    (:class:`BodyLimits`) and stream messages (:mod:`app.api.routes.stream`) alike, at most ``limit`` unless one
    alone. Driven from the event loop only (no lock)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit  # bytes (KINSERVE_MAX_PENDING_BODY_BYTES)
        self.pending = 0

    def take(self, held: int, more: int) -> bool:
        """Count ``more`` bytes of a body that holds ``held`` already; False (nothing counted) if that would pass
        the budget while other bodies hold some of it (a body alone is always taken)."""
        if self.pending > held and self.pending + more > self.limit:
            return False
        self.pending += more
        return True

    def give(self, n: int) -> None:
        self.pending -= n


class BodyLimits:
    """413 as soon as a body exceeds ``max_bytes``; 503 when a body over ``inline_bytes`` would take the bytes of such
    bodies held at once past ``max_pending_bytes`` (counted in ``budget``, which the app's streams share)."""

    def __init__(
        self,
        max_bytes: int,
        inline_bytes: int | None = None,
        max_pending_bytes: int = 0,
        budget: BodyBudget | None = None,
        path_max_bytes: dict[str, int] | None = None,
    ) -> None:
        """``path_max_bytes``: a limit of its own for the bodies of these paths (a package upload's archive)."""
        self.max_bytes = max_bytes
        self.path_max_bytes = path_max_bytes or {}
        self.inline_bytes = max_bytes if inline_bytes is None else inline_bytes  # default: no body is counted
        self.max_pending_bytes = max_pending_bytes
        self.budget = budget if budget is not None else BodyBudget(max_pending_bytes)

    @property
    def pending(self) -> int:
        """Bytes of big bodies held now by this process's requests (and streams)."""
        return self.budget.pending

    async def read(self, scope: Scope, receive: Receive, send: Send) -> tuple[bytes, Receive, int] | None:
        """The whole body of the request, read within its limits: the body, a ``receive`` that replays it (then
        waits for the disconnect) and the bytes of it counted in the budget, to :meth:`release` when the request
        ends; None when it was answered 413 or 503 instead (nothing left counted)."""
        limit = self.path_max_bytes.get(scope.get("path", ""), self.max_bytes)
        declared = 0
        for name, value in scope.get("headers", ()):
            if name == b"content-length" and value.isdigit():
                declared = int(value)
                if declared > limit:
                    await self._reject(send, limit)
                    return None
        held = 0  # bytes of this body counted in the budget
        if declared > self.inline_bytes:
            if not self.budget.take(held, declared):
                await self._busy(send)
                return None
            held = declared
        chunks: list[bytes] = []
        seen = 0
        try:
            while True:
                message = await receive()
                if message["type"] != "http.request":
                    break  # client went away; let the app see the disconnect
                chunk = message.get("body", b"")
                seen += len(chunk)
                if seen > limit:
                    await self._reject(send, limit)
                    self.release(held)
                    return None
                if seen > held and seen > self.inline_bytes:  # a chunked body, counted as it streams
                    if not self.budget.take(held, seen - held):
                        await self._busy(send)
                        self.release(held)
                        return None
                    held = seen
                chunks.append(chunk)
                if not message.get("more_body", False):
                    break
        except BaseException:
            self.release(held)
            raise
        body = chunks[0] if len(chunks) == 1 else b"".join(chunks)
        del chunks
        delivered = False

        async def replay() -> Message:
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return body, replay, held

    def release(self, held: int) -> None:
        """Give back the ``held`` bytes :meth:`read` counted, once the request has ended."""
        if held:
            self.budget.give(held)

    async def _busy(self, send: Send) -> None:
        busy = Busy(
            f"this worker holds {self.pending} bytes of request bodies over {self.inline_bytes} bytes; the limit "
            f"(KINSERVE_MAX_PENDING_BODY_BYTES) is {self.max_pending_bytes}: retry in {RETRY_AFTER} s",
            retry_after=RETRY_AFTER,
        )
        await self._answer(send, busy.status_code, busy.message, [(b"retry-after", str(busy.retry_after).encode())])

    async def _reject(self, send: Send, limit: int) -> None:
        setting = "KINSERVE_MAX_BODY_BYTES" if limit == self.max_bytes else "KINSERVE_MAX_PACKAGE_BYTES, plus 1 MiB for the form"
        await self._answer(send, 413, f"request body is over {limit} bytes, the limit ({setting})")

    async def _answer(self, send: Send, status: int, detail: str, headers: list[tuple[bytes, bytes]] | None = None) -> None:
        payload = orjson.dumps({"detail": detail})
        await send(
            {
                "type": "http.response.start",
                "status": status,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(payload)).encode()),
                    *(headers or []),
                ],
            }
        )
        await send({"type": "http.response.body", "body": payload})
