"""Robots: catalog, load (builtin / URDF / DH / file upload), list, get, delete."""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Annotated, Any, Literal

import orjson
from fastapi import APIRouter, Body, Depends, File, Form, Path, Query, Request, Response, UploadFile, status
from fastapi.exceptions import RequestValidationError
from pydantic import TypeAdapter, ValidationError
from starlette.concurrency import run_in_threadpool

from ...errors import KinserveError, TooLarge
from ...kinematics.robot import Robot
from ...registry.catalog import catalog
from ...registry.summary import describe
from ...registry.xmlread import decode_urdf
from ..answers.responses import NumpyJSONResponse
from ..requests.deps import RegistryDep, RobotDep, SettingsDep, require_compute, require_write
from ..requests.examples import LIST_CURSOR, LIST_LIMIT, LIST_VIEW, LOAD_ROBOT
from ..requests.fields import known_fields
from ..requests.routing import OrjsonRoute
from ..requests.schemas import CatalogEntryOut, CompactRobotSummary, LoadRobot, LockedJoints, RobotSummary, errors
from ..scheduling.offload import from_worker

ALREADY_LOADED: dict[int | str, dict[str, Any]] = {
    200: {"model": RobotSummary, "description": "the same robot was already loaded (same content, same id)"}
}
router = APIRouter(route_class=OrjsonRoute, prefix="/robots", tags=["robots"])


MAX_LIST_LIMIT = 1000  # most summaries a page of GET /robots may be asked for (KINSERVE_MAX_ROBOTS' default)
LIST_ID = r"^[A-Za-z0-9_.-]{1,80}$"  # a robot id: the store's keys
LINK_HEADER = {
    "Link": {
        "description": 'where the next page is, when there is one (RFC 8288): `</robots?cursor=<last id>&limit=…>; rel="next"`, '
        "the same query with `cursor` set to the last id of this page; absent on the last page",
        "schema": {"type": "string"},
        "example": '</robots?limit=100&cursor=urdf-0123456789abcdef>; rel="next"',
    }
}


def _loaded(registry: RegistryDep, robot_id: str, robot: Robot, created: bool) -> Response:
    return NumpyJSONResponse(registry.summary(robot_id, robot), status_code=201 if created else 200)


def compact(summary: dict[str, Any]) -> dict[str, Any]:
    """A summary with counts (``joint_count``, ``frame_count``) instead of its joint and frame lists."""
    out = {k: v for k, v in summary.items() if k not in ("joints", "frames", "frame_parents")}
    return {**out, "joint_count": len(summary["joints"]), "frame_count": len(summary["frames"])}


@router.get(
    "/catalog",
    response_model=list[CatalogEntryOut],
    summary="Built-in robots loadable by name",
    dependencies=[Depends(require_compute)],
    operation_id="catalog",
    responses=errors(401),
)
def list_catalog(registry: RegistryDep) -> Response:
    """Every built-in robot: the DH tables in the repository's `robots/` folder (`puma560`, `stanford`, …) and
    every URDF example-robot-data ships that builds (`ur5`, `panda`, `go1`, `talos_reduced`, …), with their joint
    counts and tip frames. Any of these names works as `robot_id` in the compute paths without loading it first.
    Served from the catalog's manifest: no model is built (except where the installed example-robot-data is not
    the version the manifest was made from)."""
    out = []
    for name, entry in catalog().items():
        dof, tip = entry.dof, entry.tip_frame
        if dof is None or tip is None:
            try:
                robot = registry.builtin(name)
            except KinserveError:
                continue  # a file of another example-robot-data version that does not build: not a built-in here
            dof, tip = robot.dof, robot.tip_frame
        out.append({"name": name, "source": entry.source, "dof": dof, "description": entry.description, "tip_frame": tip})
    return NumpyJSONResponse(out)


