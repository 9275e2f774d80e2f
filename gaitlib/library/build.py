"""The kinds of library entry as pure functions of plain data, so that any executor (a loop, a Dask
cluster) can run them: (26) per grid speed, (30) per ordered pair within the maximum jump, (29) per ordered
pair on PZ_alpha(v_f), and (if the spec asks) the optimal N-step transition per ordered pair. Each takes and
returns JSON-able records (:mod:`gaitlib.library`); failures are records too, with their solver status, never
exceptions that lose the entry."""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from typing import Any

from ..hzd.profiles import SpeedProfile
from ..hzd.surface import Surface
from ..optimization.gait import GaitSolution
from .format import LibrarySpec, connection_record, gait_record, optimal_record, same_surface_record, speed_key
from .stored import StoredGait

__all__ = ["solve_gait_entry", "solve_connection_entry", "solve_same_surface_entry", "solve_optimal_entry",
           "optimal_transition_steps", "stored_gait", "gait_entry", "grown_optima"]

log = logging.getLogger(__name__)


def stored_gait(record: dict[str, Any], spec: LibrarySpec) -> StoredGait:
    """A gait record as the surface object the transition solvers take (without its table: the entries are
    solved and judged on the exact model)."""
    import numpy as np

    return StoredGait(
        speed=record["speed"], found=record["found"], status=record["status"], reason=record["reason"],
        surface=Surface(alpha=np.asarray(record["alpha"]), z1_plus=record["z1_plus"], z1_minus=record["z1_minus"]),
        J1=record["J1"], period=record["period"], z2_plus=record["z2_plus"], multiplier=record["multiplier"],
        iterations=record["iterations"], solve_time=record["solve_time"], margins=record["margins"],
        params=spec.params, settings=spec.settings)


@functools.lru_cache(maxsize=2)
def grid_optima(spec: LibrarySpec) -> dict[float, GaitSolution]:
    """(26) over the whole grid by the multi-start sweep (:func:`gaitlib.optimization.sweep.solve_sweep`), once per
    process and spec. The sweep polishes each speed from its neighbours' optima, so it is one sequential
    computation; it is deterministic, so every process that runs it gets the same records."""
    from ..optimization.sweep import solve_sweep

    sols = solve_sweep(spec.speeds, params=spec.params, settings=spec.settings, options=spec.options,
                       start=spec.v_f)
    return {speed_key(s.speed): s for s in sols}


@functools.lru_cache(maxsize=2)
def grown_optima(spec: LibrarySpec, known: tuple[tuple[float, tuple[tuple[float, ...], ...], float, float, float], ...]
                 ) -> dict[float, GaitSolution]:
    """(26) at the grid speeds not in ``known`` (the gaits a growing library reuses: (speed, alpha, z1-, period,
    z2+) each) by :func:`~gaitlib.optimization.sweep.extend_sweep`, started next to the known gaits; once per
    process, spec and known set (deterministic, as :func:`grid_optima`)."""
    import numpy as np

    from ..optimization.sweep import decision_vector, extend_sweep

    vectors = {}
    for v, alpha, z1_minus, period, z2_plus in known:
        x = decision_vector(spec.params, v, np.asarray(alpha), z1_minus, period, z2_plus)
        if x is None:
            log.warning("the reused gait at %s m/s gives no decision vector of (26): not a start", v)
        else:
            vectors[speed_key(v)] = x
    known_speeds = {speed_key(k[0]) for k in known}
    speeds = [v for v in spec.speeds if v in vectors or v not in known_speeds]  # the known: reused, not solved
    sols = extend_sweep(speeds, vectors, params=spec.params, settings=spec.settings, options=spec.options)
    return {speed_key(v): s for v, s in sols.items()}


def solve_gait_entry(spec: LibrarySpec, speed: float, known: tuple[Any, ...] = ()) -> dict[str, Any]:
    """(26) at one grid speed: the best of several starts, smooth along the grid (:func:`grid_optima`), with
    its surface's table (:func:`gait_entry`). With ``known`` (:func:`~gaitlib.library.reuse.known_gaits`, the gaits
    a growing library reuses), solved next to those (:func:`grown_optima`) instead of in a sweep of the whole
    grid."""
    sol = (grown_optima(spec, known) if known else grid_optima(spec))[speed_key(speed)]
    if not sol.found:
        log.warning("gait at %s m/s not found: %s", speed, sol.reason)
    return gait_entry(spec, sol)


def gait_entry(spec: LibrarySpec, sol: GaitSolution) -> dict[str, Any]:
    """The library record of a solved gait: :func:`~gaitlib.library.format.gait_record`, with its surface's table
    and the orbits on it at every grid speed (:func:`~gaitlib.transitions.tables.tabulate_surface`) if found."""
    from ..dynamics.model import symbolic_model
    from ..transitions.tables import tabulate_surface

    record = gait_record(sol)
    if not sol.found:
        return record
    table = tabulate_surface(symbolic_model(spec.params), stored_gait(record, spec).surface, spec.settings,
                             orbit_speeds=spec.speeds)
    return gait_record(sol, table)


