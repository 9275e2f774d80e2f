"""Full-order simulation of the hybrid system (1): (9) under (17), guard (8), reset (6), Poincare map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitlib import Biped, InvalidInputError, solve_gait, symbolic_model
from gaitlib.hzd.reduced import reduced_state, reduced_step
from gaitlib.simulation.closed_loop import Simulation, StepCommand, simulate, simulate_passive
from gaitlib.simulation.poincare import poincare_eigenvalues

SPEED = 0.3  # [m/s] the gait every test walks (docs/design.md section 5: v_f = 0.30 m/s)
N_STEPS = 10
PERTURBATION = 0.05  # [rad] added to the hip q3 and subtracted from the swing knee q4 at the start

ENERGY_REL_TOL = 1e-6  # zero-torque pinned motion conserves T + V (relative to |E(0)|)
PASSIVE_DURATION = 1.0  # [s]
OUTPUT_TOL = 1e-6  # [rad] |y2| on the orbit, 10 steps (observed ~4e-10)
Z2_TOL = 1e-8  # [m/s] z2(t) vs the closed form of (22) (observed ~1e-12)
EFFORT_REL_TOL = 1e-3  # per-step integral of u^T u vs the orbit's quadrature, i.e. J1 to 0.1%
PERIOD_TOL = 1e-7  # [s] step duration vs the orbit's period (observed ~1e-10)
Z2_PLUS_TOL = 1e-7  # [m/s] post-impact z2 vs the orbit's fixed point (observed ~1e-11)
STEP_LENGTH_TOL = 1e-7  # [m] x of the swing sole at impact vs the surface's step length
# The decay of y2 is (O2) exactly while the stance foot is held; what is left is the integrator's global
# error (rtol = atol = 1e-10 per step, <= ~100x that over a step) times the sensitivity of y2 to q
# (|d yd / d tau| |dz1/dq| / d, ~10 here): 1e-10 * 100 * 10 = 1e-7 rad, i.e. 2e-6 of the perturbation.
O2_TOL = 1e-7  # [rad] (observed ~1e-11)
CONVERGENCE_FACTOR = 10.0  # max |y2| in the last step / in the first <= this x |lambda_max|^9 (observed 1.3x)
MULTIPLIER_REL_TOL = 1e-4  # PZ multiplier among the full-order Poincare eigenvalues (observed ~1e-5)
SECTION_EIG_TOL = 1e-6  # the eigenvalue from the section (the guard is one condition) (observed ~1e-14)
DECAY_RATE_REL_TOL = 0.05  # per-step decay of max |y2| vs the dominant Poincare eigenvalue (observed 1.3%)


@pytest.fixture(scope="module")
def gait():
    sol = solve_gait(SPEED)
    assert sol.found, sol.reason
    return sol


@pytest.fixture(scope="module")
def fixed_point(gait):
    """The on-orbit post-impact state (q+, dq+)."""
    o = gait.orbit
    return o.reset.q_plus.copy(), o.reset.dq_plus_per_z2 * o.z2_minus


@pytest.fixture(scope="module")
def on_orbit(gait, fixed_point) -> Simulation:
    sim = simulate(gait, *fixed_point, steps=N_STEPS)
    assert sim.completed, sim.reason
    return sim


@pytest.fixture(scope="module")
def perturbed(gait, fixed_point) -> Simulation:
    """Hip +0.05 rad, swing knee -0.05 rad: y2(0) = (0, 0, 0.05, -0.05) rad with z1, z2, tau and the
    swing-foot angle unchanged (so dy2(0) = 0); the swing foot stays flat, 1.6 mm above the ground."""
    q0, dq0 = fixed_point
    q = q0.copy()
    q[2] += PERTURBATION
    q[3] -= PERTURBATION
    sim = simulate(gait, q, dq0, steps=N_STEPS)
    assert sim.completed, sim.reason
    return sim


@pytest.fixture(scope="module")
def eigenvalues(gait) -> np.ndarray:
    return poincare_eigenvalues(gait)


# ------------------------------------------------------------------------------------------- passive model


def test_zero_torque_pinned_motion_conserves_energy():
    # a walking-like posture and joint rates; with no torque the robot folds up, joint rates reach ~130 rad/s
    q0 = np.array([0.1, 0.2, -0.2, -0.3, 0.2])
    dq0 = np.array([0.5, -1.0, 2.0, -1.5, 3.0])
    run = simulate_passive(q0, dq0, PASSIVE_DURATION)
    biped = Biped()
    E = np.array([sum(biped.energy(q, dq)) for q, dq in zip(run.q, run.dq, strict=True)])
    assert run.t[-1] == pytest.approx(PASSIVE_DURATION)
    assert np.max(np.abs(E - E[0])) <= ENERGY_REL_TOL * abs(E[0])


# ------------------------------------------------------------------------------------------ on the orbit


def test_on_orbit_outputs_stay_on_pz(on_orbit):
    assert on_orbit.n_completed == N_STEPS
    assert np.max(on_orbit.max_output_error) <= OUTPUT_TOL
    assert np.max(np.abs(on_orbit.y2)) <= OUTPUT_TOL


def test_on_orbit_hip_velocity_follows_22(on_orbit, gait):
    o = gait.orbit
    for k in range(N_STEPS):
        sel = on_orbit.step(k)
        s = on_orbit.t[sel] - on_orbit.t[sel][0]
        _, z2 = reduced_state(s, o.surface.z1_plus, o.z2_plus, o.speed, o.epsilon)
        np.testing.assert_allclose(on_orbit.z2[sel], z2, rtol=0.0, atol=Z2_TOL)


def test_on_orbit_effort_matches_J1(on_orbit, gait):
    o = gait.orbit
    np.testing.assert_allclose(on_orbit.step_efforts, o.effort, rtol=EFFORT_REL_TOL)
    assert on_orbit.J() == pytest.approx(o.J1, rel=EFFORT_REL_TOL)


def test_on_orbit_is_periodic(on_orbit, gait):
    o = gait.orbit
    np.testing.assert_allclose(on_orbit.step_durations, o.period, rtol=0.0, atol=PERIOD_TOL)
    post_impact_z2 = [biped_z2(imp.q_plus, imp.dq_plus) for imp in on_orbit.impacts]
    np.testing.assert_allclose(post_impact_z2, o.z2_plus, rtol=0.0, atol=Z2_PLUS_TOL)
    np.testing.assert_allclose(on_orbit.z2_plus, o.z2_plus, rtol=0.0, atol=Z2_PLUS_TOL)
    np.testing.assert_allclose(on_orbit.z2_minus, o.z2_minus, rtol=0.0, atol=Z2_PLUS_TOL)
    np.testing.assert_allclose(np.diff(on_orbit.impact_times), o.period, rtol=0.0, atol=PERIOD_TOL)


def test_on_orbit_step_length_is_the_surfaces(on_orbit, gait):
    np.testing.assert_allclose(on_orbit.step_lengths, gait.surface.step_length, rtol=0.0, atol=STEP_LENGTH_TOL)
    assert on_orbit.distance == pytest.approx(N_STEPS * gait.surface.step_length, abs=N_STEPS * STEP_LENGTH_TOL)


def biped_z2(q: np.ndarray, dq: np.ndarray) -> float:
    return Biped().z2(q, dq)


# ------------------------------------------------------------------------------------- off the orbit


def test_perturbed_outputs_converge(perturbed, eigenvalues):
    """|y2| contracts over the impacts at the full-order Poincare rate: after N - 1 impacts by about
    |lambda_max|^(N-1) (0.28^9 ~ 1e-5 on the gait at 0.30 m/s), within a factor for the transient."""
    err = perturbed.max_output_error
    assert err[0] == pytest.approx(PERTURBATION, rel=1e-12)
    rho = float(np.max(np.abs(eigenvalues)))
    assert rho < 1.0
    assert err[-1] <= CONVERGENCE_FACTOR * rho ** (N_STEPS - 1) * err[0], (err[-1] / err[0], rho)


def test_perturbed_hip_velocity_converges_to_orbit(perturbed, gait):
    o = gait.orbit
    # (O1) holds whatever y2 does: within every step z2 is the closed form of (22) from that step's z2+
    for k in range(N_STEPS):
        sel = perturbed.step(k)
        s = perturbed.t[sel] - perturbed.t[sel][0]
        _, z2 = reduced_state(s, 0.0, perturbed.z2_plus[k], o.speed, o.epsilon)
        np.testing.assert_allclose(perturbed.z2[sel], z2, rtol=0.0, atol=Z2_TOL)
    assert abs(perturbed.z2_plus[1] - o.z2_plus) > 1e3 * Z2_PLUS_TOL  # the impact did feel the perturbation
    assert abs(perturbed.z2_plus[-1] - o.z2_plus) <= Z2_PLUS_TOL
    assert abs(perturbed.step_durations[-1] - o.period) <= PERIOD_TOL


def test_perturbed_first_step_decay_is_O2_closed_form(perturbed, gait):
    eps = gait.epsilon
    sel = perturbed.step(0)
    t = perturbed.t[sel]
    y0, dy0 = perturbed.y2[sel][0], perturbed.dy2[sel][0]
    expected = (y0[None, :] + (dy0 + eps * y0)[None, :] * t[:, None]) * np.exp(-eps * t)[:, None]
    np.testing.assert_allclose(perturbed.y2[sel], expected, rtol=0.0, atol=O2_TOL)


# ------------------------------------------------------------------------------------------- Poincare map


def test_poincare_eigenvalues_inside_unit_circle(eigenvalues):
    assert eigenvalues.shape == (10,)
    assert np.all(np.abs(eigenvalues) < 1.0)


def test_poincare_eigenvalues_contain_pz_multiplier(eigenvalues, gait):
    mult = gait.orbit.multiplier
    assert np.min(np.abs(eigenvalues - mult)) <= MULTIPLIER_REL_TOL * abs(mult)


def test_poincare_eigenvalues_contain_section_zero(eigenvalues):
    assert np.min(np.abs(eigenvalues)) <= SECTION_EIG_TOL


def test_perturbation_decays_at_the_dominant_poincare_rate(perturbed, eigenvalues):
    # steps 2..6: the dominant mode has taken over and |y2| (1e-3 .. 1e-6 rad) is far above the noise
    rates = perturbed.max_output_error[3:7] / perturbed.max_output_error[2:6]
    np.testing.assert_allclose(rates, np.abs(eigenvalues[0]), rtol=DECAY_RATE_REL_TOL)


# --------------------------------------------------------------------------- speed commands and failures


def test_time_varying_speed_follows_T1(gait, fixed_point):
    a, b = SPEED, -0.1  # v_d(s) = a + b s [m/s]; (T1): z2 = a + b s - b/eps + (z2+ - a + b/eps) e^{-eps s}
    ramp = lambda s: a + b * s  # noqa: E731
    cmds = [StepCommand(gait.surface, SPEED), StepCommand(gait.surface, ramp)]
    sim = simulate(cmds, *fixed_point, epsilon=gait.epsilon)
    assert sim.completed, sim.reason
    assert sim.n_steps == 2
    sel = sim.step(1)
    s = sim.t[sel] - sim.t[sel][0]
    eps = gait.epsilon
    expected = a + b * s - b / eps + (sim.z2_plus[1] - a + b / eps) * np.exp(-eps * s)
    np.testing.assert_allclose(sim.z2[sel], expected, rtol=0.0, atol=Z2_TOL)
    np.testing.assert_allclose(sim.v_d[sel], a + b * s, rtol=0.0, atol=1e-15)
    # on PZ the full-order step is the reduced one: duration, exit speed and effort of (T1)
    red = reduced_step(symbolic_model(gait.params), gait.surface, sim.z2_plus[1], ramp, eps)
    assert sim.step_durations[1] == pytest.approx(red.period, abs=PERIOD_TOL)
    assert sim.z2_minus[1] == pytest.approx(red.z2_minus, abs=Z2_PLUS_TOL)
    assert sim.step_efforts[1] == pytest.approx(red.effort, rel=EFFORT_REL_TOL)


def test_record_dt_samples_every_step_on_a_grid(gait, fixed_point, on_orbit):
    dt = 0.01
    sim = simulate(gait, *fixed_point, steps=2, record_dt=dt)
    for k in range(2):
        s = sim.t[sim.step(k)] - sim.t[sim.step(k)][0]
        np.testing.assert_allclose(np.diff(s[:-1]), dt, rtol=1e-12)  # the last sample is the impact
        assert 0.0 < s[-1] - s[-2] <= dt
    np.testing.assert_allclose(sim.impact_times, on_orbit.impact_times[:2], rtol=0.0, atol=PERIOD_TOL)
    np.testing.assert_allclose(sim.step_efforts, on_orbit.step_efforts[:2], rtol=EFFORT_REL_TOL)


def test_step_that_cannot_reach_the_guard_stops(gait, fixed_point):
    # v_d = 0: z2 decays to 0 and z1 stops at z1+ + z2+/eps, short of z1-, so the guard is never armed.
    # The contact check is off so that the time-out is what stops the step.
    sim = simulate(gait, *fixed_point, v_d=0.0, steps=3, max_step_time=1.5, max_contact_violation=None)
    assert not sim.completed
    assert "max_step_time" in sim.reason
    assert sim.n_completed == 0
    assert sim.t[-1] == pytest.approx(1.5)
    assert math.isnan(sim.step_lengths[0])


def test_contact_violation_stops_the_run(gait, fixed_point):
    # v_d = 0 asks for a hip deceleration of eps z2+ ~ 1.9 m/s^2 at once: beyond the ZMP limit
    sim = simulate(gait, *fixed_point, v_d=0.0, steps=3)
    assert not sim.completed
    assert "contact" in sim.reason
    assert sim.contact_margins["zmp"][0] < 0.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"q0": np.zeros(4)}, "q0"),
        ({"q0": np.full(5, np.nan)}, "q0"),
        ({"dq0": np.array([0.0, 0.0, np.inf, 0.0, 0.0])}, "dq0"),
        ({"dq0": "fast"}, "dq0"),
        ({"steps": 0}, "steps"),
        ({"epsilon": -8.0}, "epsilon"),
        ({"max_step_time": 0.0}, "max_step_time"),
        ({"record_dt": float("nan")}, "record_dt"),
    ],
)
def test_bad_input_raises_naming_the_argument(gait, fixed_point, kwargs, name):
    args = {"q0": fixed_point[0], "dq0": fixed_point[1], **kwargs}
    with pytest.raises(InvalidInputError, match=name) as info:
        simulate(gait, **args)
    assert isinstance(info.value, ValueError)


def test_bad_commands_raise(gait, fixed_point):
    with pytest.raises(InvalidInputError, match="v_d"):
        simulate(gait.surface, *fixed_point)  # a bare surface needs its speed
    with pytest.raises(InvalidInputError, match="commands"):
        simulate("walk", *fixed_point, v_d=SPEED)
    with pytest.raises(InvalidInputError, match="steps"):
        simulate([StepCommand(gait.surface, SPEED)], *fixed_point, steps=2)
    with pytest.raises(InvalidInputError, match="v_d"):
        StepCommand(gait.surface, float("nan"))
