"""Per request: an ``X-Request-ID`` (echoed or generated, returned and logged), metrics, one access log line.

The metrics' ``route`` label is the route template the request matched
(``/robots/{robot_id}/fk``), ``/static`` for the page's files and ``<unmatched>``
otherwise; ``method`` is one of the standard methods or ``other``: a fixed,
small set of label values whatever clients send.
"""

from __future__ import annotations

import logging
import os
import re
import time
from typing import Any

from starlette.types import Scope

from ...logs import access_handler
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
    """The client's ``X-Request-ID`` when it is safe to log, else a fresh one (32 hex digits)."""
    for name, value in scope.get("headers", ()):
        if name == b"x-request-id":
            return value.decode("ascii") if SAFE_ID.fullmatch(value) else os.urandom(16).hex()
    return os.urandom(16).hex()


class Observer:
    """Counts and times each answer by method, route template and status (:mod:`app.metrics`) and writes its access
    line: the metric children are kept by label values (a few dozen: the labels come from fixed sets), the line
    written by the server's handler directly when it can (:func:`app.logs.access_handler`)."""

    def __init__(self) -> None:
        self._counts: dict[tuple[str, str, int], Any] = {}
        self._times: dict[tuple[str, str], Any] = {}

    def answered(self, scope: Scope, sent_method: str, path: str, status: int, elapsed: float, rid: str) -> None:
        """Request ``rid``, ``sent_method`` ``path`` (the client's method and routed path), answered ``status`` after
        ``elapsed`` s."""
        route = route_label(scope)
        method = sent_method if sent_method in METHODS else "other"
        if status == 405:  # a method the route does not serve: one label, however many methods clients try
            method = "other"
        counter = self._counts.get((method, route, status))
        if counter is None:
            counter = self._counts[(method, route, status)] = REQUESTS.labels(method, route, str(status))
        counter.inc()
        timer = self._times.get((method, route))
        if timer is None:
            timer = self._times[(method, route)] = LATENCY.labels(method, route)
        timer.observe(elapsed)
        if not log.isEnabledFor(logging.INFO):
            return
        shown = sent_method[:16]
        path = path[:200].encode("unicode_escape").decode("ascii")  # a %0A forges no log line
        ms = elapsed * 1e3
        message = f"{shown} {path} {status} {ms:.1f} ms"
        fields = {"method": shown, "path": path, "route": route, "status": status, "duration_ms": round(ms, 3)}
        handler = access_handler()
        if handler is not None:
            handler.access(time.time(), rid, message, fields)
        else:
            log.info("%s", message, extra=fields)
