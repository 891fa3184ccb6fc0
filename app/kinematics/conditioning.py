"""How well conditioned a Jacobian is: SVD-based measures (Yoshikawa 1985; Corke seed 004).

For the selected rows J (m × n), with singular values σ₁ ≥ … ≥ σₖ, k = min(m, n):
rank counts σᵢ > tolerance; condition number σ₁/σₖ (None when σₖ ≤ tolerance);
Yoshikawa manipulability w = √det(J·Jᵀ) = Πσᵢ when m ≤ n, and 0 when m > n
(fewer joints than rows: J·Jᵀ is singular, as the contract's definition says); the velocity ellipsoid {J·q̇ : ‖q̇‖ ≤ 1} has
semi-axes σᵢ along the left singular vectors uᵢ (the force ellipsoid has the
same axes with lengths 1/σᵢ). ∂w/∂qⱼ = Σᵢ (Πₗ≠ᵢ σₗ)·uᵢᵀ(∂J/∂qⱼ)vᵢ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Conditioning:
    """Measures of a stack of B Jacobians, batch axis first; k = min(m, n)."""

    singular_values: np.ndarray  # (B, k), descending
    rank: np.ndarray  # (B,) int
    condition_number: np.ndarray  # (B,), NaN where σmin ≤ tolerance (the contract's null)
    inverse_condition: np.ndarray  # (B,), 0 where σmin ≤ tolerance
    manipulability: np.ndarray  # (B,)
    determinant: np.ndarray | None  # (B,) when J is square, else None
    is_singular: np.ndarray  # (B,) bool
    ellipsoid_axes: np.ndarray  # (B, m, k): columns are unit directions, one per radius σᵢ
    manipulability_gradient: np.ndarray | None  # (B, n)


def conditioning(
    J: np.ndarray, dJ: np.ndarray | None = None, tolerance: float | None = None, singular_threshold: float = 1e-6
) -> Conditioning:
    """Measures of every J in ``J`` (B, m, n); ``dJ`` (B, n, m, n) holds ∂J/∂qⱼ for the manipulability gradient.

    The tolerance defaults to NumPy's matrix_rank one, σmax · max(m, n) · eps.
    ``is_singular``: rank deficient, or σmin/σmax below ``singular_threshold``.
    """
    B, m, n = J.shape
    U, s, Vt = np.linalg.svd(J, full_matrices=False)  # (B, m, k), (B, k), (B, k, n)
    k = s.shape[1]
    s_max = s[:, 0] if k else np.zeros(B)
    s_min = s[:, -1] if k else np.zeros(B)
    tol = s_max * max(m, n) * np.finfo(float).eps if tolerance is None else np.full(B, tolerance)
    rank = np.sum(s > tol[:, None], axis=1)
    full = s_min > tol if k else np.zeros(B, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(s_max > 0, s_min / s_max, 0.0)
        condition_number = np.where(full, s_max / s_min, np.nan)
    wide = m <= n
    gradient = None
    if dJ is not None and not wide:
        gradient = np.zeros((B, n))
    elif dJ is not None:
        leave_one_out = np.repeat(s[:, None, :], k, axis=1)
        leave_one_out[:, np.arange(k), np.arange(k)] = 1.0
        others = leave_one_out.prod(axis=2)  # (B, k): Πₗ≠ᵢ σₗ
        # uᵢᵀ ∂J/∂qⱼ vᵢ for every j, i: (B, n, k)
        dsigma = np.sum((np.swapaxes(U, 1, 2)[:, None] @ dJ) * Vt[:, None], axis=-1)
        gradient = np.einsum("bji,bi->bj", dsigma, others)
    return Conditioning(
        singular_values=s,
        rank=rank,
        condition_number=condition_number,
        inverse_condition=np.where(full, ratio, 0.0),
        manipulability=s.prod(axis=1) if wide else np.zeros(B),
        determinant=np.linalg.det(J) if m == n else None,
        is_singular=(rank < k) | (ratio < singular_threshold),
        ellipsoid_axes=U,
        manipulability_gradient=gradient,
    )
