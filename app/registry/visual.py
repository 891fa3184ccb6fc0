"""What the page needs to draw a built-in URDF robot as it looks: its URDF, the mesh files it names, its SRDF poses.

Only the curated built-in URDF arms have meshes here (``CatalogEntry.curated``:
the other example-robot-data robots' meshes add ~204 MB, so the image prunes
them and no environment serves them), and only the files their own URDF's
``<visual>`` and ``<collision>`` elements name are served: :func:`mesh_files` reads the
URDF once and maps each ``package://<package>/<path>`` URI (minus the scheme)
to the file under the installed example-robot-data folder (the visual meshes by default; with
``COLLISION`` the collision meshes too, which ``GET /robots/{id}/collision-geometry`` points at). A client's path is
only ever a key into that map; it never reaches the file system.
The built-in URDFs are the package's own trusted files (the same ones the models
are built from), so they are parsed with the standard library.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

from .catalog import CatalogEntry, catalog, example_robot_data_dir
from .erd_manifest import srdf_path

PACKAGE = "example-robot-data"  # the ROS package name the built-in URDFs' mesh URIs use
MEDIA_TYPES = {".stl": "model/stl", ".dae": "model/vnd.collada+xml", ".obj": "model/obj", ".ply": "application/octet-stream"}
# SRDF group states tried for the page's opening pose, in this order (a robot's "ready" pose first)
POSE_NAMES = ("ready", "default", "arm_up", "home", "hold-up")


def urdf_entry(robot_id: str) -> CatalogEntry | None:
    """The catalog entry of ``robot_id`` when it is a built-in URDF robot, else None."""
    entry = catalog().get(robot_id)
    return entry if entry is not None and entry.source == "urdf" else None


def package_root() -> Path | None:
    """``share/example-robot-data``: the folder ``package://example-robot-data/`` stands for."""
    robots = example_robot_data_dir()
    return robots.parent.resolve() if robots is not None else None


VISUAL = ("visual",)
COLLISION = ("visual", "collision")  # what the mesh route serves: the meshes drawn and the meshes checked


def visual_mesh_uris(urdf: Path, elements: tuple[str, ...] = VISUAL) -> list[str]:
    """The ``package://`` URIs of the meshes the URDF's ``<visual>`` (and, as ``elements`` says, ``<collision>``)
    elements name, in document order."""
    root = ET.parse(urdf).getroot()
    uris = [m.get("filename", "") for element in elements for m in root.iterfind(f".//{element}/geometry/mesh")]
    return list(dict.fromkeys(u for u in uris if u.startswith("package://")))


@lru_cache(maxsize=64)
def mesh_files(robot_id: str, elements: tuple[str, ...] = VISUAL) -> dict[str, Path]:
    """The allow-list of ``robot_id``'s mesh files: ``<package>/<path>`` (the URI after ``package://``) → file,
    of its ``<visual>`` elements (``elements``: :data:`COLLISION` adds its ``<collision>`` elements').

    Empty for robots that are not built-in URDFs and for built-ins whose meshes are not shipped. A URI whose file is missing, outside the package folder, or
    of a package other than example-robot-data is left off.
    """
    entry, root = urdf_entry(robot_id), package_root()
    if entry is None or not entry.curated or root is None:
        return {}
    files: dict[str, Path] = {}
    for uri in visual_mesh_uris(entry.path, elements):
        key = uri.removeprefix("package://")
        package, _, rest = key.partition("/")
        if package != PACKAGE or Path(rest).suffix.lower() not in MEDIA_TYPES:
            continue
        path = (root / rest).resolve()
        if path.is_relative_to(root) and path.is_file():
            files[key] = path
    return files


def builtin_mesh(uri: str) -> Path | None:
    """The installed example-robot-data file of a ``package://example-robot-data/…`` mesh URI (visual or
    collision), None for any other URI or a file that is not there."""
    root = package_root()
    package, _, rest = uri.removeprefix("package://").partition("/")
    if root is None or not uri.startswith("package://") or package != PACKAGE or Path(rest).suffix.lower() not in MEDIA_TYPES:
        return None
    path = (root / rest).resolve()
    return path if path.is_relative_to(root) and path.is_file() else None


@lru_cache(maxsize=64)
def named_poses(robot_id: str) -> tuple[tuple[str, dict[str, float]], ...]:
    """The SRDF ``<group_state>`` poses of a built-in URDF robot (name, joint → value in rad or m), those named in
    :data:`POSE_NAMES` first in that order, then the rest in document order; joints with several values (a
    floating base) are left out."""
    entry = urdf_entry(robot_id)
    srdf = srdf_path(entry.path) if entry is not None else None
    if srdf is None:
        return ()
    poses: list[tuple[str, dict[str, float]]] = []
    for state in ET.parse(srdf).getroot().iterfind("group_state"):
        values: dict[str, float] = {}
        for joint in state.iterfind("joint"):
            parts = (joint.get("value") or "").split()
            if len(parts) == 1:
                try:
                    values[joint.get("name", "")] = float(parts[0])
                except ValueError:
                    continue
        poses.append((state.get("name", ""), values))
    rank = {name: k for k, name in enumerate(POSE_NAMES)}
    return tuple(sorted(poses, key=lambda p: rank.get(p[0], len(rank))))
