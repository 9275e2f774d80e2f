"""The plans checked in an independent physics engine (MuJoCo): the MJCF against the model, closed-loop replays.

The replays are real MuJoCo runs of the shipped library's gaits and plans (no mocks); they take about a
second of computation per 15-25 s of motion here, so the 20-step walks are marked slow.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
from _pinocchio_model import OTHER_PARAMS

from gaitlib import Biped, BipedParams, InvalidInputError, Planner, TransitionPlan, ramp_plan, symbolic_model
from gaitlib.library import open_default_library
from gaitlib.mujoco import (
    ReplayOptions,
    Verdict,
    build_model,
    predictions_of,
    replay,
    reroot,
    validate,
)
from gaitlib.mujoco.mjcf import SITE_NAMES

SEED = 20240612
N_STATES = 12
DYN_TOL = 1e-9  # MuJoCo vs gaitlib mass matrix and bias forces, absolute (observed ~6e-14)
KIN_TOL = 1e-12  # [m] site positions vs gaitlib's named points
REROOT_TOL = 1e-12  # [m], [m/s], [J] the physical state before and after re-rooting

ENERGY_REL = 0.05  # the bound on each step's effort against the prediction [-]
PITCH_MAX = 1e-2  # [rad] the bound on the stance-foot pitch
ORBIT_REL = 0.01  # the steps after a plan on the final orbit: duration and pre-impact speed within this [-]

PARAM_SETS = [BipedParams(), OTHER_PARAMS]
PARAM_IDS = ["default", "other"]


@pytest.fixture(scope="module")
def library():
    return open_default_library()


def _full_mass_matrix(m: mujoco.MjModel, d: mujoco.MjData, out: np.ndarray) -> None:
    """Dense M; MuJoCo 4 takes (m, d, out), MuJoCo 3 (m, out, d.qM)."""
    if hasattr(d, "qM"):
        mujoco.mj_fullM(m, out, d.qM)
    else:
        mujoco.mj_fullM(m, d, out)


def _random_floating_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    qf = np.concatenate([rng.uniform(-1.0, 1.0, 2), rng.uniform(-0.6, 0.6, 6)])
    return qf, rng.uniform(-2.0, 2.0, 8)


# --------------------------------------------------------------------------------------------------- MJCF
@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
def test_mujoco_mass_matrix_and_bias_forces_equal_the_model(params):
    """MuJoCo's CRBA and RNE on the MJCF give gaitlib's floating-base M (D1) and C dq + G at random states."""
    m = build_model(params)
    d = mujoco.MjData(m)
    sym = symbolic_model(params)
    rng = np.random.default_rng(SEED)
    M = np.zeros((m.nv, m.nv))
    for _ in range(N_STATES):
        qf, dqf = _random_floating_state(rng)
        d.qpos[:], d.qvel[:] = qf, dqf
        mujoco.mj_forward(m, d)
        _full_mass_matrix(m, d, M)
        np.testing.assert_allclose(M, np.array(sym.M_fb(qf)), rtol=0, atol=DYN_TOL)
        np.testing.assert_allclose(d.qfrc_bias, np.array(sym.h_fb(qf, dqf)).ravel(), rtol=0, atol=DYN_TOL)


@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
def test_mjcf_total_mass_is_the_robots(params):
    m = build_model(params)
    assert float(np.sum(m.body_mass)) == pytest.approx(params.total_mass, rel=0, abs=1e-12)


@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
def test_mjcf_sites_are_the_models_named_points(params):
    m = build_model(params)
    d = mujoco.MjData(m)
    biped = Biped(params)
    rng = np.random.default_rng(SEED)
    for _ in range(N_STATES):
        q = rng.uniform(-0.6, 0.6, 5)
        d.qpos[:] = np.concatenate([[0.0, 0.0, 0.0], q])
        mujoco.mj_kinematics(m, d)
        points = biped.points(q)
        for name in SITE_NAMES:
            if name == "stance_sole":
                continue
            np.testing.assert_allclose(d.site(name).xpos[[0, 2]], points[name], atol=KIN_TOL, err_msg=name)


def test_rerooting_keeps_the_physical_state():
    """Re-rooting at the swing foot moves no point and changes no velocity nor energy."""
    m = build_model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(SEED)
    qf, dqf = _random_floating_state(rng)
    d.qpos[:], d.qvel[:] = qf, dqf
    mujoco.mj_forward(m, d)
    before = {n: d.site(n).xpos.copy() for n in SITE_NAMES}
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("hip").id, vel, 0)
    hip_vel = vel[3:].copy()
    mujoco.mj_energyPos(m, d)
    mujoco.mj_energyVel(m, d)
    energy = d.energy.copy()
    reroot(m, d)
    swapped = {"stance": "swing", "swing": "stance"}
    for name, x in before.items():
        side, _, rest = name.partition("_")
        other = f"{swapped[side]}_{rest}" if side in swapped else name
        np.testing.assert_allclose(d.site(other).xpos, x, atol=REROOT_TOL, err_msg=name)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("hip").id, vel, 0)
    np.testing.assert_allclose(vel[3:], hip_vel, atol=REROOT_TOL)
    mujoco.mj_energyPos(m, d)
    mujoco.mj_energyVel(m, d)
    np.testing.assert_allclose(d.energy, energy, atol=REROOT_TOL)


# ------------------------------------------------------------------------------------------------ replays
@pytest.mark.slow
@pytest.mark.parametrize("v", [0.15, 0.20, 0.25, 0.30])
def test_optimal_gait_walks_20_steps_in_mujoco_on_its_predicted_energy(library, v):
    verdict = validate(library.gait(v), steps=20)
    assert not verdict.fell and verdict.steps_completed == 20, verdict.reason
    for s in verdict.steps:
        assert s.effort_error < ENERGY_REL, (s.index, s.effort, s.effort_predicted)
    assert verdict.max_stance_pitch < PITCH_MAX
    assert verdict.max_friction_ratio < library.params.mu
    assert verdict.early_swing_contacts == 0
    assert verdict.passed, verdict.failures()


def test_optimal_gait_walks_three_steps_in_mujoco(library):
    """The fast-path version of the 20-step walk."""
    verdict = validate(library.gait(0.25), steps=3)
    assert verdict.passed, verdict.failures()
    assert verdict.steps_completed == 3 and verdict.max_effort_error < ENERGY_REL


@pytest.mark.slow
@pytest.mark.parametrize(("v1", "v2"), [(0.15, 0.20), (0.30, 0.25)])
@pytest.mark.parametrize("method", ["ramp", "same_surface", "connecting"])
def test_library_plan_walks_in_mujoco_and_lands_on_the_final_orbit(library, v1, v2, method):
    plan = Planner(library).plan(v1, v2, method=method)
    assert plan.ok
    verdict = validate(plan, steps=len(plan.steps) + 4)
    assert verdict.passed, verdict.failures()
    final = plan.steps[-1]
    for s in verdict.steps[len(plan.steps):]:  # four more steps of the final orbit
        assert s.duration == pytest.approx(final.duration, rel=ORBIT_REL)
        assert s.effort == pytest.approx(final.effort, rel=ENERGY_REL)
        assert s.z2_minus == pytest.approx(final.z2_minus, rel=ORBIT_REL)


def _zmp_breaking_plan(library) -> TransitionPlan:
    """0.30 -> 0.05 m/s in one step on PZ_alpha(0.30): the braking ankle torque puts the ZMP ahead of the toe
    in the transition step (the shipped library's plans are all walkable, so this one is constructed)."""
    return ramp_plan(library.gait(0.30), 0.30, 0.05, steps=1)


@pytest.mark.slow
def test_plan_flagged_for_the_zmp_falls_by_foot_rotation_in_mujoco(library):
    plan = _zmp_breaking_plan(library)
    assert not plan.ok and set(plan.violations) == {"step1.zmp_front"}
    verdict = validate(plan, steps=len(plan.steps))
    assert verdict.fell and not verdict.passed
    assert "foot rotation" in verdict.reason and verdict.reason.startswith("step 1:")
    assert verdict.steps_completed == 1  # the initial-orbit step walks; the flagged step does not
    assert verdict.steps[1].max_zmp_ratio > verdict.tolerances.zmp_edge  # centre of pressure at the toe


# -------------------------------------------------------------------------------------- verdict and input
def test_verdict_round_trips_through_json(library):
    verdict = validate(library.gait(0.30), steps=2)
    again = Verdict.from_dict(json.loads(json.dumps(verdict.to_dict())))
    assert again == verdict and again.passed == verdict.passed


def test_replay_records_the_trajectory_it_judges(library):
    r = replay(library.gait(0.30), steps=2)
    n = len(r.t)
    assert r.qpos.shape == (n, 8) and r.u.shape == (n, 5) and r.points.shape == (n, len(SITE_NAMES), 2)
    assert set(np.unique(r.step_index)) == {0, 1}
    # the hip moves forward by about two step lengths
    hip = SITE_NAMES.index("hip")
    assert r.points[-1, hip, 0] - r.points[0, hip, 0] == pytest.approx(2 * library.gait(0.30).step_length, rel=0.05)


@pytest.mark.parametrize("bad", ["a plan", 3.0, None])
def test_replay_of_something_else_is_a_clear_error(bad):
    with pytest.raises(InvalidInputError, match="TransitionPlan or a gait"):
        validate(bad)


def test_plan_replay_needs_at_least_its_own_steps(library):
    plan = Planner(library).plan(0.30, 0.25, method="same_surface")
    with pytest.raises(InvalidInputError, match=rf"steps must be an integer >= {len(plan.steps)}, got 2"):
        predictions_of(plan, steps=2)


@pytest.mark.parametrize(("field", "value"), [("control_period", 0), ("max_step_time", -1.0),
                                              ("start_depth", math.nan)])
def test_bad_replay_options_name_the_field(field, value):
    with pytest.raises(InvalidInputError, match=f"ReplayOptions.{field}"):
        ReplayOptions(**{field: value})


# ------------------------------------------------------------------------------------------ command line
def test_cli_validate_passes_a_library_plan_and_writes_the_verdict(library, tmp_path, capsys):
    from gaitlib.__main__ import main

    plan_file = tmp_path / "plan.json"
    plan_file.write_text(Planner(library).plan(0.30, 0.25, method="same_surface").to_json())
    out = tmp_path / "verdict.json"
    assert main(["validate", str(plan_file), "--steps", "5", "--out", str(out)]) == 0
    assert Verdict.from_dict(json.loads(out.read_text())).passed
    assert capsys.readouterr().out.startswith("passed (5/5 steps")


def test_cli_validate_exits_1_on_a_plan_that_falls(library, tmp_path):
    from gaitlib.__main__ import main

    plan_file = tmp_path / "plan.json"
    plan_file.write_text(_zmp_breaking_plan(library).to_json())
    assert main(["validate", str(plan_file), "--steps", "3"]) == 1


@pytest.mark.parametrize(("text", "message"), [
    ('{"v1": 0.3', "is not valid JSON: Expecting"),
    ("[1, 2]", "must be a JSON object"),
    ('{"v1": 0.3, "v2": 0.25}', "it lacks method, steps, J2, final_orbit_residual"),
])
def test_cli_validate_names_what_is_wrong_with_a_malformed_plan(tmp_path, caplog, text, message):
    from gaitlib.__main__ import main

    bad = tmp_path / "plan.json"
    bad.write_text(text)
    assert main(["validate", str(bad)]) == 2
    assert message in caplog.text


def test_cli_validate_refuses_a_plan_for_other_robot_parameters(library, tmp_path, caplog):
    from gaitlib.__main__ import main

    d = Planner(library).plan(0.30, 0.25, method="same_surface").to_dict()
    d["params"] = OTHER_PARAMS.to_dict()
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps(d))
    assert main(["validate", str(bad)]) == 2
    assert "is for other robot parameters: foot_length=0.24 (expected 0.2)" in caplog.text


def test_cli_plot_and_animate_write_their_files(library, tmp_path):
    from PIL import Image

    from gaitlib.__main__ import main

    png, gif = tmp_path / "gait.png", tmp_path / "gait.gif"
    assert main(["plot", "--speed", "0.25", "--out", str(png), "--mujoco"]) == 0
    assert main(["animate", "--speed", "0.25", "--out", str(gif), "--steps", "1", "--fps", "10"]) == 0
    assert Image.open(png).size[0] > 500
    frames = Image.open(gif).n_frames
    assert frames == pytest.approx(10 * library.gait(0.25).orbit.period, abs=1.5)


def test_cli_animate_refuses_an_unknown_format(tmp_path, caplog):
    from gaitlib.__main__ import main

    assert main(["animate", "--speed", "0.25", "--out", str(tmp_path / "a.avi"), "--no-mujoco"]) == 2
    assert "must end in .gif or .mp4, got 'a.avi'" in caplog.text
