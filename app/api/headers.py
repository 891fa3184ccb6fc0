"""Security headers: the page at ``/`` and its ``/static`` files run under a Content-Security-Policy.

The policy allows scripts, styles, images and connections from this origin
only, no inline script or style, no plugins, no ``<base>``, no framing: even
if markup from data reached the page, nothing in it could run or load.
Every answer also says ``X-Content-Type-Options: nosniff`` and
``Referrer-Policy: no-referrer``. ``/docs`` and ``/redoc`` (Swagger UI and
ReDoc load from a CDN and use inline script) are left without the policy.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .methods import route_path

PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
EVERY_ANSWER = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]


def is_page(path: str) -> bool:
    return path == "/" or path.startswith("/static/")


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        page = is_page(route_path(scope))
        extra = [*EVERY_ANSWER, (b"content-security-policy", PAGE_CSP.encode())] if page else EVERY_ANSWER
        names = {k for k, _ in extra}

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() not in names]
                message = dict(message, headers=[*headers, *extra])
            await send(message)

        await self.app(scope, receive, with_headers)
