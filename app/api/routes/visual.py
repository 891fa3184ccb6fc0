"""The look of the URDF robots that have one: their URDF document and the mesh files it names (for the page's 3D
view), for the built-in URDF robots and the robots loaded as packages (``POST /robots/package``).

A mesh path from a client is only a key into the robot's allow-list (a built-in's
:func:`app.registry.visual.mesh_files`, built from the URDF's own ``package://`` URIs; a package's
:class:`app.registry.package.PackageFiles`, its URDF's mesh URIs with their digests): it never reaches the file
system, so ``..``, absolute paths and anything else not on the list answer 404. A package's files are served
from this process's mesh cache, fetched from the robot store on first use.
"""

from __future__ import annotations

import hashlib
from email.utils import formatdate
from pathlib import Path as Path_
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from starlette.concurrency import run_in_threadpool

from ...errors import NotFound
from ...kinematics.robot import Robot
from ...registry.catalog import catalog
from ...registry.package import PackageFiles, mesh_key
from ...registry.registry import Registry
from ...registry.visual import COLLISION, MEDIA_TYPES, mesh_files, urdf_entry
from ..requests.deps import lookup_robot, require_compute
from ..requests.examples import ROBOT_ID, ROBOT_ID_DOC, examples
from ..requests.schemas import ErrorOut, errors

router = APIRouter(prefix="/robots", tags=["robots"], dependencies=[Depends(require_compute)])
MAX_AGE = 86400  # package files: they change only with the installed package
MESH_EXAMPLE = "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
RANGES: dict[int | str, dict[str, Any]] = {
    206: {"description": "the byte ranges asked for by a `Range: bytes=start-end` header"},
    400: {"model": ErrorOut, "description": "a Range header that is not `bytes=start-end[, …]`"},
    416: {"model": ErrorOut, "description": "a range asked for lies past the end of the file (`Content-Range: bytes */size`)"},
}
RobotId = Annotated[str, Path(description=ROBOT_ID_DOC, openapi_examples=ROBOT_ID)]


async def _file(request: Request, file: Path_, media_type: str, digest: str | None = None) -> Response:
    """The file, whole or the byte ranges asked for; a Range that is not ``bytes=start-end[, …]`` answers 400 and
    one with a range past the end 416, as JSON. Behind the token (KINSERVE_PROTECT_COMPUTE) it is ``private`` to shared caches.

    Whole, to a client that accepts gzip: gzip-compressed (``Content-Encoding: gzip``, with its own ETag), from the
    mesh cache's copy (made on first use). Ranges are always of the file as it is (the identity encoding), and
    every answer says ``Vary: Accept-Encoding``. ``digest``: the SHA-256 of the file's bytes, when known (a
    package's files); a built-in's copy is named by the file's path, size and modification time."""
    settings = request.app.state.settings
    scope = "private" if settings.api_token and settings.protect_compute else "public"
    headers = {"cache-control": f"{scope}, max-age={MAX_AGE}", "vary": "Accept-Encoding"}
    wanted = request.headers.get("range")
    if wanted is not None:
        size = file.stat().st_size
        problem = _range_problem(wanted, size)
        if problem is not None:
            status, text = problem
            return JSONResponse({"detail": text}, status_code=status, headers={"content-range": f"bytes */{size}"} if status == 416 else None)
    elif accepts_gzip(request.headers.get("accept-encoding")):
        registry: Registry = request.app.state.registry
        found = await run_in_threadpool(_gzipped, registry, file, digest)
        if found is not None:
            compressed, etag, modified = found
            headers.update({"content-encoding": "gzip", "etag": etag, "last-modified": modified})
            return FileResponse(compressed, media_type=media_type, headers=headers)
    return FileResponse(file, media_type=media_type, headers=headers)


