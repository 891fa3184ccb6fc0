"""Robot sources, parsed once: the DH table, the URDF source and the stored record.

The same models validate an HTTP body (``POST /robots``), a built-in file in
``robots/`` and a record read back from the store, so a table means the same
thing wherever it comes from. pydantic, not FastAPI: the HTTP layer imports
these, never the reverse.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]  # strict: true and false are not numbers
Vector3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Row3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Row4 = Annotated[list[Finite], Field(min_length=4, max_length=4)]
MAX_DH_LINKS = 64  # the schema's bound; KINSERVE_MAX_DOF may be lower


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PoseIn(Strict):
    """A pose: `matrix` alone, or `translation` (default zero) with at most one of `rotation`, `quaternion`, `rpy`."""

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

    @model_validator(mode="after")
    def _ordered_limits(self) -> DHLink:
        if self.qlim is not None and not self.qlim[0] < self.qlim[1]:
            raise ValueError(f"qlim must have lower < upper; got {self.qlim}")
        return self


class DHTable(Strict):
    name: str = Field(min_length=1, max_length=200, pattern=r"\S")
    convention: Literal["standard", "modified"] = Field(
        "standard", description="standard: Rz(θ)Tz(d)Tx(a)Rx(α); modified (Craig): Rx(αᵢ₋₁)Tx(aᵢ₋₁)Rz(θᵢ)Tz(dᵢ)"
    )
    links: list[DHLink] = Field(min_length=1, max_length=MAX_DH_LINKS)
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


class DHRecord(Strict):
    id: str
    kind: Literal["dh"]
    content: DHTable


RobotRecord = Annotated[BuiltinRecord | UrdfRecord | DHRecord, Field(discriminator="kind")]
RECORD = TypeAdapter(RobotRecord)
