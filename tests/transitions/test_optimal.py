"""The optimal N-step transition (method "optimal"): one NLP over the whole transition.

Solved from the shipped default library's gaits, once per row in a module fixture, on three Table I rows
(0.15 -> 0.30, 0.30 -> 0.15, 0.30 -> 0.21: the rows an independent prototype of this problem was measured on),
from the u3 chain (IPOPT, tens of seconds per row: slow).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from gaitlib import BipedParams, GaitSettings, InvalidInputError, StepCommand, evaluate_orbit, simulate
from gaitlib.dynamics.model import POINT_NAMES, symbolic_model
from gaitlib.hzd.profiles import profile_state
from gaitlib.hzd.reduced import dz2
from gaitlib.hzd.surface import pz_functions, reset_map
from gaitlib.library import open_default_library
from gaitlib.planner import Planner
from gaitlib.transitions.optimal import (
    OPTIMAL_OPTIONS,
    ZMP_MARGIN,
    Envelope,
    OptimalLayout,
    OptimalTransitionProblem,
)
from gaitlib.transitions.plans import TransitionPlan

N = 3
ROWS = ((0.15, 0.30), (0.30, 0.15), (0.30, 0.21))
ROW_IDS = [f"{a:.2f}->{b:.2f}" for a, b in ROWS]
ENVELOPE = (0.15, 0.30)  # [m/s] the default library's range: the planner's default envelope
FINAL_ORBIT_TOL = 1e-8  # [m/s] z2+ after the last impact vs O(v2, alpha(v2)) (an equality of the NLP)
# (TR1) at every impact: by construction at position level, through the lifted impact equality (IPOPT tolerance
# 1e-9) at velocity level
TR1_TOL = 1e-8
# [m/s] v_d sampled on a fine grid against the envelope: certified by subdivision up to IPOPT's constraint tolerance
# (observed 1.8e-9 below 0.15 at 0.30 -> 0.15); the project's fine-grid tolerance of speed bounds
ENVELOPE_TOL = GaitSettings().tolerances.speed
J2_REL_TOL = 5e-3  # simulated J2 vs the plan's (as for u3 in test_transitions)
IMPACT_TIME_TOL = 1e-6  # [s]
# the ZMP between the NLP's 41 nodes may pass the bound imposed at them by a little (the fine-grid judge allows
# GaitSettings().tolerances.moment on the moment rows); a ratio this far past it is a constraint broken between nodes
ZMP_BETWEEN_NODES = 0.01


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner(open_default_library())


@pytest.fixture(scope="module")
def plans(planner: Planner) -> dict[tuple[float, float], dict[str, TransitionPlan]]:
    """u2 and u3 from the library, and the optimal transition solved from the u3 chain alone (the start that makes
    it never dearer than u3; the planner's on-demand solve adds both end orbits and keeps the best, and the shipped
    library stores the optimum found by continuation: tests/library/test_default_library.py)."""
    out = {}
    problem = OptimalTransitionProblem(planner.params, planner.settings, steps=N)
    env = Envelope(*ENVELOPE)
    for v1, v2 in ROWS:
        row = {m: planner.plan(v1, v2, steps=N, method=m) for m in ("same_surface", "connecting")}
        a, b = planner.gait(v1), planner.gait(v2)
        x, stats, _ = problem.solve_from(a, b, problem.start_from_plan(row["connecting"]), env)
        row["optimal"] = problem.plan(a, b, x, env, str(stats["return_status"]))
        out[(v1, v2)] = row
    return out


# the envelope's own rows: a (30) link's v_d may leave [lo, hi] (the u3 chain was not designed in it)
ENVELOPE_BLOCKS = ("vd_lo", "vd_hi", "mean_speed_lo", "mean_speed_hi")
# [scaled] every other row at the u3 start: observed <= 4.1e-3 (0.15 -> 0.30: the touch-down and lift-off rows of the
# impacts, whose slope terms (30) evaluates on its own surfaces), <= 1e-6 on 0.30 -> 0.21; the start clipped into
# the envelope broke the ZMP rows by up to 6.7
U3_START_VIOLATION = 1e-2


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_the_u3_chain_starts_the_nlp_nearly_feasible(plans, planner, v1, v2):
    """The u3 chain is a feasible point of the NLP but for the envelope (and the ~1e-3 miss of O(v2)'s z2 that a
    chain designed on the orbits' z2 can have): its start is used as it is, v_d not clipped into the envelope."""
    problem = OptimalTransitionProblem(planner.params, planner.settings, steps=N)
    a, b = planner.gait(v1), planner.gait(v2)
    p = problem.parameters(a, b, Envelope(*ENVELOPE))
    x0 = problem.lift(problem.start_from_plan(plans[(v1, v2)]["connecting"]), p)
    built = problem.built
    g = np.array(built.solver.get_function("nlp_g")(x0, p)).ravel()
    violation = np.maximum(built.lbg - g, 0.0) + np.maximum(g - built.ubg, 0.0)
    worst = {name: float(violation[i:j].max()) for name, i, j in built.blocks
             if j > i and not name.endswith(ENVELOPE_BLOCKS) and name != "final_orbit_z2"}
    assert max(worst.values()) <= U3_START_VIOLATION, sorted(worst.items(), key=lambda kv: -kv[1])[:5]


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_optimal_transition_never_costs_more_than_the_connecting_chain(plans, v1, v2):
    row = plans[(v1, v2)]
    assert row["optimal"].ok, (row["optimal"].violations, row["optimal"].status, row["optimal"].warnings)
    assert row["optimal"].J2 <= row["connecting"].J2, row["optimal"].warnings


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_optimal_transition_costs_less_than_the_one_surface_profile(plans, v1, v2):
    row = plans[(v1, v2)]
    assert row["optimal"].J2 < row["same_surface"].J2


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_optimal_transition_lands_exactly_on_the_final_orbit(plans, planner, v1, v2):
    plan = plans[(v1, v2)]["optimal"]
    assert plan.final_orbit_residual <= FINAL_ORBIT_TOL
    assert plan.steps[0].surface == planner.gait(v1).surface
    assert plan.steps[-1].surface == planner.gait(v2).surface
    assert plan.n_transition_steps == N and plan.method == "optimal"


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_every_impact_of_the_optimal_transition_lands_on_the_next_surface(plans, v1, v2):
    """(TR1) generalised: the end of every step, through the impact, is the next step's start (position and
    velocity level)."""
    plan = plans[(v1, v2)]["optimal"]
    model = symbolic_model(BipedParams())
    for a, b in zip(plan.steps[:-1], plan.steps[1:], strict=True):
        assert reset_map(model, a.surface, b.surface).invariance_residual <= TR1_TOL


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_optimal_transition_keeps_v_d_inside_its_envelope_and_continuous(plans, v1, v2):
    plan = plans[(v1, v2)]["optimal"]
    assert plan.envelope == ENVELOPE
    lo, hi = ENVELOPE
    transition = [s for s in plan.steps if s.role == "transition"]
    for s in transition:
        vd = np.array([s.profile(t) for t in np.linspace(0.0, s.profile.duration, 2001)])
        assert vd.min() >= lo - ENVELOPE_TOL and vd.max() <= hi + ENVELOPE_TOL
    ends = [plan.steps[0].profile.v_end] + [x for s in transition for x in (s.profile.v_start, s.profile.v_end)]
    ends.append(plan.steps[-1].profile.v_start)
    np.testing.assert_allclose(ends[0::2], ends[1::2], atol=1e-12)  # v_d continuous at every impact (T3)


def zmp_ratios(plan: TransitionPlan, n: int = 2001) -> list[float]:
    """max |Mz| / (L/2 Fy) of every transition step, sampled at n times of its run."""
    p, st = BipedParams(), GaitSettings()
    torque = pz_functions(symbolic_model(p)).mapped("torque", n)
    out = []
    for s in plan.steps:
        if s.role != "transition":
            continue
        t = np.linspace(0.0, s.duration, n)
        z1, z2, vd = profile_state(t, s.profile.duration, s.profile.coefficients, s.surface.z1_plus, s.z2_plus,
                                   st.epsilon)
        lam = np.array(torque(z1, z2, dz2(z2, vd, st.epsilon), s.surface.alpha, s.surface.z1_plus,
                              s.surface.z1_minus)[1])
        out.append(float(np.max(np.abs(lam[2]) / (0.5 * p.foot_length * lam[1]))))
    return out


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), ROWS, ids=ROW_IDS)
def test_optimal_transition_keeps_its_zmp_margin_inside_the_sole(plans, v1, v2):
    """The ZMP of every transition step, sampled at 2001 times, stays ZMP_MARGIN of the half-sole inside the toe and
    the heel (imposed at the NLP's nodes; between them within ZMP_BETWEEN_NODES)."""
    ratios = zmp_ratios(plans[(v1, v2)]["optimal"])
    assert len(ratios) == N
    assert max(ratios) <= 1.0 - ZMP_MARGIN + ZMP_BETWEEN_NODES, ratios


