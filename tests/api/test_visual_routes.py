"""GET /robots/{id}/urdf and /robots/{id}/meshes/{path}: only the built-in URDF robots' own visual meshes are served."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from fastapi.testclient import TestClient

from app.registry.catalog import catalog
from app.registry.visual import mesh_files, visual_mesh_uris

UR5_BASE = "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
PANDA_HAND = "example-robot-data/robots/panda_description/meshes/visual/hand.dae"


def test_the_urdf_of_a_built_in_is_its_file(client: TestClient) -> None:
    r = client.get("/robots/ur5/urdf")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("application/xml")
    assert r.content == catalog()["ur5"].path.read_bytes()
    uris = {m.get("filename") for m in ET.fromstring(r.content).iterfind(".//visual/geometry/mesh")}
    assert {u.removeprefix("package://") for u in uris} == set(mesh_files("ur5"))  # every visual mesh resolves


def test_every_listed_mesh_is_served_with_its_type(client: TestClient) -> None:
    for robot, kind in (("ur5", "model/vnd.collada+xml"), ("panda", "model/vnd.collada+xml")):
        for key, path in mesh_files(robot).items():
            r = client.get(f"/robots/{robot}/meshes/{key}")
            assert r.status_code == 200, key
            assert r.headers["content-type"] == kind
            assert r.content == path.read_bytes()
    stl = next(k for k in mesh_files("so100") if k.endswith(".stl"))
    assert client.get(f"/robots/so100/meshes/{stl}").headers["content-type"] == "model/stl"
    assert client.head(f"/robots/ur5/meshes/{UR5_BASE}").status_code == 200


@pytest.mark.parametrize(
    "path",
    [
        "%2e%2e/%2e%2e/%2e%2e/etc/passwd",
        "example-robot-data/robots/ur_description/meshes/ur5/visual/%2e%2e/%2e%2e/%2e%2e/urdf/ur5_robot.urdf",
        "example-robot-data%2f..%2f..%2fpin",
        "%2fetc%2fpasswd",
        "/etc/passwd",
        "example-robot-data/robots/ur_description/meshes/ur10/collision/base.stl",  # another robot's collision mesh
        "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",  # a package file, not a mesh
        PANDA_HAND,  # another robot's mesh
        "UR5_BASE".lower(),
        UR5_BASE.upper(),
        UR5_BASE + "%00.png",
    ],
)
def test_anything_not_on_the_list_is_404(client: TestClient, path: str) -> None:
    r = client.get(f"/robots/ur5/meshes/{path}")
    assert r.status_code == 404, (path, r.status_code)
    assert "has no mesh" in r.json()["detail"]


def test_robots_without_meshes_answer_404(client: TestClient) -> None:
    for path in ("/robots/puma560/urdf", f"/robots/puma560/meshes/{UR5_BASE}", "/robots/nothing/urdf"):
        r = client.get(path)
        assert r.status_code == 404, path
        assert "only the built-in URDF robots" in r.json()["detail"]
    loaded = client.post("/robots", json={"dh": {"name": "p2", "links": [{"type": "revolute", "a": 1, "alpha": 0}]}}).json()
    assert client.get(f"/robots/{loaded['id']}/meshes/{UR5_BASE}").status_code == 404
    urdf = client.post("/robots", json={"urdf": catalog()["ur5"].path.read_text()}).json()  # the same URDF, uploaded
    assert client.get(f"/robots/{urdf['id']}/urdf").status_code == 404
    assert client.get(f"/robots/{urdf['id']}/meshes/{UR5_BASE}").status_code == 404


def test_built_ins_whose_meshes_are_not_shipped_answer_a_clear_404(client: TestClient) -> None:
    """go1's URDF names meshes, but only the curated arms' are shipped: the mesh route says so (never a 500), the
    URDF is still served, and the summary's has_meshes tells the page to draw link frames instead."""
    go1 = catalog()["go1"]
    uri = visual_mesh_uris(go1.path)[0].removeprefix("package://")
    r = client.get(f"/robots/go1/meshes/{uri}")
    assert r.status_code == 404
    assert "go1" in r.json()["detail"] and "only the curated arms' meshes are shipped" in r.json()["detail"]
    assert client.get("/robots/go1/urdf").content == go1.path.read_bytes()
    assert client.get("/robots/go1").json()["has_meshes"] is False
    assert client.get("/robots/ur5").json()["has_meshes"] is True
    assert client.get("/robots/puma560").json()["has_meshes"] is False
