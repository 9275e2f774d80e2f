"""A gait or a transition plan as the steps it runs: the command of each step and what the model predicts.

Shared by the MuJoCo replay (:mod:`gaitlib.mujoco`) and the plots (:mod:`gaitlib.plotting`): both walk
``steps`` steps of a gait's orbit, or a plan's N + 2 steps followed by its final orbit, from the
post-impact state the model starts them in.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .control.controller import control_steps
from .dynamics.model import symbolic_model
from .errors import InvalidInputError
from .hzd.surface import Surface, reset_map
from .parameters import BipedParams
from .transitions.plans import TransitionPlan

__all__ = ["StepPrediction", "predictions_of"]


@dataclass(frozen=True)
class StepPrediction:
    """One step as the reduced model predicts it, and the command that runs it.

    Attributes:
        role: "gait", "initial_orbit", "transition" or "final_orbit".
        surface: the step's surface (alpha or beta, z1+, z1-).
        v_d: desired speed [m/s] as a function of the time since the start of the step [s].
        epsilon: gain of (17) [1/s].
        z2_plus, z2_minus: predicted hip velocity after / before the step's impacts [m/s].
        duration: predicted step duration [s].
        effort: predicted integral of u^T u over the step [N^2 m^2 s].
    """

    role: str
    surface: Surface
    v_d: Callable[[float], float]
    epsilon: float
    z2_plus: float
    z2_minus: float
    duration: float
    effort: float


def _check_steps(steps: Any, minimum: int = 1) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < minimum:
        raise InvalidInputError(f"steps must be an integer >= {minimum}, got {steps!r}")
    return int(steps)


def predictions_of(plan_or_gait: Any, steps: int = 20) -> tuple[list[StepPrediction], BipedParams,
                                                                  np.ndarray, np.ndarray]:
    """The per-step predictions and commands of ``steps`` steps, the robot and the initial state (q+, dq+).

    A gait (:class:`~gaitlib.gait.Gait`: a ``GaitSolution`` or a ``StoredGait``) walks its orbit O(v, alpha)
    ``steps`` times from the orbit's post-impact state. A :class:`~gaitlib.TransitionPlan` runs its N + 2
    steps from the initial orbit's post-impact state, then repeats its final-orbit step up to ``steps``
    (``steps`` below N + 2 is an error). The commands (surface, epsilon, v_d) are the ones the runtime controller
    runs (:func:`gaitlib.control.control_steps`).

    Raises:
        InvalidInputError: not a gait or a plan, a gait without an orbit, or a bad ``steps``.
    """
    commands, hold, params = control_steps(plan_or_gait)
    if isinstance(plan_or_gait, TransitionPlan):
        plan = plan_or_gait
        n = _check_steps(steps, len(plan.steps))
        preds = [StepPrediction(role=c.role, surface=c.surface, v_d=c.v_d, epsilon=c.epsilon, z2_plus=s.z2_plus,
                                z2_minus=s.z2_minus, duration=s.duration, effort=s.effort)
                 for c, s in zip(commands, plan.steps, strict=True)]
        final = dataclasses.replace(preds[-1], v_d=hold.v_d)
        preds += [final] * (n - len(preds))
        first = plan.steps[0]
        r = reset_map(symbolic_model(params), first.surface)
        q0 = np.asarray(r.q_plus, dtype=float)
        dq0 = np.asarray(r.dq_plus_per_z2, dtype=float) * (first.z2_plus / r.delta)
        return preds, params, q0, dq0
    gait = plan_or_gait
    n = _check_steps(steps)
    orbit = gait.orbit
    pred = StepPrediction(role=hold.role, surface=hold.surface, v_d=hold.v_d, epsilon=hold.epsilon,
                          z2_plus=float(orbit.z2_plus), z2_minus=float(orbit.z2_minus), duration=float(orbit.period),
                          effort=float(orbit.effort))
    q0 = np.asarray(orbit.reset.q_plus, dtype=float)
    dq0 = np.asarray(orbit.reset.dq_plus_per_z2, dtype=float) * float(orbit.z2_minus)
    return [pred] * n, params, q0, dq0
