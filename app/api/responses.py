"""A JSON response that serialises NumPy arrays directly (orjson), NaN and ±∞ becoming null."""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson
from fastapi.responses import Response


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
