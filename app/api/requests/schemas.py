"""Request and response bodies of the HTTP contract (``shared/API.md``), with units, shapes and examples.

Units are SI (m, rad, N, N·m, s). Twists are [vx, vy, vz, wx, wy, wz], wrenches
[fx, fy, fz, nx, ny, nz], matrices row-major nested lists, quaternions
[x, y, z, w]. Every compute body takes ``q`` (one configuration) or ``qs`` (a
batch); with ``qs`` every result field becomes a list in the same order.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, create_model, field_validator, model_validator

from ...registry.locking import MAX_LOCKED
from ...registry.sources import DHLink, DHTable, Finite, Matrix3, PoseIn, Strict, Vector3, check_inertia
from ..answers.responses import NPY
from .scene import SceneFields, SceneObjects

__all__ = ["DHLink", "DHTable", "PoseIn"]  # re-exported: the HTTP bodies use the registry's source models

Vector6 = Annotated[list[Finite], Field(min_length=6, max_length=6, description="6-vector [linear; angular]")]
# Static bounds on every list a body may carry, so validation fails at once on a list too long to be right
# (the configured limits, e.g. KINSERVE_MAX_BATCH, are checked before validation in app/api/requests/bodies.py); the long
# lists stop at their first bad entry (fail_fast): 1500 rows of 1024 strings were 1.5 million errors, 23 s to build.
MAX_JOINT_VALUES = 1024  # numbers in one configuration, joint-rate or torque vector
MAX_LIST = 100_000  # entries of a per-configuration list (qs, qdots, twists, wrenches) or of frames
JointVector = Annotated[list[Finite], Field(max_length=MAX_JOINT_VALUES, fail_fast=True)]
JointObject = Annotated[dict[str, Finite], Field(max_length=MAX_JOINT_VALUES)]
# One configuration: a list in joint order or a {name: value} object. Left to right: a list is tried first
# (the common form; 4 ms per 10 000 rows of floats or ints, where pydantic's smart mode takes 15 ms for ints
# and a callable discriminator 6.6 ms).
JointValues = Annotated[JointVector | JointObject, Field(union_mode="left_to_right")]
JointVectors = Annotated[list[JointVector], Field(max_length=MAX_LIST, fail_fast=True)]  # one joint vector per configuration of `qs`
FrameName = Annotated[str, Field(max_length=1000)]
Reference = Literal["world", "local", "spatial"]
Mode = Literal["rigid", "rotate"]
RowName = Literal["vx", "vy", "vz", "wx", "wy", "wz"]
ROWS = ["vx", "vy", "vz", "wx", "wy", "wz"]

Q_DOC = (
    "Joint values, one per degree of freedom in the order of the robot's `joints` list (rad for revolute and "
    "continuous joints, m for prismatic), or an object {joint_name: value} naming every joint."
)
GRAVITY_DOC = "gravity acceleration [gx, gy, gz] in the world frame, m/s² (default [0, 0, -9.81])"
NPY_BODY = "npy_body"  # validation context key: the configurations came as an application/x-npy body


class ChoiceError(ValueError):
    """A check across fields (pydantic places it at the body), naming the ``field`` a client should fix:
    the first alternative when none was given, the second when more than one was (``app.main`` reports it)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def choice(names: tuple[str, ...], given: list[str], message: str) -> ChoiceError:
    """The error for ``given`` (fewer or more than one of ``names``)."""
    return ChoiceError(given[1] if len(given) > 1 else names[0], message)


class PoseOut(BaseModel):
    model_config = ConfigDict(extra="forbid")

    matrix: list[list[float]] = Field(description="4×4 homogeneous transform ᵂT_F (rotation and translation in m), row-major")
    translation: list[float] = Field(description="[x, y, z] of the frame's origin in world axes, m (3 numbers)")
    rotation: list[list[float]] = Field(description="3×3 rotation ᵂR_F, row-major: its columns are the frame's axes in world axes")
    quaternion: list[float] = Field(description="the rotation as [x, y, z, w] (Eigen/ROS order), unit norm, w ≥ 0 (4 numbers)")
    rpy: list[float] = Field(description="[roll, pitch, yaw], rad, with R = Rz(yaw)·Ry(pitch)·Rx(roll) (URDF convention)")


# ----------------------------------------------------------------------------- robots
LockedJoints = Annotated[dict[Annotated[str, Field(max_length=200)], Finite], Field(max_length=MAX_LOCKED)]  # joint → rad or m


class LoadRobot(Strict):
    """Exactly one of `builtin`, `urdf`, `dh`."""

    builtin: str | None = Field(None, description="a name from GET /robots/catalog", examples=["puma560"])
    urdf: str | None = Field(None, description="a URDF document (no DOCTYPE or entities)")
    name: str | None = Field(None, max_length=200, description="name for a URDF robot (default: the <robot> name)")
    tip_frame: str | None = Field(None, max_length=200, description="default frame for Jacobians (URDF only)")
    locked_joints: LockedJoints | None = Field(
        None,
        description="URDF only: joints to fix at these values (rad or m; a continuous joint's angle). They leave `joints`, "
        "`q` and every Jacobian's columns (a reduced model); a mimic joint is locked with its leader (lock the leader); "
        "part of the robot's id",
        examples=[{"panda_finger_joint1": 0.02}],
    )
    srdf: str | None = Field(
        None,
        description="URDF only: the robot's SRDF (MoveIt): its groups and group states are read (the summary's `groups`, "
        "`named_poses`), and without `tip_frame` its end effector's parent link is the tip; part of the robot's id",
    )
    group: str | None = Field(
        None,
        max_length=200,
        description="URDF with `srdf` only: keep this SRDF group's joints free and lock every other joint at its value in "
        "the SRDF's group state `default` (whatever group that state is of), else 0; `locked_joints` overrides",
        examples=["arm"],
    )
    dh: DHTable | None = Field(None, description="a Denavit–Hartenberg table, standard or modified (Craig) convention")

    @model_validator(mode="after")
    def _one_source(self) -> LoadRobot:
        sources = ("builtin", "urdf", "dh")
        given = [k for k in sources if getattr(self, k) is not None]
        if len(given) != 1:
            raise choice(sources, given, f"give exactly one of builtin, urdf, dh; got {given or 'none'}")
        for field in ("name", "tip_frame", "locked_joints", "srdf", "group"):
            if getattr(self, field) is not None and self.urdf is None:
                raise ChoiceError(field, "name, tip_frame, locked_joints, srdf and group apply to a urdf robot only")
        return self