def test_zmp_margin_must_be_a_fraction_of_the_half_sole():
    for bad in (-0.1, 1.0, float("nan"), True):
        with pytest.raises(InvalidInputError, match=f"zmp_margin must be a fraction of the half-sole in \\[0, 1\\), "
                                                    f"got {bad!r}"):
            OptimalTransitionProblem(zmp_margin=bad)


@pytest.mark.slow
def test_full_order_simulation_reproduces_the_optimal_transition(plans, planner):
    plan = plans[(0.30, 0.21)]["optimal"]
    p, st = BipedParams(), GaitSettings()
    o = evaluate_orbit(planner.gait(plan.v1), plan.v1, params=p, settings=st)
    sim = simulate([StepCommand(s.surface, s.profile) for s in plan.steps], o.reset.q_plus.copy(),
                   o.reset.dq_plus_per_z2 * o.z2_minus, epsilon=st.epsilon, params=p, max_contact_violation=None,
                   record_dt=0.002)
    assert sim.completed, sim.reason
    assert sim.n_completed == N + 2
    J2_sim = sim.effort_total / (p.total_mass * p.g * sim.distance)
    assert J2_sim == pytest.approx(plan.J2, rel=J2_REL_TOL)
    np.testing.assert_allclose(sim.impact_times, np.cumsum([s.duration for s in plan.steps]), atol=IMPACT_TIME_TOL)


