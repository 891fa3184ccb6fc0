"""Regenerate app/registry/example_robot_data.json: the built-in robots example-robot-data's URDFs make.

    python scripts/erd_manifest.py          # from a checkout, with the example-robot-data the service uses

Builds every URDF the installed example-robot-data ships (app/registry/erd_manifest.py: names, tip frames,
descriptions, refused files and why) and writes the manifest the catalog serves; tests/registry/test_erd_manifest.py
fails until it is rerun after example-robot-data or the naming rule changes.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.registry.catalog import dh_robots_dir, example_robot_data_dir  # noqa: E402
from app.registry.erd_manifest import MANIFEST, generate, write  # noqa: E402


def main() -> int:
    robots, dh = example_robot_data_dir(), dh_robots_dir()
    if robots is None:
        print("example-robot-data is not installed", file=sys.stderr)
        return 1
    data = generate(robots, {p.stem for p in dh.glob("*.json")} if dh else set())
    write(data)
    print(f"{MANIFEST}: {len(data['robots'])} robots, {len(data['refused'])} refused", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
