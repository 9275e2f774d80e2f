"""The library's tabulated surfaces (gaitlib.transitions.tables) against the exact model they stand for, and the
plans composed from them (and from stored plans) against the reference path, which runs every step on the exact
CasADi model as before the tables (``Planner(recompute=True)``), compared by ``_plans.assert_same_plan`` (its
tolerances: the same plan to round-off).
"""

from __future__ import annotations

import numpy as np
import pytest
from _plans import assert_same_plan

from gaitlib.constraints import impact_margins
from gaitlib.dynamics.model import symbolic_model
from gaitlib.hzd.orbits import cached_reset
from gaitlib.hzd.surface import reset_map
from gaitlib.library.reader import open_default_library
from gaitlib.planner import Planner
from gaitlib.transitions.evaluation import ExactSurface
from gaitlib.transitions.tables import evaluate_tabulated, tabulate_surface

TABLE_REL = 1e-9  # a table against the model, relative to each row's scale (torques ~100 N m, forces ~100 N)
# A stored number against the same number computed here, by the same code: bit for bit on the machine that built the
# library, to rounding on another (numpy picks its SIMD code for exp, sin, cos by CPU). Measured on an AMD
# EPYC against the shipped library: at most 1.3e-15 relative to a row's scale (tables), 8.6e-16 (delta, efforts).
ROUNDING_REL = 1e-13
RESIDUAL_ABS = 1e-13  # a residual that is itself rounding (the invariance of (N1), ~1e-13..1e-11): 2.1e-14 measured


