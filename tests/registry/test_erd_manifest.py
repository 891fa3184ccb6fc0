"""The catalog's example-robot-data manifest: regenerated here it equals the checked-in file, it covers every URDF
the package ships (built-in or refused with its reason), the curated arms are unchanged, and serving the catalog
builds no model."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from app.registry.catalog import catalog, dh_robots_dir, example_robot_data_dir
from app.registry.erd_manifest import CURATED, MANIFEST, catalog_names, dumps, generate, installed_version, manifest

from ..conftest import builtin

REQUIRED = ["ur5", "ur3", "ur10", "panda", "z1", "xarm7", "so100", "baxter", "pr2", "double_pendulum"]  # API.md


def test_the_checked_in_manifest_is_what_the_generator_makes() -> None:
    """If this fails, example-robot-data or the naming rule changed: run `python scripts/erd_manifest.py`."""
    robots, dh = example_robot_data_dir(), dh_robots_dir()
    assert robots is not None and dh is not None
    fresh = generate(robots, {p.stem for p in dh.glob("*.json")})
    assert fresh == manifest()
    assert dumps(fresh) == MANIFEST.read_text()
    assert fresh["example_robot_data"] == installed_version() == "6.0.0"


def test_every_urdf_the_package_ships_is_a_built_in_or_refused_with_a_reason() -> None:
    robots = example_robot_data_dir()
    assert robots is not None
    files = sorted(p.relative_to(robots).as_posix() for p in robots.rglob("*.urdf"))
    listed = [e["file"] for e in manifest()["robots"] if "group" not in e]  # variants share their arm's file
    refused = {r["file"]: r for r in manifest()["refused"]}
    assert sorted(listed + list(refused)) == files and not set(listed) & set(refused)
    assert len(files) == 69 and len(listed) == 64 and len(refused) == 5  # 16 curated + 48 more
    names = {e["name"]: e for e in manifest()["robots"]}
    assert {n: catalog()[n].path.relative_to(robots).as_posix() for n in names} == {n: e["file"] for n, e in names.items()}
    assert set(REQUIRED) <= set(catalog())
    assert not set(names) & {n for n, e in catalog().items() if e.source == "dh"}  # 65 URDF names (a variant too) + 7 DH names
    assert len(catalog()) == len(names) + len(list(dh_robots_dir().glob("*.json")))  # type: ignore[union-attr]
    assert [(e["name"], e["group"], e["dof"]) for e in manifest()["robots"] if "group" in e] == [("panda_arm", "arm", 7)]
    assert all(r["status"] in (413, 422) and r["reason"] for r in refused.values())


def test_the_curated_arms_are_unchanged_and_the_others_follow_the_naming_rule() -> None:
    for name, rel, tip, description in CURATED:
        entry = catalog()[name]
        assert (entry.source, entry.tip_frame, entry.description, entry.curated) == ("urdf", tip, description, True)
        assert entry.path.as_posix().endswith(rel)
    others = {e["file"]: e for e in manifest()["robots"] if not e["curated"]}
    by_file = {f: e["name"] for f, e in others.items()}
    taken = {n for n, *_ in CURATED} | {n for n, e in catalog().items() if e.source == "dh"}
    assert catalog_names(list(others), taken) == by_file
    assert by_file["anymal_b_simple_description/robots/anymal.urdf"] == "anymal_b_simple"  # two files named anymal.urdf
    assert by_file["anymal_c_simple_description/urdf/anymal.urdf"] == "anymal_c_simple"
    assert by_file["anymal_b_simple_description/robots/anymal-kinova.urdf"] == "anymal_kinova"
    assert by_file["alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf"] == "alexander_v1_lowerbodyonly"
    assert catalog_names(["a_description/urdf/ur5.urdf"], {"ur5"}) == {"a_description/urdf/ur5.urdf": "a_ur5"}
    for entry in others.values():
        assert entry["description"].endswith(", from example-robot-data") and not catalog()[entry["name"]].curated
        assert "/" not in entry["description"] and ".urdf" not in entry["description"]  # speaks to users, not of files
    assert others["tiago_pro_description/robots/tiago_pro.urdf"]["tip_frame"] == "arm_right_tool_link"  # a tool frame
    assert others["go1_description/urdf/go1.urdf"]["tip_frame"] == "RR_foot"  # else the deepest frame


def test_listing_the_catalog_builds_no_model_and_agrees_with_the_models(client: TestClient) -> None:
    registry = client.app.state.registry  # type: ignore[attr-defined]
    entries = client.get("/robots/catalog").json()
    assert registry.cache_info()["entries"] == 0
    assert [e["name"] for e in entries] == list(catalog())
    for e in entries:
        robot = builtin(e["name"])  # another registry's cache: the one this client's app holds stays empty
        assert (e["dof"], e["tip_frame"], e["source"]) == (robot.dof, robot.tip_frame, robot.source), e["name"]
        assert e["description"] == catalog()[e["name"]].description
    assert registry.cache_info()["entries"] == 0


@pytest.mark.parametrize("item", manifest()["refused"], ids=lambda r: r["file"].rsplit("/", 1)[-1])
def test_each_refused_file_answers_its_reason_through_post_robots(client: TestClient, item: dict) -> None:
    """What POST /robots answers for the files the catalog leaves out: a 422 (413 for the 101-DoF tiago_dual, over
    KINSERVE_MAX_DOF) with the reason the manifest records, never a 500, and nothing stored."""
    robots = example_robot_data_dir()
    assert robots is not None
    r = client.post("/robots", json={"urdf": (robots / item["file"]).read_text()})
    assert r.status_code == item["status"], r.text
    assert r.json()["detail"] == item["reason"]
    assert client.get("/robots").json() == []
    assert json.dumps(item)  # plain JSON in the manifest
