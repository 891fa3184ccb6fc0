"""Hostile and broken input: XML attacks, limits, storage failures, corrupt files, tokens, CORS."""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

import orjson
import pytest
from fastapi.testclient import TestClient

from app.config import Settings

from ..conftest import client_with
from .test_robots import MIMIC_URDF

BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
<!ENTITY lol9 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">]>
<robot name="&lol9;"><link name="a"/></robot>"""
XXE = """<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><robot name="&x;"><link name="a"/></robot>"""
XXE_LOWER = """<?xml version="1.0"?><!doctype r SYSTEM "http://example.invalid/r.dtd"><robot name="r"><link name="a"/></robot>"""


@pytest.mark.parametrize("text", [BILLION_LAUGHS, XXE, XXE_LOWER])
def test_entity_attacks_are_refused_fast(client: TestClient, text: str) -> None:
    start = time.perf_counter()
    r = client.post("/robots", json={"urdf": text})
    assert time.perf_counter() - start < 0.5
    assert r.status_code == 422 and "DOCTYPE" in r.json()["detail"]
    r = client.post("/robots/upload", files={"file": ("x.urdf", text)})
    assert r.status_code == 422


def test_meshes_are_never_opened(client: TestClient) -> None:
    """/dev/zero would never finish reading; package:// and http:// would need a resolver or network."""
    visual = "".join(
        f'<visual><geometry><mesh filename="{uri}"/></geometry></visual>'
        for uri in ("/dev/zero", "package://nowhere/meshes/x.stl", "http://example.invalid/x.dae", "file:///etc/shadow")
    )
    text = MIMIC_URDF.replace(
        '<link name="a"/>',
        f'<link name="a">{visual}<collision><geometry><mesh filename="/dev/zero"/></geometry></collision></link>',
    )
    start = time.perf_counter()
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 201, r.text
    assert time.perf_counter() - start < 2


