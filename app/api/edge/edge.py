"""The one ASGI layer every HTTP request passes before FastAPI: request id, body limits, security headers,
``HEAD`` as ``GET``, ``Allow`` on 405, metrics and the access line, and the compute routes' direct dispatch.

Each of those used to be a middleware of its own, five layers each wrapping
``send`` and awaiting the next, inside FastAPI's and Starlette's own three. Here
they are one function and one ``send`` wrapper, in front of FastAPI's stack
(:class:`app.main.Service` calls it first): a compute request reaches its
endpoint through two calls, every other request goes on to FastAPI, whose
server-error middleware still answers 500 for what no handler takes (the
direct dispatch has its own, the same class). The order of the headers and
the answers are the same as through the separate layers:

* ``X-Request-ID`` (:mod:`.observe`) on every answer, the access line and the metrics when it ends;
* bodies read up to their limit before anything parses them (:mod:`.limits`): 413 or 503 at once;
* the security headers of the path (:mod:`.headers`), replacing any of the same name;
* ``HEAD`` runs as ``GET`` on a copy of the scope, its body dropped (:mod:`.methods`);
* a 405 lists every method the path has (``Allow``, :mod:`.methods`);
* ``POST /robots/{id}/<compute route>`` straight to its dependency and endpoint (:mod:`.direct`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from starlette.middleware.errors import ServerErrorMiddleware
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ...logs import REQUEST_ID
from .direct import DirectRoute, serve
from .headers import answer_headers
from .limits import BodyLimits
from .methods import AllowTable, route_path
from .observe import Observer, request_id

DIRECT = "kinserve.direct"  # the scope key of the compute route a request is served by past the router, and its body


class Edge:
    """The edge of one app: ``app`` is FastAPI's own stack (routing, handlers), ``direct`` the compute routes served
    without it (none when CORS is on: its middleware is in that stack), ``allow`` the route table for 405s."""

    def __init__(
        self,
        app: ASGIApp,
        limits: BodyLimits,
        allow: AllowTable,
        direct: Mapping[str, DirectRoute] | None = None,
        handlers: Mapping[Any, Any] | None = None,
        error_handler: Any = None,
    ) -> None:
        self.app = app
        self.limits = limits
        self.allow = allow
        self.direct = dict(direct or {})
        self.handlers = dict(handlers or {})
        # what no handler takes: the same 500 FastAPI's stack sends (and the exception re-raised, for the server's log)
        self.errors = ServerErrorMiddleware(self._serve_direct, handler=error_handler)
        self.observer = Observer()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":  # streams and lifespan: straight to FastAPI (the stream route has its own checks)
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        rid = request_id(scope)
        token = REQUEST_ID.set(rid)
        method, path = scope["method"], route_path(scope)  # read now: a mount rewrites root_path
        extra, replaced = answer_headers(path, rid)
        head = method == "HEAD"
        status = 500  # if the app fails before it answers, the server answers 500
        held = 0

        async def reply(message: Message) -> None:
            nonlocal status
            kind = message["type"]
            if kind == "http.response.start":
                status = message["status"]
                headers = message.get("headers", [])
                if status == 405:
                    allow = ", ".join(self.allow.allowed(path)).encode()
                    headers = [*(h for h in headers if h[0].lower() != b"allow"), (b"allow", allow)]
                headers = [h for h in headers if h[0].lower() not in replaced]
                headers.extend(extra)
                message = dict(message, headers=headers)
            elif head and kind == "http.response.body":
                if message.get("more_body", False):
                    return
                message = {"type": "http.response.body", "body": b"", "more_body": False}
            await send(message)

        try:
            read = await self.limits.read(scope, receive, reply)
            if read is None:  # answered 413 or 503
                return
            body, replay, held = read
            found = None
            if method == "POST" and path.startswith("/robots/") and self.direct:
                robot_id, _, rest = path[8:].partition("/")
                found = self.direct.get(rest) if robot_id else None
                if found is not None:
                    scope["route"], scope["endpoint"], scope["path_params"] = found.route, found.endpoint, {"robot_id": robot_id}
                    scope[DIRECT] = (found, body)
            if found is not None:
                await self.errors(scope, replay, reply)
            elif head:
                as_get = dict(scope, method="GET")
                try:
                    await self.app(as_get, replay, reply)
                finally:
                    if "route" in as_get:  # for the metrics' labels
                        scope["route"] = as_get["route"]
            else:
                await self.app(scope, replay, reply)
        finally:
            self.limits.release(held)
            self.observer.answered(scope, method, path, status, time.perf_counter() - start, rid)
            REQUEST_ID.reset(token)

    async def _serve_direct(self, scope: Scope, receive: Receive, send: Send) -> None:
        found, body = scope[DIRECT]
        await serve(found, scope["path_params"]["robot_id"], body, scope, receive, send, self.handlers)
