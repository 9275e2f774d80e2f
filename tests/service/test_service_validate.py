"""POST /v1/plans/validate against a real server: a library plan walks in MuJoCo and lands on its final orbit,
a plan that falls is a 200 verdict saying so, a malformed plan or one for another robot is a 422 naming what is
wrong, and the replays are bounded like on-demand solves (503 / 504 with Retry-After).

Every replay is a real MuJoCo run in the service's worker process; nothing here depends on the machine's speed
(the 503/504 test stops the worker processes with SIGSTOP instead of racing a replay against the clock).
"""

from __future__ import annotations

import copy
import dataclasses
import time

import httpx
import pytest
from _service_support import HTTP_TIMEOUT, START_TIMEOUT, paused, run_server

from gaitlib import BipedParams, ramp_plan

ORBIT_REL = 0.01  # the final-orbit steps after a plan: duration and pre-impact speed within this [-]
EXTRA = 2  # final-orbit steps walked after the plan
OTHER_ROBOT = dataclasses.replace(BipedParams(), foot_length=0.24, name="other")
TIME_LIMIT = 1.0  # [s] solve_timeout of the 504 test (no replay finishes while its process is stopped)


def _validate(base_url: str, body: object) -> httpx.Response:
    return httpx.post(f"{base_url}/v1/plans/validate", json=body, timeout=HTTP_TIMEOUT)


@pytest.fixture(scope="module")
def library_plan(server) -> dict:
    """/v1/plans 0.30 -> 0.28 m/s, connecting (through O(0.29)): the service's own JSON."""
    r = httpx.post(f"{server.base_url}/v1/plans", json={"v1": 0.30, "v2": 0.28, "method": "connecting"},
                   timeout=HTTP_TIMEOUT)
    assert r.status_code == 200, r.text
    assert r.json()["ok"]
    return r.json()


def test_library_plan_validates_and_lands_on_its_final_orbit(server, library_plan):
    r = _validate(server.base_url, {"plan": library_plan, "steps": EXTRA})
    assert r.status_code == 200, r.text
    v = r.json()
    assert v["passed"] and not v["fell"] and v["failures"] == [], v["summary"]
    n = len(library_plan["steps"])
    assert v["steps_requested"] == v["steps_completed"] == n + EXTRA
    assert [s["role"] for s in v["steps"]] == [s["role"] for s in library_plan["steps"]] + ["final_orbit"] * EXTRA
    final = library_plan["steps"][-1]
    for s in v["steps"][n:]:  # MuJoCo keeps walking the final orbit the plan predicted
        assert s["duration"] == pytest.approx(final["duration"], rel=ORBIT_REL)
        assert s["z2_minus"] == pytest.approx(final["z2_minus"], rel=ORBIT_REL)
    assert v["max_stance_pitch"] < v["tolerances"]["pitch"]


def test_client_validate_returns_the_verdict(client, library_plan):
    from gaitlib import TransitionPlan

    verdict = client.validate(TransitionPlan.from_dict(library_plan), steps=0)
    assert verdict.passed, verdict.failures()
    assert verdict.steps_completed == len(library_plan["steps"])


def test_plan_that_falls_is_a_200_verdict_with_fell(server, planner):
    """0.30 -> 0.05 m/s in one step on PZ_alpha(0.30): the braking ankle torque puts the ZMP ahead of the toe
    (the plan is flagged), and in MuJoCo the stance foot rotates."""
    plan = ramp_plan(planner.library.gait(0.30), 0.30, 0.05, steps=1)
    assert not plan.ok and "step1.zmp_front" in plan.violations
    r = _validate(server.base_url, {"plan": plan.to_dict(), "steps": 0})
    assert r.status_code == 200, r.text
    v = r.json()
    assert v["fell"] and not v["passed"]
    assert v["reason"].startswith("step 1:") and "foot rotation" in v["reason"]
    assert v["steps_completed"] == 1  # the initial-orbit step walks; the flagged one does not


def _without(d: dict, *path: object) -> dict:
    d = copy.deepcopy(d)
    inner = d
    for p in path[:-1]:
        inner = inner[p]
    del inner[path[-1]]
    return d


def _with(d: dict, value: object, *path: object) -> dict:
    d = copy.deepcopy(d)
    inner = d
    for p in path[:-1]:
        inner = inner[p]
    inner[path[-1]] = value
    return d


