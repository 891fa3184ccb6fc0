"""Typed errors of the kinserve client: every error answer of the service raises one, carrying its status and
``detail`` (a sentence naming the field, the expected shape and the actual value, or a list of problems)."""

from __future__ import annotations

from typing import Any


class KinserveError(Exception):
    """An error answer of the service: ``status`` (HTTP) and ``detail`` (the server's ``{"detail": …}``)."""

    status: int = 0

    def __init__(self, status: int, detail: Any, method: str = "", path: str = "") -> None:
        self.status = status
        self.detail = detail
        self.method = method
        self.path = path
        super().__init__(f"{status} from {method} {path}: {detail_text(detail)}".replace("  ", " "))


class BadRequest(KinserveError):
    """400: the body is not valid JSON or multipart."""


class Unauthorized(KinserveError):
    """401: a token is required (KINSERVE_API_TOKEN) and was missing or wrong; pass ``Client(token=…)``."""


class NotFound(KinserveError):
    """404: unknown robot or frame; ``detail`` lists close matches."""


class NotAcceptable(KinserveError):
    """406: the endpoint cannot answer in the format asked for."""


class Conflict(KinserveError):
    """409: the robot store is full (KINSERVE_MAX_ROBOTS)."""


class TooLarge(KinserveError):
    """413: a body, URDF, batch or estimated cost over a limit; ``detail`` names the KINSERVE_ setting."""


class InvalidInput(KinserveError):
    """422: the request does not fit (wrong shape, unknown name, non-finite number, malformed URDF/DH,
    representation singularity…)."""


class Unavailable(KinserveError):
    """503: the service cannot serve now (data directory unreadable, connection cap); retry later."""


class StorageError(KinserveError):
    """507: the service could not write its data directory; nothing was stored."""


class ServerError(KinserveError):
    """Any other 5xx (the service promises never to answer 500 to a client's input: please report it)."""


BY_STATUS: dict[int, type[KinserveError]] = {
    400: BadRequest,
    401: Unauthorized,
    404: NotFound,
    406: NotAcceptable,
    409: Conflict,
    413: TooLarge,
    422: InvalidInput,
    503: Unavailable,
    507: StorageError,
}


def error_for(status: int, detail: Any, method: str, path: str) -> KinserveError:
    cls = BY_STATUS.get(status, ServerError if status >= 500 else KinserveError)
    return cls(status, detail, method, path)


def detail_text(detail: Any) -> str:
    """One line from a ``detail``: the sentence, or ``field: msg`` per validation problem."""
    if isinstance(detail, list):
        return "; ".join(f"{item.get('field') or item.get('loc')}: {item.get('msg')}" if isinstance(item, dict) else str(item) for item in detail)
    return str(detail)
