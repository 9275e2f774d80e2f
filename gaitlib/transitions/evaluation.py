"""One step of a plan on its surface: (T1) in closed form from an entry speed to the guard, its effort by
Gauss-Legendre quadrature, and its margins on the fine grid. What a step needs of its surface (torques, margins,
the reset) comes from a :class:`StepEvaluator`: the exact model (:class:`ExactSurface`, the reference) or the
tabulated surfaces a library stores (:mod:`gaitlib.transitions.tables`), which compose a plan in milliseconds.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.optimize import brentq

from ..constraints import (
    impact_margins,
    path_margins,
)
from ..dynamics.model import SymbolicModel
from ..errors import InvalidInputError
from ..hzd.orbits import cached_reset, gauss_legendre
from ..hzd.profiles import ProfileClosedForm, SpeedProfile
from ..hzd.reduced import dz2, reduced_state, step_time
from ..hzd.surface import ResetMap, Surface, pz_functions, reset_map
from ..settings import GaitSettings

__all__ = ["EffortSamples", "ExactSurface", "Samples", "StepEvaluator", "StepRun", "effort_samples", "grid_samples",
           "profile_end", "run_margins", "sample_row", "run_step", "step_end", "step_margins"]


@dataclass(frozen=True)
class StepRun:
    """What (T1) does on one step from a given entry speed."""

    duration: float  # [s]
    z2_plus: float  # [m/s] entry
    z2_minus: float  # [m/s] exit (before impact)
    effort: float  # integral of u^T u


class StepEvaluator(Protocol):
    """What running and judging a step needs of the surface it walks on: the torques and the path margins at
    samples of (z1, z2, dz2), and its reset. :class:`ExactSurface` evaluates the CasADi model (the reference);
    a library's :class:`~gaitlib.transitions.tables.SurfaceTable` evaluates stored series of the same functions."""

    @property
    def surface(self) -> Surface: ...

    @property
    def delta(self) -> float:
        """z2+ / z2- of the reset (24)."""
        ...

    @property
    def step_length(self) -> float:
        """Where the swing sole lands [m] (d of (31))."""
        ...

    def torque(self, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray) -> np.ndarray: ...

    def path_margins(self, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray, h_max: float) -> dict[str, float]: ...

    def impact_margins(self, z2_minus: float, d_before: float, d_after: float,
                       settings: GaitSettings) -> dict[str, float]: ...

    def invariance_into(self, next_surface: Surface | None) -> float: ...


@dataclass(frozen=True)
class ExactSurface:
    """The reference :class:`StepEvaluator`: the CasADi model of the surface (23), its torques and margins by
    :mod:`gaitlib.constraints`, its reset by :func:`~gaitlib.hzd.surface.reset_map`."""

    model: SymbolicModel
    surface: Surface

    @property
    def reset(self) -> ResetMap:
        return cached_reset(self.model, self.surface)  # (24): depends on this surface only

    @property
    def delta(self) -> float:
        return self.reset.delta

    @property
    def step_length(self) -> float:
        return self.reset.step_length

    def torque(self, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray) -> np.ndarray:
        s = self.surface
        fn = pz_functions(self.model).mapped("torque", len(z1))
        return np.array(fn(z1, z2, dz2, s.alpha, s.z1_plus, s.z1_minus)[0])

    def path_margins(self, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray, h_max: float) -> dict[str, float]:
        return path_margins(self.model, self.surface, z1, z2, dz2, h_max)

    def impact_margins(self, z2_minus: float, d_before: float, d_after: float,
                       settings: GaitSettings) -> dict[str, float]:
        return impact_margins(self.model, self.reset, z2_minus, d_before, d_after, settings)

    def invariance_into(self, next_surface: Surface | None) -> float:
        if next_surface is None or next_surface == self.surface:
            return self.reset.invariance_residual
        return reset_map(self.model, self.surface, next_surface).invariance_residual


