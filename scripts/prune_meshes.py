"""Remove example-robot-data's mesh files except those the built-in URDF arms draw and collide with (the Dockerfile).

    python scripts/prune_meshes.py <URDF path under example-robot-data's robots folder>...

Keeps every file a listed URDF's ``<visual>`` and ``<collision>`` elements name through a
``package://example-robot-data/…`` URI and deletes every other file in the package's ``meshes`` folders (the
robots whose meshes are not shipped);
then prints what is kept and its size. Standard library only: it runs before kinserve is installed.
"""

from __future__ import annotations

import importlib.metadata
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

PREFIX = "package://example-robot-data/"
ROBOTS = "cmeel.prefix/share/example-robot-data/robots"  # in the installed distribution (as app/registry/catalog.py)


def kept_files(robots: Path, urdfs: list[str]) -> set[Path]:
    share = robots.parent
    keep: set[Path] = set()
    for rel in urdfs:
        root = ET.parse(robots / rel).getroot()
        for mesh in [*root.iterfind(".//visual/geometry/mesh"), *root.iterfind(".//collision/geometry/mesh")]:
            uri = mesh.get("filename", "")
            if uri.startswith(PREFIX):
                keep.add((share / uri.removeprefix(PREFIX)).resolve())
    return keep


def main(argv: list[str]) -> int:
    robots, urdfs = Path(str(importlib.metadata.distribution("example-robot-data").locate_file(ROBOTS))).resolve(), argv
    keep = kept_files(robots, urdfs)
    kept = 0
    for folder in [*robots.glob("*/*meshes"), *robots.glob("*/*/meshes")]:
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            if path.resolve() in keep:
                kept += path.stat().st_size
            else:
                path.unlink()
    missing = [p for p in keep if not p.is_file()]
    print(f"kept {len(keep) - len(missing)} mesh files, {kept / 1e6:.1f} MB", file=sys.stderr)
    if missing:
        print(f"missing: {sorted(map(str, missing))}", file=sys.stderr)
    return 1 if missing else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
