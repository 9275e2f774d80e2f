"""The full-order simulation (9) + (17) through impacts (8), (6) of a robot with a torso (nq = 6): the dm_control
walker imported from its own walker.xml. Its optimal gait of (26) at 0.3 m/s, simulated full-order from the
orbit's post-impact state, is periodic and walks what the reduced model predicts (the orbit's period and J1); its
full-order Poincare map is stable; plot_plan draws it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gaitlib import Biped, BipedParams, InvalidInputError
from gaitlib.hzd.surface import Surface, alpha_shape
from gaitlib.optimization.gait import GaitSolution, solve_gait
from gaitlib.plotting import plan_trace, plot_plan
from gaitlib.robots import from_mjcf, walker_xml
from gaitlib.simulation.closed_loop import Simulation, simulate, simulate_passive
from gaitlib.simulation.poincare import poincare_eigenvalues

pytest.importorskip("dm_control")  # walker.xml ships with dm_control

SPEED = 0.3  # [m/s]
N_STEPS = 5
# The integrator runs at rtol = atol = 1e-10 per step (simulate's default); over a step of ~300 integrator steps
# its global error stays within ~100x that, and the reset (6) and the guard's location (8) carry it over with
# O(1) factors: 1e-10 * 100 * 10 = 1e-7 in the post-impact state, the step duration and z2. Observed on the
# walker: 4.5e-11 (state), 2.0e-12 s (duration), 1.1e-12 m/s (z2+).
STATE_TOL = 1e-7  # [rad], [rad/s] post-impact state of step k + 1 vs step k's, and the first vs the fixed point
PERIOD_TOL = 1e-7  # [s] step duration vs the orbit's period
# The effort is the (nx + 1)-th state of the ODE (the integral of u^T u), so it carries the same relative error;
# the orbit's effort is the reduced model's quadrature on the NLP's grid. Observed 3.7e-11 relative.
EFFORT_REL_TOL = 1e-6
STEP_LENGTH_TOL = 1e-7  # [m] (observed 1.8e-13)
OUTPUT_TOL = 1e-6  # [rad] |y2| on the orbit (observed 1.6e-11)
MULTIPLIER_REL_TOL = 1e-4  # the PZ multiplier among the Poincare eigenvalues (observed 2.7e-6; 1e-5 on the default)
ENERGY_REL_TOL = 1e-6  # zero-torque pinned motion without joint damping conserves T + V


@pytest.fixture(scope="module")
def walker() -> BipedParams:
    return from_mjcf(walker_xml())


@pytest.fixture(scope="module")
def walker_gait(walker: BipedParams) -> GaitSolution:
    sol = solve_gait(SPEED, params=walker)
    assert sol.found, sol.reason
    assert sol.alpha.shape == alpha_shape(6) == (5, 7)
    return sol


@pytest.fixture(scope="module")
def walker_on_orbit(walker_gait: GaitSolution) -> Simulation:
    o = walker_gait.orbit
    sim = simulate(walker_gait, o.reset.q_plus, o.reset.dq_plus_per_z2 * o.z2_minus, steps=N_STEPS)
    assert sim.completed, sim.reason
    return sim


def test_passive_motion_of_a_torso_robot_conserves_energy_without_damping(walker: BipedParams) -> None:
    """The six-joint pinned model with u = 0 (the walker without its joint damping, which would dissipate)."""
    p = dataclasses.replace(walker, hip_damping=0.0, knee_damping=0.0, ankle_damping=0.0)
    q0 = np.array([0.1, 0.2, -0.2, 0.1, -0.3, 0.2])
    dq0 = np.array([0.5, -1.0, 2.0, 1.0, -1.5, 3.0])
    run = simulate_passive(q0, dq0, 0.5, p)
    assert run.q.shape[1] == run.dq.shape[1] == 6
    biped = Biped(p)
    E = np.array([sum(biped.energy(q, dq)) for q, dq in zip(run.q, run.dq, strict=True)])
    assert np.max(np.abs(E - E[0])) <= ENERGY_REL_TOL * abs(E[0])


def test_shapes_of_another_robot_are_refused_naming_the_robots(walker: BipedParams) -> None:
    with pytest.raises(InvalidInputError, match=r"q0 must have shape \(6,\)"):
        simulate_passive(np.zeros(5), np.zeros(5), 0.1, walker)
    torso_free = Surface(np.zeros(alpha_shape(5)), -0.1, 0.1)  # a surface of a robot without a torso
    with pytest.raises(InvalidInputError, match=r"alpha is 4 x 7, but this robot \(nq = 6\) has alpha 5 x 7"):
        simulate(torso_free, np.zeros(6), np.zeros(6), v_d=SPEED, params=walker)


@pytest.mark.slow
def test_walker_gait_is_periodic_in_the_full_order_model(walker_on_orbit: Simulation,
                                                         walker_gait: GaitSolution) -> None:
    o = walker_gait.orbit
    sim = walker_on_orbit
    assert sim.q.shape[1] == sim.dq.shape[1] == sim.u.shape[1] == 6 and sim.y2.shape[1] == 5
    x_plus = [np.concatenate([o.reset.q_plus, o.reset.dq_plus_per_z2 * o.z2_minus])]
    x_plus += [np.concatenate([imp.q_plus, imp.dq_plus]) for imp in sim.impacts]
    for k in range(N_STEPS):
        np.testing.assert_allclose(x_plus[k + 1], x_plus[k], rtol=0.0, atol=STATE_TOL, err_msg=f"step {k}")
    np.testing.assert_allclose(sim.z2_plus, o.z2_plus, rtol=0.0, atol=STATE_TOL)
    np.testing.assert_allclose(sim.z2_minus, o.z2_minus, rtol=0.0, atol=STATE_TOL)
    assert float(np.max(sim.max_output_error)) < OUTPUT_TOL  # it stays on PZ


@pytest.mark.slow
def test_walker_steps_last_and_cost_what_the_reduced_model_predicts(walker_on_orbit: Simulation,
                                                                     walker_gait: GaitSolution) -> None:
    o = walker_gait.orbit
    sim = walker_on_orbit
    np.testing.assert_allclose(sim.step_durations, o.period, rtol=0.0, atol=PERIOD_TOL)
    np.testing.assert_allclose(sim.step_efforts, o.effort, rtol=EFFORT_REL_TOL)
    np.testing.assert_allclose(sim.step_lengths, walker_gait.surface.step_length, rtol=0.0, atol=STEP_LENGTH_TOL)
    assert sim.J() == pytest.approx(o.J1, rel=EFFORT_REL_TOL)


@pytest.mark.slow
def test_walker_full_order_poincare_map_is_stable(walker_gait: GaitSolution) -> None:
    ev = poincare_eigenvalues(walker_gait)
    assert ev.shape == (12,)  # 2 nq
    assert np.all(np.abs(ev) < 1.0), np.abs(ev)
    pz = walker_gait.orbit.multiplier
    assert np.min(np.abs(ev - pz)) <= MULTIPLIER_REL_TOL * abs(pz), (pz, ev)


@pytest.mark.slow
def test_plot_plan_draws_a_walker_gait(walker_gait: GaitSolution, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    trace = plan_trace(walker_gait, steps=2)
    assert trace.u.shape[1] == 6 and trace.torso_top is not None
    # the torso drawn is the model's: its top torso_length from the hip in every sample
    hip = trace.points[:, 4, :]
    length = np.linalg.norm(trace.torso_top - hip, axis=1)
    np.testing.assert_allclose(length, walker_gait.params.torso_length, rtol=1e-12)
    png = tmp_path / "walker.png"
    plot_plan(walker_gait, png, steps=2)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
