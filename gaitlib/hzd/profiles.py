"""Speed profiles v_d(t) of (T1) and the closed-form reduced dynamics they produce.

On step k the desired speed is a Bezier polynomial of degree K (default 3) in the normalised step time
s = t / T_k, where T_k is the step's predicted duration; past T_k (if the step runs long) v_d holds its last
value. Continuity at impacts (T3) is the equality of the last coefficient of one step and the first of the
next. For a polynomial v_d, (T1) dz2/dt = -eps (z2 - v_d(t)) has the closed form

    z2(t) = p(t) + (z2+ - p(0)) e^{-eps t},   p(t) = sum_{j>=0} (-1 / (eps T))^j B^{(j)}(s),

(p is the polynomial particular solution, p + p'/eps = v_d), and z1 follows by integrating p exactly
(the antiderivative of a Bezier polynomial is a Bezier polynomial of one degree more). Everything here works
on numpy arrays and on CasADi symbols, so the optimisers (29), (30) and the plan evaluator share it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from math import comb
from typing import Any

import casadi as ca
import numpy as np
from numpy.polynomial import Polynomial

from .._casadi import exp
from ..errors import InvalidInputError, check_finite_positive
from .bezier import bezier, hodograph

__all__ = ["PROFILE_DEGREE", "SpeedProfile", "profile_state", "bezier_antiderivative_coefficients"]

PROFILE_DEGREE = 3  # K: cubic Bezier per step


def _row(c: Any) -> Any:
    """Coefficients as a 1 x (K+1) row (the shape :func:`gaitlib.hzd.bezier.bezier` expects)."""
    if isinstance(c, (ca.SX, ca.MX, ca.DM)):
        return ca.reshape(c, 1, c.numel())
    return np.asarray(c, dtype=float).reshape(1, -1)


def bezier_antiderivative_coefficients(c: Any) -> Any:
    """Coefficients (degree K+1) of A(s) = int_0^s B, for B with coefficients c (row): A_0 = 0,
    A_{k+1} = (b_0 + ... + b_k) / (K + 1)."""
    K = c.shape[1] - 1
    if isinstance(c, (ca.SX, ca.MX, ca.DM)):
        cols: list[Any] = [c[:, 0] * 0]  # of c's type (SX, MX or DM); horzcat is overloaded per type
        for k in range(K + 1):
            cols.append(cols[-1] + c[:, k] / (K + 1))
        return ca.horzcat(*cols)
    return np.concatenate([np.zeros((c.shape[0], 1)), np.cumsum(c, axis=1) / (K + 1)], axis=1)


def profile_state(t: Any, T: Any, coeffs: Any, z1_plus: Any, z2_plus: Any, epsilon: float) -> tuple[Any, Any, Any]:
    """Closed-form (z1, z2, v_d) of (T1) at times 0 <= t <= T for the Bezier profile ``coeffs`` on [0, T].

    Args:
        t: times since the start of the step [s] (numpy array or CasADi row/column).
        T: the profile's duration [s].
        coeffs: K+1 Bezier coefficients of v_d in s = t / T [m/s].
        z1_plus, z2_plus: the state at t = 0.
        epsilon: gain of (T1) [1/s].
    """
    if not isinstance(t, (ca.SX, ca.MX)) and not isinstance(T, (ca.SX, ca.MX)) and not isinstance(
            coeffs, (ca.SX, ca.MX, ca.DM)):
        return _profile_state_numeric(np.asarray(t, dtype=float), float(T), np.asarray(coeffs, dtype=float).ravel(),
                                      z1_plus, z2_plus, float(epsilon))
    c = _row(coeffs)
    s = t / T
    k = -1.0 / (epsilon * T)
    # p(t) = sum_j k^j B^(j)(s); its s-antiderivative P(s) = A(s) + sum_{j>=1} k^j (B^(j-1)(s) - B^(j-1)(0))
    derivs = [c]
    while derivs[-1].shape[1] > 1:
        derivs.append(hodograph(derivs[-1]))
    p = 0
    p0 = 0
    P = bezier(bezier_antiderivative_coefficients(c), s)[0] if not isinstance(s, (ca.SX, ca.MX)) else None
    if P is None:
        P = bezier(bezier_antiderivative_coefficients(c), s)
    for j, d in enumerate(derivs):
        p = p + k**j * _bz(d, s)
        p0 = p0 + k**j * _bz(d, 0.0 * s)
        if j >= 1:
            prev = derivs[j - 1]
            P = P + k**j * (_bz(prev, s) - _bz(prev, 0.0 * s))
    e = exp(-epsilon * t)
    z2 = p + (z2_plus - p0) * e
    z1 = z1_plus + T * P + (z2_plus - p0) * (1 - e) / epsilon
    v_d = _bz(c, s)
    return z1, z2, v_d


@functools.lru_cache(maxsize=1024)
def _power_form(coeffs: tuple[float, ...], T: float, epsilon: float) -> tuple[Polynomial, Polynomial, Polynomial]:
    """(v_d, p, P) as polynomials in s: the same formulas as the symbolic path, in the power basis."""
    K = len(coeffs) - 1
    B = sum((c * comb(K, k) * Polynomial([0.0, 1.0]) ** k * Polynomial([1.0, -1.0]) ** (K - k)
             for k, c in enumerate(coeffs)), Polynomial([0.0]))
    k = -1.0 / (epsilon * T)
    p = Polynomial([0.0])
    D = B
    for j in range(K + 1):
        p = p + k**j * D
        D = D.deriv()
    P = p.integ()  # P(0) = 0
    return B, p, P


def _profile_state_numeric(t: np.ndarray, T: float, coeffs: np.ndarray, z1_plus: Any, z2_plus: Any,
                           epsilon: float) -> tuple[Any, Any, Any]:
    B, p, P = _power_form(tuple(coeffs.tolist()), T, epsilon)
    s = t / T
    e = np.exp(-epsilon * t)
    p0 = p.coef[0]
    z2 = p(s) + (z2_plus - p0) * e
    z1 = z1_plus + T * P(s) + (z2_plus - p0) * (1 - e) / epsilon
    return z1, z2, B(s)


def _bz(c: Any, s: Any) -> Any:
    """Scalar Bezier B(s) for row coefficients c (degree 0 allowed)."""
    out = bezier(c, s)
    return out[0] if not isinstance(out, (ca.SX, ca.MX, ca.DM)) else out


@dataclass(frozen=True, eq=False)
class SpeedProfile:
    """v_d(t) on one step: a Bezier polynomial in s = t / duration, held at its last value after that.

    Attributes:
        coefficients: K+1 Bezier coefficients [m/s].
        duration: T_k, the step's predicted duration [s].
    """

    coefficients: np.ndarray
    duration: float

    def __post_init__(self) -> None:
        c = np.asarray(self.coefficients, dtype=float).ravel().copy()
        if c.size < 1 or not np.all(np.isfinite(c)):
            raise InvalidInputError(f"profile coefficients must be finite, got {self.coefficients!r}")
        c.setflags(write=False)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "duration", check_finite_positive("duration", self.duration))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SpeedProfile):
            return NotImplemented
        return bool(np.array_equal(self.coefficients, other.coefficients)) and self.duration == other.duration

    def __hash__(self) -> int:
        return hash((self.coefficients.tobytes(), self.duration))

    @classmethod
    def constant(cls, v: float, duration: float, degree: int = PROFILE_DEGREE) -> SpeedProfile:
        return cls(np.full(degree + 1, float(v)), duration)

    @classmethod
    def linear(cls, v_start: float, v_end: float, duration: float, degree: int = PROFILE_DEGREE) -> SpeedProfile:
        """A straight line from v_start to v_end (degree-elevated to ``degree``)."""
        return cls(v_start + (v_end - v_start) * np.arange(degree + 1) / degree, duration)

    @property
    def v_start(self) -> float:
        return float(self.coefficients[0])

    @property
    def v_end(self) -> float:
        return float(self.coefficients[-1])

    def __call__(self, t: float) -> float:
        """v_d at time t since the start of the step [m/s]."""
        s = min(max(float(t) / self.duration, 0.0), 1.0)
        return float(_bz(self.coefficients.reshape(1, -1), s))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "bezier_in_normalised_step_time", "coefficients": self.coefficients.tolist(),
                "duration": self.duration}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SpeedProfile:
        return cls(np.asarray(data["coefficients"], dtype=float), data["duration"])
