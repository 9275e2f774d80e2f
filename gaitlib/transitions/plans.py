"""Transition plans as data, and their evaluation on the reduced model as they actually run (J2, (31)).

A plan is an ordered list of steps. Each step names its surface (alpha or beta with z1+, z1-), its speed
profile v_d (a :class:`~gaitlib.hzd.profiles.SpeedProfile`), epsilon, and the predictions: entry and exit hip
velocity, duration, step length and the integral of u^T u. The first step is one step of the initial
orbit, the last one step of the final orbit, and the N in between are the transition.

:func:`run_plan` re-runs a list of (surface, profile) steps from the initial orbit's post-impact speed:
each step enters with the speed the previous one left it with (the reset (24) between surfaces), runs
(T1) in closed form until z1 reaches z1-, and its effort is integrated with Gauss-Legendre quadrature.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import brentq

from ..constraints import (
    impact_margins,
    path_margins,
    violated,
)
from ..dynamics.model import SymbolicModel, symbolic_model
from ..errors import InvalidInputError
from ..hzd.orbits import Orbit, cached_reset, gauss_legendre
from ..hzd.profiles import SpeedProfile, profile_state
from ..hzd.reduced import dz2, reduced_state, step_time
from ..hzd.surface import Surface, pz_functions, reset_map
from ..parameters import BipedParams
from ..settings import GaitSettings

__all__ = ["PlanStep", "TransitionPlan", "StepRun", "run_step", "run_plan", "orbit_step", "finish_plan", "improvement"]


@dataclass(frozen=True)
class StepRun:
    """What (T1) does on one step from a given entry speed."""

    duration: float  # [s]
    z2_plus: float  # [m/s] entry
    z2_minus: float  # [m/s] exit (before impact)
    effort: float  # integral of u^T u


def _state(t: np.ndarray, surface: Surface, z2p: float, profile: SpeedProfile, eps: float
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z1, z2, v_d) at times t (any, including past the profile's duration, where v_d is held)."""
    T = profile.duration
    t = np.asarray(t, dtype=float)
    z1, z2, vd = profile_state(np.minimum(t, T), T, profile.coefficients, surface.z1_plus, z2p, eps)
    z1, z2, vd = np.asarray(z1, dtype=float), np.asarray(z2, dtype=float), np.asarray(vd, dtype=float)
    late = t > T
    if np.any(late):
        z1T, z2T, _ = profile_state(T, T, profile.coefficients, surface.z1_plus, z2p, eps)
        a, b = reduced_state(t[late] - T, float(z1T), float(z2T), profile.v_end, eps)
        z1 = np.where(late, 0.0, z1)
        z2 = np.where(late, 0.0, z2)
        z1[late], z2[late] = a, b
        vd = np.where(late, profile.v_end, vd)
    return z1, z2, vd


def run_step(model: SymbolicModel, surface: Surface, z2_plus: float, profile: SpeedProfile, epsilon: float,
             *, quadrature: int) -> StepRun:
    """Run (T1) on ``surface`` from (z1+, z2+) with ``profile`` until the guard z1 = z1- (closed form); the
    effort by Gauss-Legendre with ``quadrature`` nodes per smooth piece (``Tolerances.quadrature``)."""
    T = profile.duration
    zm = surface.z1_minus
    z1T, z2T, _ = profile_state(T, T, profile.coefficients, surface.z1_plus, z2_plus, epsilon)
    if float(z1T) >= zm:
        def gap(t: float) -> float:
            return float(profile_state(t, T, profile.coefficients, surface.z1_plus, z2_plus, epsilon)[0]) - zm
        t_end = float(brentq(gap, 0.0, T, xtol=1e-14, rtol=1e-14))
    else:
        if not float(z2T) > 0.0 or not profile.v_end > 0.0:
            raise InvalidInputError(f"the step stalls: z2 = {float(z2T):.4g} m/s at the end of its profile")
        t_end = T + step_time(zm - float(z1T), float(z2T), profile.v_end, epsilon)
    pieces = [(0.0, min(t_end, T))] + ([(T, t_end)] if t_end > T else [])
    effort = 0.0
    s, w = gauss_legendre(quadrature)
    torque = pz_functions(model).mapped("torque", quadrature)
    for a, b in pieces:
        t = a + (b - a) * s
        z1, z2, vd = _state(t, surface, z2_plus, profile, epsilon)
        u = np.array(torque(z1, z2, dz2(z2, vd, epsilon), surface.alpha, surface.z1_plus, surface.z1_minus)[0])
        effort += (b - a) * float(w @ np.sum(u * u, axis=0))
    z2m = float(_state(np.array([t_end]), surface, z2_plus, profile, epsilon)[1][0])
    return StepRun(duration=t_end, z2_plus=z2_plus, z2_minus=z2m, effort=effort)


