"""GET /robots/{id}/urdf and /robots/{id}/meshes/{path}: only the built-in URDF robots' own visual meshes are served,
byte ranges of them too (every refused range answered in JSON), and behind a token no shared cache may keep them."""

from __future__ import annotations

import gzip
import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.registry.catalog import catalog
from app.registry.visual import mesh_files, visual_mesh_uris

from ..conftest import client_with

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


# ----------------------------------------------------------------------------- byte ranges
@pytest.mark.parametrize(
    ("range_header", "status"),
    [("bytes=abc", 400), ("items=0-1", 400), ("bytes=5-1", 400), ("bytes=99999999-", 416)],
    ids=["not-numbers", "other-unit", "reversed", "past-the-end"],
)
def test_a_bad_range_on_a_mesh_answers_json_detail(client: TestClient, range_header: str, status: int) -> None:
    """API.md, Errors: "Every error answers JSON {"detail": …}", a Range the route cannot serve too (Starlette's
    FileResponse answers those with text/plain: "Malformed range header.", or an empty 416)."""
    assert UR5_BASE in mesh_files("ur5")
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": range_header})
    assert r.status_code == status
    assert r.headers["content-type"].startswith("application/json"), (r.headers["content-type"], r.text)
    assert isinstance(r.json().get("detail"), str)


@pytest.mark.parametrize("range_header", ["bytes=0-10, 99999999-", "bytes=99999999-, 0-10", "bytes=0-10, -0"])
def test_a_range_list_with_one_range_past_the_end_answers_json(client: TestClient, range_header: str) -> None:
    """A list of ranges of which one lies past the end (FileResponse refuses the header when any one does) answers
    the JSON 416 too, with the file's size, not only a list of which every range lies past the end."""
    size = mesh_files("ur5")[UR5_BASE].stat().st_size
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": range_header})
    assert r.status_code == 416
    assert r.headers["content-type"].startswith("application/json"), (r.headers["content-type"], r.text)
    assert r.headers["content-range"] == f"bytes */{size}"
    assert "past the end" in r.json()["detail"]


def test_a_range_list_within_the_file_is_still_served(client: TestClient) -> None:
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": "bytes=0-9, 20-29"})
    assert r.status_code == 206 and r.headers["content-type"].startswith("multipart/byteranges")
    whole = mesh_files("ur5")[UR5_BASE].read_bytes()
    assert whole[:10] in r.content and whole[20:30] in r.content


def test_a_mesh_range_answer_is_documented(client: TestClient) -> None:
    """The mesh operation answers Range requests with 206 (and 416): both are in its documented responses, so a
    client generated from /openapi.json (or a contract test) sees no undocumented status."""
    r = client.get(f"/robots/ur5/meshes/{UR5_BASE}", headers={"Range": "bytes=0-9"})
    assert r.status_code == 206 and len(r.content) == 10
    documented = client.get("/openapi.json").json()["paths"]["/robots/{robot_id}/meshes/{path}"]["get"]["responses"]
    assert {"206", "416"} <= set(documented), sorted(documented)


# ----------------------------------------------------------------------------- caching
def test_token_protected_meshes_and_urdf_are_not_cacheable_by_shared_caches(tmp_path: Path) -> None:
    """With KINSERVE_PROTECT_COMPUTE the mesh and URDF routes need the token. RFC 9111 §3.5 lets a shared cache (a
    proxy, a CDN, the Kubernetes ingress) store an answer to an authorised request only when it says ``public``,
    and then serve it to anyone without the token: behind the token the answer must not say ``public`` (the
    default ``Cache-Control: public, max-age=86400`` would keep it a day)."""
    with client_with(tmp_path, api_token="s3cret-token", protect_compute=True) as c:
        assert c.get(f"/robots/ur5/meshes/{UR5_BASE}").status_code == 401
        auth = {"Authorization": "Bearer s3cret-token"}
        for path in (f"/robots/ur5/meshes/{UR5_BASE}", "/robots/ur5/urdf"):
            r = c.get(path, headers=auth)
            assert r.status_code == 200
            cache = r.headers.get("cache-control", "")
            assert "public" not in cache, (path, cache)


def on_the_wire(client: TestClient, path: str, method: str = "GET", **headers: str) -> tuple[httpx.Response, bytes]:
    """The answer and its body as sent (not decompressed)."""
    with client.stream(method, path, headers=headers) as r:
        return r, b"".join(r.iter_raw())