def _gzipped(registry: Registry, file: Path_, digest: str | None) -> tuple[Path_, str, str] | None:
    """(the gzip copy, its ETag, the file's Last-Modified), or None when the file is better served as it is (the
    copy is no smaller, or could not be written)."""
    stat = file.stat()
    key = digest or hashlib.sha256(f"{file}\0{stat.st_size}\0{stat.st_mtime_ns}".encode()).hexdigest()
    compressed = registry.meshes.gzipped(key, file)
    if compressed is None or compressed.stat().st_size >= stat.st_size:
        return None
    return compressed, f'"{key[:32]}-gzip"', formatdate(stat.st_mtime, usegmt=True)


def accepts_gzip(value: str | None) -> bool:
    """Whether an ``Accept-Encoding`` header accepts gzip: ``gzip`` (or ``x-gzip``, or ``*`` when gzip is not
    named) with a quality above 0."""
    named: float | None = None
    anything: float | None = None
    for part in (value or "").split(","):
        coding, *params = (p.strip() for p in part.split(";"))
        quality = 1.0
        for param in params:
            name, _, number = param.partition("=")
            if name.strip().lower() == "q":
                try:
                    quality = float(number)
                except ValueError:
                    quality = 0.0
        coding = coding.lower()
        if coding in ("gzip", "x-gzip"):
            named = max(named or 0.0, quality)
        elif coding == "*":
            anything = quality
    return (named if named is not None else anything or 0.0) > 0


def _range_problem(value: str, size: int) -> tuple[int, str] | None:
    """(400 or 416, why) for a Range header this file cannot be served by, None when it can."""
    unit, _, spec = value.partition("=")
    malformed = (400, f"Range must be bytes=start-end (either may be omitted, several separated by commas); got {value[:100]!r}")
    if unit.strip().lower() != "bytes" or not spec.strip():
        return malformed
    past_the_end = False
    for part in spec.split(","):
        start, dash, end = part.strip().partition("-")
        if not dash or not (start or end) or any(x and (not x.isdigit() or len(x) > 18) for x in (start, end)):
            return malformed
        if start and end and int(end) < int(start):
            return malformed
        past_the_end |= int(start) >= size if start else int(end) == 0
    # FileResponse refuses the whole header when any one range lies past the end: say so here, as JSON
    return (416, f"Range {value[:100]!r} lies past the end of the {size}-byte file") if past_the_end else None


def mesh_url(robot_id: str, robot: Robot, uri: str) -> str | None:
    """The path ``GET /robots/{robot_id}/meshes/{path}`` serves the mesh ``uri`` of ``robot``'s URDF at
    (percent-encoded, relative to the service's root), or None when it does not serve that file."""
    key = mesh_key(uri)
    if robot_id in catalog():
        served = key in mesh_files(robot_id, COLLISION)
    else:
        served = isinstance(robot.package, PackageFiles) and key in robot.package.meshes
    return f"/robots/{quote(robot_id, safe='')}/meshes/{quote(key)}" if served else None


def _no_visual(robot_id: str) -> NotFound:
    entry = urdf_entry(robot_id)
    if entry is not None:
        return NotFound(
            f"built-in robot {robot_id!r} has no meshes to serve: only the curated arms' meshes are shipped "
            f"({', '.join(n for n, e in catalog().items() if e.curated)}); its URDF is at /robots/{robot_id}/urdf, "
            "and the page draws it as link frames"
        )
    return NotFound(
        f"robot {robot_id[:200]!r} has no URDF or meshes to serve: only the built-in URDF robots do, and robots "
        "loaded as packages (POST /robots/package); uploaded URDFs and DH tables are drawn as link frames"
    )


async def _package(request: Request, robot_id: str) -> PackageFiles:
    """The files of a robot loaded as a package (404 for any other robot, or none)."""
    try:
        robot = await lookup_robot(request, robot_id)
    except NotFound:
        raise _no_visual(robot_id) from None
    if not isinstance(robot.package, PackageFiles):
        raise _no_visual(robot_id)
    return robot.package


