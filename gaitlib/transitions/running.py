"""Transition plans as they actually run on the reduced model: :func:`run_plan` re-runs a list of (surface,
profile) steps from the initial orbit's post-impact speed, each step entering with the speed the previous one left
it with (the reset (24) between surfaces), and judges them on the fine grid; :func:`finish_plan` makes the
:class:`~gaitlib.transitions.plans.TransitionPlan` of a transition between two orbits, with its J2 (31).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from ..constraints import (
    path_margin_rows,
    violated,
)
from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError
from ..hzd.profiles import SpeedProfile
from ..hzd.surface import Surface
from ..optimization.certify import violation_phases
from ..parameters import BipedParams
from ..settings import GaitSettings
from .evaluation import (
    EffortSamples,
    ExactSurface,
    Samples,
    StepEvaluator,
    StepRun,
    effort_samples,
    grid_samples,
    run_margins,
    sample_row,
    step_end,
)
from .plans import J2_of, PlanStep, TransitionPlan
from .tables import SurfaceTable, evaluate_tabulated

__all__ = ["evaluate_steps", "Entries", "OrbitEntry", "PlanToRun", "evaluator_of", "finish_plan", "finish_plans",
           "orbit_step", "plan_violation_phases", "plan_violations", "run_plan", "run_plans"]


#: The steps of a plan to run: (role, surface, profile) each.
Entries = list[tuple[str, Surface, SpeedProfile]]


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
        us = [] if efforts is None else [evaluators[k].torque(*sample_row(efforts.samples, r))
                                         for r, k in enumerate(efforts.owner)]
        paths = None if grids is None else [on.path_margins(*sample_row(grids, k), h_max)
                                            for k, on in enumerate(evaluators)]
    return (efforts.efforts(us, len(evaluators)) if efforts is not None else []), paths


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
        for name, value in violated(run_margins(on, path, run, settings, nxt), settings.tolerances).items():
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


def plan_violation_phases(plan: TransitionPlan, settings: GaitSettings, violations: dict[str, float] | None = None
                          ) -> dict[str, list[float]]:
    """Where the plan's violated path margins are violated: per step ("step1"), the phases s = t / t_end of its
    fine grid (:func:`gaitlib.optimization.certify.violation_phases`), the margins evaluated on the exact model.
    Only the violated margins of ``violations`` (default ``plan.violations``) are located; impact and invariance
    margins are not between the nodes and give no phase."""
    bad = plan.violations if violations is None else violations
    names: dict[int, list[str]] = {}
    for key in bad:
        step, _, name = key.partition(".")
        if step.startswith("step") and step[4:].isdigit():
            names.setdefault(int(step[4:]), []).append(name)
    if not names:
        return {}
    model = symbolic_model(plan.params)
    out: dict[str, list[float]] = {}
    for k, wanted in sorted(names.items()):
        s = plan.steps[k]
        run = StepRun(duration=s.duration, z2_plus=s.z2_plus, z2_minus=s.z2_minus, effort=s.effort)
        grid = sample_row(grid_samples([s.surface], [run], [s.profile], s.epsilon, settings.tolerances.fine_grid), 0)
        rows = path_margin_rows(model, s.surface, *grid, settings.clearance)
        phases = violation_phases({n: rows[n] for n in wanted if n in rows}, settings.tolerances)
        if phases:
            out[f"step{k}"] = phases
    return out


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
