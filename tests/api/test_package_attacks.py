"""Hostile robot package archives: each is refused with a 4xx naming the problem, before anything big is unpacked,
and leaves nothing stored (no robot, no blob)."""

from __future__ import annotations

import gzip
import io
import stat
import tarfile
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

from ..packages import targz_bytes, zip_bytes

UNPACKED = 4 << 20  # KINSERVE_MAX_PACKAGE_UNPACKED_BYTES here
FILES = 50  # KINSERVE_MAX_PACKAGE_FILES here
PACKED = 2 << 20  # KINSERVE_MAX_PACKAGE_BYTES here
STL = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n"


def urdf(uri: str = "package://pkg/meshes/box.stl", head: str = "") -> bytes:
    """A one-joint URDF whose base link's collision is the mesh ``uri``."""
    return (
        f'{head}<robot name="m"><link name="base"><collision><geometry><mesh filename="{uri}"/></geometry></collision></link>'
        '<link name="l1"/><joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    ).encode()


def valid(**more: bytes) -> dict[str, bytes]:
    return {"pkg/robot.urdf": urdf(), "pkg/meshes/box.stl": STL, **more}


def tar_with(add: Callable[[tarfile.TarFile], None]) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz", encoding="utf-8", errors="surrogateescape") as archive:
        for name, data in valid().items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
        add(archive)
    return buffer.getvalue()


def special(name: str, kind: bytes, linkname: str = "") -> Callable[[tarfile.TarFile], None]:
    def add(archive: tarfile.TarFile) -> None:
        info = tarfile.TarInfo(name)
        info.type, info.linkname = kind, linkname
        archive.addfile(info)

    return add


def zip_symlink() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in valid().items():
            archive.writestr(name, data)
        info = zipfile.ZipInfo("pkg/meshes/link.stl")
        info.create_system = 3
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        archive.writestr(info, "/etc/passwd")
    return buffer.getvalue()


def zip_duplicate() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive, pytest.warns(UserWarning, match="Duplicate name"):
        for name, data in valid().items():
            archive.writestr(name, data)
        archive.writestr("pkg/meshes/box.stl", b"solid other\nendsolid other\n")
    return buffer.getvalue()


def zip_not_utf8() -> bytes:
    data = zip_bytes(valid(**{"pkg/X.stl": STL}))
    return data.replace(b"pkg/X.stl", b"pkg/\xff.stl")  # the name's bytes, in the local and the central header


def zip_bomb() -> bytes:
    return zip_bytes(valid(**{"pkg/zeros.stl": bytes(2 * UNPACKED)}), zipfile.ZIP_DEFLATED)


def targz_bomb() -> bytes:
    """A tar.gz whose one member declares, and holds, 64 MiB of zeros (64 kB compressed)."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz", compresslevel=9) as archive:
        info = tarfile.TarInfo("pkg/zeros.stl")
        info.size = 64 << 20
        archive.addfile(info, io.BytesIO(bytes(info.size)))
    return buffer.getvalue()


ATTACKS: dict[str, tuple[Callable[[], bytes], int, str]] = {
    "zip bomb": (zip_bomb, 413, "KINSERVE_MAX_PACKAGE_UNPACKED_BYTES"),
    "tar.gz bomb": (targz_bomb, 413, "KINSERVE_MAX_PACKAGE_UNPACKED_BYTES"),
    "too many members": (lambda: zip_bytes(valid(**{f"pkg/f{k}.txt": b"" for k in range(FILES)})), 413, "KINSERVE_MAX_PACKAGE_FILES"),
    "over the packed limit": (lambda: zip_bytes(valid(**{"pkg/big.txt": bytes(PACKED)})), 413, "KINSERVE_MAX_PACKAGE_BYTES"),
    "dot-dot in a zip": (lambda: zip_bytes(valid(**{"pkg/../../evil.stl": STL})), 422, "'..' part"),
    "dot-dot in a tar": (lambda: targz_bytes(valid(**{"../evil.stl": STL})), 422, "'..' part"),
    "absolute path": (lambda: targz_bytes(valid(**{"/etc/evil.stl": STL})), 422, "absolute path"),
    "drive letter": (lambda: zip_bytes(valid(**{"C:/evil.stl": STL})), 422, "absolute path"),
    "backslash": (lambda: zip_bytes(valid(**{"pkg\\..\\evil.stl": STL})), 422, "backslash"),
    "tar symlink": (lambda: tar_with(special("pkg/meshes/link.stl", tarfile.SYMTYPE, "/etc/passwd")), 422, "symbolic link"),
    "tar hard link": (lambda: tar_with(special("pkg/meshes/hard.stl", tarfile.LNKTYPE, "pkg/robot.urdf")), 422, "hard link"),
    "zip symlink": (zip_symlink, 422, "symbolic link"),
    "fifo": (lambda: tar_with(special("pkg/fifo", tarfile.FIFOTYPE)), 422, "FIFO"),
    "device": (lambda: tar_with(special("pkg/dev", tarfile.CHRTYPE)), 422, "device"),
    "duplicate names in a zip": (zip_duplicate, 422, "the same name"),
    "duplicate names in a tar": (lambda: tar_with(lambda a: a.addfile(_info("./pkg/meshes/box.stl", STL), io.BytesIO(STL))), 422, "the same name"),
    "nested archive": (lambda: zip_bytes(valid(**{"pkg/inner.zip": zip_bytes(valid())})), 422, "itself an archive"),
    "nested archive by its bytes": (lambda: zip_bytes(valid(**{"pkg/meshes/box.stl": gzip.compress(STL)})), 422, "itself an archive"),
    "non-UTF-8 zip name": (zip_not_utf8, 422, "not UTF-8"),
    "non-UTF-8 tar name": (lambda: tar_with(lambda a: a.addfile(_info("pkg/\udcff.stl", STL), io.BytesIO(STL))), 422, "not UTF-8"),
    "DOCTYPE": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf(head='<!DOCTYPE r [<!ENTITY e "x">]>')})), 422, "markup declaration"),
    "package URI escaping the root": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf("package://pkg/../../etc/passwd.stl")})), 422, "outside the archive"),
    "relative URI escaping the root": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf("../../x.stl")})), 422, "outside the archive"),
    "absolute file URI": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf("file:///etc/x.stl")})), 422, "absolute path"),
    "http URI": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf("http://example.com/x.stl")})), 422, "only package://"),
    "missing mesh": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf("package://pkg/meshes/gone.stl")})), 422, "'package://pkg/meshes/gone.stl' is not in the archive"),
    "unknown package": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf("package://other/box.stl")})), 422, "no package 'other'"),
    "unknown mesh extension": (lambda: zip_bytes(valid(**{"pkg/robot.urdf": urdf("package://pkg/meshes/box.exe"), "pkg/meshes/box.exe": STL})), 422, "only .stl, .dae, .obj, .ply"),
    "neither zip nor gzip": (lambda: b"BZh91AY&SY" + bytes(100), 422, "a .zip or a .tar.gz"),
    "gzip but not tar": (lambda: gzip.compress(b"not a tar " * 100), 422, "not a readable tar"),
    "no urdf": (lambda: zip_bytes({"pkg/meshes/box.stl": STL}), 422, "no .urdf file"),
    "two urdfs, none named": (lambda: zip_bytes(valid(**{"pkg/other.urdf": urdf()})), 422, "name one with the field urdf"),
}


def _info(name: str, data: bytes) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    return info


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, Path]]:
    data = tmp_path_factory.mktemp("attacks") / "data"
    settings = Settings(data_dir=data, max_package_unpacked_bytes=UNPACKED, max_package_files=FILES, max_package_bytes=PACKED)
    with TestClient(create_app(settings)) as c:
        yield c, data


def test_a_small_valid_package_loads(client: tuple[TestClient, Path]) -> None:
    c, data = client
    for archive in (zip_bytes(valid()), targz_bytes(valid())):
        r = c.post("/robots/package", files={"file": ("p", archive)})
        assert r.status_code in (200, 201), r.text
        assert r.json()["collision"]["geometries"] == 1
    assert c.delete(f"/robots/{r.json()['id']}").status_code == 204


@pytest.mark.parametrize("attack", list(ATTACKS))
def test_a_hostile_archive_is_refused_naming_the_problem_and_stores_nothing(client: tuple[TestClient, Path], attack: str) -> None:
    c, data = client
    make, status, says = ATTACKS[attack]
    archive = make()
    start = time.perf_counter()
    r = c.post("/robots/package", files={"file": ("package", archive)})
    elapsed = time.perf_counter() - start
    assert r.status_code == status, r.text
    assert says in r.json()["detail"], r.json()["detail"]
    assert elapsed < 2.0  # bounded before anything big is unpacked (the 64 MiB tar.gz bomb stops at 4 MiB)
    assert c.get("/robots").json() == []
    assert not any((data / "blobs").glob("*/*"))


def test_a_repeated_form_field_is_named(client: tuple[TestClient, Path]) -> None:
    c, _ = client
    r = c.post("/robots/package", files=[("file", ("p", zip_bytes(valid()))), ("urdf", (None, "pkg/robot.urdf")), ("urdf", (None, "x"))])
    assert r.status_code == 422 and "'urdf' was sent 2 times" in r.text
