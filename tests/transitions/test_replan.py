"""Re-planning from the measured state (gaitlib.transitions.replan, Planner.replan): on the shipped library, from a
measured z2+ or a projected post-impact (q, dq), with its refusals; and in MuJoCo, a plan pushed mid-transition and
re-planned at the next impact (slow)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gaitlib import BipedParams, InvalidInputError, Planner, open_default_library
from gaitlib.dynamics.model import symbolic_model
from gaitlib.hzd.surface import reset_map
from gaitlib.limits import MeasuredState
from gaitlib.routing import Source
from gaitlib.transitions.replan import MAX_OUTPUT_ERROR, project_state, replan

V1, V2, N = 0.15, 0.30, 3


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner(open_default_library())


@pytest.fixture(scope="module")
def plans(planner):
    return {m: planner.plan(V1, V2, steps=N, method=m) for m in ("ramp", "same_surface")}


def post_impact_state(plan, k: int, z2_plus: float) -> tuple[np.ndarray, np.ndarray]:
    """The post-impact state on step k's surface with hip speed z2_plus: q+ of the reset (24) into it, dq+ scaled."""
    r = reset_map(symbolic_model(plan.params), plan.steps[k - 1].surface, plan.steps[k].surface)
    return r.q_plus, r.dq_plus_per_z2 * (z2_plus / r.delta)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_same_surface_replan_lands_on_the_final_orbit_from_a_pushed_z2(planner, plans, k):
    plan = plans["same_surface"]
    z2 = 1.1 * plan.steps[k].z2_plus
    r = planner.replan(plan, k, {"z2_plus": z2})
    assert [s.role for s in r.steps] == ["transition"] * (N - k + 1) + ["final_orbit"]
    assert r.steps[0].z2_plus == z2  # run from the measured state
    assert r.status == {"same_surface_29": "Solve_Succeeded"}
    assert r.final_orbit_residual < 1e-9  # (T4): the last impact lands on O(v2)
    assert r.steps[-1].z2_plus == pytest.approx(plan.steps[-1].z2_plus, abs=1e-9)
    assert r.from_state is not None and r.from_state["step"] == k and r.from_state["z2_plus"] == z2
    assert r.ok, r.violations
    # v_d enters with the output error y1 = z2+ - v_d the plan had at that impact; optimised too, it costs no more
    y1 = plan.steps[k].z2_plus - plan.steps[k].profile.coefficients[0]
    assert z2 - r.steps[0].profile.coefficients[0] == pytest.approx(y1, abs=1e-12)
    free = replan(plan, {"step": k, "z2_plus": z2}, planner.gait(plan.v_f), free_start=True)
    assert free.ok and free.J2 <= r.J2 + 1e-9 and free.final_orbit_residual < 1e-9


def test_replan_from_the_planned_state_is_the_plan(planner, plans):
    """From exactly the planned z2+ (so v_d enters as planned), the re-plan of same_surface is (29) over the
    steps left, which the plan's own remaining steps solve: the same profiles to the solver's tolerance, and the
    ramp the same ramp."""
    for method, tol in (("same_surface", 1e-4), ("ramp", 1e-9)):
        plan = plans[method]
        r = planner.replan(plan, 2, plan.steps[2].z2_plus)
        for a, b in zip(r.steps, plan.steps[2:], strict=True):
            np.testing.assert_allclose(a.profile.coefficients, b.profile.coefficients, atol=tol)
            assert a.duration == pytest.approx(b.duration, abs=tol)


def test_ramp_replan_reramps_from_the_measured_speed(planner, plans):
    plan = plans["ramp"]
    r = planner.replan(plan, 2, {"z2_plus": 0.9 * plan.steps[2].z2_plus})
    assert len(r.steps) == N - 2 + 2 and r.status == {"ramp": "ok"}
    y1 = plan.steps[2].z2_plus - plan.steps[2].profile.coefficients[0]
    assert r.steps[0].z2_plus - r.steps[0].profile.coefficients[0] == pytest.approx(y1, abs=1e-12)
    assert r.steps[-2].profile.v_end == pytest.approx(V2)


def test_projected_state_gives_the_z2_it_was_made_with(planner, plans):
    plan = plans["same_surface"]
    q, dq = post_impact_state(plan, 2, 0.26)
    p = project_state(q, dq, plan.steps[2].surface, plan.params)
    assert p.z2 == pytest.approx(0.26, rel=1e-9)
    assert abs(p.tau) < 1e-6 and p.y2_max < 1e-6
    r = planner.replan(plan, 2, {"q": q.tolist(), "dq": dq.tolist()})
    assert r.steps[0].z2_plus == pytest.approx(0.26, rel=1e-9)
    assert r.from_state["y2_max"] < 1e-6