MALFORMED = {
    "not a plan": (lambda p: {"plan": {"v1": 0.3}}, "plan",
                   "plan is not a transition plan: it lacks v2, method, steps, J2, final_orbit_residual"),
    "a list": (lambda p: {"plan": [1, 2]}, "plan", "valid dictionary"),
    "a step without alpha": (lambda p: {"plan": _without(p, "steps", 1, "surface", "alpha")}, "plan.steps[1]",
                             "plan.steps[1] is a malformed plan step: missing field 'alpha'"),
    "a negative gain": (lambda p: {"plan": _with(p, -1.0, "steps", 0, "epsilon")}, "plan.steps[0].epsilon",
                        "plan.steps[0].epsilon (the gain of (17)) must be a finite number > 0, got -1.0"),
    "a 3 x 7 alpha": (lambda p: {"plan": _with(p, p["steps"][2]["surface"]["alpha"][:3], "steps", 2, "surface",
                                               "alpha")},
                      "plan.steps[2]", "plan.steps[2]: alpha must have shape (4, 7)"),
    "too many steps": (lambda p: {"plan": p, "steps": 21}, "steps", "allowed: an integer in [0, 20]"),
    "an unknown field": (lambda p: {"plan": p, "step": 2}, "step", "allowed fields: plan, steps"),
    "the bare plan": (lambda p: p, "body", 'send the plan under "plan"'),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_validation_request_is_422_naming_the_field(server, library_plan, case):
    make, field, message = MALFORMED[case]
    r = _validate(server.base_url, make(library_plan))
    assert r.status_code == 422, r.text
    body = r.json()
    assert message in body["detail"], body["detail"]
    assert any(e["field"].startswith(field) for e in body["errors"]), body["errors"]


def test_plan_for_other_robot_parameters_is_422(server, library_plan):
    r = _validate(server.base_url, {"plan": {**library_plan, "params": OTHER_ROBOT.to_dict()}})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "plan is for other robot parameters: " in detail and "foot_length=0.24 (expected 0.2)" in detail, detail
    assert "GET /v1/library" in detail
    assert r.json()["errors"][0]["field"] == "plan"


def test_openapi_declares_the_validation(server):
    spec = httpx.get(f"{server.base_url}/openapi.json", timeout=HTTP_TIMEOUT).json()
    op = spec["paths"]["/v1/plans/validate"]["post"]
    assert {"200", "422", "503", "504"} <= set(op["responses"])
    assert "Retry-After" in op["responses"]["504"]["headers"]
    assert op["responses"]["200"]["content"]["application/json"]["schema"]["$ref"].endswith("/VerdictPublic")


@pytest.mark.slow
def test_replays_are_bounded_503_when_busy_504_past_the_time_limit(library_path, library_plan, tmp_path):
    with run_server(library_path, tmp_path, max_concurrent_solves=1, solve_timeout=TIME_LIMIT) as server:
        deadline = time.monotonic() + START_TIMEOUT
        while (r := _validate(server.base_url, {"plan": library_plan, "steps": 0})).status_code == 504:
            assert time.monotonic() < deadline, "the first replay (which starts the replay process) never ended"
            time.sleep(float(r.headers["Retry-After"]))
        assert r.status_code == 200 and r.json()["passed"], r.text  # the replay process is up

        with paused(server, expected=1):  # the replay process (no solver process: no on-demand plan was asked for)
            slow = _validate(server.base_url, {"plan": library_plan, "steps": 1})
            assert slow.status_code == 504, slow.text
            assert "did not finish within 1 s" in slow.json()["detail"]
            busy = _validate(server.base_url, {"plan": library_plan, "steps": 2})  # the slot is still taken
            assert busy.status_code == 503, busy.text
            assert "replay slot are busy" in busy.json()["detail"]
            assert int(slow.headers["Retry-After"]) >= 1 and int(busy.headers["Retry-After"]) >= 1

        from gaitlib.client import GaitClient

        with GaitClient(server.base_url, timeout=HTTP_TIMEOUT, retries=50) as client:  # joins the replay, or
            verdict = client.validate(library_plan, steps=1)  # finds its verdict kept
        assert verdict.passed and verdict.steps_completed == len(library_plan["steps"]) + 1
