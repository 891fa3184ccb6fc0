"""A robot package on an object store shared by replicas (SeaweedFS): loaded through one replica, it rebuilds
on another, with no copy of its meshes of its own, from the blobs beside its record, collision model and mesh
route included; a delete removes the blobs too. Skipped without the ``weed`` binary unless KINSERVE_REQUIRE_S3=1."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

from .. import seaweed
from ..packages import LINK3, installed, panda, zip_bytes
from ..ports import loopback_ports
from ..seaweed import BUCKET, SeaweedFS, need_weed, seaweedfs

PANDA_FOLDED = [0.0, 0.3, 0.0, -3.0, 0.0, 0.5, 0.0, 0.0]
PORTS = range(18760, 18800)  # this module's SeaweedFS listens on ports from here


def ports_in_range(n: int) -> list[int]:
    return loopback_ports(PORTS, n)


@pytest.fixture(scope="module")
def weed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SeaweedFS]:
    binary = need_weed()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(seaweed, "free_ports", ports_in_range)
        with seaweedfs(tmp_path_factory.mktemp("seaweedfs"), binary) as store:
            yield store


def replica(weed: SeaweedFS, prefix: str, data_dir: Path, monkeypatch: pytest.MonkeyPatch) -> TestClient:
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_DEFAULT_REGION"):
        monkeypatch.setenv(name, weed.env[name])
    return TestClient(create_app(Settings(data_dir=data_dir, store=f"s3://{BUCKET}/{prefix}", s3_endpoint_url=weed.endpoint, store_timeout=5)))


def test_a_package_loaded_through_one_replica_rebuilds_with_its_meshes_on_another(
    weed: SeaweedFS, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    prefix = f"t-{uuid.uuid4().hex[:10]}"
    with replica(weed, prefix, tmp_path / "a", monkeypatch) as a, replica(weed, prefix, tmp_path / "b", monkeypatch) as b:
        loaded = a.post("/robots/package", files={"file": ("panda.zip", zip_bytes(panda("erd")))})
        assert loaded.status_code == 201, loaded.text
        robot = loaded.json()["id"]
        keys = [o["Key"] for o in weed.client().list_objects_v2(Bucket=BUCKET, Prefix=f"{prefix}/blobs/{robot}/").get("Contents", [])]
        assert len(keys) == 19  # one blob per distinct mesh file, named by its SHA-256
        summary = b.get(f"/robots/{robot}").json()
        assert summary["collision"] == {"geometries": 17, "pairs": 44, "pairs_from": "srdf"} and summary["has_meshes"]
        folded = b.post(f"/robots/{robot}/collisions", json={"q": PANDA_FOLDED}).json()
        assert folded["in_collision"] and {"a": "panda_link1", "b": "panda_link6"} in folded["pairs"]
        assert not (tmp_path / "b" / "blobs").exists()  # replica b holds only its cache, fetched from the store
        mesh = b.get(f"/robots/{robot}/meshes/{LINK3}")
        assert mesh.status_code == 200 and mesh.content == installed("package://" + LINK3).read_bytes()
        assert b.delete(f"/robots/{robot}").status_code == 204
        assert weed.client().list_objects_v2(Bucket=BUCKET, Prefix=f"{prefix}/blobs/{robot}/").get("KeyCount", 0) == 0