@router.post(
    "",
    response_model=RobotSummary,
    status_code=201,
    summary="Load a robot: a built-in by name, a URDF document or a DH table",
    responses={**ALREADY_LOADED, **errors(401, 404, 409, 413, 422, 503, 507)},
    dependencies=[Depends(require_write), Depends(known_fields(LoadRobot))],
)
async def load_robot(request: Request, body: Annotated[LoadRobot, Body(openapi_examples=LOAD_ROBOT)], registry: RegistryDep) -> Response:
    """Build a robot (a Pinocchio model) from exactly one of `builtin` (a catalog name), `urdf` (a URDF document;
    optional `name` and `tip_frame`) or `dh` (a Denavit–Hartenberg table: `standard` ⁱ⁻¹Aᵢ = Rz(θ)·Tz(d)·Tx(a)·Rx(α)
    or Craig's `modified` ⁱ⁻¹Tᵢ = Rx(α)·Tx(a)·Rz(θ)·Tz(d), as the Robotics Toolbox's `DHRobot` of
    `RevoluteDH`/`RevoluteMDH` links), store it and answer its summary. The id is derived from the content: loading
    the same source again answers 200 with the same id. Pinocchio: `buildModelFromXML` for URDF; DH tables are
    built joint by joint. A malformed document answers 422 with the parser's reason and stores nothing.
    """

    compute = from_worker(request)  # the build in the compute pool, a few at a time; the store's calls not there

    def load() -> Response:
        if body.builtin is not None:
            return _loaded(registry, *registry.load_builtin(body.builtin, compute))
        if body.urdf is not None:
            return _loaded(
                registry, *registry.load_urdf(body.urdf, body.name, body.tip_frame, compute, body.locked_joints, body.srdf, body.group)
            )
        assert body.dh is not None
        return _loaded(registry, *registry.load_dh(body.dh, compute))

    return await run_in_threadpool(load)


UPLOAD_PARTS = ("file", "name", "tip_frame", "locked_joints", "srdf", "group")  # the upload's form fields, each single-valued
PACKAGE_PARTS = ("file", "urdf", "srdf", "name", "tip_frame", "locked_joints", "group")  # the package upload's
PACKAGE_FORM_BYTES = 1 << 20  # a package upload's body beyond its archive: the other fields and the multipart framing
LOCKS: TypeAdapter[dict[str, float]] = TypeAdapter(LockedJoints)  # the JSON body's locked_joints, as JSON text


def single_parts_of(parts: tuple[str, ...]) -> Callable[[Request], Awaitable[None]]:
    """A dependency answering 422 naming each of these form fields sent more than once (FastAPI would keep the
    last one silently). The form is the one FastAPI already parsed for the route (Starlette keeps it on the request)."""

    async def single_parts(request: Request) -> None:
        form = await request.form()
        errors = [
            {"type": "duplicate_part", "loc": ("body", key), "msg": f"the multipart field {key!r} was sent {n} times; send it once", "input": n}
            for key in parts
            if (n := len(form.getlist(key))) > 1
        ]
        if errors:
            raise RequestValidationError(errors)

    return single_parts


single_parts = single_parts_of(UPLOAD_PARTS)


def parse_locks(locked_joints: str | None) -> dict[str, float] | None:
    """A form's ``locked_joints`` (JSON text of {joint: value}); 422 naming the field otherwise."""
    try:
        return LOCKS.validate_json(locked_joints) if locked_joints else None
    except ValidationError as exc:
        raise RequestValidationError(
            [{**e, "loc": ("body", "locked_joints", *e["loc"]), "msg": f"locked_joints (JSON text of {{joint: value}}): {e['msg']}"}
             for e in exc.errors(include_url=False)]
        ) from None


# The form fields the upload and the package routes share (as the JSON body's fields of POST /robots).
NameField = Annotated[str | None, Form(max_length=200, description="name for the robot (default: the <robot> name)")]
TipFrameField = Annotated[
    str | None, Form(max_length=200, description="default frame of Jacobians, twists and wrenches (a frame of the URDF)")
]
LockedJointsField = Annotated[
    str | None,
    Form(max_length=1 << 20, description='joints to fix, as JSON text: {"joint": value} (rad or m), as `locked_joints` of POST /robots'),
]
GroupField = Annotated[str | None, Form(max_length=200, description="an SRDF group to keep free, as `group` of POST /robots")]


