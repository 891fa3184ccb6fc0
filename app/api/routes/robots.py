"""Robots: catalog, load (builtin / URDF / DH / file upload), list, get, delete."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, File, Form, Response, UploadFile, status
from starlette.concurrency import run_in_threadpool

from ...errors import TooLarge
from ...kinematics.robot import Robot
from ...registry.catalog import catalog
from ...registry.urdf import decode_urdf
from ..deps import RegistryDep, RobotDep, SettingsDep, require_compute, require_write
from ..responses import NumpyJSONResponse
from ..routing import OrjsonRoute
from ..schemas import CatalogEntryOut, LoadRobot, RobotSummary

ALREADY_LOADED: dict[int | str, dict[str, Any]] = {
    200: {"model": RobotSummary, "description": "the same robot was already loaded (same content, same id)"}
}
router = APIRouter(route_class=OrjsonRoute, prefix="/robots", tags=["robots"])


def summary(robot_id: str, robot: Robot, builtin: str | None = None) -> dict[str, Any]:
    return {
        "id": robot_id,
        "name": robot.name,
        "source": robot.source,
        "dof": robot.dof,
        "tip_frame": robot.tip_frame,
        "joints": [
            {"name": j.name, "type": j.type, "lower": j.lower, "upper": j.upper, "axis": list(j.axis)} for j in robot.joints
        ],
        "frames": robot.frames,
        "frame_parents": robot.frame_parents,
        "builtin": builtin if builtin is not None else (robot_id if robot_id in catalog() else None),
        "has_inertia": robot.has_inertia,
    }


def _loaded(robot_id: str, robot: Robot, created: bool) -> Response:
    return NumpyJSONResponse(summary(robot_id, robot), status_code=201 if created else 200)


@router.get(
    "/catalog",
    response_model=list[CatalogEntryOut],
    summary="Built-in robots loadable by name",
    dependencies=[Depends(require_compute)],
)
def list_catalog(registry: RegistryDep) -> Response:
    out = []
    for name, entry in catalog().items():
        robot = registry.builtin(name)
        out.append(
            {
                "name": name,
                "source": entry.source,
                "dof": robot.dof,
                "description": entry.description,
                "tip_frame": robot.tip_frame,
            }
        )
    return NumpyJSONResponse(out)


@router.post(
    "",
    response_model=RobotSummary,
    status_code=201,
    summary="Load a robot: a built-in by name, a URDF document or a DH table",
    responses={**ALREADY_LOADED, 422: {"description": "malformed URDF/DH"}},
    dependencies=[Depends(require_write)],
)
def load_robot(body: LoadRobot, registry: RegistryDep) -> Response:
    if body.builtin is not None:
        return _loaded(*registry.load_builtin(body.builtin))
    if body.urdf is not None:
        return _loaded(*registry.load_urdf(body.urdf, body.name, body.tip_frame))
    assert body.dh is not None
    return _loaded(*registry.load_dh(body.dh))


@router.post(
    "/upload",
    response_model=RobotSummary,
    status_code=201,
    summary="Load a URDF file (multipart field `file`)",
    responses=ALREADY_LOADED,
    dependencies=[Depends(require_write)],
)
async def upload_robot(
    registry: RegistryDep,
    settings: SettingsDep,
    file: Annotated[UploadFile, File(description="the URDF file")],
    name: Annotated[str | None, Form(max_length=200)] = None,
    tip_frame: Annotated[str | None, Form(max_length=200)] = None,
) -> Response:
    """The file's bytes are decoded as XML says (BOM, UTF-16/32 without one, the declared encoding);
    the text is then checked, stored and built exactly like the `urdf` field of `POST /robots`."""
    raw = await file.read(settings.max_urdf_bytes + 1)
    if len(raw) > settings.max_urdf_bytes:
        raise TooLarge(f"file is over {settings.max_urdf_bytes} bytes, the limit (KINSERVE_MAX_URDF_BYTES)")

    def load() -> tuple[str, Robot, bool]:
        return registry.load_urdf(decode_urdf(raw), name or None, tip_frame or None)

    return _loaded(*(await run_in_threadpool(load)))


@router.get("", response_model=list[RobotSummary], summary="Loaded robots", dependencies=[Depends(require_compute)])
def list_robots(registry: RegistryDep) -> Response:
    return NumpyJSONResponse([summary(robot_id, robot) for robot_id, robot in registry.loaded()])


@router.get(
    "/{robot_id}",
    response_model=RobotSummary,
    summary="One robot (a loaded id or a built-in name)",
    dependencies=[Depends(require_compute)],
)
def get_robot_summary(robot_id: str, robot: RobotDep) -> Response:
    return NumpyJSONResponse(summary(robot_id, robot))


@router.delete(
    "/{robot_id}", status_code=status.HTTP_204_NO_CONTENT, dependencies=[Depends(require_write)], summary="Forget a loaded robot"
)
def delete_robot(robot_id: str, registry: RegistryDep) -> Response:
    registry.delete(robot_id)
    return Response(status_code=204)
