"""A robustness figure per plan: how far the robot may be from its model before the plan stops walking in MuJoCo.

The plan is replayed (:func:`~.validate.validate`, the MJCF regenerated from the robot) with the plant off its model
while the controller (17) keeps the nominal one:

- every link's mass and rotational inertia times 1 +- e for each e of :data:`MASS_ERRORS` (1%, 2%, 5%, 10%:
  :attr:`~.replay.ReplayOptions.plant_mass_scale`);
- the hip speed off by +- e at one impact for each e of :data:`SPEED_ERRORS` (5%, 10%): the post-impact velocity the
  first step starts from (:attr:`~.replay.ReplayOptions.entry_speed_scale`).

1% and 2% are there because 5% already tips the stance foot of every plan measured beyond the verdict's 1e-2 rad:
the controller (17) computes its torques for the nominal masses, and an optimal plan keeps its ZMP near the sole's
edge, so a heavier or lighter robot moves it past (the shipped library's 0.15 -> 0.20: 0.016-0.023 rad at 5%, the
gait at 0.25 m/s 0.013-0.017 rad).

Each case is judged by the verdict's physical part (:attr:`~.verdict.Verdict.passed`). The figures are the largest
error of each kind the plan survives in both directions, every smaller error of the kind surviving too (0: not
even the smallest). They are stored with the verdicts (``python -m precompute --validate --robustness``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .replay import ReplayOptions
from .validate import validate

__all__ = ["MASS_ERRORS", "SPEED_ERRORS", "RobustnessCase", "Robustness", "robustness"]

#: relative errors of every link's mass and inertia replayed, both signs [-]
MASS_ERRORS = (0.01, 0.02, 0.05, 0.10)
#: relative errors of the hip speed at one impact replayed, both signs [-]
SPEED_ERRORS = (0.05, 0.10)


@dataclass(frozen=True)
class RobustnessCase:
    """One perturbed replay: ``kind`` "mass" or "speed", the relative ``error`` (signed), whether the physical part
    passed, its first failure ("" if it passed), and the first step whose foot rotated or slipped beyond its limit
    (the plan's step index: 0 is the initial orbit's step)."""

    kind: str
    error: float
    passed: bool
    failure: str = ""
    step: int | None = None  # the first step whose stance foot rotated or slipped beyond its limit (None: none)


@dataclass(frozen=True)
class Robustness:
    """The robustness figures of one plan.

    Attributes:
        mass_error: the largest e of :data:`MASS_ERRORS` with every link's mass and inertia at 1 - e and 1 + e both
            passing (and every smaller e) [-]; 0 if the smallest fails.
        speed_error: the same for the hip speed at one impact (:data:`SPEED_ERRORS`) [-].
        cases: every replay.
    """

    mass_error: float
    speed_error: float
    cases: tuple[RobustnessCase, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"mass_error": self.mass_error, "speed_error": self.speed_error,
                "cases": [dataclasses.asdict(c) for c in self.cases]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Robustness:
        return cls(mass_error=float(d["mass_error"]), speed_error=float(d["speed_error"]),
                   cases=tuple(RobustnessCase(**c) for c in d.get("cases", ())))


def _survived(cases: Sequence[RobustnessCase], kind: str, errors: Sequence[float]) -> float:
    """The largest e of ``errors`` (ascending) whose +-e cases of ``kind`` passed, every smaller one passing too."""
    best = 0.0
    for e in sorted(errors):
        both = [c for c in cases if c.kind == kind and math.isclose(abs(c.error), e)]
        if not both or not all(c.passed for c in both):
            break
        best = e
    return best


def robustness(plan_or_gait: Any, steps: int, *, options: ReplayOptions | None = None,
               mass_errors: Sequence[float] = MASS_ERRORS, speed_errors: Sequence[float] = SPEED_ERRORS) -> Robustness:
    """Replay ``plan_or_gait`` ``steps`` steps with each perturbation (see the module's text) and return the
    figures. A larger error of a kind is replayed only if the smaller ones of that kind survived."""
    base = options or ReplayOptions()
    cases: list[RobustnessCase] = []
    for kind, errors, field in (("mass", mass_errors, "plant_mass_scale"),
                                ("speed", speed_errors, "entry_speed_scale")):
        for e in sorted(errors):
            ok = True
            for sign in (-1.0, 1.0):
                change: dict[str, Any] = {field: 1.0 + sign * e}
                v = validate(plan_or_gait, steps, options=dataclasses.replace(base, **change))
                failures = v.failures()
                tol = v.tolerances
                step = next((st.index for st in v.steps
                             if st.max_stance_pitch > tol.pitch or st.stance_slip > tol.slip), None)
                cases.append(RobustnessCase(kind, sign * e, not failures, failures[0] if failures else "", step))
                ok = ok and not failures
            if not ok:
                break
    return Robustness(mass_error=_survived(cases, "mass", mass_errors),
                      speed_error=_survived(cases, "speed", speed_errors), cases=tuple(cases))
