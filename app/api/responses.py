"""A JSON response that serialises NumPy arrays directly (orjson), NaN and ±∞ becoming null."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import orjson
from fastapi.responses import Response

from ..errors import InvalidInput, KinserveError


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


def ensure_finite(*arrays: np.ndarray | None) -> None:
    """422 when a computed array overflowed (finite but huge inputs): JSON has no Infinity, and NaN helps nobody."""
    for arr in arrays:
        if arr is not None and not np.isfinite(arr).all():
            raise InvalidInput(
                "the result is not finite: the inputs are so large that the computation overflowed; "
                "use magnitudes in a physical range"
            )


def finite_json(content: dict[str, Any], *arrays: np.ndarray | None) -> NumpyJSONResponse:
    """A 200 JSON response once ``arrays``, the computed results behind ``content``, are checked finite."""
    ensure_finite(*arrays)
    return NumpyJSONResponse(content)


NPY = "application/x-npy"


class NotAcceptable(KinserveError):
    status_code = 406


def npy_response(array: np.ndarray) -> Response:
    """The main result array as a NumPy ``.npy`` file (``Accept: application/x-npy``): float64, C order."""
    ensure_finite(array)
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array, dtype=np.float64), allow_pickle=False)
    return Response(buffer.getvalue(), media_type=NPY)


def npy_unsupported(path: str) -> NotAcceptable:
    return NotAcceptable(f"{path} answers JSON only (it returns several fields); send Accept: application/json")