class JointOut(BaseModel):
    name: str = Field(description="joint name, as `q` objects and `joint_names` use it")
    type: Literal["revolute", "continuous", "prismatic"] = Field(
        description="revolute (rad), continuous (a URDF continuous joint: unbounded, rad) or prismatic (m); a DH "
        "revolute row without qlim is revolute with null limits"
    )
    lower: float | None = Field(description="lower limit (rad or m); null when unbounded")
    upper: float | None = Field(description="upper limit (rad or m); null when unbounded")
    axis: list[float] = Field(description="unit axis [x, y, z] in the joint's own frame (3 numbers)")
    velocity: float | None = Field(None, description="velocity limit (rad/s or m/s: the URDF's <limit velocity>); null when none", examples=[3.15])
    effort: float | None = Field(None, description="effort limit (N·m or N: the URDF's <limit effort>); null when none", examples=[150.0])


class MimicJointOut(BaseModel):
    name: str = Field(description="the mimic joint: it has no coordinate of its own", examples=["panda_finger_joint2"])
    leader: str = Field(description="the joint it follows (one of `joints`)", examples=["panda_finger_joint1"])
    multiplier: float = Field(description="a in θ = a·θ_leader + b", examples=[1.0])
    offset: float = Field(description="b in θ = a·θ_leader + b (rad or m)", examples=[0.0])


class CollisionSummary(BaseModel):
    geometries: int = Field(description="collision shapes (URDF <collision> elements, DH link capsules)", examples=[17])
    pairs: int = Field(description="self-collision pairs checked", examples=[44])
    pairs_from: Literal["srdf", "adjacent+sampled", "none"] = Field(
        description="srdf: every pair of shapes on bodies that move relative to each other minus the SRDF's disabled pairs; "
        "adjacent+sampled: minus the pairs of adjacent bodies and those in collision in each of 100 random configurations; "
        "none: no pairs (no collision geometry)",
    )


class RobotBasics(BaseModel):
    """What every view of a robot summary holds."""

    id: str = Field(description="content-derived id (a built-in's id is its name): the `robot_id` of the compute paths")
    name: str = Field(description="the robot's name (the URDF's <robot name> or the DH table's `name`)")
    source: Literal["dh", "urdf"] = Field(description="what it was built from: a DH table or a URDF document")
    dof: int = Field(description="degrees of freedom: how many numbers `q`, `qdot` and `tau` hold")
    tip_frame: str = Field(description="the default `frame` of Jacobians, twists and wrenches")
    builtin: str | None = Field(None, description="catalog name when this is a built-in robot")
    has_inertia: bool = Field(description="whether gravity torques can be computed")
    mimic_joints: list[MimicJointOut] = Field(
        default_factory=list, description="the URDF's mimic joints, which move with their leaders", examples=[[]]
    )
    locked_joints: dict[str, float] = Field(
        default_factory=dict,
        description="the joints fixed at load (`locked_joints`), at their values (rad or m), mimic joints locked with "
        "their leaders included; empty when none",
        examples=[{}],
    )
    groups: dict[str, list[str]] = Field(
        default_factory=dict,
        description="the SRDF's planning groups and their joints (degrees of freedom, in the order of `q`); empty without an SRDF",
        examples=[{}],
    )
    named_poses: dict[str, dict[str, float]] = Field(
        default_factory=dict,
        description="named configurations (the SRDF's group states, or a built-in's shipped SRDF): joint → rad or m",
        examples=[{}],
    )
    warnings: list[str] = Field(
        default_factory=list,
        description="how the source was read where it could be read more than one way, a sentence per joint "
        "(a URDF <limit> without lower or upper: read as 0, as urdfdom does); empty for most robots",
        examples=[[]],
    )
    collision: CollisionSummary = Field(
        default_factory=lambda: CollisionSummary(geometries=0, pairs=0, pairs_from="none"),
        description="its collision model (POST /robots/{id}/collisions): shapes, self-collision pairs checked and where "
        'the pairs came from ("none": no collision geometry, or none the service can use)',
    )
    has_meshes: bool = Field(
        description="whether GET /robots/{id}/meshes/… serves its visual meshes (the curated built-in URDF arms, and "
        "robots loaded with POST /robots/package whose URDF names visual meshes); else a viewer draws its link frames"
    )
    task_space: list[str] = Field(
        description="the rows of the tip Jacobian [vx, vy, vz, wx, wy, wz] the joints can move at all "
        "(a planar arm in the xy plane: vx, vy, wz)"
    )
    task_rows: list[str] = Field(
        description="the rows to analyse by default (`rows` of /conditioning): at most dof independent rows of "
        "the task space, taken in order (planar2: vx, vy; a 5-DoF arm: position and the two rotations it controls)"
    )
    opening_q: list[float] = Field(
        description="a configuration away from singularities to start from (rad or m, in the order of `q`): the "
        "SRDF's named pose where a built-in ships a good one, else the documented default"
    )
    opening_source: str = Field(
        description='where opening_q comes from: "srdf:<group_state name>" or "default" (a fixed list of bent '
        "poses, the first with σmin/σmax ≥ 0.05 on task_rows)"
    )


class RobotSummary(RobotBasics):
    joints: list[JointOut] = Field(description="the dof moving joints, in the order of `q`")
    frames: list[str] = Field(description="every frame name (links, joints, tool): values for `frame`, `frames`, `expressed_in`")
    frame_parents: dict[str, str | None] = Field(
        description="each frame's parent frame in the kinematic tree (null at the root): join them to draw the robot"
    )


class CompactRobotSummary(RobotBasics):
    """A robot summary with counts instead of its joint and frame lists (`GET /robots?view=compact`)."""

    joint_count: int = Field(description="how many moving joints `joints` lists (as many as `dof`)", examples=[6])
    frame_count: int = Field(description="how many frames `frames` lists (links, joints, tool)", examples=[22])


class CatalogEntryOut(BaseModel):
    name: str = Field(description='catalog name: use it as `robot_id` directly, or load it with {"builtin": name}')
    source: Literal["dh", "urdf"] = Field(description="a DH table in robots/ or a URDF that example-robot-data ships")
    dof: int = Field(description="degrees of freedom: how many numbers `q` holds")
    description: str = Field(description="what the robot is")
    tip_frame: str = Field(description="the default `frame` of Jacobians, twists and wrenches")


