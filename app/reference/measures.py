"""Conditioning measures of a Jacobian, straight from the SVD (Yoshikawa 1985; Corke seed 004)."""

from __future__ import annotations

import numpy as np


def yoshikawa_manipulability(J: np.ndarray) -> float:
    """w = √det(J·Jᵀ) (0 for a tall J, where J·Jᵀ is singular)."""
    if J.shape[0] > J.shape[1]:
        return 0.0
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def condition_number(J: np.ndarray) -> float:
    """σmax / σmin (∞ when σmin = 0)."""
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
