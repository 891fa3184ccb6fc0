"""The optional binary forms: `Accept: application/x-npy` returns the main array, equal to the JSON one, and a
`Content-Type: application/x-npy` body carries the configurations, with the other fields in the query string."""

from __future__ import annotations

import io
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from ..conftest import client_with, quiet

NPY = {"accept": "application/x-npy"}
QS = [[0.1, -1.0, 1.2, 0.3, 0.5, 0.0], [0.0, -0.5, 0.4, 0.1, -0.2, 0.7]]


@pytest.mark.parametrize(
    "path,extra,field",
    [
        ("jacobian", {}, "jacobian"),
        ("jacobian", {"reference": "local", "point": [0, 0, 0.1]}, "jacobian"),
        ("velocity", {"qdot": [1, 0, 0, 0, 0, 0]}, "twist"),
        ("inverse-velocity", {"twist": [0.1, 0, 0, 0, 0, 0]}, "qdot"),
        ("torques", {"wrench": [0, 0, 10, 0, 0, 0]}, "tau"),
    ],
)
def test_npy_equals_json(client: TestClient, path: str, extra: dict, field: str) -> None:
    for body in ({"qs": QS}, {"q": QS[0]}):
        js = client.post(f"/robots/ur5/{path}", json={**body, **extra}).json()[field]
        r = client.post(f"/robots/ur5/{path}", json={**body, **extra}, headers=NPY)
        assert r.status_code == 200 and r.headers["content-type"] == "application/x-npy"
        arr = np.load(io.BytesIO(r.content), allow_pickle=False)
        assert arr.dtype == np.float64
        np.testing.assert_array_equal(arr, np.array(js))


def test_npy_fk_stacks_frames_in_request_order(client: TestClient) -> None:
    r = client.post("/robots/ur5/fk", json={"qs": QS, "frames": ["tool0", "base_link"]}, headers=NPY)
    arr = np.load(io.BytesIO(r.content))
    js = client.post("/robots/ur5/fk", json={"qs": QS, "frames": ["tool0", "base_link"]}).json()["poses"]
    assert arr.shape == (2, 2, 4, 4)
    np.testing.assert_array_equal(arr[1, 0], js[1]["tool0"]["matrix"])
    np.testing.assert_array_equal(arr[0, 1], js[0]["base_link"]["matrix"])


def test_npy_not_offered_for_conditioning(client: TestClient) -> None:
    r = client.post("/robots/ur5/conditioning", json={"q": QS[0]}, headers=NPY)
    assert r.status_code == 406 and "JSON" in r.json()["detail"]


def npy_bytes(array: np.ndarray, pickle: bool = False) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=pickle)
    return buffer.getvalue()


NPY_BODY = {"content-type": "application/x-npy"}


def npy_v1(header: bytes, data: bytes = b"", declared: int | None = None) -> bytes:
    """A version-1.0 .npy body with a hand-written header (numpy.save would refuse the odd ones); ``declared``
    overrides the header length field."""
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header) if declared is None else declared) + header + data


@pytest.mark.parametrize(
    "path,query,extra",
    [
        (
            "jacobian",
            "?reference=local&point=[0,0,0.1]&include_pose=false",
            {"reference": "local", "point": [0, 0, 0.1], "include_pose": False},
        ),
        ("jacobian", "?kind=analytical&orientation=euler_zyz", {"kind": "analytical", "orientation": "euler_zyz"}),
        ("fk", "?frames=all", {"frames": "all"}),
        ("velocity", "?qdot=[1,0,0.5,0,0,-1]&frame=wrist_2_link", {"qdot": [1, 0, 0.5, 0, 0, -1], "frame": "wrist_2_link"}),
        (
            "inverse-velocity",
            "?twist=[0.1,0,0,0,0,0]&method=dls&damping=0.05",
            {"twist": [0.1, 0, 0, 0, 0, 0], "method": "dls", "damping": 0.05},
        ),
        ("torques", "?wrench=[0,0,10,0,0,1]&gravity=true", {"wrench": [0, 0, 10, 0, 0, 1], "gravity": True}),
        ("conditioning", "?rows=translation", {"rows": "translation"}),
    ],
)
def test_npy_body_equals_json_body(client: TestClient, path: str, query: str, extra: dict) -> None:
    Q = np.array(QS)
    for array, key in ((Q, "qs"), (Q[1], "q")):
        expected = client.post(f"/robots/ur5/{path}", json={key: array.tolist(), **extra})
        r = client.post(f"/robots/ur5/{path}{query}", content=npy_bytes(array), headers=NPY_BODY)
        assert expected.status_code == 200 and r.status_code == 200, r.text
        assert r.json() == expected.json()