@router.get(
    "/{robot_id}/urdf",
    summary="The URDF document of a built-in URDF robot or of a robot loaded as a package",
    operation_id="robot_urdf",
    response_class=FileResponse,
    responses={200: {"content": {"application/xml": {}}, "description": "the URDF document"}, **RANGES, **errors(401, 404)},
)
async def robot_urdf(request: Request, robot_id: RobotId) -> Response:
    """The URDF file a built-in URDF robot (`ur5`, `panda`, …) is built from, as example-robot-data ships it,
    or the URDF of a robot loaded as a package (`POST /robots/package`), as its archive holds it, so a viewer
    (the page's urdf-loader) can draw it; its `package://` mesh URIs resolve through
    `GET /robots/{robot_id}/meshes/{path}`. Uploaded URDFs and DH tables answer 404."""
    entry = urdf_entry(robot_id)
    if entry is not None:
        return await _file(request, entry.path, "application/xml")
    if robot_id in catalog():
        raise _no_visual(robot_id)
    package = await _package(request, robot_id)
    registry: Registry = request.app.state.registry
    text = package.urdf.encode("utf-8")
    digest = hashlib.sha256(text).hexdigest()
    file = await run_in_threadpool(registry.meshes.put, digest, ".urdf", text)
    return await _file(request, file, "application/xml", digest)


@router.get(
    "/{robot_id}/meshes/{path:path}",
    summary="A mesh file of a built-in URDF robot or of a robot loaded as a package",
    operation_id="robot_mesh",
    response_class=FileResponse,
    responses={
        200: {"content": {t: {} for t in sorted(set(MEDIA_TYPES.values()))}, "description": "the mesh file"},
        **RANGES,
        **errors(401, 404),
    },
)
async def robot_mesh(
    request: Request,
    robot_id: RobotId,
    path: Annotated[
        str,
        Path(
            description="a mesh URI of the robot's URDF without `package://`",
            openapi_examples=examples(("ur5-base", "the UR5's base (COLLADA)", MESH_EXAMPLE)),
        ),
    ],
) -> Response:
    """One mesh file a curated built-in URDF arm's `<visual>` or `<collision>` elements name (the other example-robot-data robots'
    meshes are not shipped: 404, and the summary's `has_meshes` is false): `path` is the URI after `package://`
    (`package://example-robot-data/robots/…/base.dae` → `example-robot-data/robots/…/base.dae`), served from the
    installed example-robot-data package. Only the files on the list built from that robot's own URDF are served:
    any other path (`..`, absolute, another robot's mesh) answers 404. A robot loaded as a package
    (`POST /robots/package`) serves every mesh its URDF names (visual and collision), the bytes its archive held:
    `path` is the URI without `package://` or `file://`, or the relative path as the URDF writes it. STL as
    `model/stl`, COLLADA as `model/vnd.collada+xml`, OBJ as `model/obj`; `Range` requests are answered (206). A
    client that sends `Accept-Encoding: gzip` gets the whole file gzip-compressed (`Content-Encoding: gzip`;
    COLLADA ~3.6× smaller, STL ~2.8×); a `Range` request is answered from the file as it is."""
    files = mesh_files(robot_id, COLLISION)
    if files:
        file = files.get(path)
        if file is None:
            raise NotFound(f"robot {robot_id!r} has no mesh {path[:200]!r}: its URDF names {len(files)} mesh files")
        return await _file(request, file, MEDIA_TYPES[file.suffix.lower()])
    if robot_id in catalog():
        raise _no_visual(robot_id)
    package = await _package(request, robot_id)
    entry = package.meshes.get(path)
    if entry is None:
        raise NotFound(f"robot {robot_id[:200]!r} has no mesh {path[:200]!r}: its URDF names {len(package.meshes)} mesh files")
    uri, digest = entry
    registry: Registry = request.app.state.registry
    found = await run_in_threadpool(registry.mesh_file, robot_id, uri, digest)
    if found is None:
        raise NotFound(f"robot {robot_id[:200]!r}: its mesh {uri[:200]!r} is no longer in the robot store; load the package again")
    return await _file(request, found, MEDIA_TYPES[found.suffix.lower()], digest)
