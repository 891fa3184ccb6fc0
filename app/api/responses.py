"""The one serialiser of compute answers: JSON (orjson, NumPy arrays written directly) or a NumPy ``.npy`` file.

Compute routes build an :class:`Answer` of arrays with the batch axis first;
:func:`respond` checks them finite, drops the batch axis for a single `q`,
and writes JSON, or with ``Accept: application/x-npy`` the answer's main array.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import orjson
from fastapi.responses import Response

from ..errors import InvalidInput, NotAcceptable

NPY = "application/x-npy"


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot serialise {type(obj).__name__}")


class NumpyJSONResponse(Response):
    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        return orjson.dumps(content, default=_default, option=orjson.OPT_SERIALIZE_NUMPY)


@dataclass(frozen=True)
class Answer:
    """A computed answer: ``per_configuration`` fields (batch axis first: arrays, or lists of one entry per
    configuration, or None for the whole request), ``common`` fields, and the field an ``.npy`` answer holds."""

    per_configuration: dict[str, Any]
    common: dict[str, Any] = field(default_factory=dict)
    npy: str | None = None  # None: this endpoint answers JSON only


def ensure_finite(values: Any) -> None:
    """422 when a computed array overflowed (finite but huge inputs): JSON has no Infinity, and NaN helps nobody."""
    if isinstance(values, np.ndarray) and values.dtype.kind == "f" and not np.isfinite(values).all():
        raise InvalidInput(
            "the result is not finite: the inputs are so large that the computation overflowed; "
            "use magnitudes in a physical range"
        )


def respond(answer: Answer, batched: bool, npy: bool, path: str) -> Response:
    """``answer`` as the response: JSON, or the ``answer.npy`` array when the client accepts only ``.npy``."""
    for value in answer.per_configuration.values():
        ensure_finite(value)
    if npy:
        if answer.npy is None:
            raise NotAcceptable(f"{path} answers JSON only (it returns several fields); send Accept: application/json")
        array = answer.per_configuration[answer.npy]
        return npy_response(array if batched else array[0])
    content = dict(answer.common)
    for key, value in answer.per_configuration.items():
        content[key] = value if batched or value is None else value[0]
    return NumpyJSONResponse(content)


def npy_response(array: np.ndarray) -> Response:
    """An array as a NumPy ``.npy`` file (``Accept: application/x-npy``): float64, C order."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array, dtype=np.float64), allow_pickle=False)
    return Response(buffer.getvalue(), media_type=NPY)
