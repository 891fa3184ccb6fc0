"""POST /robots/package: the panda's own URDF, SRDF and meshes uploaded as an archive compute, collide and look
exactly like the built-in ``panda`` built from the same files; the meshes are served byte for byte, the id is
of the content (not of the archive's format), and the robot outlives a restart with its meshes."""

from __future__ import annotations

import gzip
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

from ..packages import LINK3, installed, panda, targz_bytes, zip_bytes
from .test_visual_routes import on_the_wire

PANDA_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.02]
PANDA_FOLDED = [0.0, 0.3, 0.0, -3.0, 0.0, 0.5, 0.0, 0.0]  # forearm folded back onto the shoulder (tests/api/test_collisions.py)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("packages") / "data"


@pytest.fixture(scope="module")
def client(data_dir: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(data_dir=data_dir))) as c:
        yield c


@pytest.fixture(scope="module")
def loaded(client: TestClient) -> dict[str, Any]:
    r = client.post("/robots/package", files={"file": ("panda.zip", zip_bytes(panda("erd")))})
    assert r.status_code == 201, r.text
    return r.json()  # type: ignore[no-any-return]


def post(client: TestClient, path: str, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def test_a_package_computes_like_the_built_in_robot_of_the_same_urdf(client: TestClient, loaded: dict[str, Any]) -> None:
    builtin = client.get("/robots/panda").json()
    assert loaded["joints"] == builtin["joints"] and loaded["frames"] == builtin["frames"]
    qs = np.random.default_rng(3).uniform(-1.5, 1.5, (5, loaded["dof"])).tolist()
    frames = ["panda_link4", "panda_hand_tcp", "panda_leftfinger"]
    ours = post(client, f"/robots/{loaded['id']}/fk", {"qs": qs, "frames": frames})["poses"]
    theirs = post(client, "/robots/panda/fk", {"qs": qs, "frames": frames})["poses"]
    for a, b in zip(ours, theirs, strict=True):
        for frame in frames:
            np.testing.assert_allclose(a[frame]["matrix"], b[frame]["matrix"], rtol=0, atol=1e-12)
    body = {"qs": qs, "frame": "panda_hand_tcp", "reference": "local"}
    ours_J = post(client, f"/robots/{loaded['id']}/jacobian", body)["jacobian"]
    np.testing.assert_allclose(ours_J, post(client, "/robots/panda/jacobian", body)["jacobian"], rtol=0, atol=1e-12)


def test_a_package_with_its_srdf_has_the_built_in_collision_model_and_answers(client: TestClient, loaded: dict[str, Any]) -> None:
    assert loaded["has_meshes"] is True
    # the built-in panda reads the same SRDF's disabled pairs: 17 shapes, 123 pairs between moving bodies, 44 left
    assert loaded["collision"] == client.get("/robots/panda").json()["collision"] == {"geometries": 17, "pairs": 44, "pairs_from": "srdf"}
    assert "arm" in loaded["groups"] and "default" in loaded["named_poses"]  # the SRDF's own
    for q in (PANDA_FOLDED, PANDA_READY):
        body = {"q": q, "distance": True}
        ours = post(client, f"/robots/{loaded['id']}/collisions", body)
        theirs = post(client, "/robots/panda/collisions", body)
        assert ours["in_collision"] == theirs["in_collision"] and ours["pairs"] == theirs["pairs"]
        assert ours["min_distance"] == pytest.approx(theirs["min_distance"], abs=1e-9)
    folded = post(client, f"/robots/{loaded['id']}/collisions", {"q": PANDA_FOLDED})
    assert folded["in_collision"] and {"a": "panda_link1", "b": "panda_link6"} in folded["pairs"]
    assert not post(client, f"/robots/{loaded['id']}/collisions", {"q": PANDA_READY})["in_collision"]


def test_meshes_and_urdf_are_served_with_the_archive_bytes(client: TestClient, loaded: dict[str, Any]) -> None:
    robot = loaded["id"]
    expected = installed("package://" + LINK3).read_bytes()
    r = client.get(f"/robots/{robot}/meshes/{LINK3}")
    assert r.status_code == 200 and r.headers["content-type"] == "model/stl" and r.content == expected
    dae = "example-robot-data/robots/panda_description/meshes/visual/hand.dae"
    r = client.get(f"/robots/{robot}/meshes/{dae}")
    assert r.headers["content-type"] == "model/vnd.collada+xml" and r.content == installed("package://" + dae).read_bytes()
    part = client.get(f"/robots/{robot}/meshes/{LINK3}", headers={"Range": "bytes=80-99"})
    assert part.status_code == 206 and part.content == expected[80:100]
    assert part.headers["content-range"] == f"bytes 80-99/{len(expected)}"
    past = client.get(f"/robots/{robot}/meshes/{LINK3}", headers={"Range": f"bytes={len(expected)}-"})
    assert past.status_code == 416
    urdf = client.get(f"/robots/{robot}/urdf")
    assert urdf.status_code == 200 and urdf.headers["content-type"].startswith("application/xml")
    assert urdf.content == panda("erd")["example-robot-data/robots/panda_description/urdf/panda.urdf"]
    for path in ("example-robot-data/robots/panda_description/urdf/panda.urdf", "../../etc/passwd", "meshes/collision/link3.stl"):
        assert client.get(f"/robots/{robot}/meshes/{path}").status_code == 404, path


def test_a_packages_meshes_and_urdf_go_out_gzip_compressed_and_ranges_as_they_are(client: TestClient, loaded: dict[str, Any]) -> None:
    robot = loaded["id"]
    dae = "example-robot-data/robots/panda_description/meshes/visual/hand.dae"
    for path in (LINK3, dae):
        expected = installed("package://" + path).read_bytes()
        r, sent = on_the_wire(client, f"/robots/{robot}/meshes/{path}", **{"Accept-Encoding": "gzip"})
        assert r.headers["content-encoding"] == "gzip" and r.headers["vary"] == "Accept-Encoding", path
        assert gzip.decompress(sent) == expected and r.headers["content-length"] == str(len(sent)) and len(sent) * 2 < len(expected)
        r, sent = on_the_wire(client, f"/robots/{robot}/meshes/{path}", **{"Accept-Encoding": "gzip", "Range": "bytes=80-99"})
        assert r.status_code == 206 and "content-encoding" not in r.headers and sent == expected[80:100]
    r, sent = on_the_wire(client, f"/robots/{robot}/urdf", **{"Accept-Encoding": "gzip"})
    assert gzip.decompress(sent) == panda("erd")["example-robot-data/robots/panda_description/urdf/panda.urdf"]


@pytest.mark.parametrize("layout", ["package_xml", "relative", "file"])
def test_mesh_uris_resolve_by_package_xml_and_relative_to_the_urdf(client: TestClient, layout: str) -> None:
    files = panda(layout)
    r = client.post("/robots/package", files={"file": ("panda.tar.gz", targz_bytes(files))})
    assert r.status_code == 201, r.text
    summary = r.json()
    assert summary["collision"] == {"geometries": 17, "pairs": 44, "pairs_from": "srdf"} and summary["has_meshes"]
    key = {"package_xml": "franka_description/meshes/collision/link3.stl", "relative": "meshes/collision/link3.stl", "file": "meshes/collision/link3.stl"}[layout]
    mesh = client.get(f"/robots/{summary['id']}/meshes/{key}")
    assert mesh.status_code == 200 and mesh.content == installed("package://" + LINK3).read_bytes()
    assert post(client, f"/robots/{summary['id']}/collisions", {"q": PANDA_FOLDED})["in_collision"]


def test_the_id_is_of_the_content_not_of_the_container(client: TestClient, loaded: dict[str, Any]) -> None:
    files = panda("erd")
    again = client.post("/robots/package", files={"file": ("panda.tar.gz", targz_bytes(files))})
    assert again.status_code == 200 and again.json()["id"] == loaded["id"]  # the same files, as tar.gz: the same robot
    name = "example-robot-data/robots/panda_description/meshes/collision/link5.stl"
    changed = dict(files)
    changed[name] = changed[name][:-1] + bytes([changed[name][-1] ^ 1])  # one bit of one mesh
    other = client.post("/robots/package", files={"file": ("panda.zip", zip_bytes(changed))})
    assert other.status_code == 201 and other.json()["id"] != loaded["id"]
    without_srdf = client.post("/robots/package", files={"file": ("panda.zip", zip_bytes(panda("erd", srdf=False)))})
    assert without_srdf.status_code == 201 and without_srdf.json()["id"] not in (loaded["id"], other.json()["id"])
    assert without_srdf.json()["collision"]["pairs_from"] == "adjacent+sampled"
    locked = client.post(
        "/robots/package",
        files={"file": ("panda.zip", zip_bytes(files))},
        data={"urdf": "example-robot-data/robots/panda_description/urdf/panda.urdf", "locked_joints": '{"panda_finger_joint1": 0.01}'},
    )
    assert locked.status_code == 201 and locked.json()["dof"] == loaded["dof"] - 1 and locked.json()["id"] != loaded["id"]
    assert client.delete(f"/robots/{other.json()['id']}").status_code == 204


def test_a_package_robot_outlives_a_restart_with_its_meshes_and_collisions(client: TestClient, loaded: dict[str, Any], data_dir: Path) -> None:
    shutil.rmtree(data_dir / "mesh-cache")  # this process's copies gone: the new one reads the store's blobs
    with TestClient(create_app(Settings(data_dir=data_dir))) as fresh:
        summary = fresh.get(f"/robots/{loaded['id']}").json()
        assert summary["collision"] == loaded["collision"] and summary["has_meshes"] is True
        folded = post(fresh, f"/robots/{loaded['id']}/collisions", {"q": PANDA_FOLDED})
        assert folded["in_collision"] and {"a": "panda_link1", "b": "panda_link6"} in folded["pairs"]
        assert fresh.get(f"/robots/{loaded['id']}/meshes/{LINK3}").content == installed("package://" + LINK3).read_bytes()


def test_delete_removes_a_package_robot_and_its_mesh_blobs(data_dir: Path, tmp_path: Path) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path / "data"))) as c:
        robot = c.post("/robots/package", files={"file": ("p.zip", zip_bytes(panda("relative")))}).json()["id"]
        blobs = tmp_path / "data" / "blobs" / robot
        assert len(list(blobs.iterdir())) == 19  # 9 collision STL and 10 visual COLLADA files (the two fingers share one)
        assert c.delete(f"/robots/{robot}").status_code == 204
        assert not blobs.exists()
        assert c.get(f"/robots/{robot}/meshes/meshes/collision/link3.stl").status_code == 404
        assert c.get(f"/robots/{robot}").status_code == 404
