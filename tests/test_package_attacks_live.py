"""Hostile robot packages against a real server: each is refused with 413 in bounded time while /health keeps
answering within a second (the archive is read off the event loop, under its bounds).

The attacks use the service's default limits: a zip and a tar.gz whose members unpack to 128 MiB of zeros
(KINSERVE_MAX_PACKAGE_UNPACKED_BYTES is 64 MiB), and a zip of 10 000 files (KINSERVE_MAX_PACKAGE_FILES is 1000),
three clients sending them at once, twice each.
"""

from __future__ import annotations

import io
import tarfile
import threading
import time
import zipfile
from collections.abc import Iterator

import httpx
import pytest

from .live import LiveServer, live_server

URDF = b'<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
ZEROS = 128 << 20


def zip_bomb() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("pkg/robot.urdf", URDF)
        archive.writestr("pkg/meshes/zeros.stl", bytes(ZEROS))
    return buffer.getvalue()


def targz_bomb() -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz", compresslevel=9) as archive:
        for name, data in (("pkg/robot.urdf", URDF), ("pkg/meshes/zeros.stl", bytes(ZEROS))):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def many_files() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("pkg/robot.urdf", URDF)
        for k in range(10_000):
            archive.writestr(f"pkg/f{k}.txt", b"")
    return buffer.getvalue()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("package-attacks")) as s:
        yield s


def test_hostile_packages_are_refused_in_bounded_time_and_health_keeps_answering(server: LiveServer) -> None:
    attacks = {"zip bomb": zip_bomb(), "tar.gz bomb": targz_bomb(), "10 000 files": many_files()}
    answers: list[tuple[str, int, float, str]] = []

    def attack(name: str, archive: bytes) -> None:
        with httpx.Client(base_url=server.url, timeout=60) as c:
            for _ in range(2):
                t0 = time.perf_counter()
                r = c.post("/robots/package", files={"file": ("robot.zip", archive)})
                answers.append((name, r.status_code, time.perf_counter() - t0, r.text))

    threads = [threading.Thread(target=attack, args=item) for item in attacks.items()]
    worst = 0.0
    with httpx.Client(base_url=server.url, timeout=10) as health:
        for t in threads:
            t.start()
        while any(t.is_alive() for t in threads):
            t0 = time.perf_counter()
            assert health.get("/health").status_code == 200
            worst = max(worst, time.perf_counter() - t0)
            time.sleep(0.05)
        for t in threads:
            t.join()
    assert len(answers) == 6
    for name, status, seconds, text in answers:
        assert status == 413, (name, text)
        assert ("KINSERVE_MAX_PACKAGE_FILES" if name == "10 000 files" else "KINSERVE_MAX_PACKAGE_UNPACKED_BYTES") in text
        assert seconds < 15, (name, seconds)
    assert worst < 1.0, worst
    assert httpx.get(f"{server.url}/health").json()["robots"] == 0  # nothing was stored
