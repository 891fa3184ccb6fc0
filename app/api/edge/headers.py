"""Security headers: the page at ``/`` and its ``/static`` files run under a Content-Security-Policy.

The policy allows scripts, styles, images and connections from this origin
only, no inline script or style, no plugins, no ``<base>``, no framing: even
if markup from data reached the page, nothing in it could run or load.
Every answer also says ``X-Content-Type-Options: nosniff`` and
``Referrer-Policy: no-referrer``. ``/docs`` (Swagger UI, served from the
package by :mod:`app.api.openapi.docs`, started by a script file) runs under the
page's policy too; ``/redoc`` under :data:`REDOC_CSP`, which also allows
inline styles (ReDoc writes its styles into ``<style>`` elements at run time)
and a worker made from a ``blob:`` (its search index); scripts still load from
this origin only, and ReDoc's footer logo (a CDN image) is refused.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ..openapi.docs import REDOC_PATH, SWAGGER_PATH
from .methods import route_path

PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
REDOC_CSP = PAGE_CSP.replace("style-src 'self'", "style-src 'self' 'unsafe-inline'; worker-src 'self' blob:")
EVERY_ANSWER = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]


def is_page(path: str) -> bool:
    return path == "/" or path.startswith("/static/")


def csp(path: str) -> bytes | None:
    """The Content-Security-Policy of an answer at ``path``: the page's, the docs', or none (API answers)."""
    if is_page(path):
        return PAGE_CSP.encode()
    if path == SWAGGER_PATH:
        return PAGE_CSP.encode()
    if path == REDOC_PATH:
        return REDOC_CSP.encode()
    return None


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        policy = csp(route_path(scope))
        extra = [*EVERY_ANSWER, (b"content-security-policy", policy)] if policy else EVERY_ANSWER
        names = {k for k, _ in extra}

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() not in names]
                message = dict(message, headers=[*headers, *extra])
            await send(message)

        await self.app(scope, receive, with_headers)
