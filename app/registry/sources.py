"""Robot sources, parsed once: the DH table, the URDF source and the stored record.

The same models validate an HTTP body (``POST /robots``), a built-in file in
``robots/`` and a record read back from the store, so a table means the same
thing wherever it comes from. pydantic, not FastAPI: the HTTP layer imports
these, never the reverse.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]  # strict: true and false are not numbers
Vector3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Row3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Row4 = Annotated[list[Finite], Field(min_length=4, max_length=4)]
Matrix3 = Annotated[list[Vector3], Field(min_length=3, max_length=3, description="3×3 matrix, row-major")]
Inertia6 = Annotated[list[Finite], Field(min_length=6, max_length=6, description="[Ixx, Iyy, Izz, Ixy, Iyz, Ixz]")]
SYMMETRY_TOL = 1e-9  # relative asymmetry an inertia matrix may have (rounding in a printed table)
MAX_DH_LINKS = 64  # the schema's bound; KINSERVE_MAX_DOF may be lower


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PoseIn(Strict):
    """A pose: `matrix` alone, or `translation` (default zero) with at most one of `rotation`, `quaternion`, `rpy`
    (none: the identity rotation)."""

    matrix: Annotated[list[Row4], Field(min_length=4, max_length=4)] | None = Field(
        None, description="4×4 homogeneous transform, row-major"
    )
    translation: Vector3 | None = Field(None, description="[x, y, z], m")
    rotation: Annotated[list[Row3], Field(min_length=3, max_length=3)] | None = Field(
        None, description="3×3 rotation matrix, row-major"
    )
    quaternion: Annotated[list[Finite], Field(min_length=4, max_length=4)] | None = Field(
        None, description="[x, y, z, w], unit norm"
    )
    rpy: Vector3 | None = Field(None, description="[roll, pitch, yaw], rad, R = Rz(yaw)·Ry(pitch)·Rx(roll)")

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"translation": [2, 0, 0], "rpy": [0, 0, 0]}]})


class DHLink(Strict):
    type: Literal["revolute", "prismatic"] = Field("revolute", description="joint type of this row")
    a: Finite = Field(description="link length a, m (modified: aᵢ₋₁)")
    alpha: Finite = Field(description="link twist α, rad (modified: αᵢ₋₁)")
    d: Finite = Field(0.0, description="link offset d, m; the joint variable's zero for a prismatic row")
    theta: Finite = Field(0.0, description="joint angle θ, rad; the joint variable's zero for a revolute row")
    offset: Finite = Field(0.0, description="added to the joint variable (rad or m)")
    qlim: Annotated[list[Finite], Field(min_length=2, max_length=2)] | None = Field(
        None, description="[lower, upper] joint limits (rad or m), lower < upper"
    )
    # Inertial data, Corke's DH `Link` meaning (for the dynamics endpoints); all in link frame {i}.
    m: Annotated[float, Field(ge=0, allow_inf_nan=False, strict=True)] | None = Field(None, description="link mass, kg")
    r: Vector3 | None = Field(None, description="centre of mass [x, y, z] in link frame {i}, m (default the origin)")
    I: Matrix3 | Inertia6 | None = Field(  # noqa: E741 (Corke's name)
        None,
        description="inertia about the centre of mass in link frame {i}'s axes, kg·m²: a symmetric 3×3 matrix or "
        "[Ixx, Iyy, Izz, Ixy, Iyz, Ixz] (default zero)",
    )
    radius: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False, strict=True)] | None = Field(
        None,
        description="radius of the link's collision capsule, m (default 0.05; 0: the link has no collision shape): "
        "a capsule along the segments that move with the joint, from (0, 0, −d) to the joint frame's origin (a revolute "
        "row) and on to the next frame's origin at (a, 0, 0)",
    )

    @model_validator(mode="after")
    def _ordered_limits(self) -> DHLink:
        if self.qlim is not None and not self.qlim[0] < self.qlim[1]:
            raise ValueError(f"qlim must have lower < upper; got {self.qlim}")
        if self.m is None and (self.r is not None or self.I is not None):
            raise ValueError("r and I describe the link's mass: give m (kg) too")
        if self.I is not None:
            check_inertia(inertia_matrix(self.I), "I")
        return self

    def inertia_matrix(self) -> np.ndarray:
        """I as a 3×3 matrix (kg·m², about the centre of mass, link axes), made exactly positive semi-definite
        (:func:`nearest_inertia`); zero when not given."""
        return nearest_inertia(inertia_matrix(self.I))


def inertia_matrix(value: list[list[float]] | list[float] | None) -> np.ndarray:
    """A 3×3 inertia from a 3×3 list or Corke's [Ixx, Iyy, Izz, Ixy, Iyz, Ixz]; zero for None."""
    if value is None:
        return np.zeros((3, 3))
    if isinstance(value[0], list):
        return np.array(value, dtype=float)
    xx, yy, zz, xy, yz, xz = (float(v) for v in value)  # type: ignore[arg-type]
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def nearest_inertia(inertia: np.ndarray) -> np.ndarray:
    """The symmetric positive semi-definite matrix nearest to an accepted inertia (:func:`check_inertia` lets
    asymmetry and negative eigenvalues of SYMMETRY_TOL × its scale through, as rounding in a printed table):
    Pinocchio refuses any negative eigenvalue ("The 3d inertia should be positive", even −1e-300).
    The matrix itself when it already is one."""
    sym = (inertia + inertia.T) / 2
    eig, vec = np.linalg.eigh(sym)
    if eig.min() >= 0 and np.array_equal(sym, inertia):
        return inertia
    psd = (vec * np.maximum(eig, 0.0)) @ vec.T
    return (psd + psd.T) / 2 + np.diag(np.maximum(0.0, -np.diagonal(psd)))  # no diagonal entry below 0 either