def same_to_rounding(got, want, rel: float = ROUNDING_REL) -> bool:
    """got == want to rounding: |got - want| within ``rel`` of want's scale (its largest entry for an array)."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    return got.shape == want.shape and bool(np.all(np.abs(got - want) <= rel * max(np.max(np.abs(want)), 1e-300)))
SAMPLE = 9  # the fast suite compares every SAMPLE-th ordered pair of grid speeds; the slow one every pair


@pytest.fixture(scope="module")
def library():
    return open_default_library()


@pytest.fixture(scope="module")
def fast(library):
    return Planner(library)


@pytest.fixture(scope="module")
def reference(library):
    return Planner(library, recompute=True)


def _pairs(library, method: str, every: int = 1) -> list[tuple[float, float]]:
    distinct = method in ("same_surface", "best")  # v1 == v2 is solved on demand for these
    pairs = [(a, b) for a in library.speeds for b in library.speeds if not (distinct and a == b)]
    return pairs[::every]


def _compare(fast, reference, library, method: str, steps: int, every: int) -> int:
    compared = 0
    for v1, v2 in _pairs(library, method, every):
        try:
            want = reference.plan(v1, v2, steps=steps, method=method)
        except ValueError as exc:  # refused (no chain of stored steps in so few steps): refused alike
            with pytest.raises(type(exc), match="steps must be at least|no chain"):
                fast.plan(v1, v2, steps=steps, method=method)
            continue
        assert_same_plan(fast.plan(v1, v2, steps=steps, method=method), want, (method, steps, v1, v2))
        compared += 1
    return compared


# ------------------------------------------------------------------------------------- the tables
def test_every_stored_table_is_within_its_tolerance_of_the_model(library):
    errors = [library.gait(v).table.error for v in library.speeds]
    errors += [library.connection(a, b).table.error for a, b in library.spec.connection_pairs()
               if library.has_connection(a, b)]
    assert len(errors) == len(library.speeds) + sum(library.has_connection(*p) for p in library.spec.connection_pairs())
    assert max(errors) < TABLE_REL, max(errors)


@pytest.mark.parametrize("entry", [("gait", 0.15), ("gait", 0.30), ("connection", (0.30, 0.25)),
                                   ("connection", (0.15, 0.20))])
def test_table_reproduces_the_model_at_random_states(library, entry):
    """Torques, path margins, impact margins, the reset and (TR1) of a stored table against the exact model, at
    states no table node sits on (random phase, hip velocity and acceleration)."""
    kind, key = entry
    item = library.gait(key) if kind == "gait" else library.connection(*key)
    lands_on = item.surface if kind == "gait" else library.gait(key[1]).surface
    table, model = item.table, symbolic_model(library.params)
    exact = ExactSurface(model, item.surface)
    rng = np.random.default_rng(11)
    s = item.surface
    z1 = s.z1_plus + rng.uniform(0.0, 1.0, 200) * s.step_length
    z2, dz2 = rng.uniform(0.05, 0.5, 200), rng.uniform(-1.0, 1.0, 200)
    u_ref = exact.torque(z1, z2, dz2)
    assert np.max(np.abs(table.torque(z1, z2, dz2) - u_ref)) <= TABLE_REL * np.max(np.abs(u_ref))
    h = library.settings.clearance
    ref, got = exact.path_margins(z1, z2, dz2, h), table.path_margins(z1, z2, dz2, h)
    assert got.keys() == ref.keys()
    for name in ref:
        assert abs(got[name] - ref[name]) <= 1e-7 * max(1.0, abs(ref[name])), name  # [N]: ~1e-9 relative to m g
    reset = cached_reset(model, s)
    for z2m in rng.uniform(0.05, 0.5, 5):
        ref_imp = impact_margins(model, reset, z2m, s.step_length, s.step_length, library.settings)
        got_imp = table.impact_margins(z2m, s.step_length, s.step_length, library.settings)
        assert all(abs(got_imp[k] - ref_imp[k]) <= 1e-12 * max(1.0, abs(ref_imp[k])) for k in ref_imp)
    assert same_to_rounding(table.delta, reset.delta) and same_to_rounding(table.step_length, reset.step_length)
    assert abs(table.invariance_into(None) - reset_map(model, s, lands_on).invariance_residual) <= RESIDUAL_ABS


def test_a_new_table_equals_the_stored_one(library):
    """tabulate_surface is deterministic (twice here: bit for bit), and the precompute job's table of a gait is the
    one made here (to rounding: the library may have been built on another machine)."""
    g = library.gait(0.22)
    model = symbolic_model(library.params)
    table = tabulate_surface(model, g.surface, library.settings, orbit_speeds=library.speeds)
    again = tabulate_surface(model, g.surface, library.settings, orbit_speeds=library.speeds)
    for name in ("series", "geometry", "impact", "delta", "landing", "invariance", "orbit_z2_plus", "orbit_period",
                 "orbit_J1"):
        np.testing.assert_array_equal(getattr(again, name), getattr(table, name), err_msg=name)
        got, stored = getattr(table, name), getattr(g.table, name)
        if name == "invariance":
            assert abs(got - stored) <= RESIDUAL_ABS, name
        elif np.ndim(stored) == 2:  # one row per quantity: each row within rounding of its own scale
            assert all(same_to_rounding(a, b) for a, b in zip(got, stored, strict=True)), name
        else:
            assert same_to_rounding(got, stored), name


def test_orbits_read_from_a_table_are_the_evaluated_orbits(library):
    from gaitlib.hzd.orbits import evaluate_orbit

    surface = library.gait(0.30)
    for v in (0.15, 0.22, 0.30):
        o, t = evaluate_orbit(surface, v), surface.table.orbit(v)
        assert same_to_rounding([t.z2_plus, t.period, t.J1], [o.z2_plus, o.period, o.J1])
    assert surface.table.orbit(0.225) is None  # not a grid speed: evaluated, not read


def test_batched_evaluation_equals_step_by_step(library, fast):
    """Every step of a plan evaluated at once (one basis for all phases) gives each step's own numbers."""
    plan = fast.plan(0.30, 0.25, steps=3, method="connecting")
    model = symbolic_model(library.params)
    rng = np.random.default_rng(5)
    tables = [library.gait(0.30).table, library.connection(0.30, 0.29).table, library.connection(0.29, 0.30).table,
              library.connection(0.30, 0.25).table, library.gait(0.25).table]
    assert [t.surface for t in tables] == [s.surface for s in plan.steps]
    z1 = np.array([t.surface.z1_plus + rng.uniform(0, 1, 50) * t.surface.step_length for t in tables])
    batch = (z1, rng.uniform(0.1, 0.4, z1.shape), rng.uniform(-0.5, 0.5, z1.shape))
    h = library.settings.clearance
    us, paths = evaluate_tabulated(tables, tables, batch, batch, h)
    assert paths is not None
    for k, (t, u, path) in enumerate(zip(tables, us, paths, strict=True)):
        sample = (batch[0][k], batch[1][k], batch[2][k])
        np.testing.assert_allclose(u, t.torque(*sample), rtol=1e-13, atol=1e-11)
        assert path == pytest.approx(t.path_margins(*sample, h), rel=1e-13, abs=1e-11)
        ref = ExactSurface(model, t.surface).torque(*sample)
        assert np.max(np.abs(u - ref)) <= TABLE_REL * np.max(np.abs(ref))


