"""Robot package archives for the tests, built from example-robot-data's own files (the panda's URDF, SRDF and
meshes, as the built-in ``panda`` is built from them), in the layouts a user's archive may have."""

from __future__ import annotations

import io
import tarfile
import zipfile
from collections.abc import Mapping
from functools import cache
from pathlib import Path

from app.registry.catalog import catalog

PANDA_URDF = catalog()["panda"].path
PANDA_DIR = PANDA_URDF.parents[1]  # …/example-robot-data/robots/panda_description
ERD_ROOT = PANDA_DIR.parents[1]  # …/share/example-robot-data: what package://example-robot-data/ stands for
ERD_PREFIX = "package://example-robot-data/robots/panda_description/"
LINK3 = "example-robot-data/robots/panda_description/meshes/collision/link3.stl"  # a mesh URI without package://


@cache
def _panda_files() -> tuple[tuple[str, bytes], ...]:
    """panda_description's URDF, SRDF and meshes, named relative to that folder."""
    out = [("urdf/panda.urdf", PANDA_URDF.read_bytes()), ("srdf/panda.srdf", (PANDA_DIR / "srdf/panda.srdf").read_bytes())]
    out += [(p.relative_to(PANDA_DIR).as_posix(), p.read_bytes()) for p in sorted((PANDA_DIR / "meshes").rglob("*")) if p.is_file()]
    return tuple(out)


def panda(layout: str = "erd", srdf: bool = True) -> dict[str, bytes]:
    """The panda package's files by archive name, in one of these layouts:

    * ``erd``: as installed, under ``example-robot-data/robots/panda_description/``; the URDF unchanged, its
      ``package://example-robot-data/…`` URIs resolve to the folder of that name;
    * ``package_xml``: under ``src/franka/``, whose ``package.xml`` names the package ``franka_description``,
      the URIs rewritten ``package://franka_description/…``;
    * ``relative``: the URDF at ``panda/panda.urdf`` with its URIs rewritten relative to it (``meshes/…``);
    * ``file``: as ``relative``, written ``file://meshes/…``.
    """
    files = dict(_panda_files())
    if not srdf:
        del files["srdf/panda.srdf"]
    urdf = files.pop("urdf/panda.urdf").decode()
    if layout == "erd":
        return {"example-robot-data/robots/panda_description/" + k: v for k, v in {**files, "urdf/panda.urdf": urdf.encode()}.items()}
    if layout == "package_xml":
        urdf = urdf.replace(ERD_PREFIX, "package://franka_description/")
        xml = b"<?xml version='1.0'?><package format='3'><name>franka_description</name><version>1.0.0</version></package>"
        return {"src/franka/" + k: v for k, v in {**files, "urdf/panda.urdf": urdf.encode(), "package.xml": xml}.items()}
    if layout in ("relative", "file"):
        urdf = urdf.replace(ERD_PREFIX, "" if layout == "relative" else "file://")
        return {"panda/" + k: v for k, v in {**files, "panda.urdf": urdf.encode()}.items()}
    raise ValueError(layout)


def zip_bytes(files: Mapping[str, bytes], compression: int = zipfile.ZIP_STORED) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression) as archive:
        for name, data in files.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def targz_bytes(files: Mapping[str, bytes], level: int = 1) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz", compresslevel=level) as archive:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def installed(uri: str) -> Path:
    """The installed file of a panda mesh URI as the URDF writes it (``package://example-robot-data/…``)."""
    return ERD_ROOT / uri.removeprefix("package://example-robot-data/")
