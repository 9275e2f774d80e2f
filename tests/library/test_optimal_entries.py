"""Optimal transitions stored in the library (``LibrarySpec.optimal``, ``python -m precompute --optimal``).

A real job (serial, real IPOPT: the session fixture ``optimal_library_path``) builds a two-speed library with its
optimal transitions. The planner answers method "optimal" from it by reading the stored plan, which is the plan the
stored steps re-run to on the exact model (``Planner(recompute=True)``); ``best`` weighs it; a library written
before optimal plans were stored whole is read, and its optimal plans are re-run; the policy functions say what is
stored and what is solved on demand.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _libraries import drop_group
from _plans import assert_same_plan

from gaitlib.errors import EntryNotFoundError, InvalidInputError
from gaitlib.hzd.orbits import gait_orbit
from gaitlib.hzd.profiles import SpeedProfile
from gaitlib.hzd.surface import Surface
from gaitlib.library.build import optimal_transition_steps, solve_optimal_entry
from gaitlib.library.format import LibrarySpec, optimal_record
from gaitlib.library.reader import OrbitLibrary
from gaitlib.planner import Planner, library_plans, method_support
from gaitlib.routing import Source
from gaitlib.transitions.optimal import Envelope, OptimalTransitionProblem, StartReport

SPEEDS = (0.26, 0.27)
N = 3
RECOMPOSE_REL_TOL = 1e-12  # the stored steps re-run give the stored J2 (the same arithmetic)
MEAN_SPEED_TOL = 1e-6  # [m/s] IPOPT's constraint tolerance on D_k - v T_k >= 0, over T_k ~ 0.5 s
WARM_FROM_OPTIMUM_ITERATIONS = 30  # IPOPT from the optimum itself with WARM_IPOPT (measured: see the test)
SAME_OPTIMUM_REL_TOL = 1e-6  # J2 of a solve that starts at the optimum, against that optimum (IPOPT tol 1e-8)
METHODS = ("ramp", "same_surface", "connecting", "optimal")  # what best weighs in this library


@pytest.fixture(scope="module")
def library(optimal_library_path: Path) -> OrbitLibrary:
    lib = OrbitLibrary.open(optimal_library_path)
    assert (lib.speeds, lib.spec.steps, lib.spec.optimal) == (SPEEDS, N, True)
    return lib


@pytest.fixture(scope="module")
def written_before(library: OrbitLibrary, tmp_path_factory: pytest.TempPathFactory) -> OrbitLibrary:
    """The same library as the writer before optimal plans were stored whole wrote it: its optimal entries hold
    their transition steps, and the version has no ``optimal/plan`` group (nor manifest entries for one)."""
    old = tmp_path_factory.mktemp("written_before") / "version"
    shutil.copytree(library.path, old)
    drop_group(old, "optimal/plan", reseal=True)
    return OrbitLibrary.open(old)


def test_spec_optimal_must_be_a_bool_and_round_trips() -> None:
    with pytest.raises(InvalidInputError, match="optimal must be true or false, got 'yes'"):
        LibrarySpec(speeds=SPEEDS, v_f=0.27, optimal="yes")  # type: ignore[arg-type]
    spec = LibrarySpec(speeds=SPEEDS, v_f=0.27, optimal=True)
    assert LibrarySpec.from_dict(spec.to_dict()) == spec
    assert spec.optimal_pairs() == [(0.26, 0.27), (0.27, 0.26)]
    assert LibrarySpec(speeds=SPEEDS, v_f=0.27).optimal_pairs() == []
    assert spec.envelope == (0.26, 0.27)


def test_each_optimal_pair_continues_from_the_pairs_before_it_on_its_line() -> None:
    spec = LibrarySpec(speeds=(0.15, 0.16, 0.17, 0.18, 0.19), v_f=0.19, optimal=True)
    starts = {pair: spec.optimal_starts(pair) for pair in spec.optimal_pairs()}
    # along v2 towards v1: near, then before one step further back (not v1 itself)
    assert starts[(0.15, 0.19)] == ((0.15, 0.18), (0.15, 0.17))
    assert starts[(0.15, 0.18)] == ((0.15, 0.17), (0.15, 0.16))
    assert starts[(0.15, 0.17)] == ((0.15, 0.16),)
    assert starts[(0.19, 0.16)] == ((0.19, 0.17), (0.19, 0.18))
    assert starts[(0.18, 0.16)] == ((0.18, 0.17),)
    # neighbouring speeds: along v1 away from v2; the grid's two end pairs from the end orbits
    assert starts[(0.17, 0.18)] == ((0.16, 0.18), (0.15, 0.18))
    assert starts[(0.17, 0.16)] == ((0.18, 0.16), (0.19, 0.16))
    assert starts[(0.16, 0.17)] == ((0.15, 0.17),)
    assert starts[(0.18, 0.17)] == ((0.19, 0.17),)
    assert starts[(0.15, 0.16)] == () and starts[(0.19, 0.18)] == ()
    assert [p for p, s in starts.items() if not s] == [(0.15, 0.16), (0.19, 0.18)]
    # each start pair is on the same line, one and two grid steps back: the secant's equal spacing
    S = spec.speeds
    for (v1, v2), line in starts.items():
        for k, (w1, w2) in enumerate(line, start=1):
            assert (w1 == v1) != (w2 == v2)
            moved = (S.index(v2) - S.index(w2)) if w1 == v1 else (S.index(v1) - S.index(w1))
            assert abs(moved) == k
    # the dependencies have no cycle: every pair is reached from the two end pairs
    done = {p for p, s in starts.items() if not s}
    while len(done) < len(starts):
        ready = {p for p, s in starts.items() if p not in done and set(s) <= done}
        assert ready, sorted(set(starts) - done)
        done |= ready


@pytest.mark.slow
def test_every_ordered_pair_is_stored_walkable_and_recomposes_to_its_stored_J2(library: OrbitLibrary) -> None:
    reference = Planner(library, recompute=True)  # the stored steps re-run on the exact model
    for v1, v2 in library.spec.optimal_pairs():
        transition, info = library.optimal_steps(v1, v2)
        assert len(transition) == N
        assert info["ok"], info
        assert info["status"] == "Solve_Succeeded"
        assert info["envelope"] == (0.26, 0.27)
        assert info["violations"] == {}
        assert info["iterations"] > 0
        plan = reference.plan(v1, v2, steps=N, method="optimal")
        assert plan.ok
        assert plan.J2 == pytest.approx(info["J2"], rel=RECOMPOSE_REL_TOL)
        assert plan.envelope == (0.26, 0.27)
        assert plan.chain == info["start"]
        for step, (surface, profile) in zip([s for s in plan.steps if s.role == "transition"], transition,
                                            strict=True):
            np.testing.assert_array_equal(step.surface.alpha, surface.alpha)
            np.testing.assert_array_equal(step.profile.coefficients, profile.coefficients)
        # every transition step's mean speed stays in the envelope, widened to the end orbits' mean speeds
        lo, hi = Envelope(*library.spec.envelope).mean_speed_bounds(gait_orbit(library.gait(v1)),
                                                                    gait_orbit(library.gait(v2)))
        assert len(plan.intermediate_speeds) == N
        for speed in plan.intermediate_speeds:
            assert lo - MEAN_SPEED_TOL <= speed <= hi + MEAN_SPEED_TOL


@pytest.mark.slow
def test_stored_optimal_plan_is_the_plan_its_steps_re_run_to(library: OrbitLibrary) -> None:
    """The precompute job stores the plan its solve produced; re-running the entry's stored steps between the end
    orbits on the exact model gives that plan (J2 and efforts within 1e-12 relative, z2+, z2-, durations within
    1e-12, the same violations, status, chain and ok)."""
    reference = Planner(library, recompute=True)
    for v1, v2 in library.spec.optimal_pairs():
        assert library.has_stored_plan("optimal", v1, v2)
        stored = library.stored_plan("optimal", v1, v2)
        _, info = library.optimal_steps(v1, v2)
        assert (stored.method, stored.n_transition_steps, stored.envelope) == ("optimal", N, library.spec.envelope)
        assert (stored.J2, stored.ok, stored.chain, stored.status) == (
            info["J2"], info["ok"], info["start"], {"optimal_transition": info["status"]})
        assert_same_plan(stored, reference.plan(v1, v2, steps=N, method="optimal"), (v1, v2))


@pytest.mark.slow
def test_optimal_and_best_plans_are_read_without_running_the_model(library: OrbitLibrary,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The planner answers "optimal" with the stored plan and composes "best" (which weighs it) without evaluating a
    CasADi Function: every Function call is made to fail."""
    import casadi as ca

    planner = Planner(library)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a CasADi Function was called while composing a library plan")

    monkeypatch.setattr(ca.Function, "__call__", refuse)
    monkeypatch.setattr(ca.Function, "call", refuse)
    for v1, v2 in library.spec.optimal_pairs():
        assert_same_plan(planner.plan(v1, v2, steps=N, method="optimal"), library.stored_plan("optimal", v1, v2))
        assert "optimal: J2=" in planner.plan(v1, v2, steps=N, method="best").warnings[-1]


