"""Gait optimisation (26): convergence over the Table I speeds, every docs/design.md section 4 constraint re-checked
here on a fine grid from the model (not from the optimiser's own margins), J1 against an independent
quadrature, warm against cold starts, failures reported as failures, and input validation."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.integrate import simpson

from gaitlib import (
    Biped,
    GaitOptimizationError,
    GaitProblem,
    GaitSettings,
    GaitSolution,
    SolverOptions,
    bezier,
    bezier_derivative,
    impact_map,
    solve_gait,
    solve_gait_global,
    solve_gait_strict,
)
from gaitlib.experiments.fig2 import FIG2_SPEEDS
from gaitlib.hzd.outputs import actual_outputs, actual_outputs_matrix
from gaitlib.hzd.reduced import reduced_state, step_time
from gaitlib.optimization.gait import COLD_STEP_LENGTHS, N_PERTURBED, rescaled_start

# --- the problem (docs/design.md section 4) ---
CLEARANCE = 0.02  # [m] h(tau) = 0.02 sin(pi tau)
MIN_STEP_LENGTH = 0.20  # [m]
MAX_LANDING_SPEED = 0.10  # [m/s]

# --- tolerances ---
N_FINE = 801  # fine-grid points per step (>= 400)
N_KNEE_CHECK = 2001  # phases at which the served knees are checked, no tolerance
N_QUAD = 2001  # points of the independent Simpson quadrature of J1
FORCE_TOL = 1e-6  # [N] normal force, friction cone; also [N m] ZMP moments and [N s], [N m s] impulses
ANGLE_TOL = 1e-6  # [rad] knees, landing foot angle, (N1) position level
HEIGHT_TOL = 1e-4  # [m] swing toe and heel above h(tau), landing height
LENGTH_TOL = 1e-8  # [m] step length bound (IPOPT's constr_viol_tol is 1e-9)
SPEED_TOL = 1e-6  # [m/s] landing sole speed bound
INVARIANCE_TOL = 1e-6  # (N1) velocity level [rad/s]
PERIODICITY_TOL = 1e-8  # [m/s] |P(z2+) - z2+|
Z1_TOL = 1e-9  # [m] z1(q+) against the surface's z1+
MODEL_TOL = 1e-9  # trajectory torques vs the model's inverse dynamics, relative to 1 + |u|
SURFACE_TOL = 1e-9  # [rad] outputs of the reconstructed configuration vs the Bezier polynomials
J1_REL_TOL = 1e-4  # reported J1 vs independent Simpson quadrature, relative
WARM_COLD_REL_TOL = 1e-6  # J1 warm-started from a neighbour vs cold, relative
FD_REL_STEP = 1e-6  # finite-difference step of the step-to-step map, relative to z2+
MULTIPLIER_TOL = 1e-7  # |analytic - finite-difference multiplier| (multipliers here are ~1e-3)

SPEEDS = [float(v) for v in FIG2_SPEEDS]
SPEED_IDS = [f"v={v:.2f}" for v in SPEEDS]
WARM_COLD_SPEEDS = [0.29, 0.25, 0.20]  # [m/s] interior speeds, warm-started in the sweep from v + 0.01


def _at(solutions: list[GaitSolution], speed: float) -> GaitSolution:
    (sol,) = [s for s in solutions if abs(s.speed - speed) < 1e-9]
    return sol


@dataclass(frozen=True)
class FineGrid:
    """One step of a solution re-sampled on the fine grid, with quantities recomputed from :class:`Biped`."""

    sol: GaitSolution
    traj: dict[str, np.ndarray]
    lam: np.ndarray  # (n, 3) contact wrench (Fx, Fy, Mz about the sole mid-point)
    u_model: np.ndarray  # (n, 5) inverse dynamics of (q, dq, ddq)
    tau: np.ndarray  # phase recomputed from z1(q)
    toe: np.ndarray  # [m] swing toe height
    heel: np.ndarray  # [m] swing heel height

    @property
    def clearance(self) -> np.ndarray:
        return CLEARANCE * np.sin(np.pi * self.tau)


@pytest.fixture(scope="module")
def fine_grids(sweep_solutions: list[GaitSolution]) -> dict[float, FineGrid]:
    out = {}
    for sol in sweep_solutions:
        if sol.orbit is None:
            continue
        biped = Biped(sol.params)
        tr = sol.orbit.trajectory(N_FINE)
        q, dq, ddq = tr["q"], tr["dq"], tr["ddq"]
        lam = np.array([biped.contact_wrench(*x) for x in zip(q, dq, ddq, strict=True)])
        u_model = np.array([biped.inverse_dynamics(*x) for x in zip(q, dq, ddq, strict=True)])
        z1 = np.array([biped.z1(x) for x in q])
        tau = (z1 - sol.z1_plus) / (sol.z1_minus - sol.z1_plus)
        pts = [biped.points(x) for x in q]
        toe = np.array([p["swing_toe"][1] for p in pts])
        heel = np.array([p["swing_heel"][1] for p in pts])
        out[sol.speed] = FineGrid(sol=sol, traj=tr, lam=lam, u_model=u_model, tau=tau, toe=toe, heel=heel)
    return out


@pytest.fixture(params=SPEEDS, ids=SPEED_IDS)
def grid(request: pytest.FixtureRequest, fine_grids: dict[float, FineGrid]) -> FineGrid:
    if request.param not in fine_grids:
        pytest.fail(f"no orbit to re-check at {request.param} m/s")
    return fine_grids[request.param]


def _pre_impact(g: FineGrid) -> tuple[np.ndarray, np.ndarray]:
    return g.traj["q"][-1], g.traj["dq"][-1]


# ---------------------------------------------------------------------------------------------------------
# convergence and the fine-grid re-check
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_gait_optimisation_converges_at_every_speed(sweep_solutions: list[GaitSolution]) -> None:
    assert [s.speed for s in sweep_solutions] == SPEEDS
    failed = {s.speed: (s.status, s.reason) for s in sweep_solutions if not s.found}
    assert not failed, f"(26) failed at {failed}"


def test_found_solutions_report_no_violations(sweep_solutions: list[GaitSolution]) -> None:
    for s in sweep_solutions:
        if s.found:
            assert s.status == "Solve_Succeeded"
            assert s.violations == {} and s.orbit is not None and s.orbit.feasible, (s.speed, s.violations)
            assert all(m >= -FORCE_TOL for name, m in s.margins.items() if "impulse" in name), s.margins


def test_trajectory_torques_are_the_model_inverse_dynamics(grid: FineGrid) -> None:
    u = grid.traj["u"]
    err = np.abs(u - grid.u_model) / (1.0 + np.abs(grid.u_model))
    assert err.max() <= MODEL_TOL, err.max()


def test_trajectory_stays_on_the_surface(grid: FineGrid) -> None:
    """y2 = ya(q) - yd(tau) = 0 and dy2/dt = 0 along the step: the reconstruction (23) is on PZ_alpha."""
    s = grid.sol
    tr = grid.traj
    assert np.allclose(grid.tau, tr["tau"], atol=1e-12)
    H0 = actual_outputs_matrix()
    y2 = H0 @ tr["q"].T - bezier(s.alpha, grid.tau)
    dy2 = H0 @ tr["dq"].T - bezier_derivative(s.alpha, grid.tau) * tr["z2"] / s.step_length
    assert np.abs(y2).max() <= SURFACE_TOL
    assert np.abs(dy2).max() <= SURFACE_TOL * 1e2  # [rad/s]: velocities are ~1e2 times the angles' scale


def test_contact_wrench_inside_friction_cone_and_foot(grid: FineGrid) -> None:
    """(D3)-(D5) on the fine grid: Fy >= 0, |Fx| <= mu Fy, |Mz| <= (L_foot / 2) Fy."""
    p = grid.sol.params
    Fx, Fy, Mz = grid.lam.T
    margins = {
        "normal_force": Fy.min(),
        "friction": (p.mu * Fy - np.abs(Fx)).min(),
        "zmp": (0.5 * p.foot_length * Fy - np.abs(Mz)).min(),
    }
    assert all(m >= -FORCE_TOL for m in margins.values()), margins


def test_swing_toe_and_heel_clear_the_sine_profile(grid: FineGrid) -> None:
    margins = {"toe": (grid.toe - grid.clearance).min(), "heel": (grid.heel - grid.clearance).min()}
    assert all(m >= -HEIGHT_TOL for m in margins.values()), margins


def test_knees_do_not_hyperextend(grid: FineGrid) -> None:
    q = grid.traj["q"]
    assert q[:, 1].min() >= -ANGLE_TOL, f"stance knee q2 min {q[:, 1].min():.3g} rad"
    assert q[:, 3].max() <= ANGLE_TOL, f"swing knee q4 max {q[:, 3].max():.3g} rad"


@pytest.mark.slow
def test_served_knees_hold_for_every_tau_at_2001_phases(sweep_solutions: list[GaitSolution]) -> None:
    """The knee bound is certified (de Casteljau sub-curves): no tolerance at all, q2 >= 0 and q4 <= 0."""
    tau = np.linspace(0.0, 1.0, N_KNEE_CHECK)
    for sol in sweep_solutions:
        y = bezier(sol.alpha, tau)
        assert y[1].min() >= 0.0, (sol.speed, y[1].min())
        assert y[3].max() <= 0.0, (sol.speed, y[3].max())


def test_step_length_meets_its_bound(grid: FineGrid) -> None:
    sole_x = Biped(grid.sol.params).points(_pre_impact(grid)[0])["swing_sole"][0]
    assert sole_x == pytest.approx(grid.sol.step_length, abs=1e-12)
    assert sole_x >= MIN_STEP_LENGTH - LENGTH_TOL, sole_x


def test_swing_foot_lands_flat_slowly_and_moving_down(grid: FineGrid) -> None:
    """(N3) and the touch-down constraints: sole at height 0 and angle 0, |vx| <= 0.1 m/s, toe and heel
    descending."""
    q_m, dq_m = _pre_impact(grid)
    biped = Biped(grid.sol.params)
    P, V = biped.points(q_m), biped.point_velocities(q_m, dq_m)
    assert abs(P["swing_sole"][1]) <= HEIGHT_TOL
    assert abs(np.sum(q_m)) <= ANGLE_TOL  # th5 = q1 + ... + q5
    assert abs(V["swing_sole"][0]) <= MAX_LANDING_SPEED + SPEED_TOL, V["swing_sole"]
    assert V["swing_toe"][1] < 0.0 and V["swing_heel"][1] < 0.0, (V["swing_toe"], V["swing_heel"])


def test_impact_impulse_is_physical(grid: FineGrid) -> None:
    """Normal impulse >= 0, inside the friction cone, centre of pressure inside the landing foot."""
    p = grid.sol.params
    res = impact_map(Biped(p).model, *_pre_impact(grid))
    Px, Py, Pm = res.impulse
    margins = {
        "normal": Py,
        "friction": p.mu * Py - abs(Px),
        "cop": 0.5 * p.foot_length * Py - abs(Pm),
    }
    assert all(m >= -FORCE_TOL for m in margins.values()), margins


def test_trailing_foot_lifts_off(grid: FineGrid) -> None:
    """The old stance foot's toe and heel move up after the impact (seen from both frames)."""
    biped = Biped(grid.sol.params)
    res = impact_map(biped.model, *_pre_impact(grid))
    assert np.all(res.trailing_toe_heel_vy > 0.0), res.trailing_toe_heel_vy
    V = biped.point_velocities(res.q_plus, res.dq_plus)  # relabelled: the trailing foot is the new swing foot
    assert V["swing_toe"][1] == pytest.approx(res.trailing_toe_heel_vy[0], abs=1e-9)
    assert V["swing_heel"][1] == pytest.approx(res.trailing_toe_heel_vy[1], abs=1e-9)


