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
import math
from dataclasses import dataclass
from math import comb
from typing import Any

import casadi as ca
import numpy as np

from .._casadi import exp
from ..errors import InvalidInputError, check_finite_positive
from .bezier import bezier, hodograph

__all__ = ["PROFILE_DEGREE", "SpeedProfile", "ProfileClosedForm", "closed_form", "linear_coefficients", "profile_state",
           "bezier_antiderivative_coefficients"]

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


@functools.lru_cache(maxsize=8)
def _bernstein_to_power(K: int) -> tuple[tuple[float, ...], ...]:
    """M with power coefficients (ascending in s) = M @ Bezier coefficients, for degree K:
    M[j][k] = C(K, k) C(K - k, j - k) (-1)^(j - k) for k <= j."""
    return tuple(tuple(comb(K, k) * comb(K - k, j - k) * (-1.0) ** (j - k) if k <= j else 0.0 for k in range(K + 1))
                 for j in range(K + 1))


def _exp(x: Any) -> Any:
    """e^x of a float (math, as root finding calls it) or of a numpy array."""
    return math.exp(x) if isinstance(x, float) else np.exp(x)


def _horner(c: tuple[float, ...], s: Any) -> Any:
    """sum_i c[i] s^i (ascending coefficients) for a float or a numpy array s."""
    out = c[-1] + 0.0 * s
    for ci in c[-2::-1]:
        out = out * s + ci
    return out


@dataclass(frozen=True)
class ProfileClosedForm:
    """The closed form of (T1) under one Bezier v_d on [0, T] (module docstring), in the power basis of
    s = t / T: the numeric counterpart of the symbolic path of :func:`profile_state`, with the polynomials
    built once per profile, so that root finding on the guard z1(t) = z1- evaluates a few floats per call.

    Attributes:
        T: the profile's duration [s]. epsilon: gain of (T1) [1/s].
        v_d, p, P: ascending power coefficients in s of v_d, of the particular solution p (p + p'/eps = v_d)
            and of its antiderivative int_0^s p [m/s].
        v_end: v_d at the end, exactly (the last Bezier coefficient) [m/s].
    """

    T: float
    epsilon: float
    v_d: tuple[float, ...]
    p: tuple[float, ...]
    P: tuple[float, ...]
    v_end: float  # [m/s] v_d at t = T (the last Bezier coefficient), held after T

    def _z(self, t: Any, z1_plus: float, z2_plus: float, exp: Any) -> tuple[Any, Any]:
        """(z1(t), z2(t)) for 0 <= t <= T: the closed form of the module docstring (floats or numpy arrays)."""
        s = t / self.T
        e = exp(-self.epsilon * t)
        c = z2_plus - self.p[0]
        return z1_plus + self.T * _horner(self.P, s) + c * (1 - e) / self.epsilon, _horner(self.p, s) + c * e

    def z1(self, t: Any, z1_plus: float, z2_plus: float) -> Any:
        """z1(t) [m] for 0 <= t <= T (float or numpy array)."""
        return self._z(t, z1_plus, z2_plus, _exp)[0]

    def z2(self, t: Any, z2_plus: float) -> Any:
        """z2(t) [m/s] for 0 <= t <= T (float or numpy array)."""
        return self._z(t, 0.0, z2_plus, _exp)[1]

    def speed(self, t: Any) -> Any:
        """v_d(t) [m/s] for 0 <= t <= T."""
        return _horner(self.v_d, t / self.T)

    def ends(self, t: float, z1_plus: float, z2_plus: float) -> tuple[float, float]:
        """(z1(t), z2(t)) [m], [m/s] at one time t in [0, T], in plain floats (what root finding on the guard
        calls)."""
        return self._z(t, z1_plus, z2_plus, math.exp)

    @functools.cached_property
    def matrix(self) -> np.ndarray:
        """Rows P, p, v_d of power coefficients in s (ascending), padded to the degree of P (K + 2 columns)."""
        n = len(self.P)
        return np.array([self.P, (*self.p, 0.0), (*self.v_d,) + (0.0,) * (n - len(self.v_d))])


