"""Request and response bodies of the HTTP contract (``shared/API.md``), with units, shapes and examples.

Units are SI (m, rad, N, N·m, s). Twists are [vx, vy, vz, wx, wy, wz], wrenches
[fx, fy, fz, nx, ny, nz], matrices row-major nested lists, quaternions
[x, y, z, w]. Every compute body takes ``q`` (one configuration) or ``qs`` (a
batch); with ``qs`` every result field becomes a list in the same order.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, InstanceOf, model_validator
from pydantic.json_schema import SkipJsonSchema

from .responses import NPY

Finite = Annotated[float, Field(allow_inf_nan=False)]
Vector3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Vector6 = Annotated[list[Finite], Field(min_length=6, max_length=6, description="6-vector [linear; angular]")]
JointValues = list[Finite] | dict[str, Finite]
Reference = Literal["world", "local", "spatial"]
Mode = Literal["rigid", "rotate"]
RowName = Literal["vx", "vy", "vz", "wx", "wy", "wz"]
ROWS = ["vx", "vy", "vz", "wx", "wy", "wz"]

Q_DOC = (
    "Joint values, one per degree of freedom in the order of the robot's `joints` list (rad for revolute and "
    "continuous joints, m for prismatic), or an object {joint_name: value} naming every joint."
)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


# ----------------------------------------------------------------------------- poses
class PoseIn(Strict):
    """A pose: `matrix` alone, or `translation` (default zero) with at most one of `rotation`, `quaternion`, `rpy`."""

    matrix: list[list[Finite]] | None = Field(None, description="4×4 homogeneous transform, row-major")
    translation: Vector3 | None = Field(None, description="[x, y, z], m")
    rotation: list[list[Finite]] | None = Field(None, description="3×3 rotation matrix, row-major")
    quaternion: Annotated[list[Finite], Field(min_length=4, max_length=4)] | None = Field(
        None, description="[x, y, z, w], unit norm"
    )
    rpy: Vector3 | None = Field(None, description="[roll, pitch, yaw], rad, R = Rz(yaw)·Ry(pitch)·Rx(roll)")

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"translation": [2, 0, 0], "rpy": [0, 0, 0]}]})


class PoseOut(BaseModel):
    matrix: list[list[float]] = Field(description="4×4 homogeneous transform ᵂT_F, row-major")
    translation: list[float] = Field(description="[x, y, z], m, world frame")
    rotation: list[list[float]] = Field(description="3×3 rotation ᵂR_F")
    quaternion: list[float] = Field(description="[x, y, z, w], unit norm, w ≥ 0")
    rpy: list[float] = Field(description="[roll, pitch, yaw], rad (URDF convention)")


# ----------------------------------------------------------------------------- robots
class DHLink(Strict):
    type: Literal["revolute", "prismatic"] = Field("revolute", description="joint type of this row")
    a: Finite = Field(description="link length a, m (modified: aᵢ₋₁)")
    alpha: Finite = Field(description="link twist α, rad (modified: αᵢ₋₁)")
    d: Finite = Field(0.0, description="link offset d, m; the joint variable's zero for a prismatic row")
    theta: Finite = Field(0.0, description="joint angle θ, rad; the joint variable's zero for a revolute row")
    offset: Finite = Field(0.0, description="added to the joint variable (rad or m)")
    qlim: Annotated[list[Finite], Field(min_length=2, max_length=2)] | None = Field(None, description="[lower, upper]")


class DHTable(Strict):
    name: str = Field(min_length=1, max_length=200)
    convention: Literal["standard", "modified"] = Field(
        "standard", description="standard: Rz(θ)Tz(d)Tx(a)Rx(α); modified (Craig): Rx(αᵢ₋₁)Tx(aᵢ₋₁)Rz(θᵢ)Tz(dᵢ)"
    )
    links: list[DHLink] = Field(min_length=1, max_length=64)
    base: PoseIn | None = Field(None, description="pose of the base in the world")
    tool: PoseIn | None = Field(None, description="pose of the tool in the last link frame")

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "name": "planar2",
                    "convention": "standard",
                    "links": [{"type": "revolute", "a": 1, "alpha": 0, "d": 0, "theta": 0}] * 2,
                }
            ]
        },
    )


class LoadRobot(Strict):
    """Exactly one of `builtin`, `urdf`, `dh`."""

    builtin: str | None = Field(None, description="a name from GET /robots/catalog", examples=["puma560"])
    urdf: str | None = Field(None, description="a URDF document (no DOCTYPE or entities)")
    name: str | None = Field(None, max_length=200, description="name for a URDF robot (default: the <robot> name)")
    tip_frame: str | None = Field(None, max_length=200, description="default frame for Jacobians (URDF only)")
    dh: DHTable | None = None

    @model_validator(mode="after")
    def _one_source(self) -> LoadRobot:
        given = [k for k in ("builtin", "urdf", "dh") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of builtin, urdf, dh; got {given or 'none'}")
        if (self.name is not None or self.tip_frame is not None) and self.urdf is None:
            raise ValueError("name and tip_frame apply to a urdf robot only")
        return self


class JointOut(BaseModel):
    name: str
    type: Literal["revolute", "continuous", "prismatic"]
    lower: float | None = Field(description="lower limit (rad or m); null when unbounded")
    upper: float | None = Field(description="upper limit (rad or m); null when unbounded")
    axis: list[float] = Field(description="unit axis in the joint's own frame")


class RobotSummary(BaseModel):
    id: str = Field(description="content-derived id (a built-in's id is its name)")
    name: str
    source: Literal["dh", "urdf"]
    dof: int
    tip_frame: str
    joints: list[JointOut]
    frames: list[str]
    frame_parents: dict[str, str | None] = Field(
        description="each frame's parent frame in the kinematic tree (null at the root): join them to draw the robot"
    )
    builtin: str | None = Field(None, description="catalog name when this is a built-in robot")
    has_inertia: bool = Field(description="whether gravity torques can be computed")


class CatalogEntryOut(BaseModel):
    name: str
    source: Literal["dh", "urdf"]
    dof: int
    description: str
    tip_frame: str


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    pinocchio_version: str
    robots: int = Field(description="robots loaded in the data directory")


# ----------------------------------------------------------------------------- compute bodies
class Configurations(Strict):
    """`q` for one configuration or `qs` for a batch (not both)."""

    # The array branches take the body of an application/x-npy request (app/api/routing.py); JSON never
    # produces an ndarray, and the schema does not show them. They come first, tried left to right: in
    # pydantic's default smart mode the list branch would iterate the array first (1.8 ms for 1000 rows).
    q: SkipJsonSchema[InstanceOf[np.ndarray]] | JointValues | None = Field(
        None, description=Q_DOC, examples=[[0, 0.7854, 3.1416, 0, 0.7854, 0]], union_mode="left_to_right"
    )
    qs: SkipJsonSchema[InstanceOf[np.ndarray]] | list[JointValues] | None = Field(
        None, description="a batch of configurations, each like `q`", union_mode="left_to_right"
    )

    @model_validator(mode="after")
    def _one_of_q(self) -> Configurations:
        if (self.q is None) == (self.qs is None):
            raise ValueError("give exactly one of q (one configuration) or qs (a list of them)")
        return self


class FrameSelection(BaseModel):
    frame: str | None = Field(None, description="frame whose motion is described (default: the robot's tip_frame)")
    reference: Reference | None = Field(
        None,
        description="world (default): frame origin, world axes (Pinocchio LOCAL_WORLD_ALIGNED, Craig ⁰J, Corke jacob0); "
        "local: frame origin, frame axes (LOCAL, Craig ᴺJ, Corke jacobe); spatial: body point at the world origin, "
        "world axes (WORLD)",
    )
    expressed_in: str | None = Field(None, description="re-express the world result in the axes of this frame")
    point: Vector3 | None = Field(
        None,
        description="offset [x, y, z] in `frame`'s coordinates, m (a tool tip); the spatial Jacobian does not depend on it",
    )


class FKRequest(Configurations):
    frames: list[str] | Literal["all"] | None = Field(None, description="frame names, or 'all' (default: the tip frame)")


class JacobianRequest(Configurations, FrameSelection):
    kind: Literal["geometric", "analytical"] = "geometric"
    orientation: Literal["rpy", "rpy_xyz", "euler_zyz"] = Field(
        "rpy",
        description="angles for kind=analytical: rpy [roll, pitch, yaw] R=Rz·Ry·Rx; rpy_xyz R=Rx·Ry·Rz; euler_zyz R=Rz·Ry·Rz",
    )
    qdot: list[Finite] | None = Field(None, description="joint rates (rad/s, m/s); adds jacobian_dot = dJ/dt")
    qdots: list[list[Finite]] | None = Field(None, description="joint rates per configuration of `qs`")
    include_pose: bool = Field(True, description="return `pose` (false halves the answer of a big JSON batch)")


class VelocityRequest(Configurations, FrameSelection):
    qdot: list[Finite] | None = Field(None, description="joint rates (rad/s, m/s), one per DoF", examples=[[0.1, 0, 0, 0, 0, 0]])
    qdots: list[list[Finite]] | None = Field(None, description="joint rates per configuration of `qs`")


class InverseVelocityRequest(Configurations, FrameSelection):
    twist: Vector6 | None = Field(
        None, description="requested twist [v (m/s); ω (rad/s)] in `reference`", examples=[[0, 0, 0.1, 0, 0, 0]]
    )
    twists: list[Vector6] | None = Field(None, description="one twist per configuration of `qs`")
    method: Literal["pinv", "dls"] = Field("pinv", description="pinv: q̇ = J⁺V; dls: q̇ = Jᵀ(JJᵀ + λ²I)⁻¹V")
    damping: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(0.01, description="λ for dls")
    axes: Annotated[list[bool], Field(min_length=6, max_length=6)] | None = Field(
        None, description="which twist components to satisfy [vx, vy, vz, wx, wy, wz] (default all)"
    )
    qdot_null: list[Finite] | None = Field(None, description="joint rates projected onto the null space (I − J⁺J)q̇₀")


class TorquesRequest(Configurations, FrameSelection):
    wrench: Vector6 | None = Field(
        None,
        description="wrench [f (N); n (N·m)] the end effector applies to its environment, expressed like a twist "
        "of `reference` (negate it for a load applied on the robot)",
        examples=[[0, 20, 0, 0, 0, 0]],
    )
    wrenches: list[Vector6] | None = Field(None, description="one wrench per configuration of `qs`")
    gravity: bool = Field(False, description="add g(q), the torques holding the links' weights")
    joint_wrenches: bool = Field(False, description="also return each joint's transmitted wrench (Craig's fᵢ, nᵢ)")


class ConditioningRequest(Configurations, FrameSelection):
    rows: Literal["all", "translation", "rotation"] | list[RowName] = Field(
        "all", description="rows of J to analyse: all, translation (vx..vz), rotation (wx..wz) or a list of row names"
    )
    tolerance: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = Field(
        None, description="σ at or below this counts as zero (default σmax·max(m, n)·eps)"
    )
    singular_threshold: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = Field(
        1e-6, description="is_singular when σmin/σmax is below this"
    )
    gradient: bool = Field(True, description="compute manipulability_gradient")


class TwistTransformRequest(Strict):
    pose: PoseIn = Field(description="ᴬT_B, the pose of frame B in frame A")
    twist: Vector6 = Field(description="ᴮV = [v; ω] at B's origin in B's axes")
    mode: Mode = Field("rigid", description="rigid: adjoint [[R, p×R], [0, R]]; rotate: diag(R, R)")


class WrenchTransformRequest(Strict):
    pose: PoseIn = Field(description="ᴬT_B, the pose of frame B in frame A")
    wrench: Vector6 = Field(description="ᴮF = [f; n] at B's origin in B's axes")
    mode: Mode = Field("rigid", description="rigid: [[R, 0], [p×R, R]]; rotate: diag(R, R)")


class RobotTransformRequest(Configurations):
    from_frame: str = Field(description="frame B the 6-vector is given in")
    to_frame: str = Field(description="frame A to move it to (pose ᴬT_B taken from the robot at q)")
    twist: Vector6 | None = None
    wrench: Vector6 | None = None
    mode: Mode = "rigid"


# ----------------------------------------------------------------------------- compute responses (for the docs)
Matrix = list[list[float]]


class FKResponse(BaseModel):
    poses: dict[str, PoseOut] | list[dict[str, PoseOut]]


class JacobianResponse(BaseModel):
    jacobian: Matrix | list[Matrix] = Field(description="6×dof, rows as `rows`; m/s and rad/s per unit joint rate")
    rows: list[str]
    frame: str
    reference: str
    expressed_in: str | None = None
    kind: str
    joint_names: list[str]
    pose: PoseOut | list[PoseOut] = Field(description="pose of the (point) frame in the world")
    angles: list[float] | list[list[float]] | None = Field(None, description="orientation angles (kind=analytical)")
    angle_rows: list[str] | None = Field(
        None, description="kind=analytical: what rows 4–6 hold, e.g. roll_dot, pitch_dot, yaw_dot"
    )
    jacobian_dot: Matrix | list[Matrix] | None = Field(None, description="dJ/dt at (q, qdot), same reference")


class VelocityResponse(BaseModel):
    twist: list[float] | list[list[float]]
    frame: str
    reference: str


class InverseVelocityResponse(BaseModel):
    qdot: list[float] | list[list[float]]
    achieved_twist: list[float] | list[list[float]] = Field(description="J·q̇, all six components")
    residual: float | list[float] = Field(description="‖requested − achieved‖ over the selected axes")
    joint_names: list[str]


class TorquesResponse(BaseModel):
    tau: list[float] | list[list[float]] = Field(description="joint torques (N·m) / forces (N)")
    joint_names: list[str]
    joint_wrenches: list[list[float]] | list[list[list[float]]] | None = Field(
        None, description="per joint, [f; n] its parent link exerts on its link, in the joint's own frame"
    )


class Ellipsoid(BaseModel):
    radii: list[float] = Field(description="semi-axis lengths σᵢ (velocity ellipsoid; force ellipsoid: 1/σᵢ)")
    axes: Matrix = Field(description="unit directions, one per radius (rows), in the rows' space")


class ConditioningOne(BaseModel):
    singular_values: list[float]
    rank: int
    condition_number: float | None = Field(description="σmax/σmin; null when σmin is zero")
    inverse_condition: float
    manipulability: float = Field(description="Yoshikawa √det(J·Jᵀ); 0 when the selected rows outnumber the joints")
    determinant: float | None = Field(description="det J when the selected J is square, else null")
    is_singular: bool
    ellipsoid: Ellipsoid
    manipulability_gradient: list[float] | None = Field(description="∂w/∂q, one per joint")


class ConditioningResponse(ConditioningOne):
    rows: list[str]
    frame: str
    reference: str


class TransformResponse(BaseModel):
    twist: list[float] | list[list[float]] | None = None
    wrench: list[float] | list[list[float]] | None = None
    matrix: Matrix | list[Matrix] = Field(description="the 6×6 map")


class ValidationItem(BaseModel):
    loc: list[str | int] = Field(description="where in the request: ['body', 'q', 3]")
    field: str = Field(description="the same as a dotted path, e.g. 'q.3'")
    msg: str
    type: str
    input: str | None = Field(None, description="the offending value (shortened)")


class ErrorOut(BaseModel):
    """Every error: a sentence naming the field, the expected shape and what came — or, for a body that
    does not fit the schema, one item per problem."""

    detail: str | list[ValidationItem]


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {"model": ErrorOut, "description": "the body is not valid JSON or multipart"},
    401: {"model": ErrorOut, "description": "a token is required (KINSERVE_API_TOKEN) and was missing or wrong"},
    404: {"model": ErrorOut, "description": "unknown robot or frame; the message lists close matches"},
    405: {"model": ErrorOut, "description": "method not allowed on this path"},
    406: {"model": ErrorOut, "description": "the endpoint cannot answer in the format the Accept header asks for"},
    409: {"model": ErrorOut, "description": "the robot store is full (KINSERVE_MAX_ROBOTS)"},
    413: {"model": ErrorOut, "description": "body, URDF, or batch over its limit (named in the message)"},
    422: {
        "model": ErrorOut,
        "description": "the body does not fit: wrong shape, unknown name, non-finite number, malformed URDF/DH",
    },
    507: {"model": ErrorOut, "description": "the data directory could not be written; nothing was stored"},
}


BINARY = {"type": "string", "format": "binary"}


def npy_docs(what: str) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entry for the optional binary answer (``Accept: application/x-npy``)."""
    return {
        200: {
            "description": f"JSON by default; with `Accept: application/x-npy`, {what} as a NumPy .npy file "
            "(float64, C order; batch axis first with `qs`)",
            "content": {NPY: {"schema": BINARY}},
        }
    }


# OpenAPI entry for the optional binary body of compute routes (app/api/routing.py reads it).
NPY_REQUEST_DOCS: dict[str, Any] = {
    "requestBody": {
        "content": {
            NPY: {
                "schema": {
                    **BINARY,
                    "description": "Alternative body: the configurations as a NumPy .npy array, (dof,) for `q` or "
                    "(B, dof) for `qs`; every other field goes in the query string (a value starting with [ or { "
                    "is JSON, e.g. point=[0,0,0.1]; others as plain text, e.g. frame=tool0&include_pose=false).",
                }
            }
        }
    }
}