def test_npy_body_and_npy_answer(client: TestClient) -> None:
    Q = np.random.default_rng(5).uniform(-3, 3, (50, 6)).astype(np.float32)  # any real dtype is taken as float64
    r = client.post("/robots/ur5/jacobian", content=npy_bytes(Q), headers={**NPY_BODY, **NPY})
    J = np.load(io.BytesIO(r.content))
    js = client.post("/robots/ur5/jacobian", json={"qs": Q.astype(float).tolist()}).json()["jacobian"]
    np.testing.assert_array_equal(J, np.array(js))


@pytest.mark.parametrize(
    "query,body,status,words",
    [
        ("", b"not numpy", 422, "not a .npy file"),
        ("", npy_bytes(np.zeros((2, 5))), 422, "row has 5 values; robot 'ur5' has 6 joints"),
        ("", npy_bytes(np.zeros((2, 2, 6))), 422, "shape (2, 2, 6)"),
        ("", npy_bytes(np.zeros((0, 6))), 422, "empty"),
        ("", npy_bytes(np.array([[0, 0, np.inf, 0, 0, 0]])), 422, "non-finite value at (0, 2)"),
        ("", npy_bytes(np.array(["a", "b"])), 422, "expected real numbers"),
        ("", npy_bytes(np.zeros((100, 6)))[:300], 422, "not a .npy array"),
        ("", npy_bytes(np.array([{"a": 1}], dtype=object), pickle=True), 422, "holds object; expected real numbers"),
        ("?point=[0,0", npy_bytes(np.zeros(6)), 422, "query parameter point is not valid JSON"),
        ("?qs=[[0,0,0,0,0,0]]", npy_bytes(np.zeros(6)), 422, "drop qs from the query"),
        ("?frame=nowhere", npy_bytes(np.zeros(6)), 404, "nowhere"),
        ("?colour=red", npy_bytes(np.zeros(6)), 422, "colour"),
    ],
)
def test_npy_body_errors_name_the_problem(client: TestClient, query: str, body: bytes, status: int, words: str) -> None:
    r = client.post(f"/robots/ur5/jacobian{query}", content=body, headers=NPY_BODY)
    assert r.status_code == status, r.text
    assert words in r.text


def test_npy_body_batch_limit(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from app.config import Settings
    from app.main import create_app

    with TestClient(create_app(Settings(data_dir=tmp_path, max_batch=10))) as small:
        r = small.post("/robots/ur5/jacobian", content=npy_bytes(np.zeros((11, 6))), headers=NPY_BODY)
    assert r.status_code == 413 and "KINSERVE_MAX_BATCH" in r.json()["detail"] and "10" in r.json()["detail"]


@pytest.mark.parametrize(
    "array",
    [
        np.random.default_rng(1).uniform(-3, 3, (7, 6)),  # what numpy.save writes for float64: the fast header path
        np.random.default_rng(2).uniform(-3, 3, 6),
        np.random.default_rng(3).uniform(-3, 3, (7, 6)).astype(np.float32),  # the rest: numpy's header reader
        np.asfortranarray(np.random.default_rng(4).uniform(-3, 3, (7, 6))),
        np.random.default_rng(5).uniform(-3, 3, (7, 6)).astype(">f8"),
        np.arange(42, dtype=np.int64).reshape(7, 6),
    ],
    ids=["f8", "f8-single", "f4", "fortran", "big-endian", "int64"],
)
@pytest.mark.parametrize("version", [(1, 0), (2, 0)])
def test_npy_body_reads_what_numpy_reads(array: np.ndarray, version: tuple[int, int]) -> None:
    from app.api.requests.bodies import read_npy

    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, version=version)
    raw = buffer.getvalue()
    got = read_npy(raw, 100)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, np.load(io.BytesIO(raw)).astype(float))


@pytest.mark.parametrize("shape", [(1000, 6, 6), (6,), (3, 6), (0, 6), (2, 1, 4)])
def test_npy_answer_is_what_numpy_save_writes(shape: tuple[int, ...]) -> None:
    from app.api.answers.responses import npy_response

    array = np.random.default_rng(len(shape)).uniform(-1, 1, shape)
    buffer = io.BytesIO()
    np.save(buffer, array)
    assert npy_response(array).body == buffer.getvalue()
    assert npy_response(array.T).body == npy_response(np.ascontiguousarray(array.T)).body  # any layout in, C order out


