"""Comparing two plans that should be the same plan to round-off (imported by the tests: ``from _plans import ...``).

Tolerances (the same plan, to round-off: measured 5e-15 relative at most on the shipped library):
- J2, every step's effort: relative PLAN_REL; every step's z2+, z2-, duration, step length: absolute PLAN_ABS;
- the violations: the same constraints, their margins within MARGIN_ABS;
- intermediate speeds: absolute PLAN_ABS (an optimal plan's are its steps' mean speeds, computed as it runs);
- method, chain, status, warnings, ok, v_f: identical; every step's surface identical.
"""

from __future__ import annotations

import math

import numpy as np

from gaitlib.transitions.plans import TransitionPlan

PLAN_REL = 1e-12
PLAN_ABS = 1e-12  # [m/s], [s], [m]
MARGIN_ABS = 1e-9  # [N], [m], [rad], ...


def assert_same_plan(got: TransitionPlan, want: TransitionPlan, what: object = "") -> None:
    assert (got.method, got.chain, got.status, got.warnings, got.ok, got.v_f) == (
        want.method, want.chain, want.status, want.warnings, want.ok, want.v_f), what
    assert len(got.intermediate_speeds) == len(want.intermediate_speeds), what
    pairs = zip(got.intermediate_speeds, want.intermediate_speeds, strict=True)
    assert all(abs(a - b) <= PLAN_ABS for a, b in pairs), (what, got.intermediate_speeds, want.intermediate_speeds)
    assert math.isclose(got.J2, want.J2, rel_tol=PLAN_REL, abs_tol=0.0), (what, got.J2, want.J2)
    assert abs(got.final_orbit_residual - want.final_orbit_residual) <= PLAN_ABS, what
    assert got.violations.keys() == want.violations.keys(), (what, got.violations, want.violations)
    for name, value in want.violations.items():
        assert abs(got.violations[name] - value) <= MARGIN_ABS, (what, name)
    assert len(got.steps) == len(want.steps), what
    for a, b in zip(got.steps, want.steps, strict=True):
        assert a.role == b.role and a.surface == b.surface and a.epsilon == b.epsilon, what
        np.testing.assert_allclose(a.profile.coefficients, b.profile.coefficients, rtol=0, atol=PLAN_ABS)
        assert abs(a.profile.duration - b.profile.duration) <= PLAN_ABS, what
        for name in ("z2_plus", "z2_minus", "duration", "step_length"):
            assert abs(getattr(a, name) - getattr(b, name)) <= PLAN_ABS, (what, name)
        assert math.isclose(a.effort, b.effort, rel_tol=PLAN_REL), (what, a.effort, b.effort)
