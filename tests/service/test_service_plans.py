"""End to end against a real uvicorn through :class:`gaitlib.client.GaitClient`: what the service answers
is what the in-process planner computes."""

from __future__ import annotations

import numpy as np
import pytest

from gaitlib.client import GaitInfo
from gaitlib.errors import GaitServiceInputError, InvalidInputError
from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.writer import publish
from gaitlib.planner import Planner
from gaitlib.transitions.plans import TransitionPlan, improvement

J2_TOL = 1e-12  # the same computation in another process; JSON carries floats exactly
ON_DEMAND_TOL = 1e-9  # an IPOPT solve in another process


def test_health_and_ready(client, library_path):
    assert client.health()["status"] == "ok"
    ready = client.ready()
    assert ready["ready"] is True
    assert ready["speeds"] == len(OrbitLibrary.open(library_path).speeds)
    assert set(ready["cache"]) == {"entries", "capacity", "hits", "misses"}  # no warm-up to report


def test_library_describes_grid_parameters_and_methods(client, library_path):
    lib = OrbitLibrary.open(library_path)
    info = client.library()
    assert tuple(info["speeds"]) == lib.speeds
    assert info["speed_range"] == list(lib.speed_range)
    assert (info["max_jump"], info["v_f"], info["steps"]) == (lib.spec.max_jump, lib.spec.v_f, lib.spec.steps)
    assert info["params"] == lib.params.to_dict()
    assert info["settings"] == lib.settings.to_dict()
    assert info["created"] == lib.attrs["created"] and info["code_version"] == lib.attrs["code_version"]
    methods = {m["method"]: m for m in info["methods"]}
    assert set(methods) == {"ramp", "same_surface", "connecting", "best", "optimal"}
    assert methods["connecting"]["on_demand"] is False
    assert methods["optimal"]["on_demand"] is True and methods["optimal"]["library_steps"] == []
    assert methods["same_surface"]["library_steps"] == [lib.spec.steps]


def test_gait_at_grid_speed_is_the_stored_gait(client, library_path):
    stored = OrbitLibrary.open(library_path).gait(0.29)
    g = client.gait(0.29)
    assert isinstance(g, GaitInfo)
    assert g.alpha.shape == (4, 7)
    np.testing.assert_array_equal(g.alpha, stored.alpha)
    assert (g.z1_plus, g.z1_minus, g.period, g.J1, g.multiplier, g.status) == (
        stored.z1_plus, stored.z1_minus, stored.period, stored.J1, stored.multiplier, stored.status)
    assert g.step_length == stored.step_length


@pytest.mark.parametrize("method", ["ramp", "same_surface", "connecting", "best"])
def test_library_plan_equals_in_process_planner(client, planner, method):
    got = client.plan(0.28, 0.30, steps=3, method=method)
    want = planner.plan(0.28, 0.30, steps=3, method=method)
    assert isinstance(got, TransitionPlan)
    assert abs(got.J2 - want.J2) <= J2_TOL
    assert got.method == want.method and got.chain == want.chain and got.ok == want.ok
    assert [s.role for s in got.steps] == [s.role for s in want.steps]
    for a, b in zip(got.steps, want.steps, strict=True):
        np.testing.assert_array_equal(a.surface.alpha, b.surface.alpha)
        np.testing.assert_array_equal(a.profile.coefficients, b.profile.coefficients)
        assert (a.duration, a.effort, a.z2_plus, a.z2_minus, a.step_length, a.epsilon) == (
            b.duration, b.effort, b.z2_plus, b.z2_minus, b.step_length, b.epsilon)


def test_plan_response_has_controller_parameters_and_J2_parts(client):
    d = client.plan_json(0.30, 0.28, method="same_surface")
    assert d["source"] == "library" and d["requested_method"] == "same_surface"
    assert d["envelope"] is None  # only optimal plans keep to a speed envelope
    assert len(d["steps"]) == 5 and d["n_transition_steps"] == 3
    step = d["steps"][1]
    assert step["role"] == "transition"
    assert np.asarray(step["surface"]["alpha"]).shape == (4, 7)
    assert step["profile"]["kind"] == "bezier_in_normalised_step_time"
    assert {"coefficients", "duration"} <= set(step["profile"])
    for key in ("z1_plus", "z1_minus"):
        assert isinstance(step["surface"][key], float)
    for key in ("epsilon", "duration", "step_length", "effort", "z2_plus", "z2_minus"):
        assert isinstance(step[key], float)
    assert abs(sum(d["J2_parts"]) - d["J2"]) <= 1e-12
    assert d["ok"] is True and d["violations"] == {} and d["final_orbit_residual"] < 1e-6


def test_off_grid_same_surface_and_ramp_are_solved_on_demand(client, planner):
    for method in ("same_surface", "ramp"):
        d = client.plan_json(0.285, 0.30, method=method)
        assert d["source"] == "on_demand"
        want = planner.plan(0.285, 0.30, method=method)
        assert abs(d["J2"] - want.J2) <= ON_DEMAND_TOL


