"""HTTP methods at the edge: 405 answers list every method the path supports, and HEAD is GET without the body.

Starlette builds ``Allow`` from the first route whose path matches, so a path
served by two routes (``GET /robots`` and ``POST /robots``) would advertise one
method only, and a route reached through an included router or a mount (the
``/static`` files) advertised none. :class:`AllowAllMethods` lists them all, as
RFC 9110 asks, from a table of every route's full path and methods.

FastAPI routes answer ``GET`` only; :class:`HeadAsGet` answers ``HEAD`` for
every path that has a ``GET`` (RFC 9110: the same status and headers, no
body) by running the request as ``GET`` and dropping the body. The OpenAPI
document is untouched: no duplicate operations.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from typing import Any

import fastapi.routing
from starlette.routing import BaseRoute, Mount, compile_path
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send

RouteTable = list[tuple[re.Pattern[str], frozenset[str]]]


def flat_routes(routes: Iterable[BaseRoute]) -> Iterator[Any]:
    """Every route with its full path: newer FastAPI keeps included routers as one lazy entry each."""
    expand = getattr(fastapi.routing, "iter_route_contexts", None)
    yield from (expand(list(routes)) if expand is not None else routes)


def route_table(routes: Iterable[BaseRoute]) -> RouteTable:
    table: RouteTable = []
    for route in flat_routes(routes):
        original = getattr(route, "original_route", route)
        path = getattr(route, "path", None)
        if path is None:
            continue
        if isinstance(original, Mount):
            if isinstance(original.app, StaticFiles):
                table.append((compile_path(path.rstrip("/") + "/{path:path}")[0], frozenset({"GET", "HEAD"})))
            continue
        methods = set(getattr(route, "methods", None) or ())
        if methods:
            if "GET" in methods:
                methods.add("HEAD")  # HeadAsGet
            table.append((compile_path(path)[0], frozenset(methods)))
    return table


def route_path(scope: Scope) -> str:
    """The path the routes see: without the ``root_path`` a proxy mounts the service under."""
    path: str = scope["path"]
    root = scope.get("root_path", "")
    return path[len(root) :] if root and path.startswith(root + "/") else path


class AllowAllMethods:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        self._table: RouteTable | None = None  # built on first use: routes are all registered by then

    def allowed(self, app: Any, path: str) -> list[str]:
        """The methods of the most specific routes matching ``path``: ``/robots/catalog`` is the catalog
        (GET), not a robot named "catalog" that ``/robots/{robot_id}`` could DELETE."""
        if self._table is None:
            self._table = route_table(app.router.routes)
        matches = [(pattern.groups, methods) for pattern, methods in self._table if pattern.match(path)]
        fewest = min((groups for groups, _ in matches), default=0)
        return sorted({m for groups, methods in matches if groups == fewest for m in methods})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        app, path = scope["app"], route_path(scope)  # read now: routing rewrites root_path inside a mount

        async def patched(message: Message) -> None:
            if message["type"] == "http.response.start" and message["status"] == 405:
                allow = ", ".join(self.allowed(app, path)).encode()
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() != b"allow"]
                message = dict(message, headers=[*headers, (b"allow", allow)])
            await send(message)

        await self.app(scope, receive, patched)


class HeadAsGet:
    """Runs a ``HEAD`` request as ``GET`` on a copy of the scope and drops the body.

    The server's own scope keeps ``HEAD``: uvicorn then sends the GET's status
    and headers (``Content-Length`` included) without a body and keeps the
    connection. Rewriting its scope in place made it expect the body the
    headers announce, fail with a traceback and drop the connection. The
    matched route is copied back, for the metrics' labels (app.api.edge.observe).
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return

        async def headless(message: Message) -> None:
            if message["type"] == "http.response.body":
                if message.get("more_body", False):
                    return
                message = {"type": "http.response.body", "body": b"", "more_body": False}
            await send(message)

        as_get = dict(scope, method="GET")
        try:
            await self.app(as_get, receive, headless)
        finally:
            if "route" in as_get:
                scope["route"] = as_get["route"]
