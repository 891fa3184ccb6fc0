"""Dependencies: the registry, robot lookup (404 before the route runs), access control."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Path, Request

from ..config import Settings, get_settings
from ..errors import Unauthorized
from ..kinematics.robot import Robot
from ..registry.registry import Registry


def get_registry(request: Request) -> Registry:
    return request.app.state.registry  # type: ignore[no-any-return]


RegistryDep = Annotated[Registry, Depends(get_registry)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def _check_token(request: Request, settings: Settings) -> None:
    if settings.api_token is None:
        return
    expected = settings.api_token.get_secret_value().encode()
    header = request.headers.get("authorization", "")
    scheme, _, given = header.partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(), expected):
        raise Unauthorized("this request needs the header 'Authorization: Bearer <token>' (KINSERVE_API_TOKEN)")


def require_write(request: Request, settings: SettingsDep) -> None:
    """Token check for requests that change state."""
    _check_token(request, settings)


def require_compute(request: Request, settings: SettingsDep) -> None:
    """Token check for compute requests, only when KINSERVE_PROTECT_COMPUTE is on."""
    if settings.protect_compute:
        _check_token(request, settings)


def get_robot(registry: RegistryDep, robot_id: Annotated[str, Path(description="robot id or built-in name")]) -> Robot:
    return registry.get(robot_id)


RobotDep = Annotated[Robot, Depends(get_robot)]
