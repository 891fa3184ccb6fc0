"""Built-in robots: the DH tables in ``robots/`` and every URDF example-robot-data ships that builds.

example-robot-data's PyPI wheel carries data only; its URDFs live under the
installed distribution's ``cmeel.prefix/share/example-robot-data/robots``,
located through ``importlib.metadata`` (never a machine path). Which of them
are built-ins, under which names, with which tip frames and DoF, is read from
the checked-in manifest (:mod:`.erd_manifest`): listing the catalog builds no
model. Only the curated arms' meshes are served (and kept in the image).
"""

from __future__ import annotations

import importlib.metadata
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ..config import get_settings
from .erd_manifest import installed_version, manifest

SOURCE_ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"  # a source checkout or editable install
ERD_SUBDIR = "cmeel.prefix/share/example-robot-data/robots"


@dataclass(frozen=True)
class CatalogEntry:
    """A robot loadable by name: where its source is and which frame is its tool flange."""

    name: str
    source: str  # "dh" | "urdf"
    description: str
    path: Path
    tip_frame: str | None = None
    dof: int | None = None  # None: not known without building (a DH table's links, or the manifest of another version)
    curated: bool = False  # one of the 16 hand-picked URDF arms (app/registry/erd_manifest.py CURATED): its meshes are served
    group: str | None = None  # a variant: the SRDF group kept free, every other joint locked (erd_manifest.VARIANTS)


def dh_robots_dir() -> Path | None:
    """The folder of built-in DH tables: ``KINSERVE_ROBOTS_DIR``, the checkout's ``robots/``, or the
    copy a wheel installs under ``<prefix>/share/kinserve/robots``."""
    override = get_settings().robots_dir
    if override is not None:
        return override
    if SOURCE_ROBOTS_DIR.is_dir():
        return SOURCE_ROBOTS_DIR
    try:
        dist = importlib.metadata.distribution("kinserve")
    except importlib.metadata.PackageNotFoundError:
        return None
    for file in dist.files or []:
        if file.name.endswith(".json") and "share/kinserve/robots" in file.as_posix():
            return Path(str(dist.locate_file(file))).resolve().parent
    return None


def example_robot_data_dir() -> Path | None:
    """The installed example-robot-data robots folder, or None when the package is absent."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    path = Path(str(dist.locate_file(ERD_SUBDIR)))
    return path if path.is_dir() else None


@lru_cache(maxsize=1)
def catalog() -> dict[str, CatalogEntry]:
    """All built-in robots by name: DH files first, then the manifest's URDFs that are installed (the curated arms
    first). The manifest's DoF is used only when it was generated from the installed example-robot-data version."""
    entries: dict[str, CatalogEntry] = {}
    folder = dh_robots_dir()
    for path in sorted(folder.glob("*.json")) if folder else []:
        table = json.loads(path.read_text())
        links = table.get("links")
        dof = len(links) if isinstance(links, list) else None
        entries[path.stem] = CatalogEntry(path.stem, "dh", table.get("description", ""), path, "tool", dof)
    erd = example_robot_data_dir()
    if erd is not None:
        known = manifest()
        current = known.get("example_robot_data") == installed_version()
        for item in known["robots"]:
            path = erd / item["file"]
            if item["name"] not in entries and path.is_file():
                dof = item["dof"] if current else None
                entries[item["name"]] = CatalogEntry(
                    item["name"], "urdf", item["description"], path, item["tip_frame"], dof, bool(item["curated"]), item.get("group")
                )
    return entries
