"""Bezier polynomials of the desired outputs (15): the Bernstein basis, evaluation, derivatives
and de Casteljau subdivision.

The degree is M = 6 in the Bernstein form summed from k = 0 (the seed's sum from k = 1 drops the
first term), so alpha is a 4 x 7 array of coefficients, one row per output.
"""

from __future__ import annotations

from math import comb
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["BEZIER_DEGREE", "bezier", "bezier_derivative", "bernstein", "hodograph", "subdivision_matrix"]
BEZIER_DEGREE = 6  # M of (15)


def bernstein(tau: Any, degree: int = BEZIER_DEGREE) -> list[Any]:
    """Bernstein basis b_k(tau) = C(M, k) tau^k (1 - tau)^(M - k), k = 0..M; works on numpy and SX."""
    return [comb(degree, k) * tau**k * (1 - tau) ** (degree - k) for k in range(degree + 1)]


def bezier(alpha: Any, tau: Any) -> Any:
    """Desired outputs yd(tau, alpha) of (15).

    Args:
        alpha: coefficients, shape (n_outputs, M + 1) (numpy or CasADi).
        tau: phase, a scalar (numpy, float or SX) or a 1-D numpy array.

    Returns:
        (n_outputs,) for a scalar tau, (n_outputs, len(tau)) for an array.
    """
    if isinstance(alpha, (ca.SX, ca.MX, ca.DM)):
        b = bernstein(tau, alpha.shape[1] - 1)
        return sum(alpha[:, k] * b[k] for k in range(len(b)))
    alpha = np.asarray(alpha, dtype=float)
    tau = np.asarray(tau, dtype=float)
    basis = np.array(bernstein(tau, alpha.shape[1] - 1))  # (M+1,) or (M+1, n)
    return alpha @ basis


def hodograph(alpha: Any) -> Any:
    """Coefficients (degree M - 1) of d yd / d tau for coefficients ``alpha`` of degree M (one row per output):
    M (alpha_{k+1} - alpha_k), k = 0..M-1. Works on numpy arrays and CasADi matrices."""
    degree = alpha.shape[1] - 1
    return degree * (alpha[:, 1:] - alpha[:, :-1])


def bezier_derivative(alpha: Any, tau: Any, order: int = 1) -> Any:
    """d^order yd / d tau^order, by differencing the coefficients (:func:`hodograph`)."""
    if order == 0:
        return bezier(alpha, tau)
    if alpha.shape[1] == 1:
        return 0 * bezier(alpha, tau)
    return bezier_derivative(hodograph(alpha), tau, order - 1)


def subdivision_matrix(pieces: int, degree: int = BEZIER_DEGREE) -> np.ndarray:
    """Control points of a Bezier curve split into ``pieces`` equal sub-curves, as a linear map.

    For coefficients ``a`` (shape (..., M + 1)), ``a @ S`` holds the control points of the sub-curves on
    [j/k, (j+1)/k], j = 0..k-1, side by side with their shared end points stored once: shape
    (..., M k + 1). Each sub-curve stays inside the convex hull of its own control points (de Casteljau),
    so bounds on ``a @ S`` hold for every tau in [0, 1]; their distance to the curve falls like 1/k^2.
    """
    if not (isinstance(pieces, int) and pieces >= 1):
        raise ValueError(f"pieces must be an integer >= 1, got {pieces!r}")
    M = degree
    S = np.zeros((M + 1, M * pieces + 1))
    for j in range(pieces):
        a, b = j / pieces, (j + 1) / pieces
        # control point i of the restriction to [a, b] is the blossom f(a, ..., a, b, ..., b) with i b's:
        # de Casteljau levels run at b for the first i levels and at a for the rest
        for i in range(M + 1):
            P = np.eye(M + 1)  # row r: the basis coefficient vector e_r
            for level in range(M):
                t = b if level < i else a
                P = (1.0 - t) * P[:-1] + t * P[1:]
            S[:, M * j + i] = P[0]
    return S