@pytest.mark.slow
def test_a_library_written_before_optimal_plans_were_stored_whole_re_runs_them(
        library: OrbitLibrary, written_before: OrbitLibrary) -> None:
    """Such a library opens (no schema error: the missing group is a later addition, not damage), says it stores
    no optimal plans whole, and its planner re-runs the stored steps: the same optimal and best plans as the
    library that stores them."""
    old, new = Planner(written_before), Planner(library)
    assert library_plans(written_before) == library_plans(library)
    for v1, v2 in library.spec.optimal_pairs():
        assert written_before.has_optimal(v1, v2)
        assert old.route(old.request(v1, v2, steps=N, method="optimal")).source == Source.TABLES  # steps re-run
        assert not written_before.has_stored_plan("optimal", v1, v2)
        with pytest.raises(EntryNotFoundError, match=f"no stored optimal plan {v1} -> {v2} m/s"):
            written_before.stored_plan("optimal", v1, v2)
        for method in ("optimal", "best"):
            assert_same_plan(old.plan(v1, v2, steps=N, method=method), new.plan(v1, v2, steps=N, method=method),
                             (method, v1, v2))


@pytest.mark.slow
def test_policy_says_what_is_stored_and_what_is_solved_on_demand(library: OrbitLibrary) -> None:
    planner = Planner(library)

    def source(v1: float, v2: float, steps: int = N, envelope: tuple[float, float] | None = None) -> Source:
        return planner.route(planner.request(v1, v2, steps=steps, method="optimal", envelope=envelope)).source

    assert source(0.26, 0.27) == Source.STORED
    assert source(0.26, 0.27, envelope=(0.26, 0.27)) == Source.STORED
    assert source(0.26, 0.27, envelope=(0.25, 0.27)) == Source.ON_DEMAND  # another envelope: solved on demand
    # the same envelope written another way (0.56 - 0.3 is 0.26000000000000006): a micrometre per second, as grid keys
    assert 0.56 - 0.3 != 0.26
    assert source(0.26, 0.27, envelope=(0.56 - 0.3, 0.27)) == Source.STORED
    assert planner.request_envelope("optimal", [0.56 - 0.3, 0.27], 0.26, 0.27) == Envelope(0.26, 0.27)
    assert source(0.26, 0.27, steps=N + 1) == Source.ON_DEMAND  # another N: solved on demand
    assert source(0.26, 0.26) == Source.ON_DEMAND  # v1 == v2 is not stored
    assert Planner(library, recompute=True).route(planner.request(0.26, 0.27, method="optimal")).source == Source.TABLES
    off = planner.route(planner.request(0.265, 0.27, method="optimal"))
    assert off.refused and "nearest grid speeds: 0.26 and 0.27" in off.reason
    assert not library.has_stored_plan("optimal", 0.26, 0.26)
    support = {m.method: m for m in method_support(library, 10)}
    assert support["optimal"].library_speeds == SPEEDS
    assert support["optimal"].library_steps == (N,)
    assert "optimal" in support["best"].controller
    with pytest.raises(EntryNotFoundError, match=r"no optimal transition 0.26 -> 0.26 m/s"):
        library.optimal_steps(0.26, 0.26)