class Health(BaseModel):
    status: Literal["ok"] = Field(description='"ok" whenever the service answers')
    version: str = Field(description="kinserve's version")
    pinocchio_version: str = Field(description="the version of Pinocchio that computes the answers")
    robots: int = Field(description="robots loaded in the data directory")
    store: str = Field(description='"ok", or why the data directory cannot be read ("unavailable: …") or written ("read-only: …")')
    core: Literal["compiled", "numpy"] = Field(
        description='which core computes batches of forward kinematics, Jacobians, dynamics, IK and self-collision checks: '
        '"compiled" (the C++ batch core, GIL released: the numpy path\'s numbers bit for bit, IK\'s to rounding; a model it '
        "cannot take still goes to the numpy path) or "
        '"numpy" (Pinocchio\'s Python calls per configuration: KINSERVE_CORE=numpy, or the core is not installed)'
    )


# ----------------------------------------------------------------------------- compute bodies
class Configurations(Strict):
    """`q` for one configuration or `qs` for a batch (not both); or neither, with an application/x-npy body."""

    q: JointValues | None = Field(None, description=Q_DOC, examples=[[0.1, -1.0, 1.0, 0.2, 0.3, 0.0]])
    qs: Annotated[list[JointValues], Field(max_length=MAX_LIST, fail_fast=True)] | None = Field(
        None,
        description="a batch of configurations, each like `q`: every per-configuration answer field becomes a list in the "
        "same order (batch axis first); fields that echo the request (frame, reference, rows, joint_names…) stay single",
    )

    @model_validator(mode="after")
    def _one_of_q(self, info: ValidationInfo) -> Configurations:
        if info.context and info.context.get(NPY_BODY):
            return self  # the configurations are the body; q and qs cannot also be in the query (checked there)
        if (self.q is None) == (self.qs is None):
            given = [k for k in ("q", "qs") if getattr(self, k) is not None]
            raise choice(("q", "qs"), given, "give exactly one of q (one configuration) or qs (a list of them)")
        return self


class FrameSelection(BaseModel):
    frame: FrameName | None = Field(None, description="frame whose motion is described (default: the robot's tip_frame)")
    reference: Reference | None = Field(
        None,
        description="world (default): frame origin, world axes (Pinocchio LOCAL_WORLD_ALIGNED, Craig ⁰J, Corke jacob0); "
        "local: frame origin, frame axes (LOCAL, Craig ᴺJ, Corke jacobe); spatial: body point at the world origin, "
        "world axes (WORLD). The world is the URDF's root link, or the frame a DH table's `base` pose is given in "
        "(as Corke's jacob0 with robot.base)",
    )
    expressed_in: FrameName | None = Field(
        None,
        description="another frame A: the world result re-expressed in A's axes, diag(ᴬR_W, ᴬR_W)·J (same point, other "
        "axes); with reference world only (422 with local or spatial)",
    )
    point: Vector3 | None = Field(
        None,
        description="offset [x, y, z] in `frame`'s coordinates, m (a tool tip); the spatial Jacobian does not depend on it",
    )


class FKRequest(Configurations):
    frames: Annotated[list[FrameName], Field(min_length=1, max_length=MAX_LIST, fail_fast=True)] | Literal["all"] | None = Field(None, description="frame names, or 'all' (default: the tip frame)")


class JacobianRequest(Configurations, FrameSelection):
    kind: Literal["geometric", "analytical"] = Field(
        "geometric",
        description="geometric: rows 4–6 are ω (rad/s per unit rate); analytical: rows 4–6 are the rates of the "
        "`orientation` angles φ of `frame`'s world orientation ᵂR, J_A = diag(I, B(φ)⁻¹)·J with B(φ)⁻¹ applied to ω in "
        "world axes whatever the `reference` (rows 1–3 stay those of `reference`)",
    )
    orientation: Literal["rpy", "rpy_xyz", "euler_zyz"] = Field(
        "rpy",
        description="angles for kind=analytical: rpy [roll, pitch, yaw] R=Rz·Ry·Rx; rpy_xyz R=Rx·Ry·Rz; euler_zyz R=Rz·Ry·Rz",
    )
    qdot: JointVector | None = Field(None, description="joint rates (rad/s, m/s); adds jacobian_dot = dJ/dt")
    qdots: JointVectors | None = Field(
        None, description="joint rates per configuration of `qs`"
    )
    include_pose: bool = Field(True, description="return `pose` (false halves the answer of a big JSON batch)")


class VelocityRequest(Configurations, FrameSelection):
    qdot: JointVector | None = Field(
        None, description="joint rates (rad/s, m/s), one per DoF (required: `qdot` or `qdots`)", examples=[[0.1, 0, 0, 0, 0, 0]]
    )
    qdots: JointVectors | None = Field(
        None, description="joint rates per configuration of `qs`"
    )


class InverseVelocityRequest(Configurations, FrameSelection, SceneObjects):
    twist: Vector6 | None = Field(
        None,
        description="requested twist [v (m/s); ω (rad/s)] in `reference` (required: `twist` or `twists`)",
        examples=[[0, 0, 0.1, 0, 0, 0]],
    )
    twists: Annotated[list[Vector6], Field(max_length=MAX_LIST, fail_fast=True)] | None = Field(None, description="one twist per configuration of `qs`")
    method: Literal["pinv", "dls"] = Field("pinv", description="pinv: q̇ = J⁺V; dls: q̇ = Jᵀ(JJᵀ + λ²I)⁻¹V")
    damping: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(0.01, description="λ for dls")
    axes: Annotated[list[bool], Field(min_length=6, max_length=6)] | None = Field(
        None, description="which twist components to satisfy [vx, vy, vz, wx, wy, wz] (default all)"
    )
    qdot_null: JointVector | None = Field(None, description="joint rates projected onto the null space (I − J⁺J)q̇₀")
    collision_margin: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] | None = Field(
        None,
        description="m: when the nearest pair (self-collision pairs and `obstacles`, as /collisions with distance) is closer "
        "than this, add the least-norm null-space motion that makes its distance grow at collision_gain·(margin − d) m/s "
        "(none when J⁺V already does, or the arm has no null space to do it with); the selected twist rows are unchanged. "
        "The answer's `nearest` says which pair, how far, how fast it separates and whether it was pushed",
        examples=[0.05],
    )
    collision_gain: Annotated[float, Field(gt=0, le=1000, allow_inf_nan=False)] = Field(
        1.0, description="1/s: with collision_margin, the least separation rate is collision_gain·(collision_margin − d) m/s"
    )

    @model_validator(mode="after")
    def _scene_with_margin(self) -> InverseVelocityRequest:
        given = [k for k in ("obstacles", "ignore_pairs", "collision_gain") if k in self.model_fields_set]
        if given and self.collision_margin is None:
            raise ValueError(f"{', '.join(given)} apply to the collision term: give collision_margin (m)")
        return self


