"""Optimal transitions stored in the library (``LibrarySpec.optimal``, ``python -m precompute --optimal``).

A real job (serial, real IPOPT) builds a two-speed library with its optimal transitions; the planner then
answers method "optimal" from it without solving, ``best`` weighs the stored optimal plan, and the policy
functions say what is stored and what is solved on demand.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitlib.errors import EntryNotFoundError, InvalidInputError
from gaitlib.hzd.orbits import gait_orbit
from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import OrbitLibrary
from gaitlib.planner import Planner, method_support, solved_on_demand, stores_optimal
from gaitlib.transitions.optimal import Envelope
from precompute.job import JobConfig, run_job

SPEEDS = (0.29, 0.30)
N = 3
RECOMPOSE_REL_TOL = 1e-12  # the stored steps re-run give the stored J2 (the same arithmetic)
MEAN_SPEED_TOL = 1e-6  # [m/s] IPOPT's constraint tolerance on D_k - v T_k >= 0, over T_k ~ 0.5 s


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> OrbitLibrary:
    out: Path = tmp_path_factory.mktemp("optimal") / "lib"
    spec = LibrarySpec(speeds=SPEEDS, max_jump=0.01, v_f=0.30, steps=N, optimal=True)
    result = run_job(JobConfig(spec=spec, out=out, workers=1))
    assert result.published, result.failures
    assert result.counts["optimal"].total == 2
    return OrbitLibrary.open(out)


def test_spec_optimal_must_be_a_bool_and_round_trips() -> None:
    with pytest.raises(InvalidInputError, match="optimal must be true or false, got 'yes'"):
        LibrarySpec(speeds=SPEEDS, v_f=0.30, optimal="yes")  # type: ignore[arg-type]
    spec = LibrarySpec(speeds=SPEEDS, v_f=0.30, optimal=True)
    assert LibrarySpec.from_dict(spec.to_dict()) == spec
    assert spec.optimal_pairs() == [(0.29, 0.30), (0.30, 0.29)]
    assert LibrarySpec(speeds=SPEEDS, v_f=0.30).optimal_pairs() == []
    assert spec.envelope == (0.29, 0.30)


@pytest.mark.slow
def test_every_ordered_pair_is_stored_walkable_and_recomposes_to_its_stored_J2(library: OrbitLibrary) -> None:
    for v1, v2 in library.spec.optimal_pairs():
        transition, info = library.optimal_steps(v1, v2)
        assert len(transition) == N
        assert info["ok"], info
        assert info["status"] == "Solve_Succeeded"
        assert info["envelope"] == (0.29, 0.30)
        assert info["violations"] == {}
        assert info["iterations"] > 0
        plan = Planner(library).plan(v1, v2, steps=N, method="optimal")
        assert plan.ok
        assert plan.J2 == pytest.approx(info["J2"], rel=RECOMPOSE_REL_TOL)
        assert plan.envelope == (0.29, 0.30)
        assert plan.chain == info["start"]
        for step, (surface, profile) in zip([s for s in plan.steps if s.role == "transition"], transition,
                                            strict=True):
            np.testing.assert_array_equal(step.surface.alpha, surface.alpha)
            np.testing.assert_array_equal(step.profile.coefficients, profile.coefficients)
        # every transition step's mean speed stays in the envelope, widened to the end orbits' mean speeds
        lo, hi = Envelope(*library.spec.envelope).mean_speed_bounds(gait_orbit(library.gait(v1)),
                                                                    gait_orbit(library.gait(v2)))
        assert len(plan.intermediate_speeds) == N
        for speed in plan.intermediate_speeds:
            assert lo - MEAN_SPEED_TOL <= speed <= hi + MEAN_SPEED_TOL


@pytest.mark.slow
def test_policy_says_what_is_stored_and_what_is_solved_on_demand(library: OrbitLibrary) -> None:
    assert stores_optimal(library, 0.29, 0.30, N, None)
    assert stores_optimal(library, 0.29, 0.30, N, (0.29, 0.30))
    assert not stores_optimal(library, 0.29, 0.30, N, (0.28, 0.30))  # another envelope: solved on demand
    assert not stores_optimal(library, 0.29, 0.30, N + 1, None)  # another N: solved on demand
    assert not stores_optimal(library, 0.29, 0.29, N, None)  # v1 == v2 is not stored
    assert not solved_on_demand(library, 0.29, 0.30, N, "optimal")
    assert solved_on_demand(library, 0.29, 0.30, N + 1, "optimal")
    support = {m.method: m for m in method_support(library, 10)}
    assert support["optimal"].library_speeds == SPEEDS
    assert support["optimal"].library_steps == (N,)
    assert "optimal" in support["best"].controller
    with pytest.raises(EntryNotFoundError, match=r"no optimal transition 0.29 -> 0.29 m/s"):
        library.optimal_steps(0.29, 0.29)


@pytest.mark.slow
def test_best_weighs_the_stored_optimal_plan(library: OrbitLibrary) -> None:
    planner = Planner(library)
    for v1, v2 in library.spec.optimal_pairs():
        best = planner.plan(v1, v2, steps=N, method="best")
        candidates = {m: planner.plan(v1, v2, steps=N, method=m)
                      for m in ("ramp", "same_surface", "connecting", "optimal")}
        walkable = {m: p for m, p in candidates.items() if p.ok}
        chosen = min(walkable, key=lambda m: walkable[m].J2)
        assert best.method == chosen
        assert best.J2 == pytest.approx(walkable[chosen].J2, rel=1e-12)
        assert "optimal: J2=" in best.warnings[-1]