@pytest.mark.slow
def test_best_weighs_the_stored_optimal_plan(library: OrbitLibrary) -> None:
    planner = Planner(library)
    for v1, v2 in library.spec.optimal_pairs():
        best = planner.plan(v1, v2, steps=N, method="best")
        candidates = {m: planner.plan(v1, v2, steps=N, method=m) for m in METHODS}
        walkable = {m: p for m, p in candidates.items() if p.ok}
        chosen = min(walkable, key=lambda m: walkable[m].J2)
        assert best.method == chosen
        assert best.J2 == pytest.approx(walkable[chosen].J2, rel=1e-12)
        assert "optimal: J2=" in best.warnings[-1]


# ---------------------------------------------------------------- continuation (LibrarySpec.optimal_starts)
def _record(library: OrbitLibrary, v1: float, v2: float) -> dict[str, Any]:
    """The stored optimal entry v1 -> v2 as the record the job passes to the entry it continues into."""
    return optimal_record(library.stored_plan("optimal", v1, v2))


@pytest.mark.slow
def test_an_entry_continued_from_its_own_optimum_is_that_optimum_from_one_start(library: OrbitLibrary) -> None:
    """solve_optimal_entry with ``near`` solves from the near record's steps with the warm-start settings: from
    the optimum itself, one start, a handful of iterations, the same J2."""
    v1, v2 = SPEEDS
    near = _record(library, v1, v2)
    transition = optimal_transition_steps(near)
    stored, _ = library.optimal_steps(v1, v2)
    for (S, prof, T), (S_ref, prof_ref) in zip(transition, stored, strict=True):
        np.testing.assert_array_equal(S.alpha, S_ref.alpha)
        np.testing.assert_array_equal(prof.coefficients, prof_ref.coefficients)
        assert T == prof_ref.duration
    record = solve_optimal_entry(library.spec, _gait_record(library, v1), _gait_record(library, v2), near=near)
    assert record["ok"], record["violations"]
    assert record["start"] == f"near {v1:g}->{v2:g}"
    assert 0 < record["iterations"] <= WARM_FROM_OPTIMUM_ITERATIONS
    assert record["J2"] == pytest.approx(near["J2"], rel=SAME_OPTIMUM_REL_TOL)


