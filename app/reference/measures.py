"""Conditioning measures of a Jacobian, straight from the SVD (Yoshikawa 1985; Corke seed 004)."""

from __future__ import annotations

import numpy as np


def yoshikawa_manipulability(J: np.ndarray) -> float:
    """w = √det(J·Jᵀ) for a wide or square J; √det(Jᵀ·J) for a tall one (where det(J·Jᵀ) ≡ 0)."""
    M = J @ J.T if J.shape[0] <= J.shape[1] else J.T @ J
    return float(np.sqrt(max(np.linalg.det(M), 0.0)))


def condition_number(J: np.ndarray) -> float:
    """σmax / σmin (∞ when σmin = 0)."""
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
