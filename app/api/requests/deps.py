"""Dependencies: settings, the registry, robot lookup (404 before the route runs), access control.

They are ``async def`` on purpose: each is a few microseconds of work, and a
plain ``def`` dependency would cost a thread-pool hop per request. Building a
robot's model the first time it is used is the one slow step; it runs in the
compute pool (:func:`app.api.scheduling.offload.from_worker`), a few at a time, while the
store is asked from the plain thread pool (a slow store holds no compute thread).
An object store's calls run on its own bounded pool, each waited for at most
KINSERVE_STORE_TIMEOUT, and answer 503 at once when that pool is full
(:class:`app.registry.s3store.CallPool`): lookups waiting on a hung store hold
at most KINSERVE_STORE_THREADS of the plain pool's threads.
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Path, Request
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection

from ...config import Settings
from ...errors import Unauthorized
from ...kinematics.robot import Robot
from ...registry.registry import Registry
from ..scheduling.offload import from_worker
from .examples import ROBOT_ID, ROBOT_ID_DOC


async def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


async def get_registry(request: Request) -> Registry:
    return request.app.state.registry  # type: ignore[no-any-return]


RegistryDep = Annotated[Registry, Depends(get_registry)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


def check_token(request: HTTPConnection, settings: Settings) -> None:
    """401 unless the request carries ``Authorization: Bearer <KINSERVE_API_TOKEN>`` (when a token is set)."""
    if settings.api_token is None:
        return
    expected = settings.api_token.get_secret_value().encode()
    header = request.headers.get("authorization", "")
    scheme, _, given = header.partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(), expected):
        raise Unauthorized("this request needs the header 'Authorization: Bearer <token>' (KINSERVE_API_TOKEN)")


async def require_write(request: Request, settings: SettingsDep) -> None:
    """Token check for requests that change state."""
    check_token(request, settings)


async def require_compute(request: Request, settings: SettingsDep) -> None:
    """Token check for compute requests, only when KINSERVE_PROTECT_COMPUTE is on."""
    if settings.protect_compute:
        check_token(request, settings)


async def lookup_robot(request: HTTPConnection, robot_id: str) -> Robot:
    """The robot ``robot_id`` names (404 with close matches): the store is asked in the thread pool, and building
    its model runs in the compute pool."""
    registry: Registry = request.app.state.registry
    robot = registry.cached(robot_id)
    return robot if robot is not None else await run_in_threadpool(registry.get, robot_id, from_worker(request))


async def get_robot(request: Request, robot_id: Annotated[str, Path(description=ROBOT_ID_DOC, openapi_examples=ROBOT_ID)]) -> Robot:
    return await lookup_robot(request, robot_id)


RobotDep = Annotated[Robot, Depends(get_robot)]
