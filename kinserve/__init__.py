"""kinserve's Python client: ``from kinserve import Client``.

Depends only on httpx and numpy (it does not import the service; ``load_xacro`` needs the ``xacro`` extra,
``robot.stream()``, the WebSocket for control loops, the ``websockets`` package, and ``fkine(q, as_se3=True)``
spatialmath-python). See :mod:`kinserve.client`; the types of what the methods answer are in
:mod:`kinserve.answers`, of what they take in :mod:`kinserve.inputs` and :mod:`kinserve.poses`.
"""

from .answers import (
    Array,
    BoolArray,
    CatalogEntry,
    Closest,
    CollisionModel,
    Collisions,
    CollisionsBatch,
    Conditioning,
    ConditioningBatch,
    DynamicsTerms,
    Ellipsoid,
    Health,
    IKAnswer,
    IKBatch,
    IKSolution,
    IntArray,
    Joint,
    MimicJoint,
    Pair,
    Pose,
    RobotSummary,
    Segment,
)
from .client import NPY_MIN_BATCH, AsyncClient, AsyncRobot, Client, Robot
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
from .inputs import IKOptions, Obstacle, Payload
from .poses import PoseLike
from .stream import RobotStream, StreamClosed

__all__ = [
    "Array",
    "AsyncClient",
    "AsyncRobot",
    "BadRequest",
    "BoolArray",
    "CatalogEntry",
    "Client",
    "Closest",
    "Segment",
    "CollisionModel",
    "Collisions",
    "CollisionsBatch",
    "Conditioning",
    "ConditioningBatch",
    "Conflict",
    "DynamicsTerms",
    "Ellipsoid",
    "Health",
    "IKAnswer",
    "IKBatch",
    "IKOptions",
    "IKSolution",
    "IntArray",
    "InvalidInput",
    "Joint",
    "KinserveError",
    "MimicJoint",
    "NPY_MIN_BATCH",
    "NotAcceptable",
    "NotFound",
    "Obstacle",
    "Pair",
    "Payload",
    "Pose",
    "PoseLike",
    "Robot",
    "RobotStream",
    "RobotSummary",
    "ServerError",
    "StorageError",
    "StreamClosed",
    "TooLarge",
    "Unauthorized",
    "Unavailable",
    "XacroError",
    "expand_xacro",
]
