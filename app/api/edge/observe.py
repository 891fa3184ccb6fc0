"""Per request: an ``X-Request-ID`` (echoed or generated, returned and logged), metrics, one access log line.

The metrics' ``route`` label is the route template the request matched
(``/robots/{robot_id}/fk``), ``/static`` for the page's files and ``<unmatched>``
otherwise; ``method`` is one of the standard methods or ``other``: a fixed,
small set of label values whatever clients send.
"""

from __future__ import annotations

import logging
import re
import time
import uuid

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ...logs import REQUEST_ID
from ...metrics import LATENCY, REQUESTS, UNMATCHED
from .methods import route_path

log = logging.getLogger("kinserve.access")
SAFE_ID = re.compile(rb"[A-Za-z0-9._:=+/-]{1,128}")  # used with fullmatch (a "$" would let a final \n through)
METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS"})


def route_label(scope: Scope) -> str:
    """The route template ``scope`` was routed to (the router writes it into the scope), or a fixed label."""
    template = getattr(scope.get("route"), "path", None)
    if isinstance(template, str):
        return template
    return "/static" if route_path(scope).startswith("/static/") else UNMATCHED


def request_id(scope: Scope) -> str:
    for name, value in scope.get("headers", ()):
        if name == b"x-request-id":
            return value.decode("ascii") if SAFE_ID.fullmatch(value) else uuid.uuid4().hex
    return uuid.uuid4().hex


class Observe:
    """ASGI middleware (the outermost): request id, request count and latency by route, the access line."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        rid = request_id(scope)
        token = REQUEST_ID.set(rid)
        sent_method = scope["method"][:16]
        logged = log.isEnabledFor(logging.INFO)
        sent_path = route_path(scope) if logged else ""  # read now: a mount rewrites root_path
        method = sent_method if sent_method in METHODS else "other"
        status = 500  # if the app fails before it answers, the server answers 500
        header = (b"x-request-id", rid.encode("ascii"))

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message = dict(message, headers=[*message.get("headers", []), header])
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            elapsed = time.perf_counter() - start
            route = route_label(scope)
            if status == 405:  # a method the route does not serve: one label, however many methods clients try
                method = "other"
            REQUESTS.labels(method, route, str(status)).inc()
            LATENCY.labels(method, route).observe(elapsed)
            if logged:
                path = sent_path[:200].encode("unicode_escape").decode("ascii")  # a %0A forges no log line
                log.info(
                    "%s %s %d %.1f ms",
                    sent_method,
                    path,
                    status,
                    elapsed * 1e3,
                    extra={"method": sent_method, "path": path, "route": route, "status": status, "duration_ms": round(elapsed * 1e3, 3)},
                )
            REQUEST_ID.reset(token)
