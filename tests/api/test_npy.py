"""The optional binary answer: `Accept: application/x-npy` returns the main array, equal to the JSON one."""

from __future__ import annotations

import io

import numpy as np
import pytest
from fastapi.testclient import TestClient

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
