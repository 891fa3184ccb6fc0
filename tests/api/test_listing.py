"""`GET /robots`: a page at a time (`limit`, `cursor`, `Link: rel="next"`, a byte cap), `view=compact`, and
summaries read from the stored records, so the first listing after a restart builds no model."""

from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from kinserve import Client

from ..conftest import LIMIT
from ..live import live_server

NEXT = re.compile(r'^<(/robots\?[^>]*)>; rel="next"$')


def dh(name: str, links: int) -> dict:
    return {"dh": {"name": name, "links": [{"a": 0.1, "alpha": 0.2 * (i % 3)} for i in range(links)]}}


def named_chain(prefix: str, links: int) -> str:
    """A URDF chain whose link and joint names are 250 characters long."""
    name = lambda kind, i: f"{prefix}_{kind}{i}_".ljust(250, "x")  # noqa: E731
    parts = [f'<link name="{name("l", i)}"/>' for i in range(links + 1)]
    parts += [
        f'<joint name="{name("j", i)}" type="fixed"><parent link="{name("l", i)}"/><child link="{name("l", i + 1)}"/>'
        '<origin xyz="0 0 0.01"/></joint>'
        for i in range(links - 1)
    ]
    parts.append(
        f'<joint name="{name("j", links - 1)}" type="revolute"><parent link="{name("l", links - 1)}"/>'
        f'<child link="{name("l", links)}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )
    return f'<robot name="{prefix}">{"".join(parts)}</robot>'


def all_pages(http: httpx.Client | TestClient, first: str) -> list[httpx.Response]:
    """Every page from ``first``, following each Link header (which names the same path and query, plus a cursor)."""
    out = [http.get(first)]
    while "link" in out[-1].headers:
        match = NEXT.match(out[-1].headers["link"])
        assert match, out[-1].headers["link"]
        out.append(http.get(match.group(1)))
        assert len(out) < 100, "the pages never end"
    return out


@pytest.fixture
def client(tmp_path: Path) -> TestClient:
    with TestClient(create_app(Settings(data_dir=tmp_path))) as c:
        yield c


def test_pages_follow_the_cursor_in_id_order_and_list_each_robot_once(client: TestClient) -> None:
    ids = sorted(client.post("/robots", json=dh(f"arm{i}", 2 + i)).json()["id"] for i in range(7))
    pages = all_pages(client, "/robots?limit=3")
    assert [r.status_code for r in pages] == [200] * 3
    assert [len(r.json()) for r in pages] == [3, 3, 1]
    assert [s["id"] for r in pages for s in r.json()] == ids
    assert pages[0].headers["link"] == f'</robots?limit=3&cursor={ids[2]}>; rel="next"'
    assert [s["id"] for s in client.get("/robots").json()] == ids  # the default page holds 100
    assert "link" not in client.get("/robots").headers
    after = client.get("/robots", params={"cursor": ids[4]}).json()
    assert [s["id"] for s in after] == ids[5:]


def test_compact_view_counts_the_joints_and_frames(client: TestClient) -> None:
    client.post("/robots", json=dh("arm", 4))
    client.post("/robots", json={"builtin": "panda"})
    full = {s["id"]: s for s in client.get("/robots").json()}
    compact = client.get("/robots?view=compact").json()
    assert len(compact) == 2
    for s in compact:
        whole = full[s["id"]]
        assert "joints" not in s and "frames" not in s and "frame_parents" not in s
        assert s["joint_count"] == len(whole["joints"]) == whole["dof"] and s["frame_count"] == len(whole["frames"])
        assert {k: v for k, v in s.items() if k not in ("joint_count", "frame_count")} == {
            k: v for k, v in whole.items() if k not in ("joints", "frames", "frame_parents")
        }


def test_bad_page_parameters_answer_422_naming_them(client: TestClient) -> None:
    for query, field in (("limit=0", "limit"), ("limit=1001", "limit"), ("view=huge", "view"), ("cursor=a/b", "cursor")):
        r = client.get(f"/robots?{query}")
        assert r.status_code == 422, query
        assert r.json()["detail"][0]["field"] == f"query.{field}", r.json()


def test_a_page_ends_once_it_passes_the_byte_limit(tmp_path: Path) -> None:
    """KINSERVE_LIST_PAGE_BYTES = 64 KiB with four robots whose summaries are ~90 kB (long names): each page holds
    one robot (it passes the limit at once), and the four pages list all four."""
    with TestClient(create_app(Settings(data_dir=tmp_path, list_page_bytes=64 << 10))) as c:
        ids = sorted(c.post("/robots", json={"urdf": named_chain(f"r{i}", 60)}).json()["id"] for i in range(4))
        pages = all_pages(c, "/robots")
    assert [len(r.json()) for r in pages] == [1, 1, 1, 1]
    assert [r.json()[0]["id"] for r in pages] == ids
    assert all(len(r.content) > 64 << 10 for r in pages)


def test_the_default_page_stays_near_one_mebibyte_for_robots_with_long_names(tmp_path: Path) -> None:
    """Three robots of 400 links with 250-character names (~0.6 MB of summary each): the first page ends after
    the summary that passes 1 MiB (two), the next holds the third."""
    with TestClient(create_app(Settings(data_dir=tmp_path))) as c:
        for i in range(3):
            assert c.post("/robots", json={"urdf": named_chain(f"big{i}", 400)}).status_code == 201
        pages = all_pages(c, "/robots")
    assert [len(r.json()) for r in pages] == [2, 1]
    assert 1 << 20 < len(pages[0].content) < 2 << 20


def test_the_first_listing_after_a_restart_builds_no_model(tmp_path: Path) -> None:
    """Over a socket: robots loaded, the server restarted on the same store; its first GET /robots answers every
    summary as loaded while the model cache stays empty (kinserve_model_cache_entries 0), and a compute builds one."""
    data = tmp_path / "data"
    with live_server(data) as server, httpx.Client(base_url=server.url, timeout=60) as http:
        loaded = [http.post("/robots", json=dh(f"arm{i}", 3 + i)).json() for i in range(3)]
        loaded.append(http.post("/robots", json={"urdf": named_chain("long", 30)}).json())
    with live_server(data) as server, httpx.Client(base_url=server.url, timeout=60) as http:
        listed = http.get("/robots").json()
        assert sorted(listed, key=lambda s: s["id"]) == sorted(loaded, key=lambda s: s["id"])
        assert "kinserve_model_cache_entries 0.0" in http.get("/metrics").text
        assert http.post(f"/robots/{loaded[0]['id']}/fk", json={"q": [0, 0, 0]}).status_code == 200
        assert "kinserve_model_cache_entries 1.0" in http.get("/metrics").text


def big_urdf(tag: str, dof: int = 64, links: int = 1000) -> str:
    """A URDF inside every default limit (64 DoF, 1000 links, 235 kB): about 67 MiB of model memory by the
    registry's own estimate, 0.2-0.9 s to build."""
    inertial = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
    parts = [f'<robot name="big{tag}">'] + [f'<link name="l{i}">{inertial}</link>' for i in range(links)]
    for i in range(1, links):
        if i <= dof:
            parts.append(
                f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/><origin xyz="0 0 0.1"/>'
                f'<axis xyz="0 1 0"/>{LIMIT}</joint>'
            )
        else:
            parts.append(
                f'<joint name="f{i}" type="fixed"><parent link="l{dof}"/><child link="l{i}"/><origin xyz="0.01 0 0"/></joint>'
            )
    return "".join([*parts, "</robot>"])


def test_listing_robots_does_not_rebuild_every_stored_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Listing reads the summaries, not the models: building (parsing, validating, Pinocchio's URDF parser, a
    pin.Data) every stored robot whose model is not in the byte-bounded cache would evict them in LRU order as it
    goes, so that every GET /robots rebuilt every one, up to KINSERVE_MAX_ROBOTS = 1000 × ~0.5 s, with no estimate
    or limit at the door (a live server with 4 such robots in an 80 MiB cache answered one GET /robots in 3.8 s,
    and 12 at once starved /health for 3.1 s). Here 3 big robots and a cache that holds one: the second listing
    builds none."""
    from app.registry import registry as registry_module

    app = create_app(Settings(data_dir=tmp_path / "data", model_cache_bytes=80 << 20))
    with TestClient(app) as client:
        for i in range(3):
            assert client.post("/robots", json={"urdf": big_urdf(str(i))}).status_code == 201
        assert client.get("/robots").status_code == 200
        builds = []
        real = registry_module.build_urdf_robot
        monkeypatch.setattr(registry_module, "build_urdf_robot", lambda *a, **k: builds.append(1) or real(*a, **k))
        r = client.get("/robots")
        assert r.status_code == 200 and len(r.json()) == 3
        assert not builds, f"GET /robots rebuilt {len(builds)} robot models"


def test_the_client_lists_every_page(tmp_path: Path) -> None:
    with live_server(tmp_path / "data", env={"KINSERVE_LIST_PAGE_BYTES": "4096"}) as server:
        with Client(server.url) as client:
            ids = sorted(client.load_dh(dh(f"a{i}", 30)["dh"]).id for i in range(5))
            with httpx.Client(base_url=server.url) as http:
                assert len(all_pages(http, "/robots")) == 5  # one summary a page: each is over 4 KiB
            assert [s["id"] for s in client.robots()] == ids