@pytest.mark.slow
def test_the_secant_predictor_extrapolates_the_last_two_optima_and_starts_the_entry(library: OrbitLibrary) -> None:
    """With ``before`` (near's own near), the first start is 2 x(near) - x(before): the line through the two
    optima one step on. Here before is a copy of near shifted in every v_d coefficient, so the predictor is near
    shifted the other way; with before = near it is near itself, and the entry is that optimum, labelled secant."""
    v1, v2 = SPEEDS
    near = _record(library, v1, v2)
    problem = OptimalTransitionProblem(library.params, library.settings, steps=N)
    steps = optimal_transition_steps(near)
    shifted = [(S, SpeedProfile(prof.coefficients + 0.01, T), T) for S, prof, T in steps]
    x_near, x_shift = problem.start_from_steps(steps), problem.start_from_steps(shifted)
    predictor = problem.start_secant(steps, shifted)
    np.testing.assert_allclose(predictor, np.clip(2 * x_near - x_shift, problem.built.lbx, problem.built.ubx))
    moved = np.flatnonzero(predictor != x_near)
    assert moved.size and np.allclose((x_near - predictor)[moved], 0.01)  # v_d coefficients only, by -0.01
    np.testing.assert_array_equal(problem.start_secant(steps, steps), x_near)
    record = solve_optimal_entry(library.spec, _gait_record(library, v1), _gait_record(library, v2), near=near,
                                 before=near)
    assert record["ok"], record["violations"]
    assert record["start"] == f"near {v1:g}->{v2:g} (secant)"
    assert 0 < record["iterations"] <= WARM_FROM_OPTIMUM_ITERATIONS
    assert record["J2"] == pytest.approx(near["J2"], rel=SAME_OPTIMUM_REL_TOL)


@pytest.mark.slow
def test_the_quadratic_predictor_extrapolates_the_last_three_optima_and_starts_the_entry(
        library: OrbitLibrary) -> None:
    """With ``before2`` too (before's own near), the first start is 3 x(near) - 3 x(before) + x(before2): the
    parabola through the three optima one step on. With before and before2 shifted by 0.01 and 0.02 in every v_d
    coefficient (on a line) it is the secant's point; with shifts 0.02 and 0.03 it moves the v_d coefficients
    alone, by -0.03; with all three the same optimum it is near itself, and the entry is that optimum, labelled
    quadratic."""
    v1, v2 = SPEEDS
    near = _record(library, v1, v2)
    problem = OptimalTransitionProblem(library.params, library.settings, steps=N)
    steps = optimal_transition_steps(near)

    def shifted(by: float) -> list[tuple[Surface, SpeedProfile, float]]:
        return [(S, SpeedProfile(prof.coefficients + by, T), T) for S, prof, T in steps]

    x_near = problem.start_from_steps(steps)
    np.testing.assert_allclose(problem.start_quadratic(steps, shifted(0.01), shifted(0.02)),
                               problem.start_secant(steps, shifted(0.01)), rtol=0, atol=1e-12)
    parabola = problem.start_quadratic(steps, shifted(0.02), shifted(0.03))
    moved = np.flatnonzero(np.abs(parabola - x_near) > 1e-12)
    assert moved.size and np.allclose((x_near - parabola)[moved], 0.03)  # -3 (0.02) + 0.03: v_d only, by -0.03
    np.testing.assert_array_equal(problem.start_quadratic(steps, steps, steps), x_near)
    record = solve_optimal_entry(library.spec, _gait_record(library, v1), _gait_record(library, v2), near=near,
                                 before=near, before2=near)
    assert record["ok"], record["violations"]
    assert record["start"] == f"near {v1:g}->{v2:g} (quadratic)"
    assert 0 < record["iterations"] <= WARM_FROM_OPTIMUM_ITERATIONS
    assert record["J2"] == pytest.approx(near["J2"], rel=SAME_OPTIMUM_REL_TOL)


