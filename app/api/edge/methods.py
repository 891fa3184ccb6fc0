"""HTTP methods at the edge: 405 answers list every method the path supports, and HEAD is GET without the body.

Starlette builds ``Allow`` from the first route whose path matches, so a path
served by two routes (``GET /robots`` and ``POST /robots``) would advertise one
method only, and a route reached through an included router or a mount (the
``/static`` files) advertised none. :class:`AllowTable` lists them all, as
RFC 9110 asks, from a table of every route's full path and methods.

FastAPI routes answer ``GET`` only; the edge (:mod:`.edge`) answers ``HEAD`` for
every path that has a ``GET`` (RFC 9110: the same status and headers, no
body) by running the request as ``GET`` on a copy of the scope and dropping the
body. The server's own scope keeps ``HEAD``: uvicorn then sends the GET's status
and headers (``Content-Length`` included) without a body and keeps the
connection (rewriting its scope in place made it expect the body the headers
announce, fail with a traceback and drop the connection). The OpenAPI
document is untouched: no duplicate operations.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from typing import Any

import fastapi.routing
from starlette.routing import BaseRoute, Mount, compile_path
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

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
                methods.add("HEAD")  # the edge runs HEAD as GET
            table.append((compile_path(path)[0], frozenset(methods)))
    return table


def route_path(scope: Scope) -> str:
    """The path the routes see: without the ``root_path`` a proxy mounts the service under."""
    path: str = scope["path"]
    root = scope.get("root_path", "")
    return path[len(root) :] if root and path.startswith(root + "/") else path


class AllowTable:
    """The methods each path has, for a 405's ``Allow``: from a table of every route's full path, built on first use
    (the routes are all registered by then)."""

    def __init__(self, routes: list[BaseRoute]) -> None:
        self.routes = routes
        self._table: RouteTable | None = None

    def allowed(self, path: str) -> list[str]:
        """The methods of the most specific routes matching ``path``: ``/robots/catalog`` is the catalog
        (GET), not a robot named "catalog" that ``/robots/{robot_id}`` could DELETE."""
        if self._table is None:
            self._table = route_table(self.routes)
        matches = [(pattern.groups, methods) for pattern, methods in self._table if pattern.match(path)]
        fewest = min((groups for groups, _ in matches), default=0)
        return sorted({m for groups, methods in matches if groups == fewest for m in methods})