def step_margins(model: SymbolicModel, surface: Surface, run: StepRun, profile: SpeedProfile, epsilon: float,
                 settings: GaitSettings, next_surface: Surface | None) -> dict[str, float]:
    """Smallest margin of every path and impact constraint of one executed step, on the fine grid, and its
    (N1)/(TR1) residual as the margin "invariance" (judge them with :func:`gaitlib.constraints.violated`)."""
    t = np.linspace(0.0, run.duration, settings.tolerances.fine_grid)
    z1, z2, vd = _state(t, surface, run.z2_plus, profile, epsilon)
    out = path_margins(model, surface, z1, z2, dz2(z2, vd, epsilon), settings.clearance)
    r = reset_map(model, surface, next_surface)
    d_after = (next_surface or surface).step_length
    out |= impact_margins(model, r, run.z2_minus, surface.step_length, d_after, settings)
    out["invariance"] = -r.invariance_residual
    return out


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
                   params=BipedParams.from_dict(d["params"]) if "params" in d else BipedParams())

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


def run_plan(steps: list[tuple[str, Surface, SpeedProfile]], z2_plus: float, *, epsilon: float,
             params: BipedParams | None = None, settings: GaitSettings | None = None,
             check: bool = True) -> tuple[list[PlanStep], dict[str, float]]:
    """Run (role, surface, profile) steps from ``z2_plus`` (T1)+(24) as they chain; return the steps with
    their predictions and the constraints violated on the fine grid (if ``check``)."""
    p = params or BipedParams()
    settings = settings or GaitSettings()
    model = symbolic_model(p)
    out: list[PlanStep] = []
    bad: dict[str, float] = {}
    z2p = z2_plus
    for k, (role, surface, profile) in enumerate(steps):
        run = run_step(model, surface, z2p, profile, epsilon, quadrature=settings.tolerances.quadrature)
        nxt = steps[k + 1][1] if k + 1 < len(steps) else None
        if check:
            for name, value in violated(step_margins(model, surface, run, profile, epsilon, settings, nxt),
                                           settings.tolerances).items():
                bad[f"step{k}.{name}"] = value
        reset = cached_reset(model, surface)  # (24): depends on this surface only
        out.append(PlanStep(role=role, surface=surface, profile=profile, epsilon=epsilon, z2_plus=z2p,
                            z2_minus=run.z2_minus, duration=run.duration, effort=run.effort,
                            step_length=reset.step_length))
        z2p = reset.delta * run.z2_minus
    return out, bad


def J2_of(steps: list[PlanStep], params: BipedParams) -> float:
    """(31): total effort over m g d_total."""
    return float(sum(s.effort for s in steps) / (params.total_mass * params.g * sum(s.step_length for s in steps)))


def orbit_step(orbit: Orbit) -> tuple[Surface, SpeedProfile]:
    return orbit.surface, SpeedProfile.constant(orbit.speed, orbit.period)


def finish_plan(method: str, v1: float, v2: float, entries: list[tuple[str, Surface, SpeedProfile]], z2_entry: float,
            target_orbit: Orbit, params: BipedParams, settings: GaitSettings, status: dict[str, str],
            **kw: Any) -> TransitionPlan:
    steps, bad = run_plan(entries, z2_entry, epsilon=settings.epsilon, params=params, settings=settings)
    # the post-impact speed entering the final orbit step
    residual = abs(steps[-1].z2_plus - target_orbit.z2_plus)
    return TransitionPlan(v1=v1, v2=v2, method=method, steps=tuple(steps), J2=J2_of(steps, params),
                          final_orbit_residual=residual, status=status, violations=bad, params=params, **kw)


def improvement(J_before: float, J_after: float) -> float:
    """The seed's performance improvement (J_before - J_after) / J_before * 100 [%]."""
    return (J_before - J_after) / J_before * 100.0
