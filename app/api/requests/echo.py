"""The offending value of a validation error, as a 422 shows it: bounded text, made in bounded work.

A 422 echoes each error's ``input`` (12 items of a list, 200 characters at most, then "…"). A body parsed in a
worker process (:mod:`app.api.requests.parsing`) sends its errors back with each input already made its text
(:class:`Echo`): the value itself may be a list of millions of numbers, as slow to send as to parse.
"""

from __future__ import annotations

import reprlib
from dataclasses import dataclass
from typing import Any

from fastapi.exceptions import RequestValidationError

ECHO_CHARS = 200
SHORT = reprlib.Repr()  # bounded work however big the value is
SHORT.maxlist = SHORT.maxdict = SHORT.maxtuple = 12
SHORT.maxstring = SHORT.maxother = ECHO_CHARS


@dataclass(frozen=True)
class Echo:
    """An input already made its text (:func:`echo`)."""

    text: str


def echo(value: Any) -> str:
    """The text a 422 shows for an offending value."""
    if isinstance(value, Echo):
        return value.text
    text = SHORT.repr(value)
    return text if len(text) <= ECHO_CHARS else text[:ECHO_CHARS] + "…"


def echoed(exc: RequestValidationError) -> RequestValidationError:
    """The same errors with every input made its text: small to send to another process."""
    return RequestValidationError([{**e, "input": Echo(echo(e["input"]))} if "input" in e else e for e in exc.errors()])
