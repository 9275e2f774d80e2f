"""Gaits and plans checked in an independent physics engine (MuJoCo): closed-loop replays, verdicts, commands.

The replays are real MuJoCo runs of the shipped library's gaits and plans (no mocks); they take about a
second of computation per 15-25 s of motion here, so the 20-step walks are marked slow.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from gaitlib import BipedParams, InvalidInputError, Planner, TransitionPlan, open_default_library, ramp_plan
from gaitlib.mujoco import ReplayOptions, Verdict, predictions_of, replay, validate
from gaitlib.mujoco.mjcf import SITE_NAMES

ENERGY_REL = 0.05  # the bound on each step's effort against the prediction [-]
PITCH_MAX = 1e-2  # [rad] the bound on the stance-foot pitch
ORBIT_REL = 0.01  # the steps after a plan on the final orbit: duration and pre-impact speed within this [-]
OTHER_ROBOT = dataclasses.replace(BipedParams(), foot_length=0.24, name="other")


@pytest.fixture(scope="module")
def library():
    return open_default_library()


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


def test_the_landing_transient_is_reported_not_judged(library):
    """A plan onto O(0.15, alpha(0.30)): just after each touch-down MuJoCo's normal force undershoots while the
    ankle moment holds, so the centre of pressure sits at the heel for a few ms (the rigid impact (4) predicts
    nothing there). The verdict reports it and judges the stance phase after the landing window; a 10 ms
    window ends inside the transient, where the centre of pressure is still at the heel: reported with the physical
    part, which the foot's rotation decides, not the ratio."""
    plan = Planner(library).plan(0.30, 0.15, method="ramp")
    verdict = validate(plan, steps=len(plan.steps) + 2)
    assert verdict.passed, verdict.failures()
    assert verdict.max_landing_zmp_ratio > verdict.tolerances.zmp_edge  # at the heel while it lands
    assert verdict.max_zmp_ratio < 0.95  # never near it in single support
    assert verdict.max_stance_pitch < 1e-3  # and the foot never rotates, landing included
    short = validate(plan, steps=len(plan.steps) + 2, options=ReplayOptions(impact_window=0.01))
    assert short.physical["reported"]["max_zmp_ratio"] > short.tolerances.zmp_edge  # still at the heel
    assert short.max_stance_pitch < short.tolerances.pitch and short.passed, short.failures()


def test_a_verdict_stored_before_the_landing_ratio_reads_it_as_nan(library):
    verdict = validate(library.gait(0.30), steps=2)
    d = verdict.to_dict()
    for s in d["steps"]:
        del s["landing_zmp_ratio"]
    again = Verdict.from_dict(d)
    assert math.isnan(again.max_landing_zmp_ratio) and again.passed == verdict.passed


def test_touchdown_reset_evaluates_the_touchdown_sample_like_the_runtime_controller(library):
    """The optimal 0.15 -> 0.20 lands its first transition step heel first at 0.45 m/s. On the measured state the
    next step's first control sample (taken while MuJoCo's impact has only begun, held for a control period) is
    about 37 N m and the step over its predicted effort by more than the 5% tolerance; with the touch-down state taken
    through the impact map first (``touchdown_reset``, what ``PlanController.torques`` does at a touch-down) the first
    sample is the model's (about 8 N m) and the step within it. The replay does that by default."""
    assert ReplayOptions().touchdown_reset is True
    plan = Planner(library).plan(0.15, 0.20, steps=library.spec.steps, method="optimal")
    measured = replay(plan, len(plan.steps), options=ReplayOptions(touchdown_reset=False))
    reset = replay(plan, len(plan.steps))
    assert measured.verdict.steps[2].effort_error > ENERGY_REL
    assert reset.verdict.passed and reset.verdict.fidelity_within, reset.verdict.fidelity_failures()
    assert reset.verdict.max_effort_error < ENERGY_REL

    def first_sample(r, k):
        return float(np.linalg.norm(r.u[np.argmax(r.step_index == k)]))

    assert first_sample(reset, 2) < 0.5 * first_sample(measured, 2)
    assert first_sample(reset, 0) == first_sample(measured, 0)  # step 0 starts on the prediction either way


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
                                              ("start_depth", math.nan), ("impact_window", -0.01)])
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
    printed = capsys.readouterr().out
    assert printed.startswith("passed (5/5 steps")
    header, first_step = printed.splitlines()[1:3]  # the per-step lines under a header with their units
    assert "duration [s]" in header and "[N^2 m^2 s]" in header and "z2+ [m/s]" in header and "[rad]" in header
    assert first_step.startswith("step  0 ")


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
    d["params"] = OTHER_ROBOT.to_dict()
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps(d))
    assert main(["validate", str(bad)]) == 2
    assert "is for other robot parameters: foot_length=0.24 (expected 0.2)" in caplog.text


