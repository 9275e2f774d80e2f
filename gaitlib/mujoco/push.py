"""A plan walked in MuJoCo with a push at one impact, with and without re-planning at the next one.

:func:`push_replay` scales the robot's velocity at the touch-down that begins step ``push_step`` (the hip speed
z2+ after the impact by about ``scale``: a push forward for scale > 1, backward for scale < 1) and, if a
``replan`` is given, re-plans the rest of the plan at the touch-down that begins step ``replan_step`` from the
post-impact state measured there (:meth:`gaitlib.planner.Planner.replan`), then walks the re-planned plan. What it
measures: whether the robot walks on (the verdict's physical checks: no fall, every step completed, stance foot
flat and not slipping, friction and centre of pressure inside their limits, no early swing contact), how far its
final hip speed lands from the final orbit's, and the J2 (31) it spends.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from ..transitions.plans import TransitionPlan
from .replay import ImpactAction, Replay, ReplayOptions, replay
from .verdict import Verdict

__all__ = ["PushOutcome", "push_replay", "physical_failures"]

#: Re-plans the rest of a plan at step k from the measured post-impact (q, dq): (plan, k, q, dq) -> plan.
Replanner = Callable[[TransitionPlan, int, np.ndarray, np.ndarray], TransitionPlan]


def physical_failures(verdict: Verdict) -> list[str]:
    """The verdict's failures that say the robot does not walk (a fall, steps not completed, the stance foot
    pitching or slipping, friction or the centre of pressure beyond their limits, early swing contacts), without
    the checks of the steps against their predictions (effort, duration, z2+), which a push breaks by design."""
    tol = verdict.tolerances
    out = []
    if verdict.fell or verdict.steps_completed < verdict.steps_requested:
        out.append(verdict.reason or f"walked {verdict.steps_completed} of {verdict.steps_requested} steps")
    for value, limit, what in ((verdict.max_stance_pitch, tol.pitch, "stance-foot pitch [rad]"),
                               (verdict.max_slip, tol.slip, "stance-foot slip [m]"),
                               (verdict.max_friction_ratio, verdict.mu, "friction ratio |Fx|/Fy (mu)"),
                               (verdict.max_zmp_ratio, tol.zmp_edge, "centre of pressure |M| / (L/2 Fy)")):
        if value > limit:
            out.append(f"{what} {value:.4g} > {limit:.4g}")
    if verdict.early_swing_contacts:
        out.append(f"early swing-foot contact in {verdict.early_swing_contacts} step(s)")
    return out


@dataclass(frozen=True)
class PushOutcome:
    """One pushed walk.

    Attributes:
        push_step, scale: the step whose starting impact was pushed, and the velocity scale [-].
        replan_step: the step re-planned from (None: the plan walked as it was).
        replanned: the re-planned plan (steps replan_step.. and the final orbit step), or None.
        replan_time: the re-plan's wall time [s] (NaN without one).
        replay: the MuJoCo replay (its verdict judges the re-planned steps by the re-planned predictions).
        z2_plus_pushed: the measured z2+ of the pushed step and the plan's [m/s].
        final_speed_error: |z2+ measured at the start of the last step walked - z2+ of O(v2)| / z2+ of O(v2) [-].
        J2: (31) measured over the plan's N + 2 steps: their measured effort over m g times their step lengths [-].
        physical: :func:`physical_failures` (empty: the robot walks).
    """

    push_step: int
    scale: float
    replan_step: int | None
    replanned: TransitionPlan | None
    replan_time: float
    replay: Replay
    z2_plus_pushed: tuple[float, float]
    final_speed_error: float
    J2: float
    physical: tuple[str, ...]

    @property
    def verdict(self) -> Verdict:
        return self.replay.verdict

    def to_dict(self) -> dict[str, Any]:
        v = self.verdict
        return {"push_step": self.push_step, "scale": self.scale, "replan_step": self.replan_step,
                "replan_time": self.replan_time, "z2_plus_pushed": list(self.z2_plus_pushed),
                "final_speed_error": self.final_speed_error, "J2": self.J2,
                "J2_replanned_predicted": self.replanned.J2 if self.replanned is not None else None,
                "physical_passed": not self.physical, "physical_failures": list(self.physical),
                "verdict_passed": v.passed, "verdict_failures": v.failures(), "fell": v.fell,
                "steps_completed": v.steps_completed}


def push_replay(plan: TransitionPlan, *, push_step: int, scale: float, replan: Replanner | None = None,
                replan_step: int | None = None, extra_steps: int = 4,
                options: ReplayOptions | None = None) -> PushOutcome:
    """Walk ``plan`` in MuJoCo (its N + 2 steps and ``extra_steps`` of its final orbit), pushed at the impact that
    begins step ``push_step`` (velocities scaled by ``scale``), re-planned by ``replan`` at the impact that begins
    ``replan_step`` (default the next one) if given.

    Raises:
        InvalidInputError: a push or re-plan step outside the plan's transition steps [1, N], a re-plan before the
            push, or a scale that is not a finite number > 0.
    """
    n = plan.n_transition_steps
    if isinstance(push_step, bool) or not isinstance(push_step, int) or not 1 <= push_step <= n:
        raise InvalidInputError(f"push_step must be a transition step in [1, {n}], got {push_step!r}")
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0.0):
        raise InvalidInputError(f"scale must be a finite number > 0, got {scale!r}")
    at = None
    if replan is not None:
        at = push_step + 1 if replan_step is None else replan_step
        if not push_step <= at <= n:
            raise InvalidInputError(f"replan_step must be in [{push_step}, {n}] (at or after the push, a transition "
                                    f"step), got {at!r}")
    made: list[tuple[TransitionPlan, float]] = []

    def hook(k: int, q: np.ndarray, dq: np.ndarray) -> ImpactAction | None:
        new = None
        if replan is not None and k == at:
            t0 = time.perf_counter()  # re-planned at the pushed impact: the state measured after the push
            new = replan(plan, k, q, dq * scale if k == push_step else dq)
            made.append((new, time.perf_counter() - t0))
        if k == push_step:
            return ImpactAction(velocity_scale=float(scale), plan=new)
        return ImpactAction(plan=new) if new is not None else None

    steps = len(plan.steps) + extra_steps
    opts = options or ReplayOptions(record=False)
    r = replay(plan, steps, options=opts, at_impact=hook)
    v = r.verdict
    mgd = plan.params.total_mass * plan.params.g
    walked = [s for s in v.steps[:len(plan.steps)] if s.completed]
    lengths = [s.step_length for s in plan.steps[:len(walked)]]
    J2 = sum(s.effort for s in walked) / (mgd * sum(lengths)) if len(walked) == len(plan.steps) else math.nan
    last = v.completed[-1] if v.completed else None
    target = plan.steps[-1].z2_plus
    final = abs(last.z2_plus - target) / target if last is not None and last.index > n else math.nan
    pushed = v.steps[push_step] if len(v.steps) > push_step else None
    replanned, wall = made[0] if made else (None, math.nan)
    return PushOutcome(push_step=push_step, scale=float(scale), replan_step=at, replanned=replanned, replan_time=wall,
                       replay=r, z2_plus_pushed=(pushed.z2_plus if pushed else math.nan,
                                                 plan.steps[push_step].z2_plus),
                       final_speed_error=final, J2=J2, physical=tuple(physical_failures(v)))
