"""Domain errors, raised below the HTTP layer and mapped to status codes by one handler."""

from __future__ import annotations

import difflib
import heapq
import os
from collections.abc import Iterable


class KinserveError(Exception):
    """Base class: a message a client can act on and the HTTP status it maps to."""

    status_code = 422

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class InvalidInput(KinserveError):
    """A request is well-formed JSON but its values do not fit (422)."""


class ConfigurationError(InvalidInput):
    """An input that fails at one configuration of a batch (422), e.g. a representation singularity.

    ``index`` is the configuration's position; the HTTP layer names it (``qs[3]: …``).
    """

    def __init__(self, message: str, index: int) -> None:
        super().__init__(message)
        self.index = index


class InvalidRobot(KinserveError):
    """A URDF or DH table that cannot be a robot (422); nothing is stored."""


class NotFound(KinserveError):
    """An unknown robot or frame (404)."""

    status_code = 404


class TooLarge(KinserveError):
    """A body, file or batch over a configured limit (413)."""

    status_code = 413


class NotAcceptable(KinserveError):
    """The endpoint cannot answer in the format the Accept header asks for (406)."""

    status_code = 406


class StoreFull(KinserveError):
    """The data directory holds ``KINSERVE_MAX_ROBOTS`` robots already (409); nothing was stored."""

    status_code = 409


class StorageError(KinserveError):
    """The data directory could not be written (disk full, read-only) (507); nothing was changed."""

    status_code = 507


class StoreUnavailable(KinserveError):
    """The data directory is missing, unreadable or its lock is stuck (503); try again once it is back."""

    status_code = 503


class Busy(KinserveError):
    """The service is at a budget summed over the requests in flight (503 with ``Retry-After``); nothing was
    done, and the same request can be sent again after ``retry_after`` seconds."""

    status_code = 503

    def __init__(self, message: str, retry_after: int = 1) -> None:
        super().__init__(message)
        self.retry_after = retry_after


class BrokenRecord(NotFound):
    """A stored record that is not a usable robot (404 with the reason); it is skipped everywhere."""


class Unauthorized(KinserveError):
    """A missing or wrong API token (401)."""

    status_code = 401


MATCH_CHARS = 32  # characters of a name compared: difflib's ratio costs O(length²) in Python
MATCH_CANDIDATES = 200  # names compared at most, the nearest by shared prefix and length


def forget_tracebacks(exc: BaseException) -> None:
    """Drop the tracebacks of an error that has been answered (a 4xx) and of the errors it was raised from or
    during. A traceback holds every frame the error passed through, and their locals: the request, a parsed body,
    a URDF's element tree. And a frame that awaited the future the error came through (a worker thread's, a parse
    process's) holds that future, which holds the error: a reference cycle, freed only by the cyclic GC, whose
    collections grew with them (200 ms pauses of the event loop under a flood of refused URDF uploads)."""
    pending = [exc]
    seen: set[int] = set()
    while pending:
        current = pending.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        current.__traceback__ = None
        pending += [e for e in (current.__cause__, current.__context__) if e is not None]


def close_matches(name: str, known: list[str]) -> list[str]:
    """Up to 5 of ``known`` that look like ``name`` (case-insensitive), in bounded time whatever the names: a few
    ms for a robot's thousands of frames with names of any length."""
    key = name[:MATCH_CHARS].lower()
    if len(known) > MATCH_CANDIDATES:

        def nearness(candidate: str) -> tuple[int, int]:
            return -len(os.path.commonprefix([key, candidate[:MATCH_CHARS].lower()])), abs(len(candidate) - len(name))

        known = heapq.nsmallest(MATCH_CANDIDATES, known, key=nearness)
    by_key = {candidate[:MATCH_CHARS].lower(): candidate for candidate in reversed(known)}  # the first of equal keys
    return [by_key[match] for match in difflib.get_close_matches(key, list(by_key), n=5, cutoff=0.5)]


def unknown(kind: str, name: str, known: Iterable[str]) -> NotFound:
    """A :class:`NotFound` naming ``name`` and the closest of ``known``."""
    known = list(known)
    close = close_matches(name, known)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    listing = "" if close or not known or len(known) > 40 else f"; known: {', '.join(known)}"
    shown = name if len(name) <= 200 else name[:200] + "…"  # the client's text, echoed within bounds
    return NotFound(f"unknown {kind} {shown!r}{hint}{listing}")
