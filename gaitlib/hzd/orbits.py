"""Periodic orbits O(v, alpha) on a surface PZ_alpha, their cost J1 (25) and their stability.

With constant v the reduced dynamics (22) has a closed form, so a step is the time T at which z1 reaches
z1-, and the step-to-step map of z2 is P(z2+) = delta * z2-(z2+), with delta the reset ratio of (24). The
orbit is its fixed point; its multiplier is P'(z2+). J1 integrates the torques of (17), reconstructed on
PZ by (23) and inverse dynamics, with Gauss-Legendre quadrature in time. No ODE is integrated.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from ..constraints import (
    impact_margins,
    path_margins,
    violated,
)
from ..dynamics.model import SymbolicModel, symbolic_model
from ..errors import InvalidInputError, OrbitNotFoundError, check_finite_positive
from ..gait import Gait
from ..parameters import BipedParams
from ..settings import GaitSettings, Tolerances
from .reduced import dz2, reduced_state, step_time
from .surface import ResetMap, Surface, pz_functions, reset_map

__all__ = ["Orbit", "evaluate_orbit", "gait_orbit", "cached_reset", "step_effort"]


@functools.lru_cache(maxsize=4)
def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w  # nodes and weights on [0, 1]


@dataclass(frozen=True)
class Orbit:
    """The periodic orbit O(speed, alpha) on one surface, with J1 (25) and its stability.

    Attributes:
        surface: the surface PZ_alpha.
        speed: v of (22) [m/s].
        epsilon: gain of (17), (22) [1/s].
        z2_plus, z2_minus: hip velocity just after / before impact on the orbit [m/s].
        period: step duration T [s].
        effort: integral of u^T u over one step [N^2 m^2 s].
        J1: cost of transport (25) [-].
        multiplier: d P / d z2+ of the step-to-step map on PZ; |multiplier| < 1 means stable.
        reset: the reset (24) of the surface.
        periodicity_residual: |P(z2+) - z2+| [m/s].
    """

    surface: Surface
    speed: float
    epsilon: float
    z2_plus: float
    z2_minus: float
    period: float
    effort: float
    J1: float
    multiplier: float
    reset: ResetMap
    periodicity_residual: float
    params: BipedParams
    settings: GaitSettings = GaitSettings()

    @property
    def tolerances(self) -> Tolerances:
        """The fine-grid tolerances of :attr:`settings` (the one place they are set)."""
        return self.settings.tolerances

    @property
    def step_length(self) -> float:
        """d of (25) [m]."""
        return self.surface.step_length

    @property
    def model(self) -> SymbolicModel:
        return symbolic_model(self.params)

    def trajectory(self, n: int | None = None) -> dict[str, np.ndarray]:
        """The step sampled at ``n`` equally spaced times (default the fine grid of :attr:`tolerances`):
        t, z1, z2, dz2, tau, q, dq, ddq, u, lam."""
        n = self.tolerances.fine_grid if n is None else n
        t = np.linspace(0.0, self.period, n)
        z1, z2 = reduced_state(t, self.surface.z1_plus, self.z2_plus, self.speed, self.epsilon)
        dz2_t = dz2(z2, self.speed, self.epsilon)
        s = self.surface
        u, lam, q, dq, ddq, tau = pz_functions(self.model).mapped("torque", n)(
            z1, z2, dz2_t, s.alpha, s.z1_plus, s.z1_minus
        )
        return {
            "t": t, "z1": z1, "z2": z2, "dz2": dz2_t, "tau": np.array(tau).ravel(),
            "q": np.array(q).T, "dq": np.array(dq).T, "ddq": np.array(ddq).T,
            "u": np.array(u).T, "lam": np.array(lam).T,
        }

    @functools.cached_property
    def path_margins(self) -> dict[str, float]:
        """Smallest value of each path margin over the fine grid (``tolerances.fine_grid`` times)."""
        t = np.linspace(0.0, self.period, self.tolerances.fine_grid)
        z1, z2 = reduced_state(t, self.surface.z1_plus, self.z2_plus, self.speed, self.epsilon)
        return path_margins(self.model, self.surface, z1, z2, dz2(z2, self.speed, self.epsilon),
                            self.settings.clearance)

    @functools.cached_property
    def impact_margins(self) -> dict[str, float]:
        """Margins of the physical-impact constraints at the end of the step (same surface after it)."""
        return impact_margins(self.model, self.reset, self.z2_minus, self.step_length, self.step_length,
                              self.settings)

    def violations(self) -> dict[str, float]:
        """Constraints of :attr:`settings` violated beyond :attr:`tolerances` with their margins (empty when
        feasible), plus (N1), periodicity and stability."""
        tol = self.tolerances
        out = violated(self.path_margins | self.impact_margins, tol)
        r = self.reset
        if r.invariance_residual > tol.invariance:
            out["impact_invariance"] = -r.invariance_residual
        if self.periodicity_residual > tol.periodicity:
            out["periodicity"] = -self.periodicity_residual
        if self.step_length < self.settings.min_step_length - tol.height * 1e-2:
            out["step_length"] = self.step_length - self.settings.min_step_length
        if not abs(self.multiplier) < 1.0:
            out["stability"] = 1.0 - abs(self.multiplier)
        return out

    @property
    def feasible(self) -> bool:
        """All constraints of docs/design.md section 4 hold on the fine grid, (N1) holds and the orbit is stable."""
        return not self.violations()

    def summary(self) -> dict[str, Any]:
        """Plain-data summary (for tables, JSON and the library)."""
        return {
            "speed": self.speed, "epsilon": self.epsilon, "J1": self.J1, "period": self.period,
            "step_length": self.step_length, "z2_plus": self.z2_plus, "z2_minus": self.z2_minus,
            "effort": self.effort, "multiplier": self.multiplier, "feasible": self.feasible,
        }


@functools.lru_cache(maxsize=512)
def cached_reset(model: SymbolicModel, surface: Surface) -> ResetMap:
    """(24) depends on the surface only: computed once per surface for all the speeds walked on it."""
    return reset_map(model, surface)


def step_effort(model: SymbolicModel, surface: Surface, z2_plus: float, v: float, epsilon: float,
                period: float, n: int) -> float:
    """Integral of u^T u over one step of (22) with constant v (Gauss-Legendre in time, ``n`` nodes)."""
    s, w = gauss_legendre(n)
    t = s * period
    z1, z2 = reduced_state(t, surface.z1_plus, z2_plus, v, epsilon)
    u = np.array(pz_functions(model).mapped("torque", n)(z1, z2, dz2(z2, v, epsilon), surface.alpha,
                                                          surface.z1_plus, surface.z1_minus)[0])
    return float(period * np.dot(w, np.sum(u * u, axis=0)))


def evaluate_orbit(surface: Surface | Gait, speed: float, *, epsilon: float | None = None,
                   params: BipedParams | None = None, settings: GaitSettings | None = None) -> Orbit:
    """The periodic orbit O(speed, alpha) on ``surface`` (a :class:`Surface` or a gait solution).

    Args:
        surface: the surface; a :class:`~gaitlib.gait.Gait` brings its own parameters, settings and epsilon.
        speed: v of (22) [m/s], finite and > 0.
        epsilon: gain of (22) [1/s]; default the surface's own or 8.
        params: robot parameters; default the surface's own or the default robot.
        settings: the constraints the orbit is judged by; default the surface's own or the defaults.

    Raises:
        InvalidInputError: speed or epsilon not finite and positive.
        OrbitNotFoundError: the step-to-step map has no fixed point (e.g. delta >= 1 with no bracket).
    """
    v = check_finite_positive("speed", speed)
    if not isinstance(surface, Surface):  # a Gait: its surface, with its own robot, settings and epsilon
        try:
            params = params or surface.params
            settings = settings or surface.settings
            epsilon = epsilon if epsilon is not None else surface.epsilon
            surface = surface.surface
        except AttributeError:
            raise InvalidInputError(f"surface must be a Surface or a Gait (a GaitSolution or a stored gait), "
                                    f"got {type(surface).__name__}") from None
    if not isinstance(surface, Surface):
        raise InvalidInputError(f"surface must be a Surface or a Gait, got a gait whose surface is "
                                f"{type(surface).__name__}")
    settings = settings or GaitSettings()
    eps = check_finite_positive("epsilon", settings.epsilon if epsilon is None else epsilon)
    p = params or BipedParams()
    model = symbolic_model(p)
    reset = cached_reset(model, surface)
    delta = reset.delta
    d = surface.step_length
    if not delta > 0.0:
        raise OrbitNotFoundError(f"reset ratio delta = {delta:.4g} <= 0: the surface cannot walk forward")

    def z2_minus_of(z2p: float) -> tuple[float, float]:
        T = step_time(d, z2p, v, eps)
        return float(reduced_state(T, 0.0, z2p, v, eps)[1]), T

    def residual(z2p: float) -> float:
        return delta * z2_minus_of(z2p)[0] - z2p

    lo, hi = 1e-6, 4.0 * max(v, 0.1)
    if residual(lo) <= 0.0:
        raise OrbitNotFoundError(f"no periodic orbit at speed {v} m/s on this surface (delta = {delta:.4g})")
    while residual(hi) > 0.0:
        hi *= 2.0
        if hi > 1e3:
            raise OrbitNotFoundError(f"no periodic orbit at speed {v} m/s on this surface (delta = {delta:.4g})")
    z2p = float(brentq(residual, lo, hi, xtol=1e-15, rtol=1e-15))
    z2m, T = z2_minus_of(z2p)
    e = np.exp(-eps * T)
    # P'(z2+) = delta dz2-/dz2+, with dT/dz2+ from the implicit step equation z1(T) = z1-
    multiplier = delta * e * (1.0 + (z2p - v) * (1.0 - e) / z2m)
    effort = step_effort(model, surface, z2p, v, eps, T, settings.tolerances.quadrature)
    return Orbit(
        surface=surface, speed=v, epsilon=eps, z2_plus=z2p, z2_minus=z2m, period=T, effort=effort,
        J1=effort / (p.total_mass * p.g * d), multiplier=float(multiplier), reset=reset,
        periodicity_residual=abs(delta * z2m - z2p), params=p, settings=settings,
    )


def gait_orbit(gait: Gait) -> Orbit:
    """O(gait.speed, alpha(gait)): the orbit the gait carries, evaluated if it came without one."""
    return gait.orbit if gait.orbit is not None else evaluate_orbit(gait, gait.speed)
