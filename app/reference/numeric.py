"""The first-order-difference Jacobian of Corke's toolbox (seed 004).

dT/dqⱼ ≈ (T(q + δeⱼ) − T(q)) / δ; its translation column gives the linear
rows, and S(ω) ≈ (dR/dqⱼ)·Rᵀ gives the angular rows (world axes). With
``central=True`` the difference is (T(q + δeⱼ) − T(q − δeⱼ)) / 2δ, accurate to
O(δ²) instead of O(δ).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def vee(S: np.ndarray) -> np.ndarray:
    """ω from a (nearly) skew-symmetric S(ω), using its skew part."""
    A = 0.5 * (S - S.T)
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


def first_order_difference_jacobian(
    fk: Callable[[np.ndarray], np.ndarray],
    q: np.ndarray,
    delta: float = 1e-6,
    central: bool = False,
) -> np.ndarray:
    """⁰J (6 × n) of the pose ``fk(q)`` (4×4, world frame) by finite differences."""
    q = np.asarray(q, dtype=float)
    T0 = fk(q)
    J = np.zeros((6, q.size))
    for j in range(q.size):
        step = np.zeros(q.size)
        step[j] = delta
        if central:
            dT = (fk(q + step) - fk(q - step)) / (2 * delta)
        else:
            dT = (fk(q + step) - T0) / delta
        J[:3, j] = dT[:3, 3]
        J[3:, j] = vee(dT[:3, :3] @ T0[:3, :3].T)
    return J


def central_difference(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """∂f/∂x by central differences: result[..., j] = (f(x + h eⱼ) − f(x − h eⱼ)) / 2h."""
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.size):
        step = np.zeros(x.size)
        step[j] = h
        cols.append((np.asarray(f(x + step)) - np.asarray(f(x - step))) / (2 * h))
    return np.stack(cols, axis=-1)
