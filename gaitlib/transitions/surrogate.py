"""Fast evaluation of torques and contact wrench on a fixed surface, for problem (29) and the library's tables.

On PZ_alpha the state is (q, dq, ddq) = (phi(z1), psi(z1) z2, psi'(z1) z2^2 + psi(z1) dz2) (23), and the
inverse dynamics and the contact wrench are affine in ddq and quadratic in dq, so

    u = A_u(tau) dz2 + B_u(tau) z2^2 + G_u(tau),   lambda = A_l(tau) dz2 + B_l(tau) z2^2 + G_l(tau)

exactly, with coefficient functions of the phase alone. For a fixed surface they are smooth in tau and are
interpolated here by Chebyshev series. The optimiser of (29) uses degree :data:`SURROGATE_DEGREE` = 24 at its
nodes (measured on the shipped gaits: B_u within 1.3e-4 N m s^2/m^2 on PZ_alpha(0.30), 2.4e-3 on PZ_alpha(0.15),
i.e. torques within about 1e-5 N m, against torques of ~100 N m); every plan is then re-evaluated with the exact
model (:mod:`gaitlib.transitions.plans`), so the surrogate shapes the optimum but never judges it. The library's
tables (:mod:`gaitlib.transitions.tables`) use degree 48, within 3e-13 of the model, and do judge.
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import numpy as np
from numpy.polynomial import chebyshev as cheb

from ..dynamics.model import SymbolicModel
from ..hzd.surface import Surface, pz_functions

__all__ = ["SURROGATE_DEGREE", "N_SERIES", "n_series", "series_layout", "surface_series", "series_eval",
           "chebyshev_basis",
           "torque_and_wrench"]

SURROGATE_DEGREE = 24


def n_series(nq: int, damped: bool = False) -> int:
    """Rows of a surface's series for a robot with nq joints: (A, B, G) for u (nq) and lambda (3), and E (the
    damping's term linear in z2) for a robot with joint damping."""
    return (4 if damped else 3) * (nq + 3)


def series_layout(rows: int) -> tuple[int, int]:
    """(nq + 3, blocks) of a series with ``rows`` rows: 3 blocks (A, B, G) or 4 (A, B, G, E) of nq + 3 rows."""
    for blocks in (3, 4):
        r, rest = divmod(rows, blocks)
        if not rest and r - 3 in (5, 6):
            return r, blocks
    raise ValueError(f"a surface series has 24, 27, 32 or 36 rows, got {rows}")


N_SERIES = n_series(5)  # the default robot's


@functools.lru_cache(maxsize=256)
def surface_series(model: SymbolicModel, surface: Surface, degree: int = SURROGATE_DEGREE) -> np.ndarray:
    """Chebyshev coefficients (:func:`n_series` x degree+1) in x = 2 tau - 1 of the rows
    [A_u (nq), A_l (3), B_u (nq), B_l (3), G_u (nq), G_l (3)] with u = A dz2 + B z2^2 + G on PZ (the torques
    are affine in dz2 and z2^2), then [E_u, E_l] for a robot with joint damping, whose torques have the term
    E z2 too (D dq = D psi z2)."""
    x = np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1))
    z1 = surface.z1_plus + 0.5 * (x + 1.0) * surface.step_length
    n = degree + 1
    fn = pz_functions(model).mapped("torque", n)
    zero, one = np.zeros(n), np.ones(n)

    def rows(z2: np.ndarray, dz2: np.ndarray) -> np.ndarray:
        out = fn(z1, z2, dz2, surface.alpha, surface.z1_plus, surface.z1_minus)
        return np.vstack([np.array(out[0]), np.array(out[1])])

    G = rows(zero, zero)
    if any(model.params.joint_values("damping")):
        plus, minus = rows(one, zero), rows(-one, zero)
        values = np.vstack([rows(zero, one) - G, 0.5 * (plus + minus) - G, G, 0.5 * (plus - minus)])
    else:
        values = np.vstack([rows(zero, one) - G, rows(one, zero) - G, G])
    return np.array([cheb.chebfit(x, values[i], degree) for i in range(values.shape[0])])


def chebyshev_basis(tau: Any, degree: int) -> Any:
    """T_0..T_degree at x = 2 tau - 1 for phases ``tau`` (1 x n SX, or a 1-D numpy array): (degree + 1) x n."""
    x: Any = 2 * tau - 1
    if isinstance(x, (ca.SX, ca.MX)):
        T: list[Any] = [x * 0 + 1, x]
        for _ in range(2, degree + 1):
            T.append(2 * x * T[-1] - T[-2])
        return ca.vertcat(*T)
    x = np.asarray(x, dtype=float).ravel()
    basis = np.empty((degree + 1, x.size))
    basis[0] = 1.0
    if degree >= 1:
        basis[1] = x
    x2 = 2.0 * x
    for k in range(2, degree + 1):
        np.multiply(x2, basis[k - 1], out=basis[k])
        basis[k] -= basis[k - 2]
    return basis


def series_eval(coefficients: Any, tau: Any) -> Any:
    """Evaluate the series at phases ``tau`` (1 x n, SX or numpy): N_SERIES x n."""
    return coefficients @ chebyshev_basis(tau, coefficients.shape[1] - 1)


def torque_and_wrench(series: Any, tau: Any, z2: Any, dz2: Any) -> tuple[Any, Any]:
    """(u (nq x n), lambda (3 x n)) at phases tau with hip velocity z2 and acceleration dz2 (1 x n rows)."""
    S = series_eval(series, tau)
    r, blocks = series_layout(series.shape[0])  # r = nq + 3
    A, B, G = S[0:r, :], S[r:2 * r, :], S[2 * r:3 * r, :]
    if isinstance(S, (ca.SX, ca.MX)):
        full = A * ca.repmat(dz2, r, 1) + B * ca.repmat(z2**2, r, 1) + G
        if blocks == 4:
            full = full + S[3 * r:4 * r, :] * ca.repmat(z2, r, 1)
    else:
        full = A * dz2 + B * z2**2 + G
        if blocks == 4:
            full = full + S[3 * r:4 * r, :] * z2
    return full[0:r - 3, :], full[r - 3:r, :]
