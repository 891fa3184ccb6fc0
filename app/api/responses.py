"""A JSON response that serialises NumPy arrays directly (orjson), NaN and ±∞ becoming null."""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson
from fastapi.responses import Response

from ..errors import InvalidInput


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


def _all_finite(obj: Any) -> bool:
    if isinstance(obj, np.ndarray):
        return obj.dtype.kind not in "fc" or bool(np.isfinite(obj).all())
    if isinstance(obj, float | np.floating):
        return bool(np.isfinite(obj))
    if isinstance(obj, dict):
        return all(_all_finite(v) for v in obj.values())
    if isinstance(obj, list | tuple):
        return all(_all_finite(v) for v in obj)
    return True


def finite_json(content: dict[str, Any]) -> NumpyJSONResponse:
    """A 200 response, or 422 when a result overflowed (finite but huge inputs): JSON has no Infinity."""
    if not _all_finite(content):
        raise InvalidInput(
            "the result is not finite: the inputs are so large that the computation overflowed; use magnitudes in a physical range"
        )
    return NumpyJSONResponse(content)