def test_body_size_limit_with_and_without_content_length(tmp_path: Path) -> None:
    with client_with(tmp_path, max_body_bytes=10_000) as c:
        big = b'{"urdf": "' + b"x" * 20_000 + b'"}'
        r = c.post("/robots", content=big, headers={"content-type": "application/json"})
        assert r.status_code == 413 and "KINSERVE_MAX_BODY_BYTES" in r.json()["detail"]

        def chunks():  # no Content-Length: chunked transfer
            yield b'{"urdf": "'
            for _ in range(50):
                yield b"x" * 1000
            yield b'"}'

        r = c.post("/robots", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413
        assert c.get("/robots").json() == []


def test_urdf_size_and_count_limits(tmp_path: Path) -> None:
    with client_with(tmp_path, max_urdf_bytes=5_000, max_links=5) as c:
        r = c.post("/robots", json={"urdf": "<robot name='x'>" + "<!-- pad -->" * 1000 + "</robot>"})
        assert r.status_code == 413 and "KINSERVE_MAX_URDF_BYTES" in r.json()["detail"]
        links = "".join(f"<link name='l{i}'/>" for i in range(6))
        r = c.post("/robots", json={"urdf": f"<robot name='x'>{links}</robot>"})
        assert r.status_code == 413 and "KINSERVE_MAX_LINKS" in r.json()["detail"]
        r = c.post("/robots/upload", files={"file": ("x.urdf", "<robot name='x'>" + " " * 6000 + "</robot>")})
        assert r.status_code == 413


def test_batch_and_store_limits(tmp_path: Path) -> None:
    with client_with(tmp_path, max_batch=10, max_robots=2) as c:
        r = c.post("/robots/planar2/jacobian", json={"qs": [[0, 0]] * 11})
        assert r.status_code == 413 and "10" in r.json()["detail"] and "KINSERVE_MAX_BATCH" in r.json()["detail"]
        assert c.post("/robots/planar2/jacobian", json={"qs": [[0, 0]] * 10}).status_code == 200
        assert c.post("/robots", json={"builtin": "ur5"}).status_code == 201
        assert c.post("/robots", json={"builtin": "ur3"}).status_code == 201
        r = c.post("/robots", json={"builtin": "ur10"})
        assert r.status_code == 409 and "KINSERVE_MAX_ROBOTS" in r.json()["detail"]
        assert c.post("/robots", json={"builtin": "ur5"}).status_code == 200  # already there: fine


def test_full_disk_leaves_no_partial_entry(client: TestClient, settings: Settings, monkeypatch: pytest.MonkeyPatch) -> None:
    client.post("/robots", json={"builtin": "ur5"})

    def no_space(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", no_space)
    r = client.post("/robots", json={"urdf": MIMIC_URDF})
    assert r.status_code == 507 and "No space left" in r.json()["detail"]
    monkeypatch.undo()
    folder = settings.data_dir / "robots"
    assert sorted(p.name for p in folder.iterdir()) == ["ur5.json"]
    assert [r["id"] for r in client.get("/robots").json()] == ["ur5"]
    assert client.post("/robots", json={"urdf": MIMIC_URDF}).status_code == 201


def test_corrupt_files_are_skipped_with_a_warning(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    folder = tmp_path / "data" / "robots"
    with client_with(tmp_path) as c:
        c.post("/robots", json={"builtin": "ur5"})
    (folder / "broken.json").write_text('{"id": "broken", "kind": "urdf", "content": ')
    (folder / "wrong-id.json").write_text('{"id": "other", "kind": "dh", "content": {}}')
    (folder / "bad-dh.json").write_text('{"id": "bad-dh", "kind": "dh", "content": {"name": "x", "links": []}}')
    with client_with(tmp_path) as c:
        assert c.get("/health").json()["status"] == "ok"
        assert [r["id"] for r in c.get("/robots").json()] == ["ur5"]
        assert c.post("/robots/broken/fk", json={"q": []}).status_code == 404
    assert any("broken.json" in rec.getMessage() for rec in caplog.records)


def test_token_protects_changes_and_optionally_compute(tmp_path: Path) -> None:
    with client_with(tmp_path, api_token="s3cret") as c:
        assert c.post("/robots", json={"builtin": "ur5"}).status_code == 401
        assert c.post("/robots", json={"builtin": "ur5"}, headers={"Authorization": "Bearer wrong"}).status_code == 401
        assert c.post("/robots", json={"builtin": "ur5"}, headers={"Authorization": "Basic s3cret"}).status_code == 401
        good = {"Authorization": "Bearer s3cret"}
        assert c.post("/robots", json={"builtin": "ur5"}, headers=good).status_code == 201
        assert c.delete("/robots/ur5").status_code == 401
        assert c.post("/robots/upload", files={"file": ("x", MIMIC_URDF)}).status_code == 401
        assert c.post("/robots/ur5/jacobian", json={"q": [0] * 6}).status_code == 200  # compute stays open
        assert c.get("/robots").status_code == 200
        assert c.delete("/robots/ur5", headers=good).status_code == 204
    with client_with(tmp_path, api_token="s3cret", protect_compute=True) as c:
        assert c.post("/robots/ur5/jacobian", json={"q": [0] * 6}).status_code == 401
        assert c.post("/transforms/twist", json={"pose": {}, "twist": [0] * 6}).status_code == 401
        ok = c.post("/robots/ur5/jacobian", json={"q": [0] * 6}, headers={"Authorization": "Bearer s3cret"})
        assert ok.status_code == 200


def test_cors_origins_are_configurable(tmp_path: Path) -> None:
    with client_with(tmp_path, cors_origins=["http://lab.example"]) as c:
        r = c.options(
            "/robots/ur5/jacobian",
            headers={
                "Origin": "http://lab.example",
                "Access-Control-Request-Method": "POST",
                "Access-Control-Request-Headers": "content-type",
            },
        )
        assert r.status_code == 200 and r.headers["access-control-allow-origin"] == "http://lab.example"
        r = c.get("/health", headers={"Origin": "http://evil.example"})
        assert "access-control-allow-origin" not in r.headers


@pytest.mark.parametrize(
    "urdf",
    [
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
        "<limit lower='0' upper='inf' effort='1' velocity='1'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
        "<limit lower='1' upper='-1' effort='1' velocity='1'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='continuous'><parent link='a'/><child link='b'/>"
        "<axis xyz='0 0 0'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='floating'><parent link='a'/><child link='b'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><link name='c'/>"
        "<joint name='j' type='continuous'><parent link='a'/><child link='b'/></joint>"
        "<joint name='j' type='continuous'><parent link='b'/><child link='c'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><link name='c'/>"
        "<joint name='j1' type='continuous'><parent link='a'/><child link='b'/></joint>"
        "<joint name='j2' type='continuous'><parent link='a'/><child link='b'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='continuous'><parent link='a'/><child link='b'/>"
        "<mimic joint='nope'/></joint></robot>",
        "<robot name='x'><link name='a'/></robot>",
        "<robot><link name='a'/></robot>",
        "<urdf name='x'/>",
        "",
    ],
)
def test_broken_urdfs_answer_422_with_a_reason(client: TestClient, urdf: str) -> None:
    r = client.post("/robots", json={"urdf": urdf})
    assert r.status_code == 422, r.text
    assert isinstance(r.json()["detail"], str) and len(r.json()["detail"]) > 10


@pytest.mark.parametrize(
    "table",
    [
        {"name": "", "links": [{"a": 1, "alpha": 0}]},
        {"name": "x", "links": [{"a": 1, "alpha": 0, "type": "spherical"}]},
        {"name": "x", "links": [{"a": 1}]},
        {"name": "x", "links": [{"a": 1, "alpha": 0, "qlim": [0]}]},
        {"name": "x", "links": [{"a": 1, "alpha": 0}] * 65},
        {"name": "x", "links": [{"a": 1, "alpha": 0}], "tool": {"quaternion": [0, 0, 0, 0]}},
        {"name": "x", "links": [{"a": 1, "alpha": 0, "extra": 1}]},
    ],
)
def test_broken_dh_tables_answer_422(client: TestClient, table: dict) -> None:
    assert client.post("/robots", json={"dh": table}).status_code == 422


def test_unknown_joint_names_are_echoed_within_bounds(client: TestClient) -> None:
    """A {name: value} configuration naming 1000 joints of 200 characters: the 422 names the first few, not all."""
    names = [f"{i:04d}" + "x" * 196 for i in range(1000)]
    r = client.post("/robots/ur5/fk", json={"q": dict.fromkeys(names, 0.0)})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert "unknown '0000" in detail and "and 990 more" in detail and "shoulder_pan_joint" in detail
    assert len(detail) < 3000, len(detail)


@pytest.mark.parametrize("suffix", ["", "/jacobian", "/urdf"])
def test_an_enormous_robot_id_is_echoed_within_bounds(client: TestClient, suffix: str) -> None:
    path = "/robots/" + "x" * 50_000 + suffix
    r = client.post(path, json={"q": [0]}) if suffix == "/jacobian" else client.get(path)
    assert r.status_code == 404 and "xxxx" in r.json()["detail"] and len(r.text) < 1000


def test_a_batch_of_bad_rows_answers_a_short_422_naming_the_first(client: TestClient) -> None:
    """{"qs": [["x"] * 1024] * 1500} (6 MB, inside every limit): reporting every bad number of every row, twice
    (the list and the {name: value} form of the union), would make 1.5 million errors, 23.6 s of the event loop and
    a 231 MB 422. Here 300 rows. Expected: a 422 naming qs.0, a few items, a few kilobytes."""
    body = orjson.dumps({"qs": [["x"] * 1024] * 300})
    r = client.post("/robots/ur5/jacobian", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail[0]["loc"][:3] == ["body", "qs", 0], detail[0]
    assert len(detail) <= 51 and len(r.content) < 20_000, (len(detail), len(r.content))


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/robots/ur5/jacobian", {"q": [0.0] * 6}),
        ("/robots/ur5/ik", {"target": {"translation": [0.4, 0.1, 0.4]}}),
        ("/robots", {"builtin": "ur5"}),
        ("/transforms/twist", {"pose": {"translation": [0, 0, 1]}, "twist": [1, 0, 0, 0, 0, 0]}),
    ],
    ids=["compute", "ik", "load", "transform"],
)
def test_a_body_of_made_up_keys_answers_a_short_422(client: TestClient, path: str, body: dict) -> None:
    """100 000 keys no schema knows (1.1 MB): one `extra_forbidden` error each, built at 3 µs apiece on the event
    loop, would take seconds (400 000 keys: 4.4 s and a 48 MB 422 on /jacobian, 2.1 s on POST /robots). Expected: a
    422 naming the first few and saying how many there are and which fields the body has; a few kilobytes."""
    raw = orjson.dumps({**body, **{f"k{i}": 0 for i in range(100_000)}})
    r = client.post(path, content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail[0]["loc"] == ["body", "k0"] and detail[0]["type"] == "extra_forbidden", detail[0]
    assert "100000 unknown fields" in detail[-1]["msg"], detail[-1]
    assert len(detail) <= 11 and len(r.content) < 5_000, (len(detail), len(r.content))


def test_a_made_up_key_is_echoed_within_bounds(client: TestClient) -> None:
    """A 300 000-character unknown key is named, not echoed whole (in loc and field: a 600 kB 422 for a 300 kB body)."""
    r = client.post("/robots/ur5/jacobian", json={"q": [0.0] * 6, "z" * 300_000: 1})
    assert r.status_code == 422
    assert len(r.content) < 1_000 and r.json()["detail"][0]["field"].startswith("zzz"), len(r.content)
