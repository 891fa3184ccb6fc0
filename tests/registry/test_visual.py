"""The built-in URDF robots' meshes: the allow-list, the SRDF poses, and the Dockerfile keeping those files."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from app.registry.catalog import catalog, example_robot_data_dir
from app.registry.visual import mesh_files, named_poses, visual_mesh_uris

from ..conftest import builtin

ROOT = Path(__file__).resolve().parents[2]


def test_the_allow_list_is_the_urdf_visual_meshes_and_every_file_exists() -> None:
    entry = catalog()["ur5"]
    uris = visual_mesh_uris(entry.path)
    files = mesh_files("ur5")
    assert sorted(files) == sorted(u.removeprefix("package://") for u in uris)
    assert len(files) == 7 and all(k.endswith(".dae") and "/visual/" in k for k in files)
    root = example_robot_data_dir()
    assert root is not None
    for key, path in files.items():
        assert path.is_file() and path.is_relative_to(root.parent.resolve())
        assert path.as_posix().endswith(key.removeprefix("example-robot-data/"))
    assert mesh_files("puma560") == {} and mesh_files("no-such-robot") == {}
    assert set(mesh_files("panda")).isdisjoint(files)


def test_srdf_named_poses_put_the_preferred_names_first() -> None:
    poses = dict(named_poses("panda"))
    assert list(dict(named_poses("panda")))[0] == "default"
    assert poses["default"]["panda_joint4"] == -2.35619
    assert named_poses("ur5") == () and named_poses("puma560") == ()
    assert [name for name, _ in named_poses("z1")][:2] == ["arm_up", "home"]


def test_only_the_curated_arms_serve_meshes() -> None:
    """The other example-robot-data robots' visual meshes would add ~204 MB to the image (329 files, measured with
    scripts/prune_meshes.py's kept_files): they are pruned there and served nowhere, so every environment agrees.
    A variant of a curated arm (panda_arm) serves that arm's meshes."""
    with_meshes = {n for n, e in catalog().items() if e.curated}
    variants = {n for n in with_meshes if catalog()[n].group is not None}  # drawn with their arm's meshes
    assert len(with_meshes - variants) == 16 and {"ur5", "panda", "pr2", "baxter"} <= with_meshes and variants == {"panda_arm"}
    assert mesh_files("panda_arm") == mesh_files("panda")
    assert all(catalog()[n].source == "urdf" for n in with_meshes)
    for name in ("go1", "talos_reduced", "ur3_gripper"):
        entry = catalog()[name]
        assert not entry.curated and visual_mesh_uris(entry.path), name  # its URDF names meshes; none is served
        assert mesh_files(name) == {}
    assert all(mesh_files(n) for n in with_meshes)


def test_the_dockerfile_keeps_the_meshes_of_every_built_in_urdf() -> None:
    """The image prunes example-robot-data to the visual and collision meshes of the URDFs the Dockerfile lists: that
    list must be the catalog's robots with meshes (the curated arms), or a robot would lose its meshes (or its
    collision model) in the image."""
    text = (ROOT / "Dockerfile").read_text()
    listed = set(re.findall(r"[\w-]+/(?:urdf|robots)/[\w-]+\.urdf", text))
    root = example_robot_data_dir()
    assert root is not None
    built_in = {str(e.path.relative_to(root)) for e in catalog().values() if e.curated}
    assert listed == built_in
    assert "scripts/prune_meshes.py" in (ROOT / ".dockerignore").read_text()
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from prune_meshes import kept_files
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    kept = kept_files(root, sorted(built_in))
    collision = {
        shape.mesh.resolve()
        for name, entry in catalog().items()
        if entry.curated
        for shape in builtin(name).collision_source.shapes  # type: ignore[union-attr]
        if shape.mesh is not None
    }
    assert {p for robot in catalog() for p in mesh_files(robot).values()} | collision == kept
    assert collision - {p for robot in catalog() for p in mesh_files(robot).values()}  # collision meshes of their own
