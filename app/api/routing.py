"""How request bodies are read: JSON with orjson, and for compute routes optionally a NumPy ``.npy`` array.

orjson parses a big `qs` 6× faster than the standard library, and refuses NaN
and Infinity literals, as the contract does: such a body answers 422 like any
other malformed JSON.

A compute request may instead send its configurations as a ``.npy`` file
(``Content-Type: application/x-npy``): a (dof,) array is `q`, a (B, dof)
array is `qs`, and every other field of the JSON body goes in the query
string. A value starting with ``[`` or ``{`` is decoded as JSON (``point``,
``wrench``, ``rows`` lists); anything else is passed as the string it is, which
the field's type converts (``include_pose=false``, ``damping=0.05``) or keeps
(``frame=tool0``). Parsing and validating 1000 configurations from JSON costs
more than computing their Jacobians; the array arrives ready to use.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Coroutine, Mapping
from typing import Any

import numpy as np
import orjson
from fastapi import Request, Response
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from starlette.types import Message

from ..errors import InvalidInput
from .responses import NPY
from .schemas import NPY_REQUEST_DOCS

NPY_MAGIC = b"\x93NUMPY"


class OrjsonRequest(Request):
    """A request whose ``json()`` is orjson's, or the fields an ``.npy`` request stands for."""

    def __init__(self, *args: Any, fields: dict[str, Any] | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if fields is not None:
            self._json = fields

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = orjson.loads(await self.body())
        return self._json


class OrjsonRoute(APIRoute):
    accepts_npy = False

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        accepts_npy = self.accepts_npy

        async def orjson_handler(request: Request) -> Response:
            if not (accepts_npy and request.headers.get("content-type", "").split(";")[0].strip() == NPY):
                return await handler(OrjsonRequest(request.scope, request.receive))
            body = await request.body()
            try:
                fields = npy_fields(body, request.query_params)
            except InvalidInput as exc:
                return JSONResponse({"detail": exc.message}, status_code=exc.status_code)
            # FastAPI reads bodies of JSON content types only: present the fields as the JSON body they stand for.
            headers = [(k, v) for k, v in request.scope["headers"] if k != b"content-type"]
            scope = {**request.scope, "headers": [*headers, (b"content-type", b"application/json")]}

            async def replay() -> Message:
                return {"type": "http.request", "body": body, "more_body": False}

            return await handler(OrjsonRequest(scope, replay, fields=fields))

        return orjson_handler


class ComputeRoute(OrjsonRoute):
    """A compute route: JSON bodies, or the configurations as an ``.npy`` body with the other fields in the query."""

    accepts_npy = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        extra = kwargs.get("openapi_extra") or {}
        kwargs["openapi_extra"] = {**extra, **NPY_REQUEST_DOCS}
        super().__init__(*args, **kwargs)


def npy_fields(body: bytes, query: Mapping[str, str]) -> dict[str, Any]:
    """The JSON body an ``.npy`` request stands for: the array as `q` (1-D) or `qs` (2-D), the query as the rest."""
    if not body.startswith(NPY_MAGIC):
        raise InvalidInput("the application/x-npy body is not a .npy file (no \\x93NUMPY header); send the output of numpy.save")
    try:
        array = np.load(io.BytesIO(body), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InvalidInput(f"the application/x-npy body is not a .npy array ({exc}); send the output of numpy.save") from None
    if not isinstance(array, np.ndarray) or array.dtype.kind not in "fiu":
        raise InvalidInput(
            f"the .npy body holds {getattr(array, 'dtype', type(array).__name__)}; expected real numbers (float64)"
        )
    if array.ndim not in (1, 2):
        raise InvalidInput(f"the .npy body has shape {array.shape}; expected (dof,) for q or (B, dof) for qs")
    fields: dict[str, Any] = {}
    for name, value in query.items():
        if name in ("q", "qs"):
            raise InvalidInput(f"with an application/x-npy body the body is the configurations; drop {name} from the query")
        if value[:1] in ("[", "{"):
            try:
                fields[name] = orjson.loads(value)
            except orjson.JSONDecodeError as exc:
                raise InvalidInput(f"query parameter {name} is not valid JSON ({exc}): {value[:200]!r}") from None
        else:
            fields[name] = value
    fields["q" if array.ndim == 1 else "qs"] = np.asarray(array, dtype=float)
    return fields