def test_impact_lands_on_the_surface_and_closes_the_orbit(grid: FineGrid) -> None:
    """(N1) at position and velocity level, z1(q+) = z1+ and z2(q+, dq+) = z2+ of the orbit."""
    s = grid.sol
    biped = Biped(s.params)
    res = impact_map(biped.model, *_pre_impact(grid))
    z2_plus = biped.z2(res.q_plus, res.dq_plus)
    assert np.abs(actual_outputs(res.q_plus) - s.alpha[:, 0]).max() <= ANGLE_TOL
    dy2 = actual_outputs(res.dq_plus) - bezier_derivative(s.alpha, 0.0) * z2_plus / s.step_length
    assert np.abs(dy2).max() <= INVARIANCE_TOL, dy2
    assert biped.z1(res.q_plus) == pytest.approx(s.z1_plus, abs=Z1_TOL)
    assert abs(z2_plus - s.orbit.z2_plus) <= PERIODICITY_TOL, z2_plus - s.orbit.z2_plus


def test_orbit_is_periodic_and_stable(grid: FineGrid) -> None:
    s = grid.sol
    assert s.periodicity_residual <= PERIODICITY_TOL
    assert abs(s.multiplier) < 1.0, s.multiplier


def test_multiplier_is_the_derivative_of_the_step_to_step_map(grid: FineGrid) -> None:
    """P(z2+) = delta z2-(z2+), with delta = z2+/z2- of the impact recomputed from the model."""
    s = grid.sol
    o = s.orbit
    biped = Biped(s.params)
    q_m, dq_m = _pre_impact(grid)
    res = impact_map(biped.model, q_m, dq_m)
    delta = biped.z2(res.q_plus, res.dq_plus) / biped.z2(q_m, dq_m)

    def P(z2p: float) -> float:
        T = step_time(s.step_length, z2p, o.speed, o.epsilon)
        return delta * float(reduced_state(T, 0.0, z2p, o.speed, o.epsilon)[1])

    h = FD_REL_STEP * o.z2_plus
    fd = (P(o.z2_plus + h) - P(o.z2_plus - h)) / (2 * h)
    assert abs(fd - o.multiplier) <= MULTIPLIER_TOL, (fd, o.multiplier)


