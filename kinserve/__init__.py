"""kinserve's Python client: ``from kinserve import Client``.

Depends only on httpx and numpy (it does not import the service; ``load_xacro`` needs the ``xacro`` extra, and
``robot.stream()``, the WebSocket for control loops, the ``websockets`` package). See :mod:`kinserve.client`.
"""

from .client import NPY_MIN_BATCH, AsyncClient, AsyncRobot, Client, IKSolution, Robot
from .errors import (
    BadRequest,
    Conflict,
    InvalidInput,
    KinserveError,
    NotAcceptable,
    NotFound,
    ServerError,
    StorageError,
    TooLarge,
    Unauthorized,
    Unavailable,
)
from .expand import XacroError, expand_xacro
from .stream import RobotStream, StreamClosed

__all__ = [
    "NPY_MIN_BATCH",
    "AsyncClient",
    "AsyncRobot",
    "BadRequest",
    "Client",
    "Conflict",
    "IKSolution",
    "InvalidInput",
    "KinserveError",
    "NotAcceptable",
    "NotFound",
    "Robot",
    "RobotStream",
    "ServerError",
    "StorageError",
    "StreamClosed",
    "TooLarge",
    "Unauthorized",
    "Unavailable",
    "XacroError",
    "expand_xacro",
]
