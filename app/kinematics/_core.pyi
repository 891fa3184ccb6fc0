"""Types of the compiled batch core (src/core.cpp, src/collide.cpp). Arrays are float64, C-contiguous; outputs are written in place."""

import numpy as np
import numpy.typing as npt

PINOCCHIO_VERSION: str
MAX_THREADS: int

_F = npt.NDArray[np.float64]
_I = npt.NDArray[np.int64]
_B = npt.NDArray[np.bool_]

class IKOptions:
    frame_id: int
    point: _F
    coordinate: list[int]
    circular: list[bool]
    lower: _F
    upper: _F
    angular: list[bool]
    full_turn: list[bool]
    axes: list[bool]
    position_tolerance: float
    orientation_tolerance: float
    max_iterations: int
    joint_limits: bool
    random_seed: int
    damping: float
    lambda_min: float
    progress: float
    max_step: float
    at_limit: float
    stall: int
    nearest: int
    fanout: int
    def __init__(self) -> None: ...

def uniforms(seed: int, targets: _I, attempts: _I, n: int) -> _F: ...

COAL_VERSION: str

class Collider:
    nq: int
    njoints: int
    ngeoms: int
    npairs: int
    pairs: list[tuple[int, int]]
    parent_joints: list[int]
    def __init__(self, model: str, geometry: bytes | memoryview, max_idle: int = 2) -> None: ...
    def check(
        self, Q: _F, active: _B, margin: float, first: bool, in_collision: _B, colliding: _B, threads: int = 1, chunk: int = 0
    ) -> None: ...

class Core:
    nq: int
    nv: int
    nv_extended: int
    njoints: int
    nframes: int
    def __init__(self, archive: str, max_idle: int = 2) -> None: ...
    def frame_poses(self, Q: _F, frame_ids: list[int], out: _F, threads: int = 1) -> None: ...
    def frame_jacobians(self, Q: _F, frame_id: int, reference: str, J: _F, poses: _F | None = None, threads: int = 1) -> None: ...
    def joint_jacobians(self, Q: _F, joint_id: int, J: _F, poses: _F, threads: int = 1) -> None: ...
    def placed_jacobians(self, Q: _F, frame_id: int, other_id: int, J: _F, poses: _F, rotations: _F, threads: int = 1) -> None: ...
    def inverse_dynamics(self, Q: _F, V: _F, A: _F, tau: _F, gravity: _F | None = None, threads: int = 1) -> None: ...
    def gravity_torques(self, Q: _F, g: _F, gravity: _F | None = None, threads: int = 1) -> None: ...
    def mass_matrices(self, Q: _F, M: _F, threads: int = 1) -> None: ...
    def forward_dynamics(self, Q: _F, V: _F, tau: _F, qddot: _F, gravity: _F | None = None, threads: int = 1) -> None: ...
    def dynamics_terms(
        self, Q: _F, V: _F, M: _F, C: _F, g: _F, nle: _F, gravity: _F | None = None, threads: int = 1
    ) -> None: ...
    def ik(
        self,
        options: IKOptions,
        targets: _F,
        starts: _F,
        ranges: _F,
        numbers: _I,
        which: _I,
        restarts: int,
        q: _F,
        p: _F,
        R: _F,
        e: _F,
        score: _F,
        success: _B,
        counts: _I,
        threads: int = 1,
    ) -> None: ...