def test_touchdown_speed_must_be_a_positive_speed():
    assert OptimalTransitionProblem().touchdown_speed is None
    for bad in (0.0, -0.1, float("nan"), float("inf"), True, "0.2"):
        with pytest.raises(InvalidInputError, match="touchdown_speed must be a finite speed > 0"):
            OptimalTransitionProblem(touchdown_speed=bad)


@pytest.mark.slow
def test_touchdown_speed_bounds_the_landings_between_transition_steps():
    """The rows of the bound are in the NLP at the impacts between transition steps only (the last lands on O(v2));
    solved from the stored optimum of 0.15 -> 0.20 (whose first two landings' heels come down at 0.42-0.46 m/s) the
    toe and heel land no faster than the bound, and J2 is not below the stored optimum's."""
    lib = open_default_library()
    bound = 0.30
    prob = OptimalTransitionProblem(lib.params, lib.settings, steps=N, touchdown_speed=bound)
    names = [b[0] for b in prob.built.blocks if "touchdown_speed" in b[0]]
    assert names == [f"step{k}.touchdown_speed_{p}" for k in range(N - 1) for p in ("toe", "heel")]
    stored = Planner(lib).plan(0.15, 0.20, steps=N, method="optimal")
    a, b = lib.gait(0.15), lib.gait(0.20)
    env = Envelope(*lib.spec.envelope)
    x, stats, _ = prob.solve_from(a, b, prob.start_from_plan(stored), env)
    assert stats["return_status"] == "Solve_Succeeded"
    plan = prob.plan(a, b, x, env, stats["return_status"])
    assert plan.ok, plan.violations
    assert plan.J2 >= stored.J2 - 1e-6
    model = symbolic_model(lib.params)
    fns = pz_functions(model)
    for s in plan.steps[1:N]:  # the ends of the transition steps but the last
        q, psi, _ = fns.reconstruct(s.surface.z1_minus, s.surface.alpha, s.surface.z1_plus, s.surface.z1_minus)
        V = np.array(model.point_velocities(np.array(q).ravel(), np.array(psi).ravel() * s.z2_minus))
        for point in ("swing_toe", "swing_heel"):
            assert -V[1, POINT_NAMES.index(point)] <= bound + 1e-6


def test_decision_vector_layout_covers_every_entry_once():
    for n in (1, 2, 3, 10):
        L = OptimalLayout(n)
        seen = np.zeros(L.size, dtype=int)
        for k in range(n):
            for sl in ([L.q_minus(k)] if k < n - 1 else []) + [L.mid(k), L.profile_interior(k)]:
                seen[sl] += 1
            seen[L.T(k)] += 1
            if k < n - 1:
                seen[L.junction(k)] += 1
            if k > 0:
                seen[L.dq_plus(k)] += 1
        assert np.all(seen == 1), n


@pytest.mark.parametrize("envelope", [(0.3, 0.15), (0.0, 0.3), (float("nan"), 0.3), (0.15, float("inf"))])
def test_envelope_that_is_not_an_interval_of_speeds_is_rejected(envelope):
    with pytest.raises(InvalidInputError, match="envelope"):
        Envelope(*envelope)


def test_envelope_must_contain_both_speeds(planner):
    with pytest.raises(InvalidInputError, match=r"v2 = 0.3 m/s is outside the speed envelope \[0.15, 0.25\]"):
        planner.plan(0.15, 0.30, steps=N, method="optimal", envelope=(0.15, 0.25))


def test_envelope_is_refused_for_other_methods(planner):
    with pytest.raises(InvalidInputError, match="envelope applies to method 'optimal' only"):
        planner.plan(0.15, 0.30, steps=N, method="ramp", envelope=(0.15, 0.30))


