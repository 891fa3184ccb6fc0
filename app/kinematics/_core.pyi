"""Types of the compiled batch core (src/core.cpp). Arrays are float64, C-contiguous; outputs are written in place."""

import numpy as np
import numpy.typing as npt

PINOCCHIO_VERSION: str
MAX_THREADS: int

_F = npt.NDArray[np.float64]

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
