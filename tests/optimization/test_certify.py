"""Certified between the nodes (gaitlib.optimization.certify): the located phases of a violation, and the exchange
loop on a real (26) solve with too few nodes, whose round-0 optimum the fine-grid judge fails between the nodes."""

from __future__ import annotations

import numpy as np
import pytest

from gaitlib import GaitProblem, GaitSettings
from gaitlib.constraints import PATH_MARGIN_NAMES
from gaitlib.optimization.certify import MAX_POINTS, Refinement, merge_points, violation_phases
from gaitlib.optimization.gait import initial_guess
from gaitlib.settings import Tolerances


def test_violation_phases_locate_each_run_at_its_least_value_with_neighbours() -> None:
    s = np.linspace(0.0, 1.0, 401)
    zmp = np.where((s > 0.30) & (s < 0.34), -0.01 + (s - 0.32) ** 2, 1.0)  # one dip, least at s = 0.32
    zmp[390] = -0.5  # a second run of one sample
    force = np.full(401, 5.0)  # satisfied: contributes nothing
    phases = violation_phases({"zmp_back": zmp, "normal_force": force}, Tolerances())
    assert phases == pytest.approx([127 / 400, 128 / 400, 129 / 400, 389 / 400, 390 / 400, 391 / 400])
    # within the tolerance of its kind is no violation; the ends are never points (they are nodes), their
    # neighbours are
    assert violation_phases({"zmp_back": np.full(401, -0.5e-6)}, Tolerances()) == []
    ends = violation_phases({"zmp_back": np.r_[-1.0, np.ones(399), -1.0]}, Tolerances())
    assert ends == pytest.approx([1 / 400, 399 / 400])


def test_merge_points_keeps_the_union_sorted_and_capped() -> None:
    merged = merge_points({"step1": (0.5,)}, {"step1": [0.25, 0.5], "step2": [0.75]})
    assert merged == {"step1": (0.25, 0.5), "step2": (0.75,)}
    many = merge_points({}, {"step1": list(np.linspace(0.01, 0.99, 3 * MAX_POINTS))})
    assert len(many["step1"]) == MAX_POINTS
    assert Refinement().warning is None


def test_the_exchange_loop_certifies_a_gait_solved_at_too_few_nodes() -> None:
    """(26) at 0.25 m/s with the minimum of 5 nodes converges to an optimum whose contact margins fail between the
    nodes; the loop adds their phases as constraint points and the judge passes the re-solve."""
    problem = GaitProblem(settings=GaitSettings(n_nodes=5))
    v = 0.25
    first = problem.solve_from(v, initial_guess(problem.params, v))
    assert first.status == "Solve_Succeeded"
    assert first.violations and not first.found
    assert set(first.violations) <= set(PATH_MARGIN_NAMES)  # path margins only: between the nodes
    capped = problem.refine(first, max_rounds=0)  # a loop that may not re-solve says so
    assert capped.refinement is not None and not capped.refinement.passed and not capped.found
    assert capped.refinement.reason.startswith("stopped at the cap of 0 refinement rounds")
    assert "not certified: stopped at the cap" in (capped.refinement.warning or "")
    out = problem.refine(first)
    info = out.refinement
    assert info is not None and info.passed and info.rounds >= 1 and info.n_points > 0
    assert out.found and out.violations == {}
    assert out.orbit is not None and out.orbit.violations() == {}  # the judge itself, again
    assert all(0.0 < s < 1.0 for s in info.points["step"])
    assert info.history[0].startswith(next(iter(first.violations)))
    # a solution the judge passes at once is returned as it is (the loop never runs)
    assert problem.refine(out) is out
