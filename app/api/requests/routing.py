"""Request bodies of the robot routes read with orjson (FastAPI's custom ``Request``/``APIRoute`` pattern).

orjson parses a big URDF string or DH table faster than the standard library
and refuses NaN and Infinity literals, as the contract does: such a body
answers 422 like any other malformed JSON. (Compute routes read their bodies
in :mod:`app.api.requests.bodies`.)
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

import orjson
from fastapi import Request, Response
from fastapi.routing import APIRoute


class OrjsonRequest(Request):
    """A request whose ``json()`` is orjson's (cached like Starlette's own)."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = orjson.loads(await self.body())
        return self._json


class OrjsonRoute(APIRoute):
    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def orjson_handler(request: Request) -> Response:
            return await handler(OrjsonRequest(request.scope, request.receive))

        return orjson_handler
