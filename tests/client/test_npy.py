"""The client's ``.npy`` reader answers what ``numpy.load`` answers, for every layout ``numpy.save`` writes, and
refuses what is not a plain ``.npy`` array."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest

from kinserve.npy import from_npy, to_npy

RNG = np.random.default_rng(5)


def saved(array: Any, version: tuple[int, int] | None = None) -> bytes:
    buffer = io.BytesIO()
    if version is None:
        np.save(buffer, array)
    else:
        np.lib.format.write_array(buffer, np.asarray(array), version=version)
    return buffer.getvalue()


@pytest.mark.parametrize(
    "array",
    [
        RNG.normal(size=(1000, 6, 6)),  # a Jacobian batch
        RNG.normal(size=6),
        np.asfortranarray(RNG.normal(size=(7, 3))),
        RNG.integers(-5, 5, size=(4, 2)).astype(np.int32),
        (RNG.normal(size=5) > 0),  # the /collisions flags' kind
        np.zeros((0, 6)),
        np.float64(2.5),
        RNG.normal(size=(3, 4)).astype(">f8"),  # big-endian
    ],
    ids=["jacobians", "vector", "fortran", "int32", "bool", "empty", "scalar", "big-endian"],
)
@pytest.mark.parametrize("kind", [bytes, bytearray])
def test_reads_what_numpy_load_reads(array: Any, kind: type) -> None:
    payload = kind(saved(array))
    expected = np.load(io.BytesIO(bytes(payload)), allow_pickle=False)
    got = from_npy(payload)
    assert got.dtype == expected.dtype and got.shape == expected.shape
    assert np.array_equal(got, expected)
    assert got.flags.writeable
    if got.size:
        first = (0,) * got.ndim
        got[first] = not got[first] if got.dtype == bool else got[first] + 1
        # a bytes payload stays as it was; a bytearray's is the array's memory
        assert (bytes(payload) != saved(array)) if kind is bytearray else (bytes(payload) == saved(array))


def test_reads_version_2_and_3_headers() -> None:
    array = RNG.normal(size=(2, 3))
    for version in ((2, 0), (3, 0)):
        assert np.array_equal(from_npy(saved(array, version)), array)


def test_a_bytearray_payload_is_not_copied() -> None:
    payload = bytearray(saved(np.arange(12.0).reshape(3, 4)))
    array = from_npy(payload)
    payload[-8:] = np.float64(-1.0).tobytes()
    assert array[2, 3] == -1.0


def test_writes_float64_in_c_order() -> None:
    payload = to_npy(np.asfortranarray(np.arange(6, dtype=np.int64).reshape(2, 3)))
    back = np.load(io.BytesIO(payload), allow_pickle=False)
    assert back.dtype == np.float64 and back.flags.c_contiguous
    assert np.array_equal(back, np.arange(6.0).reshape(2, 3))


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (b'{"detail": "not found"}', "not a .npy payload"),
        (saved(np.array([{"a": 1}], dtype=object)), "Python objects"),
        (saved(np.arange(4.0))[:-8], "holds 24 bytes of data"),
        (saved(np.arange(4.0)) + b"\0" * 8, "holds 40 bytes of data"),
    ],
    ids=["json", "objects", "short", "long"],
)
def test_refuses_what_is_not_a_plain_npy_array(payload: bytes, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        from_npy(payload)