def test_J1_equals_independent_quadrature(grid: FineGrid) -> None:
    """J1 (25) = (1 / (m g d)) * integral of u^T u dt, here by Simpson's rule on 2001 points."""
    s = grid.sol
    p = s.params
    tr = s.orbit.trajectory(N_QUAD)
    effort = simpson(np.sum(tr["u"] ** 2, axis=1), x=tr["t"])
    J1 = effort / (p.total_mass * p.g * s.step_length)
    assert s.J1 == pytest.approx(J1, rel=J1_REL_TOL), (s.J1, J1, s.J1_nlp)


# ---------------------------------------------------------------------------------------------------------
# warm and cold starts
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("speed", WARM_COLD_SPEEDS, ids=[f"v={v:.2f}" for v in WARM_COLD_SPEEDS])
def test_sweep_optimum_is_no_worse_than_a_single_warm_or_cold_start(
    speed: float, sweep_solutions: list[GaitSolution]
) -> None:
    neighbour = _at(sweep_solutions, round(speed + 0.01, 2))
    problem = GaitProblem()
    single = [problem.solve(speed, warm_start=neighbour), problem.solve(speed)]
    best = _at(sweep_solutions, speed)
    for sol in single:
        if sol.found:
            assert best.J1 <= sol.J1 * (1 + WARM_COLD_REL_TOL), (best.J1, sol.J1)


