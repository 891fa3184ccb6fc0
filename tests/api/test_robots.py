"""Loading, listing, persisting and deleting robots over HTTP."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import httpx
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.registry.catalog import catalog

from ..conftest import dh_table
from ..live import live_server

UR5_URDF = catalog()["ur5"].path.read_text()

MIMIC_URDF = """<robot name="mimic_demo">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0" rpy="0.2 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0.2 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-4" upper="4" effort="1" velocity="1"/><mimic joint="j2" multiplier="-2" offset="0.1"/></joint>
  <link name="d"/>
  <joint name="j4" type="continuous"><parent link="a"/><child link="d"/><origin xyz="0 0.2 0"/><axis xyz="1 0 0"/></joint>
</robot>"""


def test_catalog_lists_every_required_robot(client: TestClient) -> None:
    entries = {e["name"]: e for e in client.get("/robots/catalog").json()}
    required = [
        "puma560",
        "stanford",
        "scara",
        "rrp",
        "planar2",
        "planar3",
        "p8",
        "ur3",
        "ur5",
        "ur10",
        "panda",
        "z1",
        "xarm7",
        "so100",
        "so101",
        "baxter",
        "pr2",
        "double_pendulum",
    ]
    assert set(required) <= set(entries)
    assert entries["puma560"]["source"] == "dh" and entries["puma560"]["dof"] == 6
    assert entries["ur5"]["source"] == "urdf" and entries["ur5"]["dof"] == 6 and entries["ur5"]["tip_frame"] == "tool0"
    assert entries["p8"]["dof"] == 8 and entries["panda"]["dof"] == 8  # panda: 7 arm joints + 1 finger (the other mimics it)
    assert all(e["description"] for e in entries.values())


def test_load_builtin_twice_gives_201_then_200(client: TestClient) -> None:
    r = client.post("/robots", json={"builtin": "ur5"})
    assert r.status_code == 201
    body = r.json()
    assert body["id"] == "ur5" and body["dof"] == 6 and body["source"] == "urdf"
    assert [j["name"] for j in body["joints"]][:2] == ["shoulder_pan_joint", "shoulder_lift_joint"]
    assert client.post("/robots", json={"builtin": "ur5"}).status_code == 200
    assert [r["id"] for r in client.get("/robots").json()] == ["ur5"]


def test_builtin_is_addressable_without_loading(client: TestClient) -> None:
    r = client.get("/robots/puma560")
    assert r.status_code == 200 and r.json()["frames"] == ["base", "link1", "link2", "link3", "link4", "link5", "link6", "tool"]
    assert client.get("/robots").json() == []


def test_urdf_content_id_is_stable(client: TestClient) -> None:
    r1 = client.post("/robots", json={"urdf": UR5_URDF, "name": "my-ur5"})
    r2 = client.post("/robots", json={"urdf": UR5_URDF, "name": "my-ur5"})
    r3 = client.post("/robots", json={"urdf": UR5_URDF, "name": "other"})
    assert (r1.status_code, r2.status_code, r3.status_code) == (201, 200, 201)
    assert r1.json()["id"] == r2.json()["id"] != r3.json()["id"]
    assert r1.json()["id"].startswith("urdf-") and r1.json()["name"] == "my-ur5"


def test_naming_the_default_tip_frame_gives_the_same_id(client: TestClient) -> None:
    """Equal meaning, equal id: the tip a URDF gets by default, named or not, is one robot (one /robots entry)."""
    plain = client.post("/robots", json={"urdf": MIMIC_URDF})
    assert plain.status_code == 201, plain.text
    default = plain.json()["tip_frame"]
    named = client.post("/robots", json={"urdf": MIMIC_URDF, "tip_frame": default})
    assert named.status_code == 200 and named.json()["id"] == plain.json()["id"], named.text
    other = client.post("/robots", json={"urdf": MIMIC_URDF, "tip_frame": "a"})
    assert other.status_code == 201 and other.json()["id"] != plain.json()["id"]
    assert len(client.get("/robots").json()) == 2


def test_dh_robot_frames_and_joints(client: TestClient) -> None:
    table = dh_table("stanford")
    table.pop("description")
    r = client.post("/robots", json={"dh": table})
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["frames"] == ["base", "link1", "link2", "link3", "link4", "link5", "link6", "tool"]
    assert [j["type"] for j in body["joints"]] == ["revolute", "revolute", "prismatic", "revolute", "revolute", "revolute"]
    assert body["joints"][2]["lower"] == 12 * 0.0254 and body["tip_frame"] == "tool"
    assert client.post("/robots", json={"dh": table}).json()["id"] == body["id"]


def test_upload_urdf_file(client: TestClient) -> None:
    r = client.post("/robots/upload", files={"file": ("m.urdf", MIMIC_URDF, "application/xml")}, data={"tip_frame": "c"})
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["dof"] == 3 and body["tip_frame"] == "c"
    assert [(j["name"], j["type"]) for j in body["joints"]] == [("j1", "revolute"), ("j2", "revolute"), ("j4", "continuous")]
    assert body["joints"][2]["lower"] is None and body["joints"][2]["axis"] == [1, 0, 0]
    assert body["joints"][1]["lower"] == -2 and body["joints"][1]["axis"] == [0, 1, 0]


TWO_LINK = (Path(__file__).resolve().parents[2] / "robots" / "examples" / "two_link.urdf").read_bytes()
REPEATED_PARTS = {  # the repeated field: the multipart parts sent
    "file": [("file", ("a.urdf", TWO_LINK)), ("file", ("b.urdf", MIMIC_URDF.encode()))],
    "name": [("file", ("a.urdf", TWO_LINK)), ("name", (None, b"one")), ("name", (None, b"two"))],
    "tip_frame": [("file", ("a.urdf", TWO_LINK)), ("tip_frame", (None, b"tool")), ("tip_frame", (None, b"tool"))],
}


def test_upload_with_a_repeated_part_is_refused_naming_it(tmp_path: Path) -> None:
    """Over a socket: a second `file`, `name` or `tip_frame` part answers 422 naming it and loads nothing
    (it was the last part that loaded); the same upload with each part once loads."""
    with live_server(tmp_path / "data") as server, httpx.Client(base_url=server.url, timeout=30) as http:
        for field, parts in REPEATED_PARTS.items():
            r = http.post("/robots/upload", files=parts)
            assert r.status_code == 422, (field, r.text)
            [error] = r.json()["detail"]
            assert error["field"] == field and error["type"] == "duplicate_part", error
            assert f"'{field}' was sent 2 times" in error["msg"], error
        assert http.get("/robots").json() == []
        r = http.post("/robots/upload", files=REPEATED_PARTS["name"][:2] + [("tip_frame", (None, b"tool"))])
        assert r.status_code == 201, r.text
        assert r.json()["name"] == "one" and r.json()["tip_frame"] == "tool"


def test_robots_survive_restart_and_are_shared(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path)
    with TestClient(create_app(settings)) as a:
        urdf_id = a.post("/robots", json={"urdf": MIMIC_URDF}).json()["id"]
        dh_id = a.post("/robots", json={"dh": {"name": "p2", "links": [{"a": 1, "alpha": 0}] * 2}}).json()["id"]
        a.post("/robots", json={"builtin": "panda"})
        with TestClient(create_app(settings)) as b:  # a second process on the same folder
            assert {r["id"] for r in b.get("/robots").json()} == {urdf_id, dh_id, "panda"}
            assert b.delete(f"/robots/{dh_id}").status_code == 204
        assert a.get(f"/robots/{dh_id}").status_code == 404
    with TestClient(create_app(settings)) as c:  # a restart
        assert [r["id"] for r in c.get("/robots").json()] == sorted([urdf_id, "panda"])  # id order
        r = c.post(f"/robots/{urdf_id}/fk", json={"q": [0.1, 0.2, 0.3]})
        assert r.status_code == 200
    assert not list((tmp_path / "robots").glob(".tmp-*"))


def test_delete_unknown_and_builtin(client: TestClient) -> None:
    assert client.delete("/robots/nope").status_code == 404
    assert client.delete("/robots/ur5").status_code == 404
    client.post("/robots", json={"builtin": "ur5"})
    assert client.delete("/robots/ur5").status_code == 204
    assert client.get("/robots").json() == []
    assert client.get("/robots/ur5").status_code == 200  # still a built-in


def test_unknown_robot_lists_close_matches(client: TestClient) -> None:
    r = client.post("/robots/ur55/fk", json={"q": [0] * 6})
    assert r.status_code == 404 and "ur5" in r.json()["detail"]
    r = client.post("/robots", json={"builtin": "pumaa560"})
    assert r.status_code == 404 and "puma560" in r.json()["detail"]


def test_malformed_inputs_answer_422_and_leave_store_untouched(client: TestClient) -> None:
    client.post("/robots", json={"builtin": "ur5"})
    bad = {
        "not xml": "<robot name='x'><link name='a'>",
        "doctype": '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaa">]><robot name="x">&a;</robot>',
        "missing parent": "<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='zz'/><child link='a'/>"
        "<limit lower='0' upper='1' effort='1' velocity='1'/></joint></robot>",
        "unknown type": "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='screw'><parent link='a'/><child link='b'/></joint></robot>",
        "cycle": "<robot name='x'><link name='a'/><link name='b'/>"
        "<joint name='j1' type='continuous'><parent link='a'/><child link='b'/></joint>"
        "<joint name='j2' type='continuous'><parent link='b'/><child link='a'/></joint></robot>",
        "duplicate link": "<robot name='x'><link name='a'/><link name='a'/></robot>",
        "nan origin": "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='continuous'><parent link='a'/>"
        "<child link='b'/><origin xyz='nan 0 0'/></joint></robot>",
    }
    for what, text in bad.items():
        r = client.post("/robots", json={"urdf": text})
        assert r.status_code == 422, (what, r.text)
        assert isinstance(r.json()["detail"], str) and r.json()["detail"], what
    assert "DOCTYPE" in client.post("/robots", json={"urdf": bad["doctype"]}).json()["detail"]
    dh_bad = [
        {"name": "x", "links": []},
        {"name": "x", "links": [{"a": 1, "alpha": 0, "qlim": [1, -1]}]},
        {"name": "x", "convention": "craig", "links": [{"a": 1, "alpha": 0}]},
        {"name": "x", "links": [{"a": 1, "alpha": 0}], "base": {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}},
    ]
    for table in dh_bad:
        assert client.post("/robots", json={"dh": table}).status_code == 422, table
    assert [r["id"] for r in client.get("/robots").json()] == ["ur5"]


def test_non_finite_numbers_are_rejected(client: TestClient) -> None:
    for text in ('{"q": [NaN, 0, 0, 0, 0, 0]}', '{"q": [Infinity, 0, 0, 0, 0, 0]}', '{"q": [-Infinity, 0, 0, 0, 0, 0]}'):
        r = client.post("/robots/puma560/jacobian", content=text, headers={"content-type": "application/json"})
        assert r.status_code == 422, text
    r = client.post("/robots", json={"dh": {"name": "x", "links": [{"a": 1, "alpha": 0}]}})
    assert r.status_code == 201


def test_concurrent_loads_of_the_same_robot_store_one_entry(settings: Settings) -> None:
    with TestClient(create_app(settings)) as c:
        codes: list[int] = []

        def load() -> None:
            codes.append(c.post("/robots", json={"urdf": MIMIC_URDF}).status_code)

        threads = [threading.Thread(target=load) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(codes) == [200] * 7 + [201] and len(c.get("/robots").json()) == 1
        files = list((settings.data_dir / "robots").glob("*.json"))
        assert len(files) == 1 and json.loads(files[0].read_text())["kind"] == "urdf"


def test_summaries_carry_velocity_and_effort_limits_and_the_mimic_joints(client: TestClient) -> None:
    """Each joint's <limit velocity effort> as the file writes it (read here with ElementTree), null for a DH row;
    each mimic joint with its leader, multiplier and offset."""
    import xml.etree.ElementTree as ET

    limits = {j.get("name"): j.find("limit") for j in ET.fromstring(UR5_URDF).findall("joint")}
    ur5 = client.get("/robots/ur5").json()
    for joint in ur5["joints"]:
        limit = limits[joint["name"]]
        assert limit is not None
        assert (joint["velocity"], joint["effort"]) == (float(limit.get("velocity")), float(limit.get("effort")))
    assert ur5["mimic_joints"] == []
    loaded = client.post("/robots", json={"urdf": MIMIC_URDF}).json()
    assert loaded["mimic_joints"] == [{"name": "j3", "leader": "j2", "multiplier": -2.0, "offset": 0.1}]
    assert {(j["name"], j["velocity"], j["effort"]) for j in loaded["joints"] if j["name"] != "j4"} == {("j1", 1.0, 1.0), ("j2", 1.0, 1.0)}
    assert all(j["velocity"] is None and j["effort"] is None for j in client.get("/robots/puma560").json()["joints"])