def _states(t: np.ndarray, surfaces: Sequence[Surface], profiles: Sequence[SpeedProfile], z2_plus: Sequence[float],
            eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z1, z2, v_d) of k steps at once at times t (k x n, a row per step, any times: past a profile's duration
    v_d is held and (22) runs in its constant-speed closed form): the closed form of (T1)
    (:class:`~gaitlib.hzd.profiles.ProfileClosedForm`) with every step's polynomials stacked."""
    forms = [p.closed_form(eps) for p in profiles]
    T = np.array([f.T for f in forms])[:, None]
    z1p = np.array([s.z1_plus for s in surfaces])[:, None]
    z2p = np.asarray(z2_plus, dtype=float)[:, None]
    C = np.stack([f.matrix for f in forms])  # k x 3 x (K + 2): P, p, v_d
    late = t > T
    inside = np.minimum(t, T) if late.any() else t
    s = inside / T
    powers = np.empty((len(forms), C.shape[2], t.shape[1]))  # s^0 .. s^(K+1)
    powers[:, 0] = 1.0
    for j in range(1, C.shape[2]):
        np.multiply(powers[:, j - 1], s, out=powers[:, j])
    P, p, vd = np.matmul(C, powers).transpose(1, 0, 2)
    e = np.exp(-eps * inside)
    c = z2p - C[:, 1, :1]  # z2+ - p(0)
    z1 = z1p + T * P + c * (1 - e) / eps
    z2 = p + c * e
    for k in np.flatnonzero(late.any(axis=1)).tolist():
        f, row = forms[k], late[k]
        z1T, z2T = f.z1(f.T, surfaces[k].z1_plus, z2_plus[k]), f.z2(f.T, z2_plus[k])
        z1[k, row], z2[k, row] = reduced_state(t[k, row] - f.T, z1T, z2T, f.v_end, eps)
        vd[k, row] = f.v_end
    return z1, z2, vd


def _guard_time(f: ProfileClosedForm, z1_plus: float, z2_plus: float, z1_minus: float, g_end: float,
                guess: float | None = None) -> float:
    """The time t in (0, T] at which z1(t) = z1- under the closed form ``f`` on [0, T], given z1(0) < z1- and
    g_end = z1(T) - z1- >= 0: Newton's method on z1 (whose derivative is z2 > 0, a simple root) from ``guess``
    (default the secant through both ends of the bracket), kept inside the bracket by bisection, to round-off:
    once a Newton step is below 1e-8 T, the error after it is of the order of its square (about 1e-16 s here),
    so that step is the last (brentq to 1e-14 s is the fallback if it does not settle)."""
    T = f.T
    if g_end == 0.0:
        return T
    lo, hi = 0.0, T
    t = guess if guess is not None and 0.0 < guess < T else T * (z1_minus - z1_plus) / (g_end + z1_minus - z1_plus)
    for _ in range(60):
        z1, z2 = f.ends(t, z1_plus, z2_plus)
        g = z1 - z1_minus
        if g == 0.0:
            return t
        if g > 0.0:
            hi = t
        else:
            lo = t
        nxt = t - g / z2 if z2 > 0.0 else lo - 1.0
        if lo < nxt < hi:
            if abs(nxt - t) <= 1e-8 * T:
                return nxt
        else:
            nxt = 0.5 * (lo + hi)
        t = nxt
    return float(brentq(lambda x: f.z1(x, z1_plus, z2_plus) - z1_minus, 0.0, T, xtol=1e-14, rtol=1e-14))


def step_end(surface: Surface, z2_plus: float, profile: SpeedProfile, epsilon: float) -> tuple[float, float]:
    """When (T1) on ``surface`` from (z1+, z2+) with ``profile`` reaches the guard z1 = z1- (closed form, the root
    to round-off), and the hip velocity z2- there: (t_end [s], z2- [m/s]). Past the profile's duration v_d is
    held at its last value and (22) runs in its constant-speed closed form."""
    return profile_end(surface, z2_plus, profile.closed_form(epsilon))


def profile_end(surface: Surface, z2_plus: float, f: ProfileClosedForm, guess: float | None = None
                ) -> tuple[float, float]:
    """:func:`step_end` under the closed form ``f`` of a profile (its v_d held at its last value past its end);
    ``guess``: a time near the step's end, where the root finding starts (the same root, sooner)."""
    T, epsilon = f.T, f.epsilon
    zp, zm, z2_plus = surface.z1_plus, surface.z1_minus, float(z2_plus)
    z1T, z2T = f.ends(T, zp, z2_plus)
    if z1T >= zm:
        t_end = _guard_time(f, zp, z2_plus, zm, z1T - zm, guess)
        return t_end, f.ends(t_end, zp, z2_plus)[1]
    v_end = f.v_end
    if not z2T > 0.0 or not v_end > 0.0:
        raise InvalidInputError(f"the step stalls: z2 = {z2T:.4g} m/s at the end of its profile")
    late = step_time(zm - z1T, z2T, v_end, epsilon)
    return T + late, float(reduced_state(late, z1T, z2T, v_end, epsilon)[1])