@pytest.mark.slow
def test_no_neighbour_optimum_rescaled_and_resolved_gives_a_lower_J1(sweep_solutions: list[GaitSolution]) -> None:
    """J1 along the grid is the lower envelope of its neighbours' basins: re-solving any speed from either
    neighbour's optimum (rescaled to the speed) never beats what the sweep returned."""
    problem = GaitProblem()
    lower = []
    for i, sol in enumerate(sweep_solutions):
        for j in (i - 1, i + 1):
            if 0 <= j < len(sweep_solutions):
                nb = sweep_solutions[j]
                again = problem.solve_from(sol.speed, rescaled_start(nb, sol.speed))
                if again.found and again.J1 < sol.J1 * (1 - WARM_COLD_REL_TOL):
                    lower.append((sol.speed, nb.speed, sol.J1, again.J1))
    assert not lower, f"(speed, from neighbour, returned J1, lower J1 found): {lower}"


@pytest.fixture(scope="module")
def global_015() -> GaitSolution:
    """The multi-start solve of (26) at 0.15 m/s, where two local minima are known."""
    return solve_gait_global(0.15)


@pytest.mark.slow
def test_multistart_reports_every_start_and_keeps_the_best(global_015: GaitSolution) -> None:
    sol = global_015
    assert sol.found
    assert len(sol.starts) == len(COLD_STEP_LENGTHS) + N_PERTURBED
    found = [r for r in sol.starts if r.found]
    assert sol.n_converged == len(found) >= 1
    assert sol.J1 == pytest.approx(min(r.J1 for r in found), rel=1e-12)
    assert sol.J1_spread == pytest.approx(max(r.J1 for r in found) - min(r.J1 for r in found), abs=1e-15)
    assert all(r.iterations >= 0 and r.status for r in sol.starts)