def test_cli_plot_and_animate_write_their_files(library, tmp_path, caplog):
    from PIL import Image

    from gaitlib.__main__ import main
    from gaitlib.plotting import ANIMATE_PROGRESS_LINES

    png, gif = tmp_path / "gait.png", tmp_path / "gait.gif"
    assert main(["plot", "--speed", "0.25", "--out", str(png), "--mujoco"]) == 0
    with caplog.at_level("INFO", logger="gaitlib.plotting"):
        assert main(["animate", "--speed", "0.25", "--out", str(gif), "--steps", "1", "--fps", "10"]) == 0
    assert Image.open(png).size[0] > 500
    frames = Image.open(gif).n_frames
    assert frames == pytest.approx(10 * library.gait(0.25).orbit.period, abs=1.5)
    # animate shows its progress: a line before the frames, then one per batch of frames, the last at the end
    messages = [r.getMessage() for r in caplog.records if r.name == "gaitlib.plotting"]
    assert any(m.startswith(f"animate: writing {frames} frames") for m in messages), messages
    done = [int(m.split()[2]) for m in messages if m.startswith("animate: frame ")]
    assert 2 <= len(done) <= ANIMATE_PROGRESS_LINES and done == sorted(done) and done[-1] == frames, messages
    assert all(f"of {frames} written" in m for m in messages if m.startswith("animate: frame ")), messages


def test_cli_animate_refuses_an_unknown_format(tmp_path, caplog):
    from gaitlib.__main__ import main

    assert main(["animate", "--speed", "0.25", "--out", str(tmp_path / "a.avi"), "--no-mujoco"]) == 2
    assert "must end in .gif or .mp4, got 'a.avi'" in caplog.text


def test_cli_animate_writes_an_mp4_whose_frames_are_the_gifs(tmp_path):
    """ffmpeg (imageio-ffmpeg's binary) writes the same animation as MP4: it decodes to the GIF's frames, each
    frame closest to the GIF frame of the same index."""
    import imageio_ffmpeg
    from PIL import Image, ImageSequence

    from gaitlib.__main__ import main

    mp4, gif = tmp_path / "gait.mp4", tmp_path / "gait.gif"
    for out in (mp4, gif):
        assert main(["animate", "--speed", "0.25", "--out", str(out), "--steps", "1", "--fps", "10"]) == 0
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(reader)
    assert meta["codec"] == "h264"
    width, height = meta["size"]
    video = [np.frombuffer(f, np.uint8).reshape(height, width, 3).astype(float) for f in reader]
    pictures = [np.asarray(f.convert("RGB"), dtype=float) for f in ImageSequence.Iterator(Image.open(gif))]
    assert len(video) == len(pictures) >= 5 and video[0].shape == pictures[0].shape
    distance = np.array([[np.abs(v - p).mean() for p in pictures] for v in video])  # [grey levels]
    assert list(distance.argmin(axis=1)) == list(range(len(video)))
    off_diagonal = distance + np.diag(np.full(len(video), np.inf))
    assert distance.diagonal().max() < 0.5 * off_diagonal.min()  # codec loss far below the motion between frames