def test_a_table_refuses_another_clearance(library):
    from gaitlib.errors import InvalidInputError

    t = library.gait(0.25).table
    z = np.array([t.surface.z1_plus, t.surface.z1_minus])
    with pytest.raises(InvalidInputError, match="h_max"):
        t.path_margins(z, z, z, 2 * library.settings.clearance)


# ------------------------------------------------------------------------------ composed plans
def test_chain_steps_and_their_efforts_are_the_reference_ones(fast, reference, library):
    """The stored step efforts that rank the chains are the reference's (to rounding), so every chain search
    considers the same candidates in the same order."""
    got, want = fast._links(), reference._links()
    assert got.keys() == want.keys()
    for a in want:
        assert [b for b, _ in got[a]] == [b for b, _ in want[a]], a
        assert same_to_rounding([e for _, e in got[a]], [e for _, e in want[a]]), a
    for v1, v2 in _pairs(library, "connecting", 5):
        for n in (2, 3, 5):
            mine, theirs = fast.chain_candidates(v1, v2, n), reference.chain_candidates(v1, v2, n)
            assert [c for _, c in mine] == [c for _, c in theirs], (v1, v2, n)
            assert all(same_to_rounding(e, f) for (e, _), (f, _) in zip(mine, theirs, strict=True)), (v1, v2, n)


@pytest.mark.parametrize(("method", "steps"), [("ramp", 3), ("ramp", 1), ("same_surface", 3), ("connecting", 3),
                                               ("connecting", 5), ("best", 3)])
def test_fast_plans_match_the_reference_on_a_sample_of_pairs(fast, reference, library, method, steps):
    assert _compare(fast, reference, library, method, steps, SAMPLE) > 0


@pytest.mark.slow
@pytest.mark.parametrize(("method", "steps"), [("ramp", 1), ("ramp", 3), ("ramp", 5), ("same_surface", 3),
                                               ("connecting", 1), ("connecting", 2), ("connecting", 3),
                                               ("connecting", 5), ("best", 3)])
def test_fast_plans_match_the_reference_for_every_grid_pair(fast, reference, library, method, steps):
    assert _compare(fast, reference, library, method, steps, 1) > 0


@pytest.mark.slow
def test_long_ramps_and_chains_match_the_reference(fast, reference, library):
    for method in ("ramp", "connecting"):
        assert _compare(fast, reference, library, method, 10, 7) > 0


def test_stored_plans_are_the_plans_the_precompute_job_ran(library, reference):
    """A same-surface entry's stored plans are read back as the plans it ran: re-running (29)'s stored profiles, and
    the ramp of the same pair, on the exact model gives the same plans."""
    for v1, v2 in ((0.30, 0.25), (0.15, 0.30), (0.30, 0.15)):
        for method in ("same_surface", "ramp"):
            assert library.has_stored_plan(method, v1, v2)
            assert_same_plan(library.stored_plan(method, v1, v2), reference.plan(v1, v2, method=method))
    assert not library.has_stored_plan("ramp", 0.25, 0.25)  # v1 == v2: run on the tables


def test_fast_composition_runs_no_casadi_function(library, monkeypatch):
    """Composing what the library answers evaluates no CasADi Function (which is what made it slow): every
    Function call is made to fail, and every method still composes."""
    import casadi as ca

    planner = Planner(library)

    def refuse(*args, **kwargs):
        raise AssertionError("a CasADi Function was called while composing a library plan")

    monkeypatch.setattr(ca.Function, "__call__", refuse)
    monkeypatch.setattr(ca.Function, "call", refuse)
    for method in ("ramp", "same_surface", "connecting", "best"):
        for n in ((1, 3, 10) if method in ("ramp", "connecting") else (3,)):
            planner.plan(0.30, 0.26, steps=n, method=method)
