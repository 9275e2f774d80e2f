"""The reduced dynamics (22)/(T1) on a surface PZ_alpha: dz1 = z2, dz2 = -eps (z2 - v_d).

With a constant v_d, (22) has the closed form of :func:`reduced_state`; :func:`reduced_step`
integrates (T1) with a time-varying v_d(t) and the effort u^T u along the step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from .._casadi import exp
from ..dynamics.model import SymbolicModel
from ..errors import InvalidInputError, check_finite_positive
from .surface import Surface, pz_functions

__all__ = ["dz2", "reduced_state", "step_time", "ReducedStep", "reduced_step"]


def dz2(z2: Any, v_d: Any, epsilon: Any) -> Any:
    """Right-hand side of (22)/(T1) for the hip velocity: dz2/dt = -eps (z2 - v_d).

    The one place this formula is written: the closed loop (O1) of the controller (17), the orbits of (22),
    the plans' steps of (T1) and the optimisers (26), (29), (30) all call it. Works on numpy arrays and
    CasADi symbols (v_d constant or a profile's values at the same times).
    """
    return -epsilon * (z2 - v_d)


def reduced_state(t: Any, z1_plus: Any, z2_plus: Any, v: Any, epsilon: Any) -> tuple[Any, Any]:
    """Closed-form solution of (22) with constant v: (z1(t), z2(t)) from (z1+, z2+) at t = 0.

    z2(t) = v + (z2+ - v) e^{-eps t},  z1(t) = z1+ + v t + (z2+ - v)(1 - e^{-eps t}) / eps.
    Works on numpy arrays and CasADi symbols.
    """
    e = exp(-epsilon * t)
    z2 = v + (z2_plus - v) * e
    z1 = z1_plus + v * t + (z2_plus - v) * (1 - e) / epsilon
    return z1, z2


def step_time(step_length: float, z2_plus: float, v: float, epsilon: float) -> float:
    """Time T at which (22) from z1+ reaches z1- = z1+ + d; z1 is strictly increasing for z2+, v > 0."""

    def gap(T: float) -> float:
        return float(reduced_state(T, 0.0, z2_plus, v, epsilon)[0]) - step_length

    hi = 2.0 * step_length / min(v, z2_plus)
    while gap(hi) < 0.0:
        hi *= 2.0
    return float(brentq(gap, 0.0, hi, xtol=1e-15, rtol=1e-14))


@dataclass(frozen=True)
class ReducedStep:
    """One step of (T1) on a surface with a time-varying v_d(t): duration, exit speed and effort."""

    period: float  # [s] time at which z1 reaches z1-
    z2_minus: float  # [m/s] hip velocity just before impact
    effort: float  # integral of u^T u over the step
    t: np.ndarray  # [s] samples of the step
    z1: np.ndarray  # [m]
    z2: np.ndarray  # [m/s]


def reduced_step(
    model: SymbolicModel,
    surface: Surface,
    z2_plus: float,
    v_d: Callable[[float], float] | float,
    epsilon: float,
    *,
    max_time: float = 10.0,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> ReducedStep:
    """Integrate (T1), dz1 = z2, dz2 = -eps (z2 - v_d(t)), from (z1+, z2+) until z1 = z1- (the guard on PZ).

    The integral of u^T u rides along as a third state, u from (23) and inverse dynamics. With a constant
    v_d this reproduces the closed form of :func:`reduced_state`; it exists for profiles v_d(t) of (29)-(30).

    Raises:
        InvalidInputError: z2_plus or epsilon not finite and positive.
        OrbitNotFoundError-like ``InvalidInputError``: z1- not reached within ``max_time``.
    """
    from scipy.integrate import solve_ivp

    z2p = check_finite_positive("z2_plus", z2_plus)
    eps = check_finite_positive("epsilon", epsilon)
    vd = (lambda t, c=float(v_d): c) if not callable(v_d) else v_d
    torque = pz_functions(model).torque
    a, zp, zm = surface.alpha, surface.z1_plus, surface.z1_minus

    def rhs(t: float, x: np.ndarray) -> list[float]:
        dz2_t = dz2(x[1], vd(t), eps)
        u = np.array(torque(x[0], x[1], dz2_t, a, zp, zm)[0]).ravel()
        return [x[1], dz2_t, float(u @ u)]

    def guard(t: float, x: np.ndarray) -> float:
        return x[0] - zm

    guard.terminal = True  # type: ignore[attr-defined]
    guard.direction = 1.0  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (0.0, max_time), [zp, z2p, 0.0], method="DOP853", events=guard, rtol=rtol, atol=atol)
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        raise InvalidInputError(
            f"the step does not reach z1- = {zm:.4g} m within max_time = {max_time} s (z2+ = {z2p}, epsilon = {eps})"
        )
    x_end = sol.y_events[0][0]
    return ReducedStep(period=float(sol.t_events[0][0]), z2_minus=float(x_end[1]), effort=float(x_end[2]),
                       t=sol.t, z1=sol.y[0], z2=sol.y[1])
