"""Transitions between walking speeds (seed sections IV-V, Table I): u1 ramp, u2 (29), u3 chained (30).

Every plan is computed from scratch (no library: (26) at every speed a plan walks, (29), the (30) links) once, by
:func:`gaitlib.experiments.table1.table1` in a module fixture, on four of the 12 rows of Table I (``ROWS``), three
controllers each. The full-order simulations run on two of them, 0.30 -> 0.25 and 0.15 -> 0.20, for each
controller; the other two, 0.15 -> 0.30 and 0.30 -> 0.15, are rows where u3 beats u2, the first two rows where it
does not, so both outcomes of the seed's ordering are pinned. The 12 rows cost 24 solves of (26) and 36 of (30)
(5.5 min of the suite on this 2-core machine); these four share their end speeds and 0.20, 0.25: 8 gaits, 12
links. The whole table is ``python -m gaitlib table1`` (the README's numbers).

The seed's orderings J2(u2) < J2(u1) and J2(u3) < J2(u2) are asserted per row; where this robot's physics
disagrees, the assertion is a strict xfail carrying the measured numbers (docs/design.md section 5: the orderings
are results to measure, not targets to tune towards).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from gaitlib import (
    BipedParams,
    GaitSettings,
    InvalidInputError,
    Simulation,
    StepCommand,
    evaluate_orbit,
    plan_transition,
    simulate,
)
from gaitlib.experiments.table1 import SEED_TABLE1, TABLE1_ROWS, Table1Result, Table1Row, table1
from gaitlib.limits import MAX_STEPS
from gaitlib.transitions.connecting import connection, optimal_gait
from gaitlib.transitions.plans import TransitionPlan, improvement

V_F = 0.30  # [m/s] the surface of u1 and u2 (docs/design.md section 5)
N = 3  # transition steps
SPEED_RANGE = (0.15, 0.30)  # [m/s] what plan_transition accepts by default

FINAL_ORBIT_TOL = 1e-8  # [m/s] u2 ends exactly on O(v2, alpha(v_f)) (T4) (observed <= 6e-13)
TR1_TOL = 1e-8  # (TR1) residual of every connecting surface used (observed <= 1.3e-9)
CONTINUITY_TOL = 1e-9  # [m/s] v_d across an impact (T3) (observed 0 for (29)/(30), ~1e-12 for the ramp)
J2_REL_TOL = 5e-3  # simulated J2 vs the plan's (observed ~1e-10 for u1/u2; 0.1-0.4% for u3, see below)
IMPACT_TIME_TOL = 1e-6  # [s] simulated impact times vs the plan's cumulated step durations (observed ~2e-10)
STEP_LENGTH_TOL = 1e-6  # [m] simulated step lengths vs the plan's (observed ~2e-12 on one surface)
OUTPUT_TOL = 1e-6  # [rad] |y2| in the simulation: the impacts land on the next surface (observed ~1e-10)
# The plan checks contact on a 401-point grid per step, the simulation at its samples (record_dt below):
# the two minima of an active margin differ by its curvature between samples.
CONTACT_TOL = 1e-3  # [N], [N m] a margin the plan claims is >= 0 may be this negative in the simulation
CONTACT_MATCH_TOL = 1e-2  # [N], [N m] a violation the plan reports is reproduced to this
CLEARANCE_TOL = 1e-4  # [m] the fine-grid height tolerance of gaitlib.settings.Tolerances
RECORD_DT = 0.002  # [s] simulation sampling (~350-700 samples per step)

CONTROLLERS = ("u1", "u2", "u3")
SIMULATED_ROWS = ((0.30, 0.25), (0.15, 0.20))
ROWS = (*SIMULATED_ROWS, (0.15, 0.30), (0.30, 0.15))  # the rows of Table I computed here (module docstring)
ROW_IDS = [f"{a:.2f}->{b:.2f}" for a, b in ROWS]

# Rows where J2(u3) >= J2(u2) was measured on this robot (7 of 12; see README "Table I on this robot" for the
# numbers, which the failing assertion also prints; two of them are in ROWS). The reason is physics, stated below.
MEASURED_U3_U2 = {(0.15, 0.20), (0.15, 0.22), (0.30, 0.25), (0.30, 0.23), (0.30, 0.21), (0.30, 0.19), (0.30, 0.17)}
U3_U2_REASON = (
    "physics of this robot, not a bug: J1 falls steeply with speed, and (29)'s ends-only conditions let it run "
    "near 0.30 m/s mid-transition, whereas the (30) chain is pinned to the intermediate orbits at every impact; "
    "u3 wins only where the start on PZ_alpha(0.30) is costly enough (README, 'Table I on this robot')"
)


def _xfail_u3(row: tuple[float, float]) -> pytest.MarkDecorator:
    return pytest.mark.xfail(strict=True, reason=f"J2(u3) >= J2(u2) measured for {row[0]} -> {row[1]}: {U3_U2_REASON}")


# --------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def table() -> Table1Result:
    """Table I: the three plans of each of ``ROWS`` (default robot and settings, v_f = 0.30, N = 3)."""
    result = table1(v_f=V_F, steps=N, rows=ROWS)
    assert result.complete, [r.errors for r in result.rows if r.errors]
    return result


def _row(table: Table1Result, v1: float, v2: float) -> Table1Row:
    for r in table.rows:
        if math.isclose(r.v1, v1) and math.isclose(r.v2, v2):
            return r
    raise KeyError((v1, v2))


def _initial_state(plan: TransitionPlan) -> tuple[np.ndarray, np.ndarray]:
    """The post-impact state of the plan's first step, on its initial orbit: O(v1, alpha(v_f)) for u1, u2,
    O(v1, alpha(v1)) for u3."""
    p, st = BipedParams(), GaitSettings()
    gait = optimal_gait(V_F if plan.method != "connecting" else plan.v1, p, st)
    o = evaluate_orbit(gait, plan.v1, params=p, settings=st)
    return o.reset.q_plus.copy(), o.reset.dq_plus_per_z2 * o.z2_minus


@pytest.fixture(scope="module")
def simulated(table: Table1Result):
    """(v1, v2, u) -> (plan, full-order Simulation of all N + 2 steps under (17)), run once each, on demand."""
    runs: dict[tuple[float, float, str], tuple[TransitionPlan, Simulation]] = {}

    def get(v1: float, v2: float, u: str) -> tuple[TransitionPlan, Simulation]:
        key = (v1, v2, u)
        if key not in runs:
            plan = _row(table, v1, v2).plans[u]
            commands = [StepCommand(s.surface, s.profile) for s in plan.steps]
            sim = simulate(commands, *_initial_state(plan), epsilon=GaitSettings().epsilon, params=BipedParams(),
                           max_contact_violation=None, record_dt=RECORD_DT)
            runs[key] = (plan, sim)
        return runs[key]

    return get


SIM_CASES = [pytest.param(a, b, u, id=f"{a:.2f}->{b:.2f}-{u}") for a, b in SIMULATED_ROWS for u in CONTROLLERS]


# ----------------------------------------------------------------------------------- u2 ends on the orbit
@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_optimal_profile_ends_exactly_on_final_orbit_of_v_f_surface(table, v1, v2):
    plan = _row(table, v1, v2).plans["u2"]
    gait = optimal_gait(V_F, BipedParams(), GaitSettings())
    target = evaluate_orbit(gait, v2)
    assert all(s.surface == gait.surface for s in plan.steps)  # every step on PZ_alpha(v_f)
    assert plan.final_orbit_residual <= FINAL_ORBIT_TOL
    assert abs(plan.steps[-1].z2_plus - target.z2_plus) <= FINAL_ORBIT_TOL  # independently of the plan's own number


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_ramp_reports_its_finite_distance_from_final_orbit(table, v1, v2):
    plan = _row(table, v1, v2).plans["u1"]
    target = evaluate_orbit(optimal_gait(V_F, BipedParams(), GaitSettings()), v2)
    assert math.isfinite(plan.final_orbit_residual) and plan.final_orbit_residual > 0.0
    assert plan.final_orbit_residual == pytest.approx(abs(plan.steps[-1].z2_plus - target.z2_plus), abs=1e-12)
    assert plan.to_dict()["final_orbit_residual"] == plan.final_orbit_residual  # reported in the result


# -------------------------------------------------------------------------------------- (30) connections
# (30) links of the Table I chains measured not found (none since 0.2: in 0.1, 0.2233 -> 0.26 m/s dipped 1.1e-4 m
# under the clearance profile between the nodes; the clearance is now also imposed at 100 phases)
CONNECTION_NOT_FOUND: dict[tuple[float, float], str] = {}
CONNECTION_CASES = [pytest.param(a, b, id=i, marks=pytest.mark.xfail(strict=True, reason=CONNECTION_NOT_FOUND[(a, b)])
                                 if (a, b) in CONNECTION_NOT_FOUND else ())
                    for (a, b), i in zip(ROWS, ROW_IDS, strict=True)]


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), CONNECTION_CASES)
def test_every_connecting_surface_used_satisfies_tr1_and_fine_grid_constraints(table, v1, v2):
    plan = _row(table, v1, v2).plans["u3"]
    speeds = [plan.v1, *plan.intermediate_speeds, plan.v2]
    assert len(speeds) == N + 1
    transition = [s for s in plan.steps if s.role == "transition"]
    for (a, b), step in zip(zip(speeds[:-1], speeds[1:], strict=True), transition, strict=True):
        c = connection(a, b, BipedParams(), GaitSettings())  # cached: the solution the chain used
        assert step.surface == c.surface and step.profile == c.profile
        assert c.tr1_residual <= TR1_TOL, (a, b, c.tr1_residual)
        assert not c.violations, (a, b, c.violations)
        assert c.found, (a, b, c.status)


# ------------------------------------------------------------------------------------ (T3) continuity
@pytest.mark.slow
@pytest.mark.parametrize("u", CONTROLLERS)
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_speed_profile_is_continuous_at_impacts(table, v1, v2, u):
    plan = _row(table, v1, v2).plans[u]
    transition = [s.profile for s in plan.steps if s.role == "transition"]
    assert len(transition) == N
    assert transition[0].v_start == pytest.approx(v1, abs=CONTINUITY_TOL)
    assert transition[-1].v_end == pytest.approx(v2, abs=CONTINUITY_TOL)
    for before, after in zip(transition[:-1], transition[1:], strict=True):
        assert after.v_start == pytest.approx(before.v_end, abs=CONTINUITY_TOL)
    # the orbit steps around the transition hold v1 and v2: continuous over all N + 2 steps
    profiles = [s.profile for s in plan.steps]
    for before, after in zip(profiles[:-1], profiles[1:], strict=True):
        assert after(0.0) == pytest.approx(before(before.duration), abs=CONTINUITY_TOL)


# ----------------------------------------------------------------------------------- full-order checks
@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2", "u"), SIM_CASES)
def test_full_order_simulation_completes_every_step_on_the_plan_surfaces(simulated, v1, v2, u):
    plan, sim = simulated(v1, v2, u)
    assert sim.completed, sim.reason
    assert sim.n_completed == len(plan.steps) == N + 2
    assert np.max(sim.max_output_error) <= OUTPUT_TOL  # (O2) held and every impact landed on the next surface


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2", "u"), SIM_CASES)
def test_full_order_simulation_reproduces_plan_J2(simulated, v1, v2, u):
    plan, sim = simulated(v1, v2, u)
    p = BipedParams()
    J2_sim = sim.effort_total / (p.total_mass * p.g * sim.distance)
    assert J2_sim == pytest.approx(plan.J2, rel=J2_REL_TOL)


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2", "u"), SIM_CASES)
def test_full_order_simulation_reproduces_plan_step_efforts(simulated, v1, v2, u):
    plan, sim = simulated(v1, v2, u)
    np.testing.assert_allclose(sim.step_efforts, [s.effort for s in plan.steps], rtol=1e-6)


_CONTACT = {"normal_force": ("normal_force",), "friction": ("friction_pos", "friction_neg"),
            "zmp": ("zmp_front", "zmp_back")}


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2", "u"), SIM_CASES)
def test_full_order_simulation_keeps_contact_where_plan_claims_it(simulated, v1, v2, u):
    """Where the plan claims a contact constraint holds in a step, the simulated stance foot keeps it; where
    the plan reports a violation, the simulation shows the same one."""
    plan, sim = simulated(v1, v2, u)
    for k in range(len(plan.steps)):
        for sim_name, plan_names in _CONTACT.items():
            reported = [plan.violations[f"step{k}.{n}"] for n in plan_names if f"step{k}.{n}" in plan.violations]
            margin = sim.contact_margins[sim_name][k]
            if reported:
                assert margin == pytest.approx(min(reported), abs=CONTACT_MATCH_TOL), (k, sim_name)
            else:
                assert margin >= -CONTACT_TOL, (k, sim_name, margin)


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2", "u"), SIM_CASES)
def test_full_order_simulation_clears_ground_where_plan_claims_it(simulated, v1, v2, u):
    plan, sim = simulated(v1, v2, u)
    for k in range(len(plan.steps)):
        if not any(f"step{k}.{n}" in plan.violations for n in ("toe_clearance", "heel_clearance")):
            assert sim.min_swing_clearance[k] >= -CLEARANCE_TOL, (k, sim.min_swing_clearance[k])


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2", "u"), SIM_CASES)
def test_full_order_simulation_lands_at_the_plan_impact_times(simulated, v1, v2, u):
    plan, sim = simulated(v1, v2, u)
    np.testing.assert_allclose(sim.impact_times, np.cumsum([s.duration for s in plan.steps]), atol=IMPACT_TIME_TOL)
    np.testing.assert_allclose(sim.step_durations, [s.duration for s in plan.steps], atol=IMPACT_TIME_TOL)


LENGTH_CASES = [pytest.param(a, b, u, id=f"{a:.2f}->{b:.2f}-{u}") for a, b in SIMULATED_ROWS for u in CONTROLLERS]


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2", "u"), LENGTH_CASES)
def test_full_order_simulation_lands_at_the_plan_step_lengths(simulated, v1, v2, u):
    plan, sim = simulated(v1, v2, u)
    np.testing.assert_allclose(sim.step_lengths, [s.step_length for s in plan.steps], atol=STEP_LENGTH_TOL)


# ----------------------------------------------------------------------------------- Table I orderings
@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_optimal_profile_costs_less_than_ramp(table, v1, v2):
    row = _row(table, v1, v2)
    assert row.J2("u2") < row.J2("u1")


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), [pytest.param(a, b, id=i, marks=_xfail_u3((a, b)) if (a, b) in MEASURED_U3_U2
                                                     else ()) for (a, b), i in zip(ROWS, ROW_IDS, strict=True)])
def test_connecting_chain_costs_less_than_optimal_profile(table, v1, v2):
    row = _row(table, v1, v2)
    assert row.J2("u3") < row.J2("u2"), f"J2(u3) = {row.J2('u3'):.5f}, J2(u2) = {row.J2('u2'):.5f}"


# ----------------------------------------------------------------------------------------- Table I data
@pytest.mark.slow
def test_table1_improvements_follow_the_seed_definition(table):
    for r in table.rows:
        assert r.improvement_u2 == pytest.approx((r.J2("u1") - r.J2("u2")) / r.J2("u1") * 100.0, rel=1e-12)
        assert r.improvement_u3 == pytest.approx((r.J2("u2") - r.J2("u3")) / r.J2("u2") * 100.0, rel=1e-12)
        assert r.ok("u2") == r.plans["u2"].ok


def test_the_rows_computed_here_are_rows_of_table1():
    assert set(ROWS) <= set(TABLE1_ROWS) and MEASURED_U3_U2 <= set(TABLE1_ROWS)
    assert {r for r in ROWS if r in MEASURED_U3_U2} == set(SIMULATED_ROWS)  # both outcomes of the ordering pinned


def test_seed_table1_percentages_match_its_own_J2_columns():
    """The copied seed rows are self-consistent (the percentages follow from the printed J2 to print rounding)."""
    assert len(SEED_TABLE1) == 12
    for r in SEED_TABLE1:
        assert improvement(r.J2_u1, r.J2_u2) == pytest.approx(r.improvement_u2, abs=0.02)
        assert improvement(r.J2_u2, r.J2_u3) == pytest.approx(r.improvement_u3, abs=0.02)


@pytest.mark.slow
def test_table1_outputs_round_trip_and_render(table, tmp_path):
    md = table.to_markdown()
    rows = [line for line in md.splitlines() if re.match(r"^\| \d\.\d\d -> \d\.\d\d \|", line)]
    assert len(rows) == len(ROWS)
    seeds = {(r.v1, r.v2): r for r in SEED_TABLE1}
    for line, seed in zip(rows, [seeds[row] for row in ROWS], strict=True):
        assert f"{seed.v1:.2f} -> {seed.v2:.2f}" in line and f"{seed.J2_u3:.4f}" in line  # the seed's numbers beside
    path = table.to_json(tmp_path / "table1.json")
    data = json.loads(path.read_text())
    assert Table1Result.from_dict(data).to_dict() == table.to_dict()
    png = table.plot(tmp_path / "table1.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------------------- serialisation
@pytest.mark.slow
@pytest.mark.parametrize("u", CONTROLLERS)
@pytest.mark.parametrize(("v1", "v2"), SIMULATED_ROWS, ids=[f"{a:.2f}->{b:.2f}" for a, b in SIMULATED_ROWS])
def test_plan_round_trips_through_dict_and_json(table, v1, v2, u):
    plan = _row(table, v1, v2).plans[u]
    d = plan.to_dict()
    assert TransitionPlan.from_dict(d).to_dict() == d
    text = plan.to_json()
    assert TransitionPlan.from_json(text).to_json() == text
    assert json.loads(text) == d


# ------------------------------------------------------------------------------------------- bad input
def _message_names(exc: pytest.ExceptionInfo, *parts: str) -> None:
    msg = str(exc.value)
    for part in parts:
        assert part in msg, (part, msg)


@pytest.mark.parametrize("arg", ["v1", "v2", "v_f"])
@pytest.mark.parametrize("value", [0.10, 0.35, -0.2, math.nan, math.inf, -math.inf])
def test_speed_outside_range_or_not_finite_is_rejected(arg, value):
    kw = {"v1": 0.30, "v2": 0.25, "v_f": V_F} | {arg: value}
    with pytest.raises(ValueError) as exc:
        plan_transition(kw.pop("v1"), kw.pop("v2"), **kw)
    assert isinstance(exc.value, InvalidInputError)
    _message_names(exc, arg, f"[{SPEED_RANGE[0]}, {SPEED_RANGE[1]}]", repr(value))


@pytest.mark.parametrize("steps", [0, MAX_STEPS + 1, 2.5, True, math.nan, -1])
def test_steps_not_an_integer_in_range_is_rejected(steps):
    with pytest.raises(ValueError) as exc:
        plan_transition(0.30, 0.25, steps=steps)
    _message_names(exc, "steps", f"[1, {MAX_STEPS}]", repr(steps))


def test_unknown_method_is_rejected():
    with pytest.raises(ValueError) as exc:
        plan_transition(0.30, 0.25, method="fastest")
    _message_names(exc, "method", "ramp", "same_surface", "connecting", "best", "'fastest'")


def test_library_that_is_not_an_orbit_library_is_rejected():
    with pytest.raises(ValueError) as exc:
        plan_transition(0.30, 0.25, library=42)
    _message_names(exc, "library", "OrbitLibrary", "int")


def test_library_path_without_a_library_is_refused(tmp_path):
    from gaitlib.errors import LibraryError

    with pytest.raises(LibraryError, match="no orbit library"):
        plan_transition(0.30, 0.25, library=tmp_path / "missing")


@pytest.mark.parametrize("rows", [[], [(0.30,)], [(0.30, 0.10)], "0.3->0.25"])
def test_table1_rejects_bad_rows_before_solving(rows):
    with pytest.raises(ValueError):
        table1(rows=rows)
