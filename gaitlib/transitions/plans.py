"""Transition plans as data, and their evaluation on the reduced model as they actually run (J2, (31)).

A plan is an ordered list of steps. Each step names its surface (alpha or beta with z1+, z1-), its speed
profile v_d (a :class:`~gaitlib.hzd.profiles.SpeedProfile`), epsilon, and the predictions: entry and exit hip
velocity, duration, step length and the integral of u^T u. The first step is one step of the initial
orbit, the last one step of the final orbit, and the N in between are the transition.

:func:`run_plan` re-runs a list of (surface, profile) steps from the initial orbit's post-impact speed:
each step enters with the speed the previous one left it with (the reset (24) between surfaces), runs
(T1) in closed form until z1 reaches z1-, and its effort is integrated with Gauss-Legendre quadrature. What
each step needs of its surface (torques, margins on the fine grid, the reset) comes from a
:class:`StepEvaluator`: the exact model (:class:`ExactSurface`, the reference) or the tabulated surfaces a
library stores (:mod:`gaitlib.transitions.tables`), which compose a plan in milliseconds.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from scipy.optimize import brentq

from ..constraints import (
    impact_margins,
    path_margins,
    violated,
)
from ..dynamics.model import SymbolicModel, symbolic_model
from ..errors import InvalidInputError
from ..hzd.orbits import cached_reset, gauss_legendre
from ..hzd.profiles import ProfileClosedForm, SpeedProfile
from ..hzd.reduced import dz2, reduced_state, step_time
from ..hzd.surface import ResetMap, Surface, pz_functions, reset_map
from ..parameters import BipedParams
from ..settings import GaitSettings
from .tables import SurfaceTable, evaluate_tabulated

__all__ = ["PlanStep", "TransitionPlan", "StepRun", "StepEvaluator", "ExactSurface", "evaluator_of", "OrbitEntry",
           "Samples", "EffortSamples", "step_end", "profile_end", "effort_samples", "grid_samples", "run_step",
           "step_margins", "evaluate_steps", "Entries", "run_plan", "run_plans", "plan_violations", "orbit_step",
           "PlanToRun", "finish_plan", "finish_plans", "improvement"]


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


def _row(samples: Samples, k: int) -> Samples:
    """Step k's samples out of a batch."""
    return samples[0][k], samples[1][k], samples[2][k]


