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
    singular_values: np.ndarray
    rank: int
    condition_number: float | None
    inverse_condition: float
    manipulability: float
    determinant: float | None
    is_singular: bool
    ellipsoid_radii: np.ndarray
    ellipsoid_axes: np.ndarray  # columns: unit directions, one per radius (m × k)
    manipulability_gradient: np.ndarray | None


def default_tolerance(J: np.ndarray, s: np.ndarray) -> float:
    """NumPy's matrix_rank default: σmax · max(m, n) · eps."""
    return float((s[0] if s.size else 0.0) * max(J.shape) * np.finfo(float).eps)


def conditioning(
    J: np.ndarray, dJ: np.ndarray | None = None, tolerance: float | None = None, singular_threshold: float = 1e-6
) -> Conditioning:
    """Measures of ``J``; ``dJ`` (n, m, n) holds ∂J/∂qⱼ for the manipulability gradient.

    ``is_singular``: rank deficient, or σmin/σmax below ``singular_threshold``.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    tol = default_tolerance(J, s) if tolerance is None else tolerance
    k = s.size
    rank = int(np.sum(s > tol))
    full = k > 0 and s[-1] > tol
    inverse_condition = float(s[-1] / s[0]) if k and s[0] > 0 else 0.0
    wide = J.shape[0] <= J.shape[1]
    w = float(np.prod(s)) if wide else 0.0
    determinant = float(np.linalg.det(J)) if J.shape[0] == J.shape[1] else None
    gradient = None
    if dJ is not None and not wide:
        gradient = np.zeros(J.shape[1])
    elif dJ is not None:
        others = np.array([np.prod(np.delete(s, i)) for i in range(k)])
        # uᵢᵀ ∂J/∂qⱼ vᵢ for every j, i
        dsigma = np.einsum("mi,jmn,in->ji", U, dJ, Vt)
        gradient = dsigma @ others
    return Conditioning(
        singular_values=s,
        rank=rank,
        condition_number=float(s[0] / s[-1]) if full else None,
        inverse_condition=inverse_condition if full else 0.0,
        manipulability=w,
        determinant=determinant,
        is_singular=rank < k or inverse_condition < singular_threshold,
        ellipsoid_radii=s,
        ellipsoid_axes=U,
        manipulability_gradient=gradient,
    )