def check_inertia(inertia: np.ndarray, field: str) -> None:
    """ValueError unless ``inertia`` is a symmetric, positive semi-definite 3×3 matrix (a rotational inertia)."""
    scale = max(float(np.abs(inertia).max()), 1e-300)
    if np.abs(inertia - inertia.T).max() > SYMMETRY_TOL * scale:
        raise ValueError(f"{field} must be symmetric; got {inertia.tolist()}")
    eig = np.linalg.eigvalsh((inertia + inertia.T) / 2)
    if eig.min() < -SYMMETRY_TOL * scale:
        raise ValueError(f"{field} must be positive semi-definite (an inertia); its eigenvalues are {eig.tolist()}")


class DHTable(Strict):
    name: str = Field(min_length=1, max_length=200, pattern=r"\S", description="the robot's name (at most 200 characters)")
    convention: Literal["standard", "modified"] = Field(
        "standard", description="standard: Rz(θ)Tz(d)Tx(a)Rx(α); modified (Craig): Rx(αᵢ₋₁)Tx(aᵢ₋₁)Rz(θᵢ)Tz(dᵢ)"
    )
    links: list[DHLink] = Field(
        min_length=1,
        max_length=MAX_DH_LINKS,
        description="one row per joint, base to tip (1 to 64 rows): joint i moves frame linki (`q[i-1]`, rad or m)",
    )
    base: PoseIn | None = Field(None, description="pose of the base in the world")
    tool: PoseIn | None = Field(None, description="pose of the tool in the last link frame")
    description: str | None = Field(None, max_length=2000, description="free text (the built-in tables carry one)")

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


class BuiltinRecord(Strict):
    id: str
    kind: Literal["builtin"]
    content: str = Field(description="the catalog name")


class UrdfRecord(Strict):
    id: str
    kind: Literal["urdf"]
    content: str = Field(description="the URDF document")
    name: str | None = None
    tip_frame: str | None = None
    locked_joints: dict[str, float] | None = None
    srdf: str | None = None
    group: str | None = None
    meshes: dict[str, Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]] | None = Field(
        None, description="a package's mesh files: URI as the URDF writes it → SHA-256 of the file (its blob in the store)"
    )


class DHRecord(Strict):
    id: str
    kind: Literal["dh"]
    content: DHTable


RobotRecord = Annotated[BuiltinRecord | UrdfRecord | DHRecord, Field(discriminator="kind")]
RECORD = TypeAdapter(RobotRecord)