def _step_margins(on: StepEvaluator, path: dict[str, float], run: StepRun, settings: GaitSettings,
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
    us = [on.torque(*_row(nodes.samples, r)) for r in range(len(nodes.owner))]
    return dataclasses.replace(run, effort=nodes.efforts(us, 1)[0])


def step_margins(on: StepEvaluator, run: StepRun, profile: SpeedProfile, epsilon: float,
                 settings: GaitSettings, next_surface: Surface | None) -> dict[str, float]:
    """Smallest margin of every path and impact constraint of one executed step, on the fine grid, and its
    (N1)/(TR1) residual as the margin "invariance" (judge them with :func:`gaitlib.constraints.violated`)."""
    grid = _row(grid_samples([on.surface], [run], [profile], epsilon, settings.tolerances.fine_grid), 0)
    return _step_margins(on, on.path_margins(*grid, settings.clearance), run, settings, next_surface)


def evaluate_steps(evaluators: Sequence[StepEvaluator], efforts: EffortSamples | None, grids: Samples | None,
                   h_max: float) -> tuple[list[float], list[dict[str, float]] | None]:
    """Every step's effort from the torques at its quadrature nodes (if ``efforts``: :func:`effort_samples`) and
    its path margins on its fine grid (if ``grids``: :func:`grid_samples`). Steps that are all tabulated are
    evaluated in one batch (:func:`gaitlib.transitions.tables.evaluate_tabulated`), others one by one."""
    tables = [on for on in evaluators if isinstance(on, SurfaceTable)]
    if len(tables) == len(evaluators):
        rows = [tables[k] for k in efforts.owner] if efforts is not None else []
        us, paths = evaluate_tabulated(rows, tables, efforts.samples if efforts is not None else None, grids, h_max)
    else:
        us = [] if efforts is None else [evaluators[k].torque(*_row(efforts.samples, r))
                                         for r, k in enumerate(efforts.owner)]
        paths = None if grids is None else [on.path_margins(*_row(grids, k), h_max) for k, on in enumerate(evaluators)]
    return (efforts.efforts(us, len(evaluators)) if efforts is not None else []), paths


@dataclass(frozen=True)
class PlanStep:
    """One step of a plan: the controller's parameters and what the reduced model predicts for it.

    Attributes:
        role: "initial_orbit", "transition" or "final_orbit".
        surface: the surface (alpha or beta) with z1+, z1-.
        profile: v_d(t) on the step.
        epsilon: gain of (17) [1/s].
        z2_plus, z2_minus: predicted entry / exit hip velocity [m/s].
        duration: predicted step duration [s].
        effort: predicted integral of u^T u.
    """

    role: str
    surface: Surface
    profile: SpeedProfile
    epsilon: float
    z2_plus: float
    z2_minus: float
    duration: float
    effort: float
    step_length: float  # [m] where the swing sole lands (d of (31)), from the impact geometry

    def to_dict(self) -> dict[str, Any]:
        return {"role": self.role, "surface": self.surface.to_dict(), "profile": self.profile.to_dict(),
                "epsilon": self.epsilon, "z2_plus": self.z2_plus, "z2_minus": self.z2_minus,
                "duration": self.duration, "step_length": self.step_length, "effort": self.effort}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlanStep:
        return cls(role=d["role"], surface=Surface.from_dict(d["surface"]),
                   profile=SpeedProfile.from_dict(d["profile"]), epsilon=float(d["epsilon"]),
                   z2_plus=float(d["z2_plus"]), z2_minus=float(d["z2_minus"]), duration=float(d["duration"]),
                   effort=float(d["effort"]), step_length=float(d["step_length"]))


@dataclass(frozen=True)
class TransitionPlan:
    """A transition from v1 to v2 in N steps, with one step of each orbit around it, and its J2 (31).

    Attributes:
        v1, v2: initial and final speeds [m/s].
        method: "ramp", "same_surface", "connecting" or "optimal".
        steps: the N + 2 steps, as they run.
        J2: (31) over all the steps [-].
        final_orbit_residual: |z2+ after the last transition impact - z2+ of the final orbit| [m/s].
        intermediate_speeds: the orbits the transition passes through (connecting chains).
        status: solver status of every solve that produced the plan.
        violations: constraints violated on the fine grid (empty for a good plan).
        warnings: anything the user should know (e.g. a chain other than the default).
        from_state: a re-plan's origin (None for a plan from the initial orbit): its steps are the plan's steps
            from ``from_state["step"]`` on, run from the measured ``z2_plus``.
    """

    v1: float
    v2: float
    method: str
    steps: tuple[PlanStep, ...]
    J2: float
    final_orbit_residual: float
    intermediate_speeds: tuple[float, ...] = ()
    status: dict[str, str] = field(default_factory=dict)
    violations: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    v_f: float | None = None
    chain: str = ""  # connecting plans: "equal" (equally spaced intermediates) or "best" (least J2 on a grid);
    # optimal plans: the start the kept solve came from
    params: BipedParams = field(default_factory=BipedParams)
    envelope: tuple[float, float] | None = None  # optimal plans: the speed envelope [lo, hi] [m/s] it kept to
    from_state: dict[str, float] | None = None

    @property
    def n_transition_steps(self) -> int:
        return sum(1 for s in self.steps if s.role == "transition")

    @property
    def distance(self) -> float:
        """d_total of (31) [m]."""
        return float(sum(s.step_length for s in self.steps))

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.steps))

    @property
    def ok(self) -> bool:
        """No constraint violated, and every part a solver success or "ok" (a part nothing was solved for:
        the ramp, a chain's orbit step)."""
        return not self.violations and all(v in ("Solve_Succeeded", "ok") for v in self.status.values())

    def to_dict(self) -> dict[str, Any]:
        return {"v1": self.v1, "v2": self.v2, "method": self.method, "J2": self.J2,
                "final_orbit_residual": self.final_orbit_residual,
                "intermediate_speeds": list(self.intermediate_speeds), "status": dict(self.status),
                "violations": dict(self.violations), "warnings": list(self.warnings), "v_f": self.v_f,
                "chain": self.chain, "envelope": list(self.envelope) if self.envelope else None,
                "params": self.params.to_dict(), "steps": [s.to_dict() for s in self.steps],
                "from_state": dict(self.from_state) if self.from_state is not None else None,
                "distance": self.distance, "duration": self.duration}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TransitionPlan:
        return cls(v1=float(d["v1"]), v2=float(d["v2"]), method=d["method"],
                   steps=tuple(PlanStep.from_dict(s) for s in d["steps"]), J2=float(d["J2"]),
                   final_orbit_residual=float(d["final_orbit_residual"]),
                   intermediate_speeds=tuple(float(v) for v in d.get("intermediate_speeds", ())),
                   status=dict(d.get("status", {})), violations=dict(d.get("violations", {})),
                   warnings=tuple(d.get("warnings", ())), v_f=d.get("v_f"), chain=d.get("chain", ""),
                   envelope=(float(d["envelope"][0]), float(d["envelope"][1])) if d.get("envelope") else None,
                   params=BipedParams.from_dict(d["params"]) if "params" in d else BipedParams(),
                   from_state=dict(d["from_state"]) if d.get("from_state") else None)

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    def plot(self, path: Any = None, **kwargs: Any) -> Any:
        """Draw v_d, hip speed, torques, ZMP, friction ratio and clearance over the steps
        (:func:`gaitlib.plotting.plot_plan`; needs matplotlib); returns the Figure."""
        from ..plotting import plot_plan

        return plot_plan(self, path, **kwargs)

    @classmethod
    def from_json(cls, text: str) -> TransitionPlan:
        return cls.from_dict(json.loads(text))