@pytest.mark.slow
def test_a_near_start_that_the_warm_start_settings_do_not_walk_is_solved_again_with_the_default_ones(
        library: OrbitLibrary) -> None:
    """A near start whose v_d is the lower bound of the box everywhere (the walker stalls) and whose steps take twice
    the stored durations: with the warm-start settings IPOPT does not get it walkable (measured), with the default
    settings from the same start it does, so the end orbits are not needed (the next stage, run by the same loop
    when this one fails too). (With the stored durations the warm-start settings walked it once the objective's
    gradient came by the chain rule: the same gradient to 1e-15, another path of IPOPT.)"""
    v1, v2 = SPEEDS
    a, b = library.gait(v1), library.gait(v2)
    stalled = [(S, SpeedProfile(np.full_like(prof.coefficients, 0.01), 2.0 * T), 2.0 * T)
               for S, prof, T in optimal_transition_steps(_record(library, v1, v2))]
    report: list[StartReport] = []
    plan = OptimalTransitionProblem(library.params, library.settings, steps=N).solve_near(
        a, b, stalled, envelope=Envelope(*library.spec.envelope), report=report)
    assert [r.label for r in report] == ["near", "near (default settings)"]
    assert not report[0].ok and report[1].ok
    assert plan.ok and plan.chain == "near (default settings)"
    assert plan.J2 == pytest.approx(library.optimal_steps(v1, v2)[1]["J2"], rel=SAME_OPTIMUM_REL_TOL)
    assert "starts near:" in plan.warnings[-1]


@pytest.mark.slow
def test_the_grids_end_pairs_are_solved_from_both_end_orbits_with_warm_start_settings(library: OrbitLibrary) -> None:
    """The job's entries with no pair to continue from (the grid's end pairs: here both pairs of the two-speed grid):
    both end orbits with the warm-start settings, which end walkable here, so the default settings are not tried;
    the result is the optimum the job stored (from the same starts), to IPOPT's tolerance."""
    v1, v2 = SPEEDS
    report: list[StartReport] = []
    plan = OptimalTransitionProblem(library.params, library.settings, steps=N).solve_from_orbits(
        library.gait(v1), library.gait(v2), envelope=Envelope(*library.spec.envelope), report=report)
    assert [r.label for r in report] == ["orbit_v1 (warm)", "orbit_v2 (warm)"]
    assert plan.ok and plan.chain in ("orbit_v1 (warm)", "orbit_v2 (warm)")
    _, info = library.optimal_steps(v1, v2)
    assert info["start"] == plan.chain
    assert plan.J2 == pytest.approx(info["J2"], rel=SAME_OPTIMUM_REL_TOL)


def test_a_near_start_with_another_number_of_steps_is_refused(library: OrbitLibrary) -> None:
    steps = optimal_transition_steps(_record(library, *SPEEDS))
    problem = OptimalTransitionProblem(library.params, library.settings, steps=N)
    with pytest.raises(InvalidInputError, match="the start has 2 transition steps, the problem 3"):
        problem.start_from_steps(steps[:2])


def _gait_record(library: OrbitLibrary, v: float) -> dict[str, Any]:
    """The stored gait at v as the record a job's optimal task takes (the fields :func:`stored_gait` reads)."""
    g = library.gait(v)
    return {"speed": g.speed, "found": g.found, "status": g.status, "reason": g.reason, "alpha": g.alpha.tolist(),
            "z1_plus": g.z1_plus, "z1_minus": g.z1_minus, "J1": g.J1, "period": g.period, "z2_plus": g.z2_plus,
            "multiplier": g.multiplier, "iterations": g.iterations, "solve_time": g.solve_time,
            "margins": dict(g.margins)}
