"""The runtime controller of a plan (gaitlib.control.PlanController): it walks the plan on the pinned model with its
impacts, switching at the guard (8) or at a contact flag, holds the final orbit, reads the served JSON, and refuses
what is not its plan or its robot. (The MuJoCo replays, which it drives, are tested in tests/mujoco.)"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _model_walk import DT, walk

from gaitlib import BipedParams, InvalidInputError, Planner, controller_functions, open_default_library, symbolic_model
from gaitlib.control import ControllerState, PlanController
from gaitlib.runs import predictions_of

DURATION_REL = 0.01  # [-] a step's duration in the model run against the plan's prediction
OTHER_ROBOT = dataclasses.replace(BipedParams(), foot_length=0.24, name="other")


@pytest.fixture(scope="module")
def library():
    return open_default_library()


@pytest.fixture(scope="module")
def plan(library):
    return Planner(library).plan(0.20, 0.25, method="same_surface")


@pytest.mark.parametrize("sensor", [False, True], ids=["guard", "contact_flag"])
def test_controller_walks_the_plan_on_the_model_in_the_predicted_step_durations(plan, sensor):
    steps = len(plan.steps) + 2  # the plan, and one step of its final orbit held after it
    ctrl = PlanController(plan, dt=DT)
    ended = walk(plan, ctrl, steps, sensor=sensor)
    assert [k for k, _ in ended] == list(range(steps - 1))
    predicted = [s.duration for s in plan.steps] + [plan.steps[-1].duration]
    for (k, duration), want in zip(ended, predicted, strict=True):
        assert duration == pytest.approx(want, rel=DURATION_REL), (k, duration, want)
    state = ctrl.state
    assert state.step == steps - 1 and state.role == "final_orbit" and state.stance == (steps - 1) % 2
    assert state.time_in_step == 0.0 and not state.lifted  # the step has just begun


def test_controller_torques_are_those_of_17_on_the_running_step(plan):
    ctrl = PlanController(plan, dt=DT)
    _, params, q, dq = predictions_of(plan, len(plan.steps))
    u = ctrl.torques(q, dq)
    step = plan.steps[0]
    fn = controller_functions(symbolic_model(params)).control
    want = fn(q, dq, step.surface.alpha, step.surface.z1_plus, step.surface.z1_minus, step.profile(0.0),
              step.epsilon)
    np.testing.assert_array_equal(u, np.array(want[0]).ravel())
    state = ctrl.state
    assert isinstance(state, ControllerState) and len(state.y2) == params.n_outputs == len(state.dy2)
    assert state.tau == pytest.approx(0.0, abs=1e-12) and state.v_d == step.profile(0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.step = 3  # type: ignore[misc]


def test_after_the_plan_the_final_orbit_is_held(plan):
    ctrl = PlanController(plan, dt=DT)
    n = ctrl.n_steps
    assert n == len(plan.steps)
    last = plan.steps[-1]
    for k in (n, n + 5):
        held = ctrl.step_at(k)
        assert held.role == "final_orbit" and held.surface == last.surface
        assert [held.v_d(s) for s in (0.0, 0.3, 10.0)] == [last.profile.v_end] * 3


def test_served_json_runs_as_the_plan(plan, tmp_path):
    served = {**plan.to_dict(), "schema_version": "1.0", "ok": plan.ok, "source": "library",
              "requested_method": "same_surface", "n_transition_steps": plan.n_transition_steps}
    served = json.loads(json.dumps(served))
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(served))
    _, _, q, dq = predictions_of(plan, len(plan.steps))
    runs = [PlanController(p, BipedParams(), dt=DT) for p in (plan, served, path)]
    u = [c.torques(q, dq) for c in runs]
    np.testing.assert_array_equal(u[0], u[1])
    np.testing.assert_array_equal(u[0], u[2])
    robot = tmp_path / "robot.json"
    BipedParams().to_file(robot)
    np.testing.assert_array_equal(PlanController(served, robot, dt=DT).torques(q, dq), u[0])
    with pytest.raises(InvalidInputError, match="schema_version must be 1.x"):
        PlanController({**served, "schema_version": "2.0"}, dt=DT)


def test_a_gait_is_run_as_its_orbit(library):
    gait = library.gait(0.25)
    ctrl = PlanController(gait, dt=DT)
    assert ctrl.n_steps == 1 and ctrl.step_at(7).surface == gait.orbit.surface
    assert ctrl.step_at(0).v_d(0.4) == pytest.approx(0.25)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"robot": OTHER_ROBOT}, "the plan is for robot 'default'"),
    ({"dt": 0.0}, "dt must be a finite number > 0"),
    ({"dt": float("nan")}, "dt must be a finite number > 0"),
    ({"floor_tolerance": -1.0}, "floor_tolerance must be"),
    ({"robot": 3}, "robot must be a BipedParams or the path"),
])
def test_bad_arguments_are_refused_naming_them(plan, kwargs, message):
    args = {"dt": DT, **kwargs}
    with pytest.raises(InvalidInputError, match=message):
        PlanController(plan, **args)


@pytest.mark.parametrize("bad", [{"v1": 0.2}, "no such plan.json", 3.0])
def test_what_is_not_a_plan_is_refused(bad):
    with pytest.raises(InvalidInputError):
        PlanController(bad, dt=DT)