def test_compare_lists_every_method_with_the_seed_improvements(client, planner):
    c = client.compare(0.28, 0.30, steps=3)
    rows = {r["method"]: r for r in c["methods"]}
    assert [r["method"] for r in c["methods"]] == ["ramp", "same_surface", "connecting", "optimal", "best"]
    # the test library stores no optimal transitions, and a comparison solves none on demand
    assert not rows["optimal"]["available"] and "built without --optimal" in rows["optimal"]["reason"]
    assert "POST /v1/plans with method optimal" in rows["optimal"]["reason"]
    J2 = {m: planner.plan(0.28, 0.30, method=m).J2 for m in ("ramp", "same_surface", "connecting")}
    for m, value in J2.items():
        assert rows[m]["available"] and abs(rows[m]["J2"] - value) <= J2_TOL
    assert c["improvement_u2_percent"] == pytest.approx(improvement(J2["ramp"], J2["same_surface"]), abs=1e-9)
    assert c["improvement_u3_percent"] == pytest.approx(improvement(J2["same_surface"], J2["connecting"]), abs=1e-9)


def test_best_is_the_same_plan_in_process_through_the_service_and_in_compare(client, planner, library_path):
    """One code path: ``best`` for every ordered pair of grid speeds is the in-process planner's plan on the same
    library, through POST /v1/plans and in POST /v1/compare's best row alike."""
    lib = OrbitLibrary.open(library_path)
    for v1 in lib.speeds:
        for v2 in lib.speeds:
            if v1 == v2:
                continue
            want = planner.plan(v1, v2, steps=3, method="best")
            got = client.plan(v1, v2, steps=3, method="best")
            row = {r["method"]: r for r in client.compare(v1, v2, steps=3)["methods"]}["best"]
            assert (got.method, got.chain, got.intermediate_speeds, got.warnings) == (
                want.method, want.chain, want.intermediate_speeds, want.warnings), (v1, v2)
            assert abs(got.J2 - want.J2) <= J2_TOL and [s.effort for s in got.steps] == [s.effort for s in want.steps]
            assert (row["chosen_method"], row["chain"], tuple(row["intermediate_speeds"]), tuple(row["warnings"])) == (
                want.method, want.chain, want.intermediate_speeds, want.warnings), (v1, v2)
            assert abs(row["J2"] - want.J2) <= J2_TOL and row["ok"] == want.ok


def test_compare_off_grid_marks_connecting_unavailable(client):
    c = client.compare(0.285, 0.30)
    rows = {r["method"]: r for r in c["methods"]}
    assert rows["ramp"]["available"] and rows["same_surface"]["available"]
    assert not rows["connecting"]["available"] and "nearest grid speeds" in rows["connecting"]["reason"]
    assert c["improvement_u2_percent"] is not None and c["improvement_u3_percent"] is None


def test_library_plans_are_answered_from_the_cache(client):
    """A plan composed once is a cache hit every time after, with the same bytes (how fast that is, benchmarks/
    measures)."""
    first = client.plan_json(0.29, 0.28, method="connecting")
    before = client.ready()["cache"]
    again = [client.plan_json(0.29, 0.28, method="connecting") for _ in range(20)]
    after = client.ready()["cache"]
    assert all(d == first for d in again)
    assert after["hits"] - before["hits"] == 20 and after["misses"] == before["misses"]
    assert after["entries"] == before["entries"]


def test_connecting_with_no_stored_chain_at_all_is_refused_clearly(test_library, tmp_path):
    """A library whose 0.29 -> 0.30 connection failed: 0.28 -> 0.30 has no chain in any number of steps."""
    if test_library.records is None:
        pytest.skip("needs the records of a library built in this session")
    gaits, conns, same = test_library.records
    failed = [dict(c, found=False, status="Infeasible_Problem_Detected") if (c["v"], c["v_next"]) == (0.29, 0.30)
              else c for c in conns]
    assert failed != conns
    publish(tmp_path / "lib", test_library.spec, gaits, failed, same)
    planner = Planner(OrbitLibrary.open(tmp_path / "lib"))
    assert planner.plan(0.30, 0.28, steps=2, method="connecting", chain="best").n_transition_steps == 2
    for n in (2, 10):
        with pytest.raises(InvalidInputError) as exc:
            planner.plan(0.28, 0.30, steps=n, method="connecting", chain="best")
        msg = str(exc.value)
        assert "no chain of stored connections joins 0.28 and 0.3 m/s" in msg and "any number of steps" in msg, msg


def test_from_state_replans_the_rest_of_the_plan_as_in_process(client, planner):
    """POST /v1/plans with from_state: the plan's steps from the measured state on, re-planned as Planner.replan
    does (same_surface: (29) solved again in a solver process; ramp: composed on the library's tables); a step
    outside the plan is a 422 naming from_state.step and its range."""
    plan = planner.plan(0.28, 0.30, steps=3, method="same_surface")
    z2 = 1.05 * plan.steps[2].z2_plus
    d = client.plan_json(0.28, 0.30, steps=3, method="same_surface", from_state={"step": 2, "z2_plus": z2})
    want = planner.replan(plan, 2, {"z2_plus": z2})
    assert d["source"] == "on_demand" and d["n_transition_steps"] == 2
    assert d["from_state"]["step"] == 2 and d["from_state"]["z2_plus"] == z2
    assert abs(d["J2"] - want.J2) <= ON_DEMAND_TOL and d["final_orbit_residual"] < 1e-9
    ramp = client.plan(0.28, 0.30, steps=3, method="ramp", from_state={"step": 3, "z2_plus": z2})
    assert ramp.J2 == pytest.approx(planner.replan(planner.plan(0.28, 0.30, method="ramp"), 3, z2).J2, abs=J2_TOL)
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.28, 0.30, steps=3, from_state={"step": 4, "z2_plus": z2})
    assert exc.value.status_code == 422 and "from_state.step must be an integer in [1, 3]" in exc.value.message
    assert [e["field"] for e in exc.value.errors] == ["from_state.step"]