@router.post(
    "/upload",
    response_model=RobotSummary,
    status_code=201,
    summary="Load a URDF file (multipart field `file`)",
    dependencies=[Depends(require_write), Depends(single_parts)],
    responses={**ALREADY_LOADED, **errors(400, 401, 409, 413, 422, 503, 507)},
)
async def upload_robot(
    request: Request,
    registry: RegistryDep,
    settings: SettingsDep,
    file: Annotated[UploadFile, File(description="the URDF file")],
    name: NameField = None,
    tip_frame: TipFrameField = None,
    locked_joints: LockedJointsField = None,
    srdf: Annotated[
        str | None, Form(description="the robot's SRDF, as text (curl: -F 'srdf=<robot.srdf'), as `srdf` of POST /robots")
    ] = None,
    group: GroupField = None,
) -> Response:
    """Load a URDF from a file upload (`curl -F file=@robot.urdf -F tip_frame=tool0`). The file's bytes are
    decoded as XML says (BOM, UTF-16/32 without one, the declared encoding); the text is then checked, stored
    and built exactly like the `urdf` field of `POST /robots`, and the answer is the same robot summary. Each of
    `file`, `name`, `tip_frame`, `locked_joints`, `srdf` and `group` is sent at most once: a repeated part answers
    422 naming it."""
    locks = parse_locks(locked_joints)
    raw = await file.read(settings.max_urdf_bytes + 1)
    if len(raw) > settings.max_urdf_bytes:
        raise TooLarge(f"file is over {settings.max_urdf_bytes} bytes, the limit (KINSERVE_MAX_URDF_BYTES)")

    def load() -> Response:  # the build in the compute pool, as POST /robots
        return _loaded(
            registry,
            *registry.load_urdf(decode_urdf(raw), name or None, tip_frame or None, from_worker(request), locks, srdf or None, group or None),
        )

    return await run_in_threadpool(load)


@router.post(
    "/package",
    response_model=RobotSummary,
    status_code=201,
    summary="Load a robot package: an archive of a URDF, its meshes and optionally an SRDF (multipart field `file`)",
    dependencies=[Depends(require_write), Depends(single_parts_of(PACKAGE_PARTS))],
    responses={**ALREADY_LOADED, **errors(400, 401, 409, 413, 422, 503, 507)},
)
async def upload_package(
    request: Request,
    registry: RegistryDep,
    settings: SettingsDep,
    file: Annotated[UploadFile, File(description="a .zip or .tar.gz archive: the URDF, the mesh files it names, optionally an SRDF")],
    urdf: Annotated[
        str | None, Form(max_length=1024, description="the URDF's path in the archive (optional when the archive holds exactly one .urdf)")
    ] = None,
    srdf: Annotated[
        str | None,
        Form(max_length=1024, description="the SRDF's path in the archive (default: the archive's only .srdf, if it holds one)"),
    ] = None,
    name: NameField = None,
    tip_frame: TipFrameField = None,
    locked_joints: LockedJointsField = None,
    group: GroupField = None,
) -> Response:
    """Load a robot with its meshes (`curl -F file=@my_robot_description.zip -F urdf=urdf/robot.urdf`). The archive
    (recognised by its first bytes: zip, or gzip-compressed tar) holds the URDF, every mesh file its `<visual>` and
    `<collision>` elements name, and optionally an SRDF. A mesh URI resolves inside the archive only:
    `package://<pkg>/<path>` to `<path>` in the folder holding a `package.xml` that names `pkg`, else the folder
    named `pkg`; `file://<path>` and a relative `<path>` from the URDF's folder. Meshes are `.stl`, `.dae`, `.obj`
    or `.ply`. The meshes are stored with the robot (shared by every replica) and served by
    `GET /robots/{id}/meshes/{path}` (`path`: the URI without `package://` or `file://`) with the URDF at
    `GET /robots/{id}/urdf`; the collision meshes make its collision model (`/collisions`). The id covers the
    URDF, the SRDF, the options and every mesh's bytes, not the archive's format or layout. Refused before any
    model is built: an archive over `KINSERVE_MAX_PACKAGE_BYTES` (32 MiB), one unpacking to more than
    `KINSERVE_MAX_PACKAGE_UNPACKED_BYTES` (64 MiB) or holding more than `KINSERVE_MAX_PACKAGE_FILES` (1000)
    members (413); member names that are absolute, hold `..`, a backslash, a drive letter or non-UTF-8 bytes,
    duplicate names, links, devices, FIFOs, nested archives, a mesh the archive lacks or of another format, a
    URI that points outside the archive (422, naming it). A failed upload changes nothing."""
    locks = parse_locks(locked_joints)
    raw = await file.read(settings.max_package_bytes + 1)
    if len(raw) > settings.max_package_bytes:
        raise TooLarge(f"file is over {settings.max_package_bytes} bytes, the limit (KINSERVE_MAX_PACKAGE_BYTES)")
    compute = from_worker(request)

    def load() -> Response:  # the archive is read, and the meshes stored, in this thread; the build in the compute pool
        return _loaded(
            registry,
            *registry.load_package(raw, urdf or None, srdf or None, name or None, tip_frame or None, compute, locks, group or None),
        )

    return await run_in_threadpool(load)


