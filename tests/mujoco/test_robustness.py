"""The robustness figure (gaitlib.mujoco.robustness): a gait replayed in MuJoCo with the plant off its model (every
link's mass and inertia, the hip speed at one impact), judged by the verdict's physical part."""

from __future__ import annotations

import pytest

from gaitlib import BipedParams, InvalidInputError, open_default_library
from gaitlib.mujoco import ReplayOptions, robustness, scaled_plant, validate
from gaitlib.mujoco.robustness import Robustness, RobustnessCase, _survived


def test_a_scaled_plant_scales_every_link_and_keeps_the_geometry() -> None:
    p = BipedParams()
    heavy = scaled_plant(p, 1.05)
    assert heavy.total_mass == pytest.approx(1.05 * p.total_mass)
    for link in ("foot", "shin", "thigh"):
        assert heavy.inertia(link) == pytest.approx(1.05 * p.inertia(link))
    assert (heavy.foot_length, heavy.shin_length, heavy.thigh_length) == (p.foot_length, p.shin_length,
                                                                          p.thigh_length)
    assert scaled_plant(p, 1.0) is p
    with pytest.raises(InvalidInputError, match=r"ReplayOptions.plant_mass_scale must be a finite number in \[0.5,"):
        ReplayOptions(plant_mass_scale=3.0)


def test_the_figure_is_the_largest_error_survived_both_ways_and_every_smaller_one() -> None:
    cases = [RobustnessCase("mass", -0.01, True), RobustnessCase("mass", 0.01, True),
             RobustnessCase("mass", -0.02, True), RobustnessCase("mass", 0.02, False),
             RobustnessCase("speed", -0.05, True), RobustnessCase("speed", 0.05, True)]
    assert _survived(cases, "mass", (0.01, 0.02, 0.05)) == 0.01
    assert _survived(cases, "speed", (0.05, 0.10)) == 0.05  # 10% not replayed: not survived
    assert _survived(cases[2:], "mass", (0.01, 0.02)) == 0.0  # 1% not replayed
    assert Robustness.from_dict(Robustness(0.01, 0.05, tuple(cases)).to_dict()) == Robustness(0.01, 0.05, tuple(cases))


def test_a_gait_replayed_off_its_model() -> None:
    """The shipped gait at 0.20 m/s with every link 1% off and the hip speed 5% off at the first impact: the
    perturbation changes what MuJoCo measures, and the figures are what the replays' physical parts say."""
    gait = open_default_library().gait(0.20)
    steps = 3
    nominal = validate(gait, steps)
    heavy = validate(gait, steps, options=ReplayOptions(plant_mass_scale=1.01))
    assert heavy.steps[0].effort > nominal.steps[0].effort  # a heavier robot costs more
    slow = validate(gait, steps, options=ReplayOptions(entry_speed_scale=0.95))
    assert slow.steps[0].duration > nominal.steps[0].duration  # a slower entry takes longer
    r = robustness(gait, steps, mass_errors=(0.01,), speed_errors=(0.05,))
    assert [(c.kind, c.error) for c in r.cases] == [("mass", -0.01), ("mass", 0.01), ("speed", -0.05), ("speed", 0.05)]
    passed = {(c.kind, c.error): c.passed for c in r.cases}
    assert passed[("mass", 0.01)] == heavy.passed and passed[("speed", -0.05)] == slow.passed
    assert r.mass_error == (0.01 if passed[("mass", -0.01)] and passed[("mass", 0.01)] else 0.0)
    assert r.speed_error == (0.05 if passed[("speed", -0.05)] and passed[("speed", 0.05)] else 0.0)
    assert all(c.failure == "" for c in r.cases if c.passed) and all(c.failure for c in r.cases if not c.passed)
