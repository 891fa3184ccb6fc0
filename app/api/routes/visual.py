"""The look of the built-in URDF robots: their URDF document and the mesh files it names (for the page's 3D view).

A mesh path from a client is only a key into the robot's allow-list
(:func:`app.registry.visual.mesh_files`, built from the URDF's own
``package://`` URIs): it never reaches the file system, so ``..``, absolute
paths and anything else not on the list answer 404.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Path
from fastapi.responses import FileResponse

from ...errors import NotFound
from ...registry.visual import MEDIA_TYPES, mesh_files, urdf_entry
from ..deps import require_compute
from ..examples import ROBOT_ID, ROBOT_ID_DOC, examples
from ..schemas import errors

router = APIRouter(prefix="/robots", tags=["robots"], dependencies=[Depends(require_compute)])
CACHE = {"cache-control": "public, max-age=86400"}  # package files: they change only with the installed package
MESH_EXAMPLE = "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
RobotId = Annotated[str, Path(description=ROBOT_ID_DOC, openapi_examples=ROBOT_ID)]


def _no_visual(robot_id: str) -> NotFound:
    return NotFound(
        f"robot {robot_id!r} has no URDF or meshes to serve: only the built-in URDF robots do "
        "(uploaded URDFs and DH tables are drawn as link frames)"
    )


@router.get(
    "/{robot_id}/urdf",
    summary="The URDF document of a built-in URDF robot",
    operation_id="robot_urdf",
    response_class=FileResponse,
    responses={200: {"content": {"application/xml": {}}, "description": "the URDF document"}, **errors(401, 404)},
)
def robot_urdf(robot_id: RobotId) -> FileResponse:
    """The URDF file a built-in URDF robot (`ur5`, `panda`, …) is built from, as example-robot-data ships it,
    so a viewer (the page's urdf-loader) can draw it; its `package://` mesh URIs resolve through
    `GET /robots/{robot_id}/meshes/{path}`. Uploaded URDFs and DH tables answer 404."""
    entry = urdf_entry(robot_id)
    if entry is None:
        raise _no_visual(robot_id)
    return FileResponse(entry.path, media_type="application/xml", headers=CACHE)


@router.get(
    "/{robot_id}/meshes/{path:path}",
    summary="A mesh file of a built-in URDF robot",
    operation_id="robot_mesh",
    response_class=FileResponse,
    responses={
        200: {"content": {t: {} for t in sorted(set(MEDIA_TYPES.values()))}, "description": "the mesh file"},
        **errors(401, 404),
    },
)
def robot_mesh(
    robot_id: RobotId,
    path: Annotated[
        str,
        Path(
            description="a mesh URI of the robot's URDF without `package://`",
            openapi_examples=examples(("ur5-base", "the UR5's base (COLLADA)", MESH_EXAMPLE)),
        ),
    ],
) -> FileResponse:
    """One mesh file a built-in URDF robot's `<visual>` elements name: `path` is the URI after `package://`
    (`package://example-robot-data/robots/…/base.dae` → `example-robot-data/robots/…/base.dae`), served from the
    installed example-robot-data package. Only the files on the list built from that robot's own URDF are served:
    any other path (`..`, absolute, another robot's mesh) answers 404. STL as `model/stl`, COLLADA as
    `model/vnd.collada+xml`."""
    files = mesh_files(robot_id)
    if not files:
        raise _no_visual(robot_id)
    file = files.get(path)
    if file is None:
        raise NotFound(f"robot {robot_id!r} has no mesh {path[:200]!r}: its URDF names {len(files)} mesh files")
    return FileResponse(file, media_type=MEDIA_TYPES[file.suffix.lower()], headers=CACHE)