@router.get(
    "",
    response_model=list[RobotSummary] | list[CompactRobotSummary],
    summary="Loaded robots, a page at a time",
    dependencies=[Depends(require_compute)],
    responses={200: {"description": "a page of robot summaries, in id order", "headers": LINK_HEADER}, **errors(401, 422, 503)},
)
def list_robots(
    request: Request,
    registry: RegistryDep,
    settings: SettingsDep,
    limit: Annotated[
        int, Query(ge=1, le=MAX_LIST_LIMIT, description="most summaries on this page (1 to 1000)", openapi_examples=LIST_LIMIT)
    ] = 100,
    cursor: Annotated[
        str | None,
        Query(
            pattern=LIST_ID,
            description="where this page starts: after this robot id (the `cursor` of the `Link` header's next page; "
            "absent: the first page)",
            openapi_examples=LIST_CURSOR,
        ),
    ] = None,
    view: Annotated[
        Literal["full", "compact"],
        Query(description="`full`: whole summaries; `compact`: `joint_count` and `frame_count` instead of `joints`, "
        "`frames` and `frame_parents`", openapi_examples=LIST_VIEW),
    ] = "full",
) -> Response:
    """The summaries of the robots loaded into the store (built-ins answer by name without being listed), sorted by
    id, a page at a time: a page ends after `limit` summaries, or once its summaries pass `KINSERVE_LIST_PAGE_BYTES`
    (1 MiB; at least one summary a page). When more follow, the `Link` header names the next page (`rel="next"`,
    RFC 8288: the same query with `cursor` set to this page's last id); robots loaded or deleted meanwhile show or
    not, and none is listed twice. A summary is stored with its robot at load, so listing builds no model (except
    robots stored by a version older than the listing's, built once per process)."""
    parts: list[bytes] = []
    size, more, last = 0, False, ""
    for value, follows in registry.summaries(cursor):
        parts.append(orjson.dumps(compact(value) if view == "compact" else value))
        size, last = size + len(parts[-1]) + 1, value["id"]
        if len(parts) >= limit or size > settings.list_page_bytes:
            more = follows  # ids after this one (if all turn out unusable, the next page is empty)
            break
    headers = {}
    if more:
        query = request.url.include_query_params(cursor=last).query
        headers["Link"] = f'<{request.url.path}?{query}>; rel="next"'
    return Response(b"[" + b",".join(parts) + b"]", media_type="application/json", headers=headers)


@router.get(
    "/{robot_id}",
    response_model=RobotSummary,
    summary="One robot (a loaded id or a built-in name)",
    dependencies=[Depends(require_compute)],
    operation_id="get_robot",
    responses=errors(401, 404, 413, 503),
)
def get_robot_summary(robot_id: str, robot: RobotDep) -> Response:
    """The robot's summary: its joints in the order `q` takes them (type, limits in rad or m, axis), every frame
    name, each frame's parent (to draw it), its tip frame and whether it has inertial data (for `gravity`)."""
    return NumpyJSONResponse(describe(robot_id, robot))


@router.delete(
    "/{robot_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=[Depends(require_write)],
    summary="Forget a loaded robot",
    responses=errors(401, 404, 503, 507),
)
def delete_robot(robot_id: Annotated[str, Path(description="id of a loaded robot (from POST /robots)")], registry: RegistryDep) -> Response:
    """Remove a loaded robot from the data directory (every worker and replica forgets it). Built-in robots
    stay addressable by name; deleting one that was never loaded answers 404."""
    registry.delete(robot_id)
    return Response(status_code=204)