class TorquesRequest(Configurations, FrameSelection):
    wrench: Vector6 | None = Field(
        None,
        description="wrench [f (N); n (N·m)] the end effector applies to its environment, expressed like a twist "
        "of `reference` (negate it for a load applied on the robot); required: `wrench` or `wrenches`, also with gravity",
        examples=[[0, 20, 0, 0, 0, 0]],
    )
    wrenches: Annotated[list[Vector6], Field(max_length=MAX_LIST, fail_fast=True)] | None = Field(None, description="one wrench per configuration of `qs`")
    gravity: bool = Field(False, description="add g(q), the torques holding the links' weights")
    joint_wrenches: bool = Field(False, description="also return each joint's transmitted wrench (Craig's fᵢ, nᵢ)")
    gravity_vector: Vector3 | None = Field(None, description=GRAVITY_DOC)  # used with gravity: true
    payload: Payload | None = Field(None, description="a rigid body fixed to a frame, held too with gravity: true")


class ConditioningRequest(Configurations, FrameSelection):
    rows: Literal["all", "translation", "rotation"] | Annotated[list[RowName], Field(max_length=6)] = Field(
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
    from_frame: FrameName = Field(description="frame B the 6-vector is given in")
    to_frame: FrameName = Field(description="frame A to move it to (pose ᴬT_B taken from the robot at q)")
    twist: Vector6 | None = Field(None, description="ᴮV = [v (m/s); ω (rad/s)] at B's origin in B's axes (/transforms/twist)")
    wrench: Vector6 | None = Field(None, description="ᴮF = [f (N); n (N·m)] at B's origin in B's axes (/transforms/wrench)")
    mode: Mode = Field("rigid", description="rigid: move the reference point too (adjoint); rotate: change axes only")


# ----------------------------------------------------------------------------- compute answers
Matrix = list[list[float]]


class Answer(BaseModel):
    """A compute answer for one `q`. ``PER_CONFIGURATION`` names the fields that become lists with `qs`;
    :func:`batch_of` derives that batch form, and the two together are the documented response."""

    model_config = ConfigDict(extra="forbid")
    PER_CONFIGURATION: ClassVar[tuple[str, ...]] = ()
    form: Literal["single"] = Field(
        description='"single": the answer to one `q` (or `target`); a batch answer says "batch"', examples=["single"]
    )


class Echo(Answer):
    frame: str = Field(description="the frame whose motion is described")
    reference: Reference = Field(description="how the 6-vectors are expressed (see the request)")
    expressed_in: str | None = Field(description="the frame whose axes the world result is expressed in, if any")


class FKAnswer(Answer):
    PER_CONFIGURATION = ("poses",)
    poses: dict[str, PoseOut] = Field(description="world pose of each requested frame, by name")


class JacobianAnswer(Echo):
    PER_CONFIGURATION = ("jacobian", "pose", "angles", "jacobian_dot")
    jacobian: Matrix = Field(description="6×dof, rows as `rows`; m/s and rad/s per unit joint rate (rad/s or m/s)")
    rows: list[str] = Field(description="what each row holds: [vx, vy, vz, wx, wy, wz] (6 names)")
    kind: Literal["geometric", "analytical"] = Field(description="as requested: geometric, or analytical (rows 4–6 are angle rates)")
    orientation: Literal["rpy", "rpy_xyz", "euler_zyz"] | None = Field(
        None, description="kind=analytical: the angles whose rates rows 4–6 hold"
    )
    angle_rows: list[str] | None = Field(
        None, description="kind=analytical: what rows 4–6 hold, e.g. roll_dot, pitch_dot, yaw_dot"
    )
    joint_names: list[str] = Field(description="the joint of each column (dof names)")
    pose: PoseOut | None = Field(description="pose of the (point) frame in the world; null with include_pose=false")
    angles: list[float] | None = Field(None, description="kind=analytical: the orientation angles φ of `frame`, rad")
    jacobian_dot: Matrix | None = Field(None, description="with qdot: dJ/dt at (q, qdot), 6×dof, same reference, per s")


class VelocityAnswer(Echo):
    PER_CONFIGURATION = ("twist",)
    twist: list[float] = Field(description="J·q̇ = [v (m/s); ω (rad/s)] in `reference`")


class NearestOut(BaseModel):
    model_config = ConfigDict(extra="forbid")

    a: str = Field(description="the nearest pair's first: a link name", examples=["link3"])
    b: str = Field(description="its second: a link or obstacle name", examples=["obstacle[0]"])
    distance: float = Field(description="their distance at q, m (negative: penetration depth)", examples=[0.031])
    distance_rate: float | None = Field(
        description="ḋ = ∂d/∂q·q̇ for the answered q̇, m/s (null where the pair has no normal: meshes in contact)", examples=[0.019]
    )
    pushed: bool = Field(description="whether the null-space term was added (within the margin, ḋ too low, a null space)", examples=[True])


class InverseVelocityAnswer(Echo):
    PER_CONFIGURATION = ("qdot", "achieved_twist", "residual", "nearest")
    qdot: list[float] = Field(description="joint rates, rad/s or m/s, in the order of `joint_names`")
    achieved_twist: list[float] = Field(description="J·q̇, all six components [v (m/s); ω (rad/s)]")
    residual: float = Field(description="‖requested − achieved‖ over the selected axes (m/s and rad/s mixed)")
    joint_names: list[str] = Field(description="the joint of each entry of `qdot` (dof names)")
    method: Literal["pinv", "dls"] = Field(description="as requested: pseudo-inverse or damped least squares")
    nearest: NearestOut | None = Field(
        None, description="with collision_margin: the nearest checked pair at q (null when nothing is checked)"
    )


class TorquesAnswer(Echo):
    PER_CONFIGURATION = ("tau", "joint_wrenches")
    tau: list[float] = Field(description="joint torques (N·m) / forces (N), in the order of `joint_names`")
    joint_names: list[str] = Field(description="the joint of each entry of `tau` (dof names)")
    joint_wrenches: list[list[float]] | None = Field(
        None, description="with joint_wrenches: per joint, [f (N); n (N·m)] its parent link exerts on its link, in the joint's frame"
    )
    gravity: bool = Field(description="whether g(q) is included")


class Ellipsoid(BaseModel):
    model_config = ConfigDict(extra="forbid")

    radii: list[float] = Field(description="semi-axis lengths σᵢ (velocity ellipsoid; force ellipsoid: 1/σᵢ)")
    axes: Matrix = Field(description="unit directions, one per radius (rows), in the space of the selected rows")


class ConditioningAnswer(Echo):
    PER_CONFIGURATION = (
        "singular_values",
        "rank",
        "condition_number",
        "inverse_condition",
        "manipulability",
        "determinant",
        "is_singular",
        "ellipsoid",
        "manipulability_gradient",
    )
    singular_values: list[float] = Field(description="σ₁ ≥ … ≥ σₖ of the selected rows, k = min(rows, dof)")
    rank: int = Field(description="how many σᵢ exceed the tolerance")
    condition_number: float | None = Field(description="σmax/σmin; null when σmin is zero")
    inverse_condition: float = Field(description="σmin/σmax, 0 at a singularity")
    manipulability: float = Field(description="Yoshikawa √det(J·Jᵀ); 0 when the selected rows outnumber the joints")
    determinant: float | None = Field(description="det J when the selected J is square, else null")
    is_singular: bool = Field(description="rank deficient, or σmin/σmax below singular_threshold")
    ellipsoid: Ellipsoid = Field(description="the velocity manipulability ellipsoid of the selected rows")
    manipulability_gradient: list[float] | None = Field(description="∂w/∂q, one per joint; null with gradient=false")
    rows: list[str] = Field(description="the rows of J analysed")


class TransformAnswer(Answer):
    """A twist or a wrench moved by a pose (no robot)."""

    twist: list[float] | None = Field(None, description="ᴬV = M·ᴮV = [v (m/s); ω (rad/s)] (6 numbers; twist endpoints only)")
    wrench: list[float] | None = Field(None, description="ᴬF = M·ᴮF = [f (N); n (N·m)] (6 numbers; wrench endpoints only)")
    matrix: Matrix = Field(description="the 6×6 map M, row-major (its upper-right or lower-left block carries p×R, m)")
    mode: Mode = Field(description="as requested: rigid (adjoint) or rotate (diag(R, R))")


class RobotTransformAnswer(TransformAnswer):
    PER_CONFIGURATION = ("twist", "wrench", "matrix")
    from_frame: str = Field(description="frame B the 6-vector was given in")
    to_frame: str = Field(description="frame A it is expressed in now")


class CollisionsRequest(Configurations, SceneFields):
    """Self-collision and obstacle checks at `q` (or each of `qs`)."""

    self_: bool = Field(True, alias="self", description="check the robot against itself (its self-collision pairs)")
    distance: bool = Field(False, description="also compute the minimum distance, its pair, witness points and normal")
    q_end: JointVector | None = Field(
        None,
        description="the other end of a straight joint-space segment from each configuration (one per joint, like a `q` "
        "list): q + t·(q_end − q), t ∈ [0, 1], checked at steps of at most `resolution` per joint, stopping at the first "
        "configuration in collision; answered in `segment`",
        examples=[[0.5, -1.2, 1.4, 0.0, 0.3, 0.0]],
    )
    q_ends: JointVectors | None = Field(None, description="one segment end per configuration of `qs`")
    resolution: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = Field(
        0.01,
        description="with q_end: the largest change of any joint between consecutive configurations checked along the "
        "segment, rad (m for a prismatic joint)",
    )


class PairOut(BaseModel):
    a: str = Field(description="a link name")
    b: str = Field(description="a link or obstacle name")


class ClosestOut(BaseModel):
    a: str = Field(description="the first of the closest pair: a link name")
    b: str = Field(description="the second: a link or obstacle name")
    points: Matrix = Field(description="[[x, y, z] on a, [x, y, z] on b], world coordinates, m")
    normal: list[float] | None = Field(
        description="unit vector from a towards b (world axes); null where the pair touches and has none (meshes in contact)"
    )


class SegmentOut(BaseModel):
    model_config = ConfigDict(extra="forbid")

    valid: bool = Field(description="no configuration checked along q → q_end is in collision (within `margin`)", examples=[False])
    checked: int = Field(description="configurations checked, q included; fewer than `steps` + 1 when one collided", examples=[38])
    steps: int = Field(description="the segment's steps: ⌈max |q_end − q| / resolution⌉ (at least 1)", examples=[120])
    collision_at: float | None = Field(description="t ∈ [0, 1] of the first configuration in collision; null when valid", examples=[0.3083])
    q_collision: list[float] | None = Field(description="that configuration (joint values in the order of `joints`)", examples=[None])
    pairs: list[PairOut] = Field(description="its pairs in collision (empty when valid)", examples=[[]])


class CollisionsAnswer(Answer):
    PER_CONFIGURATION = ("in_collision", "pairs", "min_distance", "closest", "segment")
    in_collision: bool = Field(description="whether any checked pair is within `margin` (in contact when margin is 0)")
    pairs: list[PairOut] = Field(description="the pairs within `margin`, each once (link names, obstacle names)")
    min_distance: float | None = Field(
        None,
        description="with distance: the smallest distance over the checked pairs, m (negative: penetration depth of "
        "convex shapes; a mesh pair in contact reports 0); null when nothing is checked",
    )
    closest: ClosestOut | None = Field(None, description="with distance: the pair at min_distance")
    segment: SegmentOut | None = Field(
        None, description="with q_end: the straight segment q → q_end (in_collision, pairs and min_distance are about q itself)"
    )


class MeshOut(BaseModel):
    model_config = ConfigDict(extra="forbid")

    uri: str = Field(
        description="the mesh file as the URDF's <collision> names it",
        examples=["package://example-robot-data/robots/ur_description/meshes/ur5/collision/shoulder.stl"],
    )
    url: str | None = Field(
        description="the path the service serves the file at (GET /robots/{id}/meshes/{path}, relative to the service's "
        "root, percent-encoded); null when it does not serve it",
        examples=["/robots/ur5/meshes/example-robot-data/robots/ur_description/meshes/ur5/collision/shoulder.stl"],
    )
    scale: list[float] = Field(description="the URDF's scale [sx, sy, sz] of the file's coordinates (3 numbers)", examples=[[1.0, 1.0, 1.0]])


class HullOut(BaseModel):
    model_config = ConfigDict(extra="forbid")

    vertices: Matrix = Field(
        description="[[x, y, z], …] the hull's vertices in the shape's frame, m (scale applied): a subset of the mesh's",
        examples=[[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]]],
    )
    faces: list[list[int]] = Field(
        description="[[i, j, k], …] its triangles, indices into `vertices`, counter-clockwise seen from outside",
        examples=[[[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]],
    )


class CollisionShapeOut(BaseModel):
    model_config = ConfigDict(extra="forbid")

    link: str = Field(
        description="the link it is fixed to: a frame name of the robot (its world pose is /fk's pose of that frame) and "
        "the name /collisions reports",
        examples=["shoulder_link"],
    )
    kind: Literal["box", "sphere", "cylinder", "capsule", "mesh"] = Field(description="the shape's kind", examples=["mesh"])
    placement: PoseOut = Field(
        description="the shape's pose in the link's frame (a URDF <collision>'s <origin>; a DH capsule's segment): a "
        "box, cylinder or capsule is centred on its origin, its length along its z axis; a mesh's coordinates are in it"
    )
    size: list[float] | None = Field(
        description="m: a box's full lengths [x, y, z]; a sphere's [radius]; a cylinder's or capsule's [radius, length] "
        "(the segment between the capsule's two sphere centres); null for a mesh. A shape as an obstacle of /collisions "
        "takes the same size",
        examples=[[0.05, 0.3]],
    )
    mesh: MeshOut | None = Field(description="a mesh's file; null for a primitive")
    hull: HullOut | None = Field(
        None, description="with hulls=true, a mesh's convex hull (null for a primitive, or a flat mesh that has none)"
    )


class CollisionGeometryAnswer(BaseModel):
    model_config = ConfigDict(extra="forbid")

    robot: str = Field(description="the robot id as the path gave it", examples=["ur5"])
    collision: CollisionSummary = Field(description="the robot's collision model as its summary describes it")
    shapes: list[CollisionShapeOut] = Field(description="every collision shape, in the order of the robot's source")


def batch_of(single: type[Answer]) -> type[Answer]:
    """The answer to a `qs` batch: every per-configuration field of ``single`` as a list, in the batch's order
    (a field that is null for the whole request stays null)."""
    fields: dict[str, Any] = {}
    for name in single.PER_CONFIGURATION:
        info = single.model_fields[name]
        item = info.annotation
        nullable = type(None) in get_args(item)
        batch: Any = list[item] | None if nullable else list[item]  # type: ignore[valid-type]
        description = f"one per configuration of `qs`: {info.description or name}"
        fields[name] = (batch, Field(None if not info.is_required() else ..., description=description))
    form: Any = (Literal["batch"], Field(description='"batch": the answer to `qs` (or `targets`)', examples=["batch"]))
    return create_model(f"{single.__name__}Batch", __base__=single, form=form, **fields)


def answer_model(single: type[Answer]) -> Any:
    """The documented response of a compute route: the single answer, or its batch form, told apart by `form`
    (the OpenAPI ``discriminator``)."""
    return Annotated[single | batch_of(single), Field(discriminator="form")]


class ValidationItem(BaseModel):
    loc: list[str | int] = Field(
        description="where in the request: ['body', 'q', 3]; for a rule across fields (exactly one of q or qs), "
        "the field to fix: the first alternative when none was given, the second when both were"
    )
    field: str = Field(description="the same as a dotted path, e.g. 'q.3'")
    msg: str = Field(description="what is wrong, in words")
    type: str = Field(description="pydantic's error type, e.g. 'missing', 'too_short', 'finite_number'")
    input: str | None = Field(None, description="the offending value (shortened)")


class ErrorOut(BaseModel):
    """Every error: a sentence naming the field, the expected shape and what came — or, for a body that
    does not fit the schema, one item per problem."""

    detail: str | list[ValidationItem] = Field(
        description="a sentence naming the field, the expected shape and the actual value; or one item per problem"
    )


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {"model": ErrorOut, "description": "the body is not valid JSON or multipart"},
    401: {"model": ErrorOut, "description": "a token is required (KINSERVE_API_TOKEN) and was missing or wrong"},
    404: {"model": ErrorOut, "description": "unknown robot or frame; the message lists close matches"},
    406: {"model": ErrorOut, "description": "the endpoint cannot answer in the format the Accept header asks for"},
    409: {"model": ErrorOut, "description": "the robot store is full (KINSERVE_MAX_ROBOTS)"},
    413: {"model": ErrorOut, "description": "body, URDF, or batch over its limit (named in the message)"},
    422: {
        "model": ErrorOut,
        "description": "the body does not fit: wrong shape, unknown name, non-finite number, malformed URDF/DH",
    },
    503: {"model": ErrorOut, "description": "the data directory cannot be read now (missing, unreadable, lock stuck); retry later"},
    507: {"model": ErrorOut, "description": "the data directory could not be written; nothing was stored"},
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The documented error answers of an operation: only the statuses it can answer, each with the {"detail"} schema."""
    return {code: ERROR_RESPONSES[code] for code in codes}


COMPUTE_ERRORS = (401, 404, 413, 422, 503)  # token, robot or frame, door limits, bad body, store unreadable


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


NPY_BODY_DOC = (
    "Alternative body: the configurations as a NumPy .npy array, (dof,) for `q` or (B, dof) for `qs`; every other "
    "field goes in the query string (a value starting with [ or { is JSON, e.g. point=[0,0,0.1]; others as plain "
    "text, e.g. frame=tool0&include_pose=false)."
)
COMPUTE_REQUESTS: list[type[BaseModel]] = []  # request models read by app/api/requests/bodies.py; main.py adds their schemas


def compute_request_docs(model: type[BaseModel], examples: dict[str, Any] | None = None, npy: bool = True) -> dict[str, Any]:
    """OpenAPI ``requestBody`` of a compute route: ``model`` as JSON (with named ``examples``, as in
    :mod:`app.api.requests.examples`), or (``npy``) an ``.npy`` body with the rest in the query."""
    if model not in COMPUTE_REQUESTS:
        COMPUTE_REQUESTS.append(model)
    json_body: dict[str, Any] = {"schema": {"$ref": f"#/components/schemas/{model.__name__}"}}
    if examples:
        json_body["examples"] = examples
    content: dict[str, Any] = {"application/json": json_body}
    if npy:
        content[NPY] = {"schema": {**BINARY, "description": NPY_BODY_DOC}}
    return {"requestBody": {"required": True, "content": content}}


# ============================================================================= dynamics (shared/API.md "Dynamics")
class Payload(Strict):
    """A rigid body fixed to `frame` for this request only (the robot is not changed)."""

    mass: Annotated[float, Field(ge=0, allow_inf_nan=False, strict=True)] = Field(description="kg", examples=[2.0])
    com: Vector3 | None = Field(None, description="centre of mass [x, y, z] in the frame's axes, m (default the frame's origin)")
    inertia: Matrix3 | None = Field(
        None, description="3×3 inertia about the centre of mass in the frame's axes, kg·m², symmetric (default zero: a point mass)"
    )
    frame: str | None = Field(None, description="the frame it is fixed to (default the robot's tip_frame)")

    @model_validator(mode="after")
    def _physical(self) -> Payload:
        if self.inertia is not None:
            check_inertia(np.asarray(self.inertia, dtype=float), "payload.inertia")
        return self


class GravityOptions(BaseModel):
    gravity_vector: Vector3 | None = Field(None, description=GRAVITY_DOC, examples=[[0, 0, -9.81]])
    payload: Payload | None = Field(None, description="a rigid body fixed to a frame for this request")


RATES = "joint rates (rad/s, m/s), one per DoF (default zero)"
ACCELERATIONS = "joint accelerations (rad/s², m/s²), one per DoF (default zero)"
TIP_WRENCH = (
    "wrench [f (N); n (N·m)] the end effector applies to its environment, expressed like a twist of `reference` "
    "(as in /torques; default none)"
)


class InverseDynamicsRequest(Configurations, FrameSelection, GravityOptions):
    qdot: JointVector | None = Field(None, description=RATES)
    qdots: JointVectors | None = Field(None, description="joint rates per configuration of `qs`")
    qddot: JointVector | None = Field(None, description=ACCELERATIONS, examples=[[0.1, 0, 0, 0, 0, 0]])
    qddots: JointVectors | None = Field(None, description="joint accelerations per configuration of `qs`")
    wrench: Vector6 | None = Field(None, description=TIP_WRENCH)
    wrenches: Annotated[list[Vector6], Field(max_length=MAX_LIST, fail_fast=True)] | None = Field(None, description="one wrench per configuration of `qs`")


class MassMatrixRequest(Configurations):
    payload: Payload | None = Field(None, description="a rigid body fixed to a frame for this request")


class DynamicsTermsRequest(Configurations, GravityOptions):
    qdot: JointVector | None = Field(None, description=RATES)
    qdots: JointVectors | None = Field(None, description="joint rates per configuration of `qs`")


class ForwardDynamicsRequest(Configurations, FrameSelection, GravityOptions):
    qdot: JointVector | None = Field(None, description=RATES)
    qdots: JointVectors | None = Field(None, description="joint rates per configuration of `qs`")
    tau: JointVector | None = Field(
        None, description="joint torques (N·m) / forces (N), one per DoF (required: `tau` or `taus`)", examples=[[0, 0, 0, 0, 0, 0]]
    )
    taus: JointVectors | None = Field(None, description="joint torques per configuration of `qs`")
    wrench: Vector6 | None = Field(None, description=TIP_WRENCH)
    wrenches: Annotated[list[Vector6], Field(max_length=MAX_LIST, fail_fast=True)] | None = Field(None, description="one wrench per configuration of `qs`")


class DynamicsAnswer(Answer):
    joint_names: list[str] = Field(description="the joint of each entry (rows and columns of matrices)")
    gravity_vector: list[float] = Field(description="the gravity used, m/s², world frame")


class InverseDynamicsAnswer(DynamicsAnswer):
    PER_CONFIGURATION = ("tau",)
    tau: list[float] = Field(description="τ = M·q̈ + C·q̇ + g + Jᵀ·F: joint torques (N·m) / forces (N)")


class MassMatrixAnswer(Answer):
    PER_CONFIGURATION = ("mass_matrix",)
    mass_matrix: Matrix = Field(description="M(q), dof×dof, symmetric positive definite; kg·m², kg·m, kg")
    joint_names: list[str] = Field(description="the joint of each row and column")


class DynamicsTermsAnswer(DynamicsAnswer):
    PER_CONFIGURATION = ("mass_matrix", "coriolis_matrix", "gravity_torques", "nonlinear_effects")
    mass_matrix: Matrix = Field(description="M(q), dof×dof, symmetric")
    coriolis_matrix: Matrix = Field(description="C(q, q̇), dof×dof: C·q̇ the Coriolis and centrifugal torques, Ṁ − 2C skew")
    gravity_torques: list[float] = Field(description="g(q), N·m / N")
    nonlinear_effects: list[float] = Field(description="C·q̇ + g, N·m / N")


class ForwardDynamicsAnswer(DynamicsAnswer):
    PER_CONFIGURATION = ("qddot",)
    qddot: list[float] = Field(description="q̈ with M·q̈ + C·q̇ + g + Jᵀ·F = τ, rad/s² / m/s²")


TorquesRequest.model_rebuild()  # its payload field names Payload, defined in this section


# ----------------------------------------------------------------------------- inverse kinematics (POST /robots/{id}/ik)
PositiveFinite = Annotated[float, Field(gt=0, allow_inf_nan=False, strict=True)]
StrictInt = Annotated[int, Field(strict=True)]
AXES_DOC = "[x, y, z, rx, ry, rz]"
IK_SEED_DOC = (
    "First guess: one configuration (like `q`) used for every target, or a list of them, one per target. Default: the "
    "middle of each joint's limits (as its mimic joints' narrow them, see `joint_limits`; 0 for unbounded joints); with "
    "`seed_from_previous`, each target after the first starts from the previous target's answer instead"
)


MAX_TOLERANCE = 1e100  # m or rad: the solver compares squared errors with its square (a bigger one overflows float64)
Tolerance = Annotated[PositiveFinite, Field(le=MAX_TOLERANCE)]


class IKTolerance(Strict):
    position: Tolerance = Field(1e-6, description="largest accepted position error, m (norm of the selected x, y, z), at most 1e100")
    orientation: Tolerance = Field(
        1e-6,
        description="largest accepted orientation error, rad (norm of the selected components of log(R_target·Rᵀ)), at most 1e100",
    )


class IKRequest(Strict, SceneFields):
    """Joint values that put `frame` (+ `point`) at `target`, or at each of `targets` (a batch, answered in order).

    Damped least squares (Levenberg–Marquardt, λ = 0.05·‖e‖² + 1e-9) on the pose error e = [p_target − p(q);
    log(R_target·R(q)ᵀ)] (world axes), joints held within their limits at every step, random restarts within the
    limits after a failed attempt (deterministic for a given `random_seed`). Targets of a batch are solved together
    and independently: each starts from its own seed (default: the middle of the limits), not from the previous
    target's answer, unless `seed_from_previous` is true (for a Cartesian path).
    """

    target: PoseIn | None = Field(
        None, description="world pose of the (point) frame to reach", examples=[{"translation": [0.4, 0.1, 0.4], "rpy": [3.1416, 0, 0]}]
    )
    targets: Annotated[list[PoseIn], Field(max_length=MAX_LIST, fail_fast=True)] | None = Field(
        None, description="a batch of target poses; every per-target answer field becomes a list"
    )
    frame: str | None = Field(None, description="frame to place (default: the robot's tip_frame)")
    point: Vector3 | None = Field(None, description="offset [x, y, z] in `frame`'s coordinates, m (a tool tip); default its origin")
    seed: JointValues | Annotated[list[JointValues], Field(max_length=MAX_LIST, fail_fast=True)] | None = Field(None, description=IK_SEED_DOC)
    seed_from_previous: bool = Field(
        False,
        description="with `targets`: target i+1 starts from target i's answer (a path; solved one after another); "
        "target 0 from `seed` (one configuration) or the default",
    )
    axes: Annotated[list[bool], Field(min_length=6, max_length=6)] | None = Field(
        None,
        description=f"which pose error components {AXES_DOC} must vanish (default all six): "
        "[true, true, true, false, false, false] is position only, a planar arm uses [true, true, false, false, false, true]",
    )
    tolerance: IKTolerance = Field(default_factory=IKTolerance, description="success thresholds (m, rad)")
    max_iterations: Annotated[StrictInt, Field(ge=1, le=10_000)] = Field(30, description="steps per attempt")
    restarts: Annotated[StrictInt, Field(ge=0, le=10_000)] = Field(
        50,
        description="attempts from random joint values within the limits allowed after the first one fails: the first 3 "
        "start at the configurations nearest the target in a fixed table of 1024 drawn uniformly within the limits, "
        "the later ones at draws from random_seed",
    )
    joint_limits: bool = Field(
        True,
        description="keep every bounded joint within its lower/upper limits (and require it for success), mimic joints "
        "included: a URDF mimic joint a·q_leader + b keeps its own `<limit>` (which Pinocchio drops) by bounding its leader "
        "to [(lower − b)/a, (upper − b)/a] (swapped for a < 0) within the leader's own limits; these narrowed bounds are "
        "also what the default seed (their middle) and the restarts draw within. A continuous mimic joint has no limits, nor "
        "has one with lower = upper = 0 (as for any joint); a URDF whose mimic limits no value of the leader satisfies is "
        "refused when loaded (422)",
    )
    random_seed: Annotated[StrictInt, Field(ge=-(2**63), le=2**63 - 1)] = Field(
        0,
        description="seed of the random restarts, any 64-bit integer (default 0): the same request with the same "
        "random_seed gives the same answer",
    )

    avoid_collisions: bool = Field(
        False,
        description="a success must also be collision-free (self-collision and `obstacles`, within `margin`, except "
        "`ignore_pairs`): a solution in collision ends its attempt and the restarts go on; on failure `q` is the "
        "collision-free attempt with the smallest pose error if any, and `reason` says when every solution found collided",
    )

    @model_validator(mode="after")
    def _scene_with_collisions(self) -> IKRequest:
        given = [k for k in ("obstacles", "ignore_pairs") if getattr(self, k) is not None] + (["margin"] if self.margin else [])
        if given and not self.avoid_collisions:
            raise ValueError(f"{', '.join(given)} apply to collision-aware IK: set avoid_collisions: true")
        return self

    @model_validator(mode="after")
    def _one_target_form(self) -> IKRequest:
        if (self.target is None) == (self.targets is None):
            given = [k for k in ("target", "targets") if getattr(self, k) is not None]
            raise choice(("target", "targets"), given, "give exactly one of target (one pose) or targets (a list of them)")
        return self

    @field_validator("axes")
    @classmethod
    def _some_axis(cls, axes: list[bool] | None) -> list[bool] | None:
        if axes is not None and not any(axes):
            raise ValueError(f"axes selects no pose error component; mark at least one of {AXES_DOC} true")
        return axes

    @field_validator("targets")
    @classmethod
    def _some_target(cls, targets: list[PoseIn] | None) -> list[PoseIn] | None:
        if targets is not None and not targets:
            raise ValueError("targets is empty; give at least one pose")
        return targets


class IKAnswer(Answer):
    PER_CONFIGURATION = ("q", "success", "position_error", "orientation_error", "iterations", "attempts", "reason", "pose", "collision_free")
    q: list[float] = Field(
        description="joint values (rad, m) in the order of `joint_names`: a solution, or on failure the best configuration "
        "found; continuous (and unbounded revolute) joints in (−π, π]"
    )
    success: bool = Field(
        description="both errors within `tolerance` and, with joint_limits, every joint within its limits (mimic joints included)"
    )
    position_error: float = Field(description="norm of the selected components of p_target − p(q), m")
    orientation_error: float = Field(description="norm of the selected components of log(R_target·R(q)ᵀ) (world axes), rad")
    iterations: int = Field(description="damped least-squares steps taken, over all attempts")
    attempts: int = Field(description="attempts started: 1 from the seed, then random restarts (several may run at once)")
    reason: str | None = Field(description="null on success; else why: joint limits, target out of reach, iteration limit")
    pose: PoseOut = Field(description="world pose of the (point) frame at `q`")
    collision_free: bool | None = Field(
        None,
        description="with avoid_collisions: whether `q` is collision-free (always on success; on failure `q` is the "
        "collision-free attempt with the smallest pose error when there is one)",
    )
    joint_names: list[str] = Field(description="the joint of each entry of `q`")
