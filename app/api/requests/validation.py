"""The 422 of a body that does not fit its model: one list of problems, each naming its field, for the POST routes
(the app's handler of ``RequestValidationError``) and the stream's error messages alike."""

from __future__ import annotations

import re
from typing import Any

from fastapi.exceptions import RequestValidationError

from .echo import echo
from .schemas import ChoiceError

MAX_ERRORS = 50  # validation problems listed in one 422
MAX_LOC_CHARS = 100  # characters of one location part (a key a client made up) in a 422


def _short(part: object) -> object:
    return part if not isinstance(part, str) or len(part) <= MAX_LOC_CHARS else part[:MAX_LOC_CHARS] + "…"


# pydantic names the branch of a union in an error's location ('list[float]', "literal['all']"); the documented
# location is the request's own path (['body', 'q', 3], 'q.3'), so branches move to the message
UNION_BRANCH = re.compile(r"[a-z][a-z_-]*\[.*\]")


def request_location(loc: tuple[Any, ...]) -> tuple[list[Any], list[str]]:
    """(the location in the request, the union branches it went through) of a validation error."""
    path = [p for p in loc if not (isinstance(p, str) and UNION_BRANCH.fullmatch(p))]
    return path, [p for p in loc if isinstance(p, str) and UNION_BRANCH.fullmatch(p)]


def validation_detail(exc: RequestValidationError) -> list[dict[str, Any]]:
    """The ``detail`` of a 422: at most ``MAX_ERRORS`` problems, each with its location, field, message and input."""
    errors = []
    found = exc.errors()
    for err in found[:MAX_ERRORS]:
        path, branches = request_location(tuple(err.get("loc", ())))
        where = [_short(p) for p in path]  # a made-up key is a location too: bounded
        msg = str(err.get("msg", ""))[:2000]
        msg = msg if not branches else f"as {branches[-1]}: {msg}"
        cause = (err.get("ctx") or {}).get("error")
        if isinstance(cause, ChoiceError):  # a check across fields: located at the field it names
            where = [*where, cause.field]
        field = ".".join(str(p) for p in where if p != "body")
        item = {"loc": where, "field": field, "msg": msg, "type": err.get("type", "")}
        if "input" in err:
            item["input"] = echo(err["input"])  # bounded work however big the offending value is
        errors.append(item)
    if len(found) > MAX_ERRORS:
        more = f"and {len(found) - MAX_ERRORS} more problems (the first {MAX_ERRORS} are listed)"
        errors.append({"loc": ["body"], "field": "", "msg": more, "type": "too_many_errors"})
    return errors