def test_meshes_and_urdfs_go_out_gzip_compressed_to_a_client_that_accepts_gzip(client: TestClient, settings: Settings) -> None:
    mesh = f"/robots/ur5/meshes/{UR5_BASE}"
    expected = mesh_files("ur5")[UR5_BASE].read_bytes()
    plain, sent = on_the_wire(client, mesh, **{"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and sent == expected and plain.headers["content-length"] == str(len(expected))
    assert plain.headers["vary"] == "Accept-Encoding"
    for accepted in ("gzip", "gzip, deflate, br", "br;q=1.0, gzip;q=0.5", "*", "GZIP", "x-gzip"):
        r, sent = on_the_wire(client, mesh, **{"Accept-Encoding": accepted})
        assert r.status_code == 200 and r.headers["content-encoding"] == "gzip", accepted
        assert r.headers["content-length"] == str(len(sent)) and gzip.decompress(sent) == expected
        assert len(sent) * 3 < len(expected)  # COLLADA is text
        assert r.headers["vary"] == "Accept-Encoding" and r.headers["content-type"] == "model/vnd.collada+xml"
        assert r.headers["etag"] != plain.headers["etag"] and r.headers["last-modified"] == plain.headers["last-modified"]
    for refused in ("identity", "deflate, br", "gzip;q=0", "*;q=0", "gzip;q=0, *", ""):
        r, sent = on_the_wire(client, mesh, **{"Accept-Encoding": refused})
        assert "content-encoding" not in r.headers and sent == expected, refused
    head, sent = on_the_wire(client, mesh, "HEAD", **{"Accept-Encoding": "gzip"})
    assert head.headers["content-encoding"] == "gzip" and int(head.headers["content-length"]) * 3 < len(expected) and sent == b""
    urdf, sent = on_the_wire(client, "/robots/ur5/urdf", **{"Accept-Encoding": "gzip"})
    assert urdf.headers["content-encoding"] == "gzip" and gzip.decompress(sent) == catalog()["ur5"].path.read_bytes()
    assert client.get(mesh).content == expected  # httpx asks for gzip and decompresses
    copies = sorted((settings.data_dir / "mesh-cache").glob("*.gz"))
    assert len(copies) == 2 and {gzip.decompress(c.read_bytes()) for c in copies} == {expected, catalog()["ur5"].path.read_bytes()}


def test_a_range_is_of_the_file_as_it_is_whatever_the_client_accepts(client: TestClient) -> None:
    mesh = f"/robots/ur5/meshes/{UR5_BASE}"
    expected = mesh_files("ur5")[UR5_BASE].read_bytes()
    gzipped, _ = on_the_wire(client, mesh, **{"Accept-Encoding": "gzip"})
    r, sent = on_the_wire(client, mesh, **{"Accept-Encoding": "gzip", "Range": "bytes=100-199"})
    assert r.status_code == 206 and "content-encoding" not in r.headers and sent == expected[100:200]
    assert r.headers["content-range"] == f"bytes 100-199/{len(expected)}" and r.headers["content-length"] == "100"
    assert r.headers["vary"] == "Accept-Encoding"
    r, sent = on_the_wire(client, mesh, **{"Accept-Encoding": "gzip", "Range": "bytes=-10"})
    assert r.status_code == 206 and sent == expected[-10:]
    multi = client.get(mesh, headers={"Accept-Encoding": "gzip", "Range": "bytes=0-9, 20-29"})
    assert multi.status_code == 206 and multi.headers["content-type"].startswith("multipart/byteranges")
    assert expected[:10] in multi.content and expected[20:30] in multi.content
    # If-Range naming the gzip answer's ETag: not this (identity) representation's, so the whole file, as it is
    r, sent = on_the_wire(client, mesh, **{"Accept-Encoding": "gzip", "Range": "bytes=0-9", "If-Range": gzipped.headers["etag"]})
    assert r.status_code == 200 and "content-encoding" not in r.headers and sent == expected


def test_with_a_mesh_cache_that_cannot_be_written_files_go_out_as_they_are(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    (tmp_path / "file").write_text("")
    with TestClient(create_app(Settings(data_dir=tmp_path / "data", mesh_cache_dir=tmp_path / "file" / "cache"))) as c:
        expected = mesh_files("ur5")[UR5_BASE].read_bytes()
        for _ in range(2):
            r, sent = on_the_wire(c, f"/robots/ur5/meshes/{UR5_BASE}", **{"Accept-Encoding": "gzip"})
            assert r.status_code == 200 and "content-encoding" not in r.headers and sent == expected
    assert sum("served uncompressed" in rec.getMessage() for rec in caplog.records if rec.levelno == logging.WARNING) == 1
