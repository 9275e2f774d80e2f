"""The library shipped inside the package must match the code that reads it.

If one of these fails after a change to the model, the problem settings or the library schema, rebuild
the shipped library with the command in README.md ("The orbit library").
"""

from __future__ import annotations

import numpy as np
import pytest

from gaitlib import BipedParams, GaitSettings, evaluate_orbit
from gaitlib.library.format import SCHEMA_VERSION
from gaitlib.library.reader import default_library_path, open_default_library
from gaitlib.planner import Planner
from gaitlib.transitions.connecting import ConnectingProblem
from gaitlib.transitions.same_surface import SameSurfaceProblem

DEFAULT_GRID = tuple(round(0.15 + 0.01 * k, 6) for k in range(16))
RESOLVE_REL = 1e-6  # re-solving an entry reproduces the stored cost to this relative tolerance


@pytest.fixture(scope="module")
def library():
    return open_default_library()


def test_shipped_library_exists_inside_the_package():
    assert (default_library_path() / "zarr.json").is_file()


def test_shipped_library_has_the_current_schema_and_default_robot(library):
    assert library.attrs["schema_version"] == SCHEMA_VERSION
    assert library.params == BipedParams() and library.settings == GaitSettings()


def test_shipped_library_covers_the_default_grid(library):
    spec = library.spec
    assert spec.speeds == DEFAULT_GRID
    assert (spec.max_jump, spec.v_f, spec.steps) == (0.05, 0.30, 3)
    counts = library.attrs["counts"]
    assert counts == {"gaits": 16, "connections": len(spec.connection_pairs()),
                      "same_surface": len(spec.same_surface_pairs()), "optimal": len(spec.optimal_pairs())}
    assert spec.optimal  # every ordered pair's optimal transition is stored (README, "The optimal transition")


def test_every_shipped_gait_was_found(library):
    assert all(library.gait(v).found for v in library.speeds)