@pytest.mark.slow
def test_multistart_finds_the_lower_of_two_minima_at_slow_speed(global_015: GaitSolution) -> None:
    """Measured: at 0.15 m/s the cold start with d = 0.25 m ends in a minimum ~6% above the one the other
    starts reach; the multi-start result is the lower one."""
    single = GaitProblem().solve(0.15)
    best = global_015
    assert single.found and best.found
    assert best.n_minima >= 2, [(r.label, r.J1) for r in best.starts]
    assert best.J1 < single.J1 * (1 - 0.01), (best.J1, single.J1)


# ---------------------------------------------------------------------------------------------------------
# failures are failures
# ---------------------------------------------------------------------------------------------------------

INFEASIBLE = GaitSettings(min_step_length=0.9)  # [m]: longer than the legs allow


@pytest.mark.slow
def test_strict_raises_with_status_when_infeasible() -> None:
    with pytest.raises(GaitOptimizationError) as info:
        solve_gait_strict(0.25, settings=INFEASIBLE)
    err = info.value
    assert isinstance(err, RuntimeError)
    assert err.status and err.status != "Solve_Succeeded"
    assert err.status in str(err)
    assert isinstance(err.result, GaitSolution) and not err.result.found
    assert err.result.status == err.status


@pytest.mark.slow
def test_non_strict_returns_not_found_with_status_when_infeasible() -> None:
    sol = solve_gait(0.25, settings=INFEASIBLE)
    assert not sol.found
    assert sol.status not in ("", "Solve_Succeeded"), sol.status
    assert sol.status in sol.reason


@pytest.mark.slow
def test_iteration_limit_is_reported_not_found() -> None:
    options = SolverOptions(max_iter=2)
    sol = solve_gait(0.25, options=options)
    assert not sol.found and sol.status == "Maximum_Iterations_Exceeded" and sol.iterations == 2
    with pytest.raises(GaitOptimizationError) as info:
        solve_gait_strict(0.25, options=options)
    assert info.value.status == "Maximum_Iterations_Exceeded"


