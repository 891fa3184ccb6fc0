"""Craig's Cartesian velocity and force transforms (Craig §5.10, seed 001).

For frames {A} and {B} on one rigid body with ᴬT_B = (ᴬR_B, ᴬP_Borg):

    ᴬT_v = [[ᴬR_B, −ᴬR_B·S(ᴮP_Aorg)], [0, ᴬR_B]]     [ᴬv; ᴬω] = ᴬT_v [ᴮv; ᴮω]
    ᴬT_f = [[ᴬR_B, 0], [S(ᴬP_Borg)·ᴬR_B, ᴬR_B]]      [ᴬf; ᴬn] = ᴬT_f [ᴮf; ᴮn]

where ᴮP_Aorg = −ᴮR_A·ᴬP_Borg is A's origin seen from B. "Rotate only" maps
change axes but keep the reference point: diag(R, R).
"""

from __future__ import annotations

import numpy as np

from .rotations import skew


def velocity_transform(T_AB: np.ndarray) -> np.ndarray:
    """ᴬT_v (6×6), twists [v; ω] from {B} to {A}, the reference point moving with the frame."""
    R, p_B_in_A = T_AB[:3, :3], T_AB[:3, 3]
    p_A_in_B = -R.T @ p_B_in_A
    Tv = np.zeros((6, 6))
    Tv[:3, :3] = R
    Tv[:3, 3:] = -R @ skew(p_A_in_B)
    Tv[3:, 3:] = R
    return Tv


def force_transform(T_AB: np.ndarray) -> np.ndarray:
    """ᴬT_f (6×6), wrenches [f; n] from {B} to {A}, moments taken about the new origin."""
    R, p_B_in_A = T_AB[:3, :3], T_AB[:3, 3]
    Tf = np.zeros((6, 6))
    Tf[:3, :3] = R
    Tf[3:, :3] = skew(p_B_in_A) @ R
    Tf[3:, 3:] = R
    return Tf


def rotation_transform(T_AB: np.ndarray) -> np.ndarray:
    """diag(ᴬR_B, ᴬR_B): the same point, other axes (twists and wrenches alike)."""
    R = T_AB[:3, :3]
    M = np.zeros((6, 6))
    M[:3, :3] = R
    M[3:, 3:] = R
    return M
