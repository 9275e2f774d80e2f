"""An optimal plan the library stores, asked in another speed envelope, is solved on demand by continuing from the
stored optimum; the u3 chain and both end orbits are solved too only if that plan is not walkable or is dearer than
the u3 chain (``Planner._optimal``).

The decision is tested with the planner's two solves replaced by stand-ins that return real plans of the shipped
library under other labels (the rule, not the math: no IPOPT); one slow test solves for real.
"""

from __future__ import annotations

import dataclasses

import pytest

from gaitlib.hzd.orbits import gait_orbit
from gaitlib.library.reader import open_default_library
from gaitlib.planner import Planner
from gaitlib.transitions.optimal import Envelope, OptimalTransitionProblem
from gaitlib.transitions.plans import TransitionPlan

V1, V2, N = 0.20, 0.26, 3
OTHER = (0.18, 0.28)  # [m/s] an envelope inside the library's [0.15, 0.30]: not stored, solved on demand
MEAN_SPEED_TOL = 1e-6  # [m/s] IPOPT's constraint tolerance on the mean-speed rows D_k - v T_k, over T_k ~ 0.5 s


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner(open_default_library())


def _labelled(plan: TransitionPlan, label: str, J2: float, ok: bool = True) -> TransitionPlan:
    status = dict(plan.status) if ok else {"optimal_transition": "Maximum_Iterations_Exceeded"}
    return dataclasses.replace(plan, J2=J2, status=status, chain=label, envelope=OTHER)


class _Solves:
    """Stand-ins for solve_near and solve: each returns its plan and records that it ran."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, near: TransitionPlan, full: TransitionPlan) -> None:
        self.calls: list[str] = []
        solves = self

        def solve_near(self: OptimalTransitionProblem, a, b, near_steps, **kw):  # noqa: ANN001, ANN003
            solves.calls.append("near")
            assert kw["orbits"] is False and kw["label"] == "stored optimum"
            assert kw["envelope"].lo == OTHER[0] and kw["envelope"].hi == OTHER[1]
            assert len(near_steps) == N
            return near

        def solve(self: OptimalTransitionProblem, a, b, *, starts=(), envelope=None, **kw):  # noqa: ANN001, ANN003
            solves.calls.append("full")
            assert [p.method for p in starts] == ["connecting"]
            return full

        monkeypatch.setattr(OptimalTransitionProblem, "solve_near", solve_near)
        monkeypatch.setattr(OptimalTransitionProblem, "solve", solve)


def _plans(planner: Planner) -> tuple[TransitionPlan, float]:
    stored = planner.library.stored_plan("optimal", V1, V2)
    u3 = planner.plan(V1, V2, steps=N, method="connecting")
    assert u3.ok and stored.ok
    return stored, u3.J2


def test_a_walkable_continuation_no_dearer_than_u3_is_answered_alone(planner, monkeypatch) -> None:
    stored, u3 = _plans(planner)
    near = _labelled(stored, "stored optimum", u3)  # as dear as u3: still answered
    solves = _Solves(monkeypatch, near, _labelled(stored, "full", u3 / 2))
    got = planner.plan(V1, V2, steps=N, method="optimal", envelope=OTHER)
    assert solves.calls == ["near"] and got is near


@pytest.mark.parametrize("near_ok", [True, False], ids=["dearer-than-u3", "not-walkable"])
def test_otherwise_the_full_solve_runs_and_the_cheaper_walkable_plan_is_answered(planner, monkeypatch,
                                                                                near_ok: bool) -> None:
    stored, u3 = _plans(planner)
    near = _labelled(stored, "stored optimum", u3 * 1.01 if near_ok else u3 * 0.5, ok=near_ok)
    near = dataclasses.replace(near, warnings=("starts stored optimum: Solve_Succeeded, J2=1 (not walkable); kept "
                                               "stored optimum",))
    full = _labelled(stored, "full", u3 * 0.9)
    solves = _Solves(monkeypatch, near, full)
    got = planner.plan(V1, V2, steps=N, method="optimal", envelope=OTHER)
    assert solves.calls == ["near", "full"]
    # the full solve's plan, its warnings accounting for the stored optimum's starts too
    assert got.chain == "full" and got.J2 == full.J2
    assert got.warnings == full.warnings + (f"also tried: {near.warnings[0]}",)


def test_a_dearer_full_solve_leaves_the_walkable_continuation(planner, monkeypatch) -> None:
    stored, u3 = _plans(planner)
    near = _labelled(stored, "stored optimum", u3 * 1.01)
    solves = _Solves(monkeypatch, near, _labelled(stored, "full", u3 * 1.02))
    assert planner.plan(V1, V2, steps=N, method="optimal", envelope=OTHER) is near
    assert solves.calls == ["near", "full"]


def test_if_nothing_is_walkable_the_least_J2_plan_is_answered(planner, monkeypatch) -> None:
    stored, u3 = _plans(planner)
    near = _labelled(stored, "stored optimum", u3 * 0.8, ok=False)
    full = _labelled(stored, "full", u3 * 0.9, ok=False)
    _Solves(monkeypatch, near, full)
    got = planner.plan(V1, V2, steps=N, method="optimal", envelope=OTHER)
    assert got is near and not got.ok


def test_the_library_envelope_is_still_read_and_never_solved(planner, monkeypatch) -> None:
    stored, _ = _plans(planner)
    solves = _Solves(monkeypatch, stored, stored)
    got = planner.plan(V1, V2, steps=N, method="optimal", envelope=planner.library.spec.envelope)
    assert solves.calls == [] and got.J2 == stored.J2


@pytest.mark.slow
def test_a_real_continuation_in_another_envelope_is_walkable_inside_it_and_no_dearer_than_u3(planner) -> None:
    u3 = planner.plan(V1, V2, steps=N, method="connecting")
    got = planner.plan(V1, V2, steps=N, method="optimal", envelope=OTHER)
    assert got.ok, got.violations
    assert got.chain == "stored optimum" and got.envelope == OTHER
    assert got.J2 <= u3.J2
    lo, hi = Envelope(*OTHER).mean_speed_bounds(gait_orbit(planner.gait(V1)), gait_orbit(planner.gait(V2)))
    assert all(lo - MEAN_SPEED_TOL <= v <= hi + MEAN_SPEED_TOL for v in got.intermediate_speeds), (
        lo, hi, got.intermediate_speeds)
    # the narrower envelope costs at least what the library's optimum in its wider one costs
    assert got.J2 >= planner.library.stored_plan("optimal", V1, V2).J2 * (1 - 1e-6)