@functools.lru_cache(maxsize=1024)
def closed_form(coeffs: tuple[float, ...], T: float, epsilon: float) -> ProfileClosedForm:
    """The :class:`ProfileClosedForm` of the profile with Bezier ``coeffs`` on [0, T] (built once per profile;
    plain floats: a profile has K + 1 = 4 coefficients)."""
    K = len(coeffs) - 1
    B = []
    for j, row in enumerate(_bernstein_to_power(K)):  # row j has nonzero entries k <= j only
        acc = 0.0
        for m, c in zip(row[: j + 1], coeffs, strict=False):
            acc += m * c
        B.append(acc)
    k = -1.0 / (epsilon * T)
    p = [0.0] * (K + 1)
    D, kj = B, 1.0
    for _ in range(K + 1):  # p = sum_j k^j d^j B / ds^j
        for i, d in enumerate(D):
            p[i] += kj * d
        D, kj = [(i + 1) * D[i + 1] for i in range(len(D) - 1)], kj * k
    P = [0.0] + [pi / (i + 1) for i, pi in enumerate(p)]  # P(0) = 0
    return ProfileClosedForm(T=float(T), epsilon=float(epsilon), v_d=tuple(B), p=tuple(p), P=tuple(P),
                             v_end=float(coeffs[-1]))


def linear_coefficients(v_start: float, v_end: float, degree: int = PROFILE_DEGREE) -> tuple[float, ...]:
    """The Bezier coefficients of the straight line from v_start to v_end, degree-elevated to ``degree``."""
    return tuple(v_start + (v_end - v_start) * k / degree for k in range(degree + 1))


def _profile_state_numeric(t: np.ndarray, T: float, coeffs: np.ndarray, z1_plus: Any, z2_plus: Any,
                           epsilon: float) -> tuple[Any, Any, Any]:
    f = closed_form(tuple(coeffs.tolist()), T, epsilon)
    return f.z1(t, z1_plus, z2_plus), f.z2(t, z2_plus), f.speed(t)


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
        return cls(np.array(linear_coefficients(v_start, v_end, degree)), duration)

    def closed_form(self, epsilon: float) -> ProfileClosedForm:
        """The closed form of (T1) under this profile on [0, duration] (:func:`closed_form`)."""
        return closed_form(tuple(self.coefficients.tolist()), self.duration, epsilon)

    @property
    def v_start(self) -> float:
        return float(self.coefficients[0])

    @property
    def v_end(self) -> float:
        return float(self.coefficients[-1])

    def __call__(self, t: float) -> float:
        """v_d at time t since the start of the step [m/s]: sum_k c_k C(K, k) s^k (1 - s)^(K - k), s = t / duration
        held in [0, 1].

        Evaluated on Python floats (about a microsecond: the runtime controller calls it every control period) in the
        operations of :func:`~gaitlib.hzd.bezier.bezier` on numpy, so the numbers are that evaluation's bit for bit
        (tests/hzd/test_profiles.py): there s^k of a 0-d array is squared for k = 2 and a libm pow otherwise,
        (1 - s)^j of a numpy scalar is always a pow, and the products are summed in order.
        """
        s = min(max(float(t) / self.duration, 0.0), 1.0)
        r = 1.0 - s
        coeffs = self._terms
        K = len(coeffs) - 1
        v = 0.0
        for k, (c, b) in enumerate(coeffs):
            v += c * (b * (s * s if k == 2 else math.pow(s, k)) * math.pow(r, K - k))
        return v

    @functools.cached_property
    def _terms(self) -> tuple[tuple[float, float], ...]:
        """(c_k, C(K, k)) as Python floats."""
        K = self.coefficients.size - 1
        return tuple((float(c), float(comb(K, k))) for k, c in enumerate(self.coefficients))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "bezier_in_normalised_step_time", "coefficients": self.coefficients.tolist(),
                "duration": self.duration}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SpeedProfile:
        return cls(np.asarray(data["coefficients"], dtype=float), data["duration"])