def test_request_envelope_defaults_to_the_planners_range_for_optimal_only(planner):
    """The rule the service applies before it plans (or spends an on-demand slot): the default resolved, so the
    library's own envelope named or not is one request."""
    assert planner.request_envelope("optimal", None, 0.15, 0.30) == Envelope(*ENVELOPE)
    assert planner.request_envelope("optimal", [0.1, 0.4], 0.15, 0.30) == Envelope(0.1, 0.4)
    assert planner.request_envelope("best", None, 0.15, 0.30) is None
    with pytest.raises(InvalidInputError, match=r"envelope must be two speeds \[lo, hi\] in m/s, got \[0.1\]"):
        planner.request_envelope("optimal", [0.1], 0.15, 0.30)


def test_optimal_from_a_library_refuses_speeds_off_its_grid(planner):
    with pytest.raises(InvalidInputError, match=r"v1=0.155 m/s is off the grid, nearest grid speeds: 0.15 and 0.16"):
        planner.plan(0.155, 0.30, steps=N, method="optimal")


HESSIAN_REL = 1e-12  # of the largest entry: the chain rule and CasADi's symbolic Hessian agree to rounding (~1e-15)


@pytest.mark.slow
def test_optimal_transition_derivatives_equal_casadis_symbolic_ones(planner):
    """The solver's Hessian of the Lagrangian and constraint Jacobian (the chain rule through the node Functions,
    gaitlib.optimization.structured) against CasADi's of the same NLP (f, g as IPOPT sees them), at the
    orbit start and at a point off it, with multipliers drawn at random; N = 2, so one impact joins two transition
    steps (the lifted dq+)."""
    problem = OptimalTransitionProblem(planner.params, planner.settings, steps=2)
    built = problem.built
    a, b = planner.library.gait(0.20), planner.library.gait(0.25)
    p = problem.parameters(a, b, Envelope(*ENVELOPE))
    oracle = built.solver.oracle()
    xs, ps = ca.SX.sym("x", built.lbx.size), ca.SX.sym("p", p.size)
    f, g = oracle(xs, ps)[:2]
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    reference = ca.Function("reference", [xs, ps, lam_f, lam_g],
                            [ca.densify(ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), xs)[0]))])
    reference_jacobian = ca.Function("reference_jacobian", [xs, ps], [ca.densify(ca.jacobian(g, xs))])
    hessian, jacobian = built.solver.get_function("nlp_hess_l"), built.solver.get_function("nlp_jac_g")
    rng = np.random.default_rng(3)
    x_orbit = problem.lift(problem.start_from_orbit(a), p)
    for x in (x_orbit, problem.lift(x_orbit + 0.01 * rng.normal(size=x_orbit.size), p)):
        lf, lg = rng.uniform(0.5, 2.0), rng.normal(size=g.numel())
        want = np.array(reference(x, p, lf, lg))
        got = np.array(ca.densify(hessian(x, p, lf, lg)))
        assert np.abs(got - want).max() <= HESSIAN_REL * np.abs(want).max()
        want_J = np.array(reference_jacobian(x, p))
        got_J = np.array(ca.densify(jacobian(x, p)[1]))
        assert np.abs(got_J - want_J).max() <= HESSIAN_REL * np.abs(want_J).max()


def test_a_start_stopped_at_the_iteration_cap_is_continued_from_where_it_stopped(planner, monkeypatch):
    """When no start ends walkable, the least-J2 one is solved once more from its end point, with the warm-start
    settings (every start capped at 5 iterations here, so none converges)."""
    options = dataclasses.replace(OPTIMAL_OPTIONS, max_iter=5)
    problem = OptimalTransitionProblem(planner.params, planner.settings, options, steps=1)
    a, b = planner.library.gait(0.20), planner.library.gait(0.22)
    runs = []  # (x0, x, warm) of every IPOPT run, in order
    solve_from = problem.solve_from

    def recording(a_, b_, x0, env, *, warm=False):
        x, stats, wall = solve_from(a_, b_, x0, env, warm=warm)
        runs.append((np.array(x0), x, warm))
        return x, stats, wall

    monkeypatch.setattr(problem, "solve_from", recording)
    report = []
    plan = problem.solve_from_orbits(a, b, envelope=Envelope(*ENVELOPE), report=report)
    starts, restart = report[:-1], report[-1]
    assert len(starts) == 4 and not any(r.ok for r in starts)  # warm and default settings from both orbits
    k = min(range(4), key=lambda i: starts[i].J2)
    assert restart.label == f"{starts[k].label} (restarted)"
    np.testing.assert_array_equal(runs[-1][0], runs[k][1])  # from where the least-J2 start stopped
    assert runs[-1][2]  # with the warm-start settings
    assert plan.J2 == min(r.J2 for r in report)  # none walkable: the least J2 of all five, restart included