#: The steps of a plan to run: (role, surface, profile) each.
Entries = list[tuple[str, Surface, SpeedProfile]]


def run_plan(steps: Entries, z2_plus: float, *, epsilon: float, params: BipedParams | None = None,
             settings: GaitSettings | None = None, check: bool = True,
             evaluators: Sequence[StepEvaluator] | None = None) -> tuple[list[PlanStep], dict[str, float]]:
    """Run (role, surface, profile) steps from ``z2_plus`` (T1)+(24) as they chain; return the steps with
    their predictions and the constraints violated on the fine grid (if ``check``).

    ``evaluators`` (one per step, on that step's surface) say how each step's torques, margins and reset are
    evaluated: by default the exact model (:class:`ExactSurface`); a library passes its tabulated surfaces.
    """
    return run_plans([(steps, z2_plus, evaluators)], epsilon=epsilon, params=params, settings=settings,
                     check=check)[0]


def run_plans(plans: Sequence[tuple[Entries, float, Sequence[StepEvaluator] | None]], *, epsilon: float,
              params: BipedParams | None = None, settings: GaitSettings | None = None, check: bool = True
              ) -> list[tuple[list[PlanStep], dict[str, float]]]:
    """:func:`run_plan` of several plans, (steps, z2_plus, evaluators) each: every plan's steps run as they chain,
    then the surfaces of all their steps evaluated at once (one batch: what ranking candidate plans costs)."""
    p = params or BipedParams()
    settings = settings or GaitSettings()
    flat_steps: list[tuple[str, Surface, SpeedProfile]] = []
    flat_on: list[StepEvaluator] = []
    runs: list[StepRun] = []
    for steps, z2_plus, evaluators in plans:
        if evaluators is None:
            model = symbolic_model(p)
            evaluators = [ExactSurface(model, surface) for _, surface, _ in steps]
        elif len(evaluators) != len(steps):
            raise InvalidInputError(f"one evaluator per step: got {len(evaluators)} for {len(steps)} steps")
        z2p = z2_plus  # the steps as they chain (closed form, one after the other)
        for (_, surface, profile), on in zip(steps, evaluators, strict=True):
            t_end, z2m = step_end(surface, z2p, profile, epsilon)
            runs.append(StepRun(duration=t_end, z2_plus=z2p, z2_minus=z2m, effort=math.nan))
            z2p = on.delta * z2m
        flat_steps += steps
        flat_on += evaluators
    surfaces, profiles = [s for _, s, _ in flat_steps], [p for _, _, p in flat_steps]
    nodes = effort_samples(surfaces, runs, profiles, epsilon, settings.tolerances.quadrature)
    grids = grid_samples(surfaces, runs, profiles, epsilon, settings.tolerances.fine_grid) if check else None
    efforts, paths = evaluate_steps(flat_on, nodes, grids, settings.clearance)
    out = []
    start = 0
    for steps, _, _ in plans:
        k = slice(start, start + len(steps))
        start = k.stop
        planned = [PlanStep(role=role, surface=surface, profile=profile, epsilon=epsilon, z2_plus=run.z2_plus,
                            z2_minus=run.z2_minus, duration=run.duration, effort=effort, step_length=on.step_length)
                   for (role, surface, profile), on, run, effort in zip(steps, flat_on[k], runs[k], efforts[k],
                                                                         strict=True)]
        bad = _violations(surfaces[k], flat_on[k], runs[k], paths[k], settings) if paths is not None else {}
        out.append((planned, bad))
    return out


def _violations(surfaces: Sequence[Surface], evaluators: Sequence[StepEvaluator], runs: Sequence[StepRun],
                paths: Sequence[dict[str, float]], settings: GaitSettings) -> dict[str, float]:
    """The constraints violated by the steps, "step{k}.{name}": margin, from their path margins on the fine grid
    and their impacts (each into the next step's surface, the last into its own)."""
    bad: dict[str, float] = {}
    for k, (on, run, path) in enumerate(zip(evaluators, runs, paths, strict=True)):
        nxt = surfaces[k + 1] if k + 1 < len(surfaces) else None
        for name, value in violated(_step_margins(on, path, run, settings, nxt), settings.tolerances).items():
            bad[f"step{k}.{name}"] = value
    return bad