@pytest.mark.slow
def test_the_multistart_sweep_reproduces_every_shipped_gait(library, sweep_solutions):
    """The job stores the multi-start sweep of (26) (gaitlib.library.build.grid_optima): the same sweep, run
    here, gives every stored gait."""
    for sol in sweep_solutions:
        stored = library.gait(sol.speed)
        assert sol.found
        assert sol.J1 == pytest.approx(stored.J1, rel=RESOLVE_REL), sol.speed
        np.testing.assert_allclose(sol.alpha, stored.alpha, atol=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize(("v", "v_next"), [(0.25, 0.30), (0.30, 0.26)])
def test_resolving_a_connection_reproduces_the_shipped_one(library, v, v_next):
    stored = library.connection(v, v_next)
    c = ConnectingProblem().solve(library.gait(v), library.gait(v_next))
    assert c.found
    assert c.J1 == pytest.approx(stored.J1, rel=RESOLVE_REL)


@pytest.mark.slow
def test_resolving_a_same_surface_profile_reproduces_the_shipped_one(library):
    profiles, status = library.same_surface_profiles(0.30, 0.25)
    plan = SameSurfaceProblem(library.gait(0.30)).solve(0.30, 0.25)
    assert status == "Solve_Succeeded" and plan.ok
    for step, stored in zip([s for s in plan.steps if s.role == "transition"], profiles, strict=True):
        np.testing.assert_allclose(step.profile.coefficients, stored.coefficients, atol=1e-6)


def test_shipped_same_surface_entries_are_walkable_only_where_both_orbits_are(library):
    """A (29) plan walks one step of O(v1, alpha(v_f)) and one of O(v2, alpha(v_f)), so it can only be ok
    where both orbits satisfy every constraint (Fig. 2 says which); near v_f every entry is ok."""
    surface = library.gait(library.spec.v_f)
    feasible = {v: evaluate_orbit(surface.surface, v, params=library.params, settings=library.settings).feasible
                for v in library.speeds}
    ok_pairs = 0
    for v1, v2 in library.spec.same_surface_pairs():
        entry = library.same_surface_entry(v1, v2)
        assert entry["status"] == "Solve_Succeeded", (v1, v2, entry["status"])
        if entry["ok"]:
            assert feasible[v1] and feasible[v2], (v1, v2)
            ok_pairs += 1
    assert library.same_surface_entry(0.30, 0.25)["ok"] and library.same_surface_entry(0.25, 0.30)["ok"]
    assert ok_pairs >= 1


def test_every_shipped_entry_carries_what_composing_needs(library):
    """Schema 3: every gait and found connection has its surface's table, every same-surface pair its stored plan
    and ramp, so that no plan the library answers runs the CasADi model (tests/transitions/test_tables.py checks
    the numbers)."""
    from gaitlib.transitions.tables import TABLE_DEGREE

    tables = [library.gait(v).table for v in library.speeds] + [
        library.connection(a, b).table for a, b in library.spec.connection_pairs() if library.has_connection(a, b)]
    assert all(t is not None and t.series.shape[1] == TABLE_DEGREE + 1 for t in tables)
    assert max(t.error for t in tables) < 1e-9
    assert all(library.gait(v).table.orbit(u) is not None for v in library.speeds for u in library.speeds)
    for v1, v2 in library.spec.same_surface_pairs():
        for method in ("same_surface", "ramp"):
            assert library.has_stored_plan(method, v1, v2), (method, v1, v2)
            assert library.stored_plan(method, v1, v2).n_transition_steps == library.spec.steps


FINAL_ORBIT_TOL = 1e-8  # [m/s] z2+ after the last impact vs O(v2): an equality of the optimal NLP


def test_every_shipped_optimal_transition_is_walkable_and_was_replayed(library):
    """The shipped library stores the optimal transition of every ordered grid pair, each walkable in the model
    (converged, every constraint on the fine grid), on O(v2) at the end, in the grid's envelope, with the MuJoCo
    verdict of exactly that plan."""
    spec = library.spec
    assert len(spec.optimal_pairs()) == 240
    for v1, v2 in spec.optimal_pairs():
        _, info = library.optimal_steps(v1, v2)
        assert info["ok"] and not info["violations"] and info["envelope"] == spec.envelope, (v1, v2, info["status"])
        plan = library.stored_plan("optimal", v1, v2)
        assert plan.ok and plan.J2 == info["J2"] and plan.final_orbit_residual <= FINAL_ORBIT_TOL, (v1, v2)
        assert library.stored_verdict(plan) is not None, (v1, v2)


def test_best_answers_a_plan_that_failed_its_replay_only_if_every_walkable_candidate_did(library):
    """Over every grid pair: best is walkable, and a plan whose stored verdict failed only when every walkable
    candidate's did, and every plan it answers carries its stored verdict (the validation replays every plan the
    library answers at its N, the least-J2 grid chains that "connecting" falls back to among them)."""
    planner = Planner(library)
    chosen = set()
    for v1 in library.speeds:
        for v2 in library.speeds:
            if v1 == v2:
                continue
            best = planner.plan(v1, v2, steps=library.spec.steps, method="best")
            chosen.add(best.method)
            verdict = library.stored_verdict(best)
            assert best.ok, (v1, v2)
            assert verdict is not None, (v1, v2, best.method, best.chain)
            if not verdict.passed:
                assert best.warnings[-1].endswith("every walkable candidate failed its MuJoCo replay"), (v1, v2)
    assert "optimal" in chosen


def test_the_shipped_library_opened_lazily_serves_the_same_arrays_and_plans(library):
    """A lazy open (what the service does) decodes only what it is asked for, and what it decodes is bit for bit
    what the eager open holds; a plan composed from it is the same plan."""
    from gaitlib.library.reader import OrbitLibrary

    lazy = OrbitLibrary.open(default_library_path(), params=BipedParams(), settings=GaitSettings(), lazy=True)
    held = {name for arrays in lazy._data.values() for name in arrays if name in arrays._held}
    total = sum(len(a) for a in lazy._data.values())
    assert held <= {"speed", "v", "v_next", "v1", "v2"}  # the index arrays only (speeds and pairs of each kind)
    a = Planner(library).plan(0.2, 0.3, steps=3, method="optimal")
    b = Planner(lazy).plan(0.2, 0.3, steps=3, method="optimal")
    assert a.J2 == b.J2 and [s.duration for s in a.steps] == [s.duration for s in b.steps]
    assert sum(x.held for x in lazy._data.values()) < total  # one plan reads its own group only
    for group, arrays in library._data.items():
        assert list(lazy._data[group]) == list(arrays), group
        for name, value in arrays.items():
            got = lazy._data[group][name]
            assert got.dtype == value.dtype and got.shape == value.shape, (group, name)
            assert np.array_equal(got, value, equal_nan=value.dtype.kind == "f"), (group, name)
    assert lazy.validation is not None and library.validation is not None
    assert lazy.validation_summary() == library.validation_summary()


def test_stored_fidelity_steps_carry_the_roles_the_replay_walked(library):
    """Each stored step figure is labelled as the live verdict labels it: a plan's N + 2 steps (one of the initial
    orbit, N transition steps, one of the final orbit) and the extra steps of its final orbit; a gait's all "gait"."""
    from gaitlib.mujoco import validate

    n = library.spec.steps
    extra = library.validation.spec.extra_steps
    stored = library.verdict(0.30, 0.25, "same_surface")
    roles = [s["role"] for s in stored.fidelity["steps"]]
    assert roles == ["initial_orbit", *["transition"] * n, *["final_orbit"] * (1 + extra)]
    plan = Planner(library).plan(0.30, 0.25, steps=n, method="same_surface")
    live = validate(plan, steps=len(plan.steps) + extra)
    assert [s.role for s in live.completed] == roles
    assert {s["role"] for s in library.verdict(0.20, 0.20, "gait").fidelity["steps"]} == {"gait"}
