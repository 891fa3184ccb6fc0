"""405 answers that list every method the path supports in ``Allow``.

Starlette builds ``Allow`` from the first route whose path matches, so a path
served by two routes (``GET /robots`` and ``POST /robots``) would advertise one
method only; this middleware lists them all, as RFC 9110 asks.
"""

from __future__ import annotations

from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class AllowAllMethods:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    def _allowed(self, scope: Scope) -> list[str]:
        methods: set[str] = set()
        for route in scope["app"].router.routes:
            probe = dict(scope, method="GET")
            for method in getattr(route, "methods", None) or ():
                probe["method"] = method
                match, _ = route.matches(probe)
                if match == Match.FULL:
                    methods.add(method)
        return sorted(methods)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def patched(message: Message) -> None:
            if message["type"] == "http.response.start" and message["status"] == 405:
                allow = ", ".join(self._allowed(scope)).encode()
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() != b"allow"]
                message = dict(message, headers=[*headers, (b"allow", allow)])
            await send(message)

        await self.app(scope, receive, patched)
