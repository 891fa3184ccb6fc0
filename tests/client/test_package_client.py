"""Client.load_package against a live server: a description folder (zipped by the client) and an archive's
bytes load the panda with its meshes, which compute like the built-in ``panda``."""

from __future__ import annotations

import io
import shutil
import zipfile
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from kinserve import Client, InvalidInput
from kinserve.client import zip_folder

from ..live import LiveServer, live_server
from ..packages import ERD_PREFIX, PANDA_DIR, installed, panda, zip_bytes
from ..ports import loopback_ports

Q = [0.1, -0.5, 0.2, -2.0, 0.1, 1.5, 0.7, 0.01]


def free_port_in_range() -> int:
    return loopback_ports(range(18700, 18760))[0]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("package-client"), port=free_port_in_range()) as s:
        yield s


@pytest.fixture
def description(tmp_path: Path) -> Path:
    """A copy of panda_description whose URDF names its meshes ``package://panda_description/…``."""
    folder = tmp_path / "panda_description"
    for name in ("meshes", "srdf"):
        shutil.copytree(PANDA_DIR / name, folder / name)
    (folder / "urdf").mkdir()
    text = (PANDA_DIR / "urdf/panda.urdf").read_text().replace(ERD_PREFIX, "package://panda_description/")
    (folder / "urdf/panda.urdf").write_text(text)
    (folder / "urdf/panda_collision.urdf").write_text(text)  # a second URDF: the client must name one
    (folder / ".git").mkdir()
    (folder / ".git/config").write_text("[core]")
    return folder


def test_load_package_from_a_folder_zips_it_and_serves_its_meshes(server: LiveServer, description: Path) -> None:
    with Client(server.url) as client:
        with pytest.raises(InvalidInput, match="name one with the field urdf"):
            client.load_package(description)
        robot = client.load_package(description, urdf="panda_description/urdf/panda.urdf")
        assert robot.summary["has_meshes"] and robot.summary["collision"]["pairs_from"] == "srdf"
        builtin = client.robot("panda")
        np.testing.assert_allclose(robot.fkine(Q, frames="panda_link8"), builtin.fkine(Q, frames="panda_link8"), rtol=0, atol=1e-12)
        mesh = "panda_description/meshes/collision/link2.stl"
        got = httpx.get(f"{server.url}/robots/{robot.id}/meshes/{mesh}", timeout=30)
        assert got.content == (description / "meshes/collision/link2.stl").read_bytes()
    names = zipfile.ZipFile(io.BytesIO(zip_folder(description))).namelist()
    assert "panda_description/urdf/panda.urdf" in names and not any(".git" in n for n in names)


def test_load_package_from_bytes_round_trips(server: LiveServer) -> None:
    with Client(server.url) as client:
        robot = client.load_package(zip_bytes(panda("relative")), name="panda-rel", locked_joints={"panda_finger_joint1": 0.02})
        assert robot.summary["name"] == "panda-rel" and robot.summary["locked_joints"] == {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}  # its mimic joint with it
        again = client.load_package(zip_bytes(panda("relative")), name="panda-rel", locked_joints={"panda_finger_joint1": 0.02})
        assert again.id == robot.id
        got = httpx.get(f"{server.url}/robots/{robot.id}/meshes/meshes/collision/link3.stl", timeout=30)
        assert got.content == installed(ERD_PREFIX + "meshes/collision/link3.stl").read_bytes()
        assert robot.collisions(Q[:7])["in_collision"] is False
        client.delete(robot)
