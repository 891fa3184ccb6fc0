"""Requirements from pyproject.toml, one a line, for ``pip install -r`` (the Dockerfile; a slim virtualenv).

    python scripts/requirements.py build            # [build-system] requires
    python scripts/requirements.py run              # [project] dependencies, as `pip install .` installs them
    python scripts/requirements.py slim [EXTRA...]  # the same, less [tool.kinserve.slim]'s, plus its `instead`
    python scripts/requirements.py no-deps          # what `slim` leaves out, for `pip install --no-deps -r`

``slim`` and ``no-deps`` install the service without what its code never reaches: yourdfpy requires
``trimesh[easy]`` (scipy, embreex, pillow, networkx, shapely, manifold3d, rtree…, ~240 MiB) for meshes and scene
graphs, and the service reads URDFs with it without either, which needs trimesh's core (numpy) and six only.
``EXTRA`` names optional-dependency groups to add (``test``). Standard library only: it runs before anything is
installed. Give ``--pyproject PATH`` when pyproject.toml is not in the current folder.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from pathlib import Path


def name(requirement: str) -> str:
    """A requirement's distribution name, normalised (PEP 503)."""
    found = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)
    if found is None:
        raise ValueError(f"not a requirement: {requirement!r}")
    return re.sub(r"[-_.]+", "-", found.group(1)).lower()


def requirements(project: dict, what: str, extras: list[str]) -> list[str]:
    if what == "build":
        return list(project["build-system"]["requires"])
    run = list(project["project"]["dependencies"])
    for extra in extras:
        run += project["project"]["optional-dependencies"][extra]
    slim = project["tool"]["kinserve"]["slim"]
    without = {name(r) for r in slim["without-dependencies"]}
    if what == "run":
        return run
    if what == "no-deps":
        return [r for r in run if name(r) in without]
    return [r for r in run if name(r) not in without] + list(slim["instead"])


def main(argv: list[str] | None = None) -> None:
    cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cli.add_argument("what", choices=["build", "run", "slim", "no-deps"])
    cli.add_argument("extras", nargs="*", metavar="EXTRA", help="optional-dependency groups to add (run, slim, no-deps)")
    cli.add_argument("--pyproject", type=Path, default=Path("pyproject.toml"))
    args = cli.parse_args(argv)
    project = tomllib.loads(args.pyproject.read_text())
    sys.stdout.write("".join(f"{r}\n" for r in requirements(project, args.what, args.extras)))


if __name__ == "__main__":
    main()