def plan_violations(steps: Sequence[PlanStep], *, settings: GaitSettings, evaluators: Sequence[StepEvaluator]
                    ) -> dict[str, float]:
    """What :func:`run_plan` with ``check`` reports of steps it ran without: the constraints the steps violate on
    the fine grid, from their own predictions (entry speed, duration, exit speed; nothing is run again)."""
    runs = [StepRun(duration=s.duration, z2_plus=s.z2_plus, z2_minus=s.z2_minus, effort=s.effort) for s in steps]
    if len({s.epsilon for s in steps}) != 1:
        raise InvalidInputError("plan_violations needs steps with one epsilon, as run_plan makes them")
    grids = grid_samples([s.surface for s in steps], runs, [s.profile for s in steps], steps[0].epsilon,
                         settings.tolerances.fine_grid)
    _, paths = evaluate_steps(evaluators, None, grids, settings.clearance)
    assert paths is not None
    return _violations([s.surface for s in steps], evaluators, runs, paths, settings)


def J2_of(steps: list[PlanStep], params: BipedParams) -> float:
    """(31): total effort over m g d_total."""
    return float(sum(s.effort for s in steps) / (params.total_mass * params.g * sum(s.step_length for s in steps)))


class _Tabulated(Protocol):
    """A gait or a chain link that may carry a library's table of its surface."""

    @property
    def surface(self) -> Surface: ...

    @property
    def table(self) -> SurfaceTable | None: ...


def evaluator_of(source: _Tabulated, params: BipedParams) -> StepEvaluator:
    """How to run a step on ``source``'s surface: its table if it carries one (a library's), else the exact model of
    the robot ``params`` (built only then: a library's plans never build it)."""
    return source.table if source.table is not None else ExactSurface(symbolic_model(params), source.surface)


class OrbitEntry(Protocol):
    """What a plan reads of a periodic orbit O(v, alpha) it starts or ends on: an
    :class:`~gaitlib.hzd.orbits.Orbit`, or a :class:`~gaitlib.transitions.tables.TabulatedOrbit` of a library."""

    @property
    def surface(self) -> Surface: ...

    @property
    def speed(self) -> float: ...

    @property
    def z2_plus(self) -> float: ...

    @property
    def period(self) -> float: ...


def orbit_step(orbit: OrbitEntry) -> tuple[Surface, SpeedProfile]:
    """One step of the orbit: its surface, and v_d held at its speed for one period."""
    return orbit.surface, SpeedProfile.constant(orbit.speed, orbit.period)


def finish_plan(method: str, v1: float, v2: float, entries: Entries, z2_entry: float, target_orbit: OrbitEntry,
                params: BipedParams, settings: GaitSettings, status: dict[str, str], *,
                evaluators: Sequence[StepEvaluator] | None = None, check: bool = True, **kw: Any) -> TransitionPlan:
    """The plan of ``entries`` run from ``z2_entry`` (:func:`run_plan`), with J2 (31) and how far its last impact
    lands from ``target_orbit``."""
    return finish_plans([PlanToRun(method, v1, v2, entries, z2_entry, target_orbit, status, evaluators, kw)],
                        params, settings, check=check)[0]


@dataclass(frozen=True)
class PlanToRun:
    """What :func:`finish_plans` needs of one plan (the arguments of :func:`finish_plan`; ``extra`` are further
    fields of the :class:`TransitionPlan`)."""

    method: str
    v1: float
    v2: float
    entries: Entries
    z2_entry: float
    target_orbit: OrbitEntry
    status: dict[str, str]
    evaluators: Sequence[StepEvaluator] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def finish_plans(plans: Sequence[PlanToRun], params: BipedParams, settings: GaitSettings, *,
                 check: bool = True) -> list[TransitionPlan]:
    """:func:`finish_plan` of several plans, run at once (:func:`run_plans`)."""
    ran = run_plans([(p.entries, p.z2_entry, p.evaluators) for p in plans], epsilon=settings.epsilon, params=params,
                    settings=settings, check=check)
    # the final orbit residual: the post-impact speed entering the final orbit step, against the orbit's
    return [TransitionPlan(v1=p.v1, v2=p.v2, method=p.method, steps=tuple(steps), J2=J2_of(steps, params),
                           final_orbit_residual=abs(steps[-1].z2_plus - p.target_orbit.z2_plus), status=p.status,
                           violations=bad, params=params, **p.extra)
            for p, (steps, bad) in zip(plans, ran, strict=True)]


def improvement(J_before: float, J_after: float) -> float:
    """The seed's performance improvement (J_before - J_after) / J_before * 100 [%]."""
    return (J_before - J_after) / J_before * 100.0
