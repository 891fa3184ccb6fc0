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

from ..openapi.docs import REDOC_PATH, SWAGGER_PATH

PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
REDOC_CSP = PAGE_CSP.replace("style-src 'self'", "style-src 'self' 'unsafe-inline'; worker-src 'self' blob:")
_PAGE, _REDOC = PAGE_CSP.encode(), REDOC_CSP.encode()
EVERY_ANSWER = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]


def is_page(path: str) -> bool:
    return path == "/" or path.startswith("/static/")


def csp(path: str) -> bytes | None:
    """The Content-Security-Policy of an answer at ``path``: the page's, the docs', or none (API answers)."""
    if is_page(path) or path == SWAGGER_PATH:
        return _PAGE
    if path == REDOC_PATH:
        return _REDOC
    return None


NAMES = frozenset(k for k, _ in EVERY_ANSWER)
WITH_POLICY = NAMES | {b"content-security-policy"}


def answer_headers(path: str, request_id: str) -> tuple[list[tuple[bytes, bytes]], frozenset[bytes]]:
    """The headers every answer at ``path`` ends with (the security headers, then ``X-Request-ID``), and the names
    of those that replace any header of the same name the route set."""
    policy = csp(path)
    rid = (b"x-request-id", request_id.encode("ascii"))
    if policy is None:
        return [*EVERY_ANSWER, rid], NAMES
    return [*EVERY_ANSWER, (b"content-security-policy", policy), rid], WITH_POLICY