def test_request_with_from_state_routes_and_answers_the_replan(planner, plans):
    req = planner.request(V1, V2, steps=N, method="same_surface", from_state={"step": 2, "z2_plus": 0.26})
    assert req.from_state == MeasuredState(step=2, z2_plus=0.26) and req.solve_steps == 2
    assert planner.route(req).source == Source.ON_DEMAND
    assert req != dataclasses.replace(req, from_state=None)  # keyed by its state
    ramp = planner.request(V1, V2, steps=N, method="ramp", from_state={"step": 2, "z2_plus": 0.18})
    assert planner.route(ramp).source == Source.TABLES
    assert planner.answer(ramp).steps[0].z2_plus == 0.18
    for method in ("connecting", "optimal", "best"):
        bad = planner.request(V1, V2, steps=N, method=method, from_state={"step": 2, "z2_plus": 0.26})
        r = planner.route(bad)
        assert r.refused and r.reason.startswith("from_state re-plans methods ramp and same_surface only")


@pytest.mark.parametrize("state, field, limit", [
    ({"step": 0, "z2_plus": 0.2}, "from_state.step", "[1, 3]"),
    ({"step": 4, "z2_plus": 0.2}, "from_state.step", "[1, 3]"),
    ({"step": 2, "z2_plus": -0.2}, "from_state.z2_plus", "> 0"),
    ({"step": 2, "z2_plus": 0.5}, "from_state.z2_plus", "times the z2+"),
    ({"step": 2, "q": [0.0] * 4, "dq": [0.0] * 5}, "from_state.q", "nq = 5"),
    ({"step": 2}, "from_state", "either z2_plus"),
    ({"step": 2, "z2_plus": 0.2, "q": [0.0] * 5, "dq": [0.0] * 5}, "from_state", "either z2_plus"),
])
def test_bad_states_are_refused_naming_the_field_and_the_limit(planner, plans, state, field, limit):
    with pytest.raises(InvalidInputError) as e:
        planner.answer(planner.request(V1, V2, steps=N, from_state=state))
    assert str(e.value).split(" ", 1)[0] == field and limit in str(e.value)


def test_a_state_off_the_surface_is_refused(planner, plans):
    plan = plans["same_surface"]
    q, dq = post_impact_state(plan, 2, 0.25)
    q = q.copy()
    q[2] += 2 * MAX_OUTPUT_ERROR  # the hip output off by twice the limit
    with pytest.raises(InvalidInputError, match=r"^from_state.q is off step 2's surface .* > 0.05 rad"):
        planner.replan(plan, 2, {"q": q.tolist(), "dq": dq.tolist()})


def test_a_plan_for_another_robot_or_of_another_method_is_refused(planner, plans):
    other = dataclasses.replace(plans["same_surface"], params=dataclasses.replace(BipedParams(), name="other",
                                                                                  foot_length=0.24))
    with pytest.raises(InvalidInputError, match=r"^plan is for the robot 'other'"):
        planner.replan(other, 2, 0.25)
    connecting = planner.plan(0.28, 0.30, steps=2, method="connecting")
    with pytest.raises(InvalidInputError, match=r"^plan of method 'connecting' cannot be re-planned"):
        planner.replan(connecting, 1, 0.25)
    once = planner.replan(plans["ramp"], 2, 0.25)
    with pytest.raises(InvalidInputError, match=r"^plan must be a whole plan"):
        planner.replan(once, 1, 0.25)


# ------------------------------------------------------------------------------------------------ MuJoCo
@pytest.mark.slow
@pytest.mark.parametrize("scale", [1.1, 0.9])
def test_pushed_mid_transition_and_replanned_at_the_next_impact_walks_to_v2(planner, plans, scale):
    """same_surface 0.15 -> 0.30 in 3 steps, pushed at the impact that begins step 2 (hip speed x 1.1 or x 0.9),
    re-planned at the next impact from the post-impact (q, dq) measured there: the robot walks on to O(v2), the
    re-planned steps as the re-plan predicts; the same push without re-planning is measured too."""
    pytest.importorskip("mujoco")
    from gaitlib.mujoco.push import push_replay

    plan = plans["same_surface"]
    replanner = lambda p, k, q, dq: planner.replan(p, k, {"q": q.tolist(), "dq": dq.tolist()})  # noqa: E731
    pushed = push_replay(plan, push_step=2, scale=scale)
    re = push_replay(plan, push_step=2, scale=scale, replan=replanner)
    assert abs(re.z2_plus_pushed[0] / re.z2_plus_pushed[1] - scale) < 0.03  # the push happened
    assert re.replan_step == 3 and re.replanned is not None and re.replanned.ok
    assert not re.physical, re.physical
    assert re.final_speed_error < 0.01  # on O(v2): z2+ of the last step within 1% of the orbit's
    tol = re.verdict.tolerances
    for s in re.verdict.steps[3:]:  # the re-planned steps and the final orbit, against the re-plan's predictions
        assert s.completed and s.z2_plus_error < tol.z2_plus and s.effort_error < tol.effort, s
    assert pushed.final_speed_error < 0.01 and not pushed.physical  # without re-planning: measured, reported
    print(f"scale {scale}: with re-planning {re.to_dict()}; without {pushed.to_dict()}")