@pytest.mark.slow
def test_optimum_that_fails_the_fine_grid_is_not_found() -> None:
    """With 9 nodes IPOPT converges to a gait whose foot dips under h(tau) between nodes: not found."""
    sol = solve_gait(0.25, settings=GaitSettings(n_nodes=9))
    assert sol.orbit is not None
    assert sol.found == (sol.status == "Solve_Succeeded" and sol.orbit.feasible)
    if sol.status == "Solve_Succeeded" and not sol.orbit.feasible:
        assert "fine-grid" in sol.reason and sol.violations == sol.orbit.violations()
    else:
        pytest.skip(f"9 nodes gave status {sol.status!r}, feasible={sol.orbit.feasible}: branch not exercised")


# ---------------------------------------------------------------------------------------------------------
# input validation
# ---------------------------------------------------------------------------------------------------------

BAD_SPEEDS = [
    pytest.param(0, id="zero"),
    pytest.param(-0.1, id="negative"),
    pytest.param(math.nan, id="nan"),
    pytest.param(math.inf, id="inf"),
    pytest.param("abc", id="string"),
    pytest.param(0.001, id="too-slow"),
    pytest.param(3.0, id="too-fast"),
]


@pytest.mark.parametrize("speed", [p.values[0] for p in BAD_SPEEDS], ids=[p.id for p in BAD_SPEEDS])
def test_bad_speed_raises_value_error_naming_speed(speed: object) -> None:
    for call in (lambda: solve_gait(speed), lambda: GaitProblem().solve(speed)):  # type: ignore[arg-type]
        with pytest.raises(ValueError, match=r"\bspeed\b") as info:
            call()
        assert repr(speed) in str(info.value)


@pytest.mark.parametrize("speed", BAD_SPEEDS)
def test_bad_speed_error_names_the_allowed_range(speed: object) -> None:
    with pytest.raises(ValueError, match=r"\bspeed\b") as info:
        solve_gait(speed)  # type: ignore[arg-type]
    assert re.search(r"\[0\.01, 2(\.0)?\]", str(info.value)), str(info.value)


BAD_SETTINGS = [
    pytest.param(GaitSettings, {"epsilon": 0.0}, "epsilon", id="epsilon-zero"),
    pytest.param(GaitSettings, {"epsilon": "fast"}, "epsilon", id="epsilon-string"),
    pytest.param(GaitSettings, {"n_nodes": 2}, "n_nodes", id="n_nodes-too-few"),
    pytest.param(GaitSettings, {"clearance": -0.02}, "clearance", id="clearance-negative"),
    pytest.param(GaitSettings, {"min_step_length": math.nan}, "min_step_length", id="step-nan"),
    pytest.param(GaitSettings, {"max_landing_speed": math.inf}, "max_landing_speed", id="landing-inf"),
    pytest.param(GaitSettings, {"n_nodes": 7.5}, "n_nodes", id="n_nodes-fraction"),
    pytest.param(GaitSettings, {"max_landing_speed": True}, "max_landing_speed", id="landing-bool"),
    pytest.param(SolverOptions, {"hessian": "newton"}, "hessian", id="hessian"),
    pytest.param(SolverOptions, {"linear_solver": "ma97"}, "linear_solver", id="ma97"),
    pytest.param(SolverOptions, {"max_iter": 0}, "max_iter", id="max_iter-zero"),
    pytest.param(SolverOptions, {"graph": "jit"}, "graph", id="graph"),
    pytest.param(SolverOptions, {"tol": -1e-8}, "tol", id="tol-negative"),
]


@pytest.mark.parametrize(("cls", "kwargs", "field"), BAD_SETTINGS)
def test_bad_settings_raise_value_error_naming_the_field(cls: type, kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        cls(**kwargs)


def test_unknown_settings_field_is_rejected_by_name() -> None:
    with pytest.raises(ValueError, match="clearence"):
        GaitSettings.from_dict({"clearence": 0.02})