@pytest.mark.parametrize("digits", [19, 5000])
def test_npy_header_with_an_enormous_dimension_is_a_422(client: TestClient, digits: int) -> None:
    """A float64 header whose shape has a 19- or 5000-digit dimension (int() refuses over 4300 digits): 422 with
    a bounded message, never a 500."""
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (" + b"9" * digits + b", 6), }"
    header += b" " * ((64 - (10 + len(header) + 1) % 64) % 64) + b"\n"
    r = quiet(client).post("/robots/ur5/jacobian", content=npy_v1(header), headers=NPY_BODY)
    assert r.status_code in (413, 422), r.text[:300]
    assert len(r.text) < 1000


def test_npy_header_with_negative_dimensions_is_a_422(client: TestClient) -> None:
    """shape (-1, -6): numpy's header reader accepts negative ints, and their product (6) matches 48 data bytes, so
    the length check alone would pass and reshape raise ValueError (a 500). Expected: 422 naming the shape."""
    body = npy_v1(b"{'descr': '<f8', 'fortran_order': False, 'shape': (-1, -6), }\n", b"\0" * 48)
    r = quiet(client).post("/robots/ur5/jacobian", content=body, headers=NPY_BODY)
    assert r.status_code == 422, r.text
    assert "shape" in r.json()["detail"]


@pytest.mark.parametrize(
    "body",
    [
        # numpy.save's header, its length field saying 5: numpy's reader gets "{'des" and raises tokenize.TokenError
        npy_v1(b"{'descr': '<f8', 'fortran_order': False, 'shape': (6,), }\n", b"\0" * 48, declared=5),
        npy_v1(b"{'descr\n"),  # an unterminated string
        npy_v1(b"{\n"),  # an unclosed brace
    ],
    ids=["length-lies-short", "unterminated-string", "unclosed-brace"],
)
def test_an_npy_header_that_does_not_tokenize_is_a_4xx(client: TestClient, body: bytes) -> None:
    """A header that ends inside a bracket or a string makes numpy's fallback tokenizer raise
    ``tokenize.TokenError``, none of the errors a header reader is usually expected to raise (ValueError, OSError,
    EOFError, SyntaxError). API.md: "The service never answers 500 to a client's input"."""
    r = quiet(client).post("/robots/ur5/fk", content=body, headers=NPY_BODY)
    assert 400 <= r.status_code < 500, (r.status_code, r.text)
    assert "npy" in r.json()["detail"]


@pytest.mark.parametrize(
    ("header", "data"),
    [("(True, 6)", 48), ("(True,)", 8), ("(False, 6)", 0)],
    ids=["true-rows", "true-1d", "false-rows"],
)
def test_an_npy_shape_of_booleans_is_a_4xx(client: TestClient, header: str, data: int) -> None:
    """numpy's header reader accepts ``True``/``False`` as dimensions (bool is an int subclass): the batch and
    length checks pass (True > max_batch is False, the product is 6), and ``reshape((True, 6))`` would raise
    TypeError, a 500."""
    text = "{'descr': '<f8', 'fortran_order': False, 'shape': " + header + ", }\n"
    r = quiet(client).post("/robots/ur5/fk", content=npy_v1(text.encode(), b"\0" * data), headers=NPY_BODY)
    assert 400 <= r.status_code < 500, (r.status_code, r.text)


def test_accept_prefers_json_when_the_client_ranks_npy_lower(client: TestClient) -> None:
    """`Accept: application/json, application/x-npy;q=0.1` ranks JSON first (RFC 9110 §12.5.1), and `q=0` means
    "not acceptable": both answer JSON, not the .npy form a test for the substring would pick."""
    for accept in ("application/json, application/x-npy;q=0.1", "application/x-npy;q=0, application/json"):
        r = client.post("/robots/ur5/jacobian", json={"q": [0.0] * 6}, headers={"accept": accept})
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("application/json"), accept
        assert len(r.json()["jacobian"]) == 6


def test_frames_in_the_query_of_an_npy_body_have_the_json_limit(tmp_path: Path) -> None:
    """The door (KINSERVE_MAX_FRAMES, KINSERVE_MAX_BATCH on lists) checks the `frames` list in the query string of
    an ``.npy`` request as it checks the same list in a JSON body: 413 for both."""
    frames = ["base_link", "tool0", "wrist_1_link"]
    with client_with(tmp_path, max_frames=2) as c:
        as_json = c.post("/robots/ur5/fk", json={"qs": [[0.0] * 6] * 2, "frames": frames})
        as_npy = c.post(
            "/robots/ur5/fk", content=npy_bytes(np.zeros((2, 6))), headers=NPY_BODY, params={"frames": json.dumps(frames)}
        )
    assert as_json.status_code == 413
    assert as_npy.status_code == 413, as_npy.text[:200]
    assert "KINSERVE_MAX_FRAMES" in as_npy.json()["detail"]
