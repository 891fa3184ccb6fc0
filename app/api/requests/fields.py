"""Unknown fields of a request body, found before validation and reported a few at a time.

pydantic reports every key a ``extra="forbid"`` model does not know as one error, and building the error list
costs about 3 µs an error: a 5 MB body of 400 000 made-up keys kept the event loop for 4.4 s and answered a
48 MB 422. :func:`unknown_fields` walks the parsed JSON along the model's fields (nested models and lists of
them included), in time linear in the keys, and names at most :data:`SHOWN` of them.
"""

from __future__ import annotations

import types
from collections.abc import Awaitable, Callable
from functools import cache
from typing import Annotated, Any, Union, get_args, get_origin

import orjson
from fastapi import Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel

SHOWN = 10  # unknown fields named in one 422


@cache
def _nested(model: type[BaseModel]) -> dict[str, tuple[type[BaseModel], bool]]:
    """Per field of ``model`` whose value is one model (or a list of one model): that model and whether a list."""
    out: dict[str, tuple[type[BaseModel], bool]] = {}
    for name, field in model.model_fields.items():
        found: list[tuple[type[BaseModel], bool]] = []

        def visit(t: Any, in_list: bool, found: list[tuple[type[BaseModel], bool]] = found) -> None:
            origin = get_origin(t)
            if origin is Annotated:
                visit(get_args(t)[0], in_list)
            elif origin in (Union, types.UnionType):
                for arg in get_args(t):
                    visit(arg, in_list)
            elif origin is list:
                visit(get_args(t)[0], True)
            elif isinstance(t, type) and issubclass(t, BaseModel):
                found.append((t, in_list))

        visit(field.annotation, False)
        if len(found) == 1:
            out[name] = found[0]
    return out


@cache
def _keys(model: type[BaseModel]) -> tuple[list[str], frozenset[str], bool]:
    """``model``'s fields as a body writes them (aliases), as a set, and whether it forbids other keys (looked up once
    per model: ``model_fields`` costs microseconds a call, once per object of a body of thousands)."""
    fields = [info.alias or name for name, info in model.model_fields.items()]
    return fields, frozenset(fields), model.model_config.get("extra") == "forbid"


def unknown_fields(model: type[BaseModel], data: Any, loc: tuple[str | int, ...] = ()) -> list[dict[str, Any]]:
    """Validation errors (pydantic's ``extra_forbidden`` form) for at most SHOWN unknown keys of ``data`` and of the
    objects nested in it, plus one error counting the rest and listing the fields expected there."""
    errors: list[dict[str, Any]] = []
    _walk(model, data, loc, errors)
    return errors


def _walk(model: type[BaseModel], data: Any, loc: tuple[str | int, ...], errors: list[dict[str, Any]]) -> None:
    if not isinstance(data, dict) or len(errors) >= SHOWN:
        return
    fields, known, forbid = _keys(model)
    if forbid:
        extra = [key for key in data if key not in known]
        room = SHOWN - len(errors)
        for key in extra[:room]:
            errors.append({"type": "extra_forbidden", "loc": (*loc, key), "msg": "Extra inputs are not permitted", "input": data[key]})
        if len(extra) > room:
            msg = f"{len(extra)} unknown fields here; the fields are {', '.join(fields)}"
            errors.append({"type": "extra_forbidden", "loc": loc, "msg": msg, "input": {}})
            return
    for name, (nested, many) in _nested(model).items():
        value = data.get(name)
        if many and isinstance(value, list):
            for i, item in enumerate(value):
                if len(errors) >= SHOWN:
                    return
                _walk(nested, item, (*loc, name, i), errors)
        else:
            _walk(nested, value, (*loc, name), errors)


def known_fields(model: type[BaseModel]) -> Callable[[Request], Awaitable[None]]:
    """A route dependency for a body FastAPI validates as ``model``: 422 for unknown fields before it does
    (FastAPI solves a route's dependencies before its body, and reads the body once)."""

    async def check(request: Request) -> None:
        try:
            data = orjson.loads(await request.body())
        except orjson.JSONDecodeError:
            return  # FastAPI answers a body that is not JSON
        errors = unknown_fields(model, data)
        if errors:
            raise RequestValidationError([{**e, "loc": ("body", *e["loc"])} for e in errors])

    return check
