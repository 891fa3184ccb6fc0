"""Red-team findings: each test reproduces one defect found by probing as a hostile client or a careful user,
and asserts the behaviour the contract (shared/API.md) asks for. Numbers come from an independent source
(the reference module, numpy, or plain arithmetic)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from fastapi.testclient import TestClient

JSON_FINITE_MSG = "not finite"
HUGE = 1.7e308  # finite, inside every limit; two of them along one axis overflow to inf


def npy_bytes(header: str, data: bytes) -> bytes:
    """A version-1.0 .npy file with a hand-written header (numpy.save would refuse the odd ones)."""
    h = header.encode("latin1")
    h += b" " * (16 - (10 + len(h) + 1) % 16) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h + data


def load_dh(client: TestClient, name: str, links: list[dict]) -> str:
    r = client.post("/robots", json={"dh": {"name": name, "convention": "standard", "links": links}})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def two_prismatic_on_one_axis(client: TestClient) -> str:
    """Two prismatic joints sliding along the same z axis: the tool is at z = q1 + q2."""
    return load_dh(client, "slides", [{"type": "prismatic", "a": 0, "alpha": 0}] * 2)


def test_npy_header_with_negative_dimensions_is_a_422(client: TestClient) -> None:
    """shape (-1, -6): numpy's header reader accepts negative ints; their product (6) matches 48 data bytes, so the
    length check passes and reshape raises ValueError -> 500. Expected: 422 naming the shape."""
    body = npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (-1, -6), }", b"\0" * 48)
    r = client.post("/robots/ur5/jacobian", content=body, headers={"content-type": "application/x-npy"})
    assert r.status_code == 422, r.text
    assert "shape" in r.json()["detail"]


@pytest.mark.parametrize(
    "path,extra",
    [
        ("conditioning", {}),
        ("conditioning", {"reference": "spatial"}),
        ("inverse-velocity", {"twist": [1, 0, 0, 0, 0, 0]}),
        ("inverse-velocity", {"twist": [1, 0, 0, 0, 0, 0], "method": "dls", "damping": 0.1}),
    ],
)
def test_svd_of_an_overflowed_jacobian_is_a_422_not_500(client: TestClient, path: str, extra: dict) -> None:
    """Finite joint values (prismatic, unbounded) whose poses overflow: J holds inf/NaN and numpy's SVD raises
    LinAlgError ('SVD did not converge') -> 500. Expected: the same 422 the other endpoints give
    ('the result is not finite ...'). A 3-DoF chain: 2 slides on z, then a revolute joint whose column mixes in p."""
    rid = load_dh(client, "slides3", [{"type": "prismatic", "a": 0, "alpha": 0}] * 2 + [{"a": 0.1, "alpha": 0.2}])
    r = client.post(f"/robots/{rid}/{path}", json={"q": [HUGE, HUGE, 0.0], **extra})
    assert r.status_code == 422, r.text
    assert JSON_FINITE_MSG in r.text


@pytest.mark.parametrize("path,extra", [("fk", {}), ("fk", {"frames": "all"}), ("jacobian", {}), ("jacobian", {"reference": "local"})])
def test_overflowed_pose_is_not_answered_as_null(client: TestClient, path: str, extra: dict) -> None:
    """At q = [1.7e308, 1.7e308] the tool is at z = inf. orjson writes inf as null, and ensure_finite only looks at
    ndarray fields, not at the pose dicts: the answer is 200 with "matrix": [..., null] (schema: numbers).
    The .npy form of the same request answers 422. Expected: 422 like every other overflow."""
    rid = two_prismatic_on_one_axis(client)
    assert HUGE + HUGE == np.inf  # the true z is not representable
    r = client.post(f"/robots/{rid}/{path}", json={"q": [HUGE, HUGE], **extra})
    assert r.status_code == 422, r.text[:300]
    assert JSON_FINITE_MSG in r.text