#: Samples of steps at which their surfaces are evaluated: (z1, z2, dz2) at times along them [m], [m/s], [m/s^2],
#: each k x n (a row per step) for a batch of k steps, or 1-D for one step.
Samples = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class EffortSamples:
    """The Gauss-Legendre nodes of k executed steps, ``quadrature`` per smooth piece of each (the profile, then v_d
    held if the step runs past it): a row of ``samples`` per piece, piece r of step ``owner[r]`` being
    ``length[r]`` seconds long, so that the effort of step k is the sum over its pieces of
    length[r] * (weights @ sum(u_r * u_r, axis=0)) (Gauss-Legendre on [0, 1])."""

    samples: Samples
    owner: tuple[int, ...]
    length: tuple[float, ...]
    weights: np.ndarray

    def efforts(self, us: Sequence[np.ndarray], k: int) -> list[float]:
        """The efforts of the k steps from u at every piece's nodes (5 x quadrature each)."""
        out = [0.0] * k
        for r, u in enumerate(us):
            out[self.owner[r]] += self.length[r] * float(self.weights @ np.sum(u * u, axis=0))
        return out


def effort_samples(surfaces: Sequence[Surface], runs: Sequence[StepRun], profiles: Sequence[SpeedProfile],
                   epsilon: float, quadrature: int) -> EffortSamples:
    """The quadrature nodes of k executed steps (:class:`EffortSamples`)."""
    s, w = gauss_legendre(quadrature)
    starts, owner, length = [], [], []
    for k, (run, profile) in enumerate(zip(runs, profiles, strict=True)):
        T, t_end = profile.duration, run.duration
        for a, b in [(0.0, min(t_end, T))] + ([(T, t_end)] if t_end > T else []):
            starts.append(a)
            owner.append(k)
            length.append(b - a)
    t = np.array(starts)[:, None] + np.array(length)[:, None] * s
    z1, z2, vd = _states(t, [surfaces[k] for k in owner], [profiles[k] for k in owner],
                         [runs[k].z2_plus for k in owner], epsilon)
    return EffortSamples(samples=(z1, z2, dz2(z2, vd, epsilon)), owner=tuple(owner), length=tuple(length), weights=w)


def grid_samples(surfaces: Sequence[Surface], runs: Sequence[StepRun], profiles: Sequence[SpeedProfile],
                 epsilon: float, fine_grid: int) -> Samples:
    """The fine grid of k executed steps (a row each): ``fine_grid`` equally spaced times from each step's start to
    its impact."""
    t = np.array([r.duration for r in runs])[:, None] * _unit_grid(fine_grid)
    z1, z2, vd = _states(t, surfaces, profiles, [r.z2_plus for r in runs], epsilon)
    return z1, z2, dz2(z2, vd, epsilon)


@functools.lru_cache(maxsize=4)
def _unit_grid(n: int) -> np.ndarray:
    """n equally spaced points from 0 to 1 (read-only)."""
    grid = np.linspace(0.0, 1.0, n)
    grid.setflags(write=False)
    return grid


def sample_row(samples: Samples, k: int) -> Samples:
    """Step k's samples out of a batch."""
    return samples[0][k], samples[1][k], samples[2][k]


def run_margins(on: StepEvaluator, path: dict[str, float], run: StepRun, settings: GaitSettings,
                  next_surface: Surface | None) -> dict[str, float]:
    """A step's path margins on the fine grid, with its impact margins and (N1)/(TR1) residual ("invariance")."""
    surface = on.surface
    d_after = (next_surface or surface).step_length
    out = path | on.impact_margins(run.z2_minus, surface.step_length, d_after, settings)
    out["invariance"] = -on.invariance_into(next_surface)
    return out


def run_step(on: StepEvaluator, z2_plus: float, profile: SpeedProfile, epsilon: float, *,
             quadrature: int) -> StepRun:
    """Run (T1) on the surface of ``on`` from (z1+, z2+) with ``profile`` until the guard z1 = z1- (closed form,
    :func:`step_end`); the effort by Gauss-Legendre with ``quadrature`` nodes per smooth piece
    (``Tolerances.quadrature``), the torques from ``on``."""
    t_end, z2m = step_end(on.surface, z2_plus, profile, epsilon)
    run = StepRun(duration=t_end, z2_plus=z2_plus, z2_minus=z2m, effort=math.nan)
    nodes = effort_samples([on.surface], [run], [profile], epsilon, quadrature)
    us = [on.torque(*sample_row(nodes.samples, r)) for r in range(len(nodes.owner))]
    return dataclasses.replace(run, effort=nodes.efforts(us, 1)[0])


def step_margins(on: StepEvaluator, run: StepRun, profile: SpeedProfile, epsilon: float,
                 settings: GaitSettings, next_surface: Surface | None) -> dict[str, float]:
    """Smallest margin of every path and impact constraint of one executed step, on the fine grid, and its
    (N1)/(TR1) residual as the margin "invariance" (judge them with :func:`gaitlib.constraints.violated`)."""
    grid = sample_row(grid_samples([on.surface], [run], [profile], epsilon, settings.tolerances.fine_grid), 0)
    return run_margins(on, on.path_margins(*grid, settings.clearance), run, settings, next_surface)
