"""``.npy`` bodies and answers (``application/x-npy``): arrays to bytes and back, as ``numpy.save`` and
``numpy.load`` would, without ``numpy.load``'s detour through a file object (0.4 ms for a 1000-configuration
Jacobian batch, 288 KB, against 0.04 ms here: the header parsed by ``numpy.lib.format``, the data taken as it is).
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
import numpy.lib.format as npy_format
import numpy.typing as npt

MAGIC = b"\x93NUMPY"


def to_npy(array: npt.ArrayLike) -> bytes:
    """``numpy.save`` of ``array`` as float64, C order."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array, dtype=np.float64), allow_pickle=False)
    return buffer.getvalue()


def from_npy(payload: bytes | bytearray) -> npt.NDArray[Any]:
    """The array of a ``.npy`` payload, writable, as ``numpy.load(…, allow_pickle=False)`` returns it: a view of a
    ``bytearray`` payload (nothing copied), a copy of the data of a ``bytes`` one. ``ValueError`` for a payload that
    is not a ``.npy`` array of plain numbers, or whose length is not its header's."""
    if not payload.startswith(MAGIC) or len(payload) < 10:
        raise ValueError(f"not a .npy payload (no \\x93NUMPY header): {bytes(payload[:20])!r}")
    major = payload[6]
    if major not in (1, 2):
        return np.load(io.BytesIO(payload), allow_pickle=False)  # type: ignore[no-any-return]  # 3.0: a UTF-8 header
    size_bytes = 2 if major == 1 else 4
    offset = 8 + size_bytes + int.from_bytes(payload[8 : 8 + size_bytes], "little")
    head = io.BytesIO(bytes(payload[:offset]))
    npy_format.read_magic(head)
    read_header = npy_format.read_array_header_1_0 if major == 1 else npy_format.read_array_header_2_0
    shape, fortran, dtype = read_header(head)
    if dtype.hasobject:
        raise ValueError(f"the .npy payload holds Python objects ({dtype}): not loaded")
    count = math.prod(shape)
    if len(payload) - offset != count * dtype.itemsize:
        raise ValueError(f"the .npy payload declares {shape} of {dtype} and holds {len(payload) - offset} bytes of data")
    array = np.frombuffer(payload, dtype=dtype, count=count, offset=offset)
    if isinstance(payload, bytes):
        array = array.copy()
    return array.reshape(shape, order="F" if fortran else "C")