def solve_connection_entry(spec: LibrarySpec, gait_a: dict[str, Any], gait_b: dict[str, Any]) -> dict[str, Any]:
    """(30) from O(v, alpha(v)) onto PZ_alpha(v') (the solver is built once per process), with the table of the
    connecting surface if it was found."""
    from ..dynamics.model import symbolic_model
    from ..transitions.connecting import ConnectingProblem
    from ..transitions.tables import tabulate_surface

    b = stored_gait(gait_b, spec)
    c = ConnectingProblem(spec.params, spec.settings, spec.options).solve(stored_gait(gait_a, spec), b)
    if not c.found:
        log.warning("connection %s -> %s not found: %s %s", gait_a["speed"], gait_b["speed"], c.status, c.violations)
        return connection_record(c)
    return connection_record(c, tabulate_surface(symbolic_model(spec.params), c.surface, spec.settings,
                                                 lands_on=b.surface))


def solve_same_surface_entry(spec: LibrarySpec, gait_f: dict[str, Any], v1: float, v2: float) -> dict[str, Any]:
    """(29) from O(v1, alpha(v_f)) to O(v2, alpha(v_f)) in spec.steps steps, and the ramp u1 of the same pair on the
    same surface (evaluated, a few tens of milliseconds), both plans run on the exact model."""
    from ..transitions.ramp import ramp_plan
    from ..transitions.same_surface import SameSurfaceProblem

    surface = stored_gait(gait_f, spec)
    problem = SameSurfaceProblem(surface, steps=spec.steps, options=spec.options)
    problem.built  # noqa: B018 -- build (once per process) outside the timed solve
    t0 = time.perf_counter()
    plan = problem.solve(speed_key(v1), speed_key(v2))
    solve_time = time.perf_counter() - t0
    return same_surface_record(plan, solve_time, ramp_plan(surface, speed_key(v1), speed_key(v2), steps=spec.steps))


def optimal_transition_steps(record: dict[str, Any]) -> list[tuple[Surface, SpeedProfile, float]]:
    """The N transition steps of an optimal record (:func:`~gaitlib.library.format.optimal_record`) as
    (surface, v_d profile, step time) each."""
    import numpy as np

    return [(Surface(alpha=np.asarray(al), z1_plus=zp, z1_minus=zm), SpeedProfile(np.asarray(c), T), T)
            for al, zp, zm, c, T in zip(record["alpha"], record["z1_plus"], record["z1_minus"], record["profile"],
                                        record["duration"], strict=True)]


def solve_optimal_entry(spec: LibrarySpec, gait_a: dict[str, Any], gait_b: dict[str, Any],
                        near: dict[str, Any] | None = None, before: dict[str, Any] | None = None,
                        before2: dict[str, Any] | None = None) -> dict[str, Any]:
    """The optimal N = spec.steps transition from O(v1, alpha(v1)) to O(v2, alpha(v2)), in the envelope of the
    grid's range (the solvers are built once per process). Without ``near``, from both end orbits
    (:meth:`OptimalTransitionProblem.solve_from_orbits`); with ``near``, the walkable optimal record of the pair
    next to it on its line (the first of :meth:`~gaitlib.library.format.LibrarySpec.optimal_starts`), by
    continuation from its transition steps (:meth:`OptimalTransitionProblem.solve_near`, which falls back to the
    default settings, then to both end orbits, if that start does not end walkable). ``before``, the walkable
    record of the pair one grid step further back on the same line, makes the first start the secant predictor
    through the two (used only with ``near``); ``before2``, the one after that, makes it the quadratic predictor
    through the three (used only with ``before``; the job does not pass it: see
    :meth:`~gaitlib.transitions.optimal.OptimalTransitionProblem.solve_near`). A transition that no start makes
    walkable is recorded with ``ok`` False and its violations.

    The record's plan is the solve's plan as the library answers it: without the warning in which the solve
    accounts for its starts (the last of its warnings; the record keeps the kept start, the status, the iterations
    and the wall time), which is the plan its stored steps re-run to (:func:`~gaitlib.transitions.optimal.optimal_plan`,
    the path of ``Planner(recompute=True)`` and of libraries without stored optimal plans)."""
    from ..transitions.optimal import Envelope, OptimalTransitionProblem, StartReport

    problem = OptimalTransitionProblem(spec.params, spec.settings, steps=spec.steps)
    problem.built  # noqa: B018 -- build both solvers (once per process) outside the timed solve
    problem.built_warm  # noqa: B018
    report: list[StartReport] = []
    a, b, envelope = stored_gait(gait_a, spec), stored_gait(gait_b, spec), Envelope(*spec.envelope)
    t0 = time.perf_counter()
    if near is None:
        plan = problem.solve_from_orbits(a, b, envelope=envelope, report=report)
    else:
        label = f"near {near['v1']:g}->{near['v2']:g}"
        plan = problem.solve_near(a, b, optimal_transition_steps(near), label=label, envelope=envelope,
                                  before=None if before is None else optimal_transition_steps(before),
                                  before2=None if before2 is None else optimal_transition_steps(before2), report=report)
    wall = time.perf_counter() - t0
    if not plan.ok:
        log.warning("optimal transition %s -> %s not walkable: %s %s", gait_a["speed"], gait_b["speed"],
                    plan.status, sorted(plan.violations)[:5])
    answered = dataclasses.replace(plan, warnings=plan.warnings[:-1])
    return optimal_record(answered, wall, sum(r.iterations for r in report))
