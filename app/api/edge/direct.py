"""The compute routes without the router: ``POST /robots/{robot_id}/<route>`` straight to its endpoint.

A single ``/jacobian`` spent about as long in FastAPI's routing and dependency
solving (matching 19 route patterns, building the dependency graph's values,
checking each parameter's kind) as in the rest of the request. Every compute
route has the same shape, ``endpoint(request, call)`` with ``call`` the value of
one dependency of ``(request, robot_id)`` (:func:`app.api.requests.bodies.compute_call`
or :func:`app.api.routes.ik.ik_call`), so the edge reads the
robot id from the path, awaits that dependency and the endpoint itself, and
sends the endpoint's response: the same functions, the same answer bytes
(:func:`serve`, called by the edge, :mod:`.edge`).

Only routes of exactly that shape are served here, found in the app's routes at
startup (:func:`direct_routes`); any other request, and any other method on
these paths, goes on to FastAPI. Errors are answered by the app's own exception
handlers (the ones FastAPI would call), so a 4xx is the same JSON either way;
an exception no handler takes propagates to the server-error middleware as
before. The scope gets the matched route, so metrics and logs label it by its
template (:mod:`app.api.edge.observe`).
"""

from __future__ import annotations

import inspect
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass
from typing import Any

import fastapi.routing
from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import BaseRoute
from starlette.types import Receive, Scope, Send

from .methods import flat_routes

PREFIX = "/robots/{robot_id}/"
Handler = Callable[[Request, Any], Response | Awaitable[Response]]  # as Starlette takes them


@dataclass(frozen=True)
class DirectRoute:
    """A compute route: its route object (for the scope), its endpoint and the one dependency it takes."""

    route: Any
    endpoint: Callable[..., Awaitable[Response]]
    dependency: Callable[..., Awaitable[Any]]
    argument: str  # the endpoint's parameter that takes the dependency's value


def direct_routes(routes: list[BaseRoute]) -> dict[str, DirectRoute]:
    """The POST routes under ``/robots/{robot_id}/`` whose endpoint takes the request and one dependency of
    ``(request, robot_id)`` and nothing else, by the rest of their path (``"jacobian"``, ``"transforms/twist"``)."""
    found: dict[str, DirectRoute] = {}
    for entry in flat_routes(routes):
        route = getattr(entry, "original_route", entry)
        path = getattr(entry, "path", "")
        if not isinstance(route, fastapi.routing.APIRoute) or route.methods != {"POST"} or not path.startswith(PREFIX):
            continue
        rest = path.removeprefix(PREFIX)
        top, inner = route.dependant, route.dependant.dependencies
        if "{" in rest or len(inner) != 1 or _params(top) or top.request_param_name != "request":
            continue
        dep = inner[0]
        if dep.dependencies or dep.request_param_name != "request" or [p.name for p in _params(dep)] != ["robot_id"]:
            continue
        if dep.name is None or dep.call is None:
            continue
        found[rest] = DirectRoute(entry, route.endpoint, dep.call, dep.name)
    return found


def _params(dependant: Any) -> list[Any]:
    return [*dependant.path_params, *dependant.query_params, *dependant.header_params, *dependant.cookie_params, *dependant.body_params]


async def serve(
    found: DirectRoute, robot_id: str, body: bytes, scope: Scope, receive: Receive, send: Send, handlers: Mapping[Any, Handler]
) -> None:
    """Answer a request for ``found`` (the scope already routed to it by the edge, its ``body`` read): its dependency,
    its endpoint, and for an exception the app's handler of its class (``handlers``, by class), as FastAPI would; an
    exception no handler takes propagates (to the server-error middleware: 500)."""
    request = Request(scope, receive, send)
    request._body = body  # Starlette's own copy of the body, which request.body() answers (the edge has read it)
    try:
        value = await found.dependency(request=request, robot_id=robot_id)
        response = await found.endpoint(request=request, **{found.argument: value})
    except Exception as exc:
        handler = next((handlers[k] for k in type(exc).__mro__ if k in handlers), None)
        if handler is None:
            raise
        answer = handler(request, exc)
        response = await answer if inspect.isawaitable(answer) else answer
    await response(scope, receive, send)
