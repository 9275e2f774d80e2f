"""Re-planning from the measured state: the rest of a plan planned again from the post-impact state a robot
measured at the start of one of its transition steps (after a push, a slip, a misjudged impact).

A plan's transition steps are planned from the initial orbit's post-impact hip speed z2+; a robot pushed off it
enters step k with another z2+. :func:`replan` takes the measured state at that impact, either z2+ itself or
the full post-impact (q, dq) projected onto step k's surface (:func:`project_state`: z1 = theta(q) (10), z2 =
dtheta/dq dq (12), and the output errors y2, dy2 of (13) reported), and plans the plan's remaining N - k + 1
transition steps from it, ending on the same final orbit O(v2) with the same method.

v_d enters the first re-planned step with the output error y1 = z2+ - v_d (11) the plan had at that impact, so
(17) asks the hip for the planned acceleration there: v_d steps at the impact by the measured z2+'s deviation
instead of staying continuous (T3), which would ask for more (a push back) or less (a push forward) of the
ankle. ``free_start=True`` lets (29) optimise the entering v_d too: the reduced model's J2 drops and its
constraints hold, but its optimum sits on the ZMP bound, and measured in MuJoCo (benchmarks/bench_replan.py) a
push at the first transition step of 0.15 -> 0.30 m/s re-planned that way rocks the foot onto its toe; it is not
the default.

- ``same_surface`` (u2): (29) solved again from the measured z2+ on PZ_alpha(v_f) for the steps left, the last
  impact landing exactly on O(v2, alpha) (T4); IPOPT starts from the plan's remaining profiles (0.04-0.5 s once
  the solver of that many steps is built);
- ``ramp`` (u1): v_d ramps again to v2 over the steps left, run from the measured z2+ (no solve: the library's
  tables compose it in milliseconds). A ramp does not aim its last impact at O(v2): its final-orbit residual says
  how far off it lands, as for any ramp;
- ``connecting`` and ``optimal`` are refused: their steps' surfaces were solved for the planned speeds, so a new
  entry speed needs new surfaces ((30) per hop, or the whole-transition NLP, seconds to tens of seconds, beyond
  the few seconds a re-plan between two impacts can take); re-plan such a transition with same_surface.

The re-planned plan is a :class:`~gaitlib.transitions.plans.TransitionPlan` of the steps left (its first step is
step k of the plan, its last the final orbit step; no initial-orbit step), with ``from_state`` saying where it
starts. A new :class:`gaitlib.control.PlanController` of it runs from that impact on (its step 0 is the plan's
step k, so its stance leg is the plan's stance leg of step k if k is even, the other one if k is odd).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError
from ..gait import Gait
from ..hzd.controller import controller_functions
from ..hzd.profiles import SpeedProfile
from ..hzd.surface import Surface
from ..limits import MeasuredState, Method, parse_state
from ..parameters import BipedParams
from .plans import TransitionPlan
from .ramp import ramp_profiles
from .running import evaluator_of, finish_plan
from .same_surface import SameSurfaceProblem
from .tables import orbit_on

__all__ = ["MAX_OUTPUT_ERROR", "MAX_OUTPUT_RATE_ERROR", "MAX_PHASE_ERROR", "Z2_RATIO_RANGE", "REPLANNED_METHODS",
           "Projection", "project_state", "measured_z2_plus", "replan", "check_plan_robot", "check_replannable"]

#: The largest output error |y2| (13) a measured post-impact state may have [rad]: (17) drives it to zero at the
#: rate epsilon, so the reduced model the re-plan runs on holds after a transient; beyond it the robot is not on the
#: step's surface and a plan of its zero dynamics says nothing of what it will do.
MAX_OUTPUT_ERROR = 0.05
#: The largest output rate error |dy2| [rad/s] of a measured post-impact state.
MAX_OUTPUT_RATE_ERROR = 0.5
#: The largest |phase (16)| at the impact [-]: the step starts at z1 = z1+ (tau = 0).
MAX_PHASE_ERROR = 0.05
#: The measured z2+ over the z2+ the plan predicts at that step must lie in this range [-] (a push of at most
#: half the hip speed, either way).
Z2_RATIO_RANGE = (0.5, 1.5)
#: The methods whose plans are re-planned (the others are refused, see the module's docstring).
REPLANNED_METHODS = (Method.SAME_SURFACE, Method.RAMP)


@dataclass(frozen=True)
class Projection:
    """A measured pinned state projected onto a surface PZ_alpha: z1 (10) [m], z2 (12) [m/s], the phase (16) [-],
    and the output errors y2 = ya(q) - yd(tau) (13) [rad] and their rates dy2 [rad/s] (zero on the surface)."""

    z1: float
    z2: float
    tau: float
    y2: tuple[float, ...]
    dy2: tuple[float, ...]

    @property
    def y2_max(self) -> float:
        return float(max(abs(x) for x in self.y2))

    @property
    def dy2_max(self) -> float:
        return float(max(abs(x) for x in self.dy2))


def project_state(q: Any, dq: Any, surface: Surface, params: BipedParams) -> Projection:
    """(q, dq) in the stance leg's pinned coordinates projected onto ``surface``: (z1, z2) of the zero dynamics
    and what is left off it (y2, dy2), from the controller's own functions (:func:`gaitlib.controller_functions`,
    the outputs (13) and (16) of (17))."""
    model = symbolic_model(params)
    fns = controller_functions(model)
    q = np.asarray(q, dtype=float).ravel()
    dq = np.asarray(dq, dtype=float).ravel()
    if q.size != params.nq or dq.size != params.nq:
        raise InvalidInputError(f"from_state.q and from_state.dq must have the robot's nq = {params.nq} entries, "
                                f"got {q.size} and {dq.size}")
    args = (q, dq, surface.alpha, surface.z1_plus, surface.z1_minus, 0.0, 0.0)
    _, y1, y2, dy2, tau = fns.runtime(*args)  # with v_d = 0, y1 = z2 - v_d is z2
    z1 = float(model.z1(q))
    return Projection(z1=z1, z2=float(y1), tau=float(tau), y2=tuple(np.array(y2).ravel().tolist()),
                      dy2=tuple(np.array(dy2).ravel().tolist()))


def check_plan_robot(plan: TransitionPlan, params: BipedParams) -> None:
    """Refuse a plan made for another robot than ``params``.

    Raises:
        InvalidInputError: naming both robots.
    """
    if plan.params != params:
        raise InvalidInputError(f"plan is for the robot {plan.params.name!r} (nq = {plan.params.nq}), not for this "
                                f"planner's robot {params.name!r} (nq = {params.nq}): re-plan it with a planner of "
                                "that robot")


def check_replannable(plan: TransitionPlan) -> None:
    """Refuse a plan whose method is not re-planned (:data:`REPLANNED_METHODS`), or one that is not a whole plan.

    Raises:
        InvalidInputError: naming the method, or what the plan is.
    """
    if plan.method not in REPLANNED_METHODS:
        raise InvalidInputError(f"plan of method {plan.method!r} cannot be re-planned from a measured state (its "
                                "surfaces were solved for the planned speeds; a new entry speed needs new surfaces, "
                                "seconds to tens of seconds): re-plan methods "
                                f"{', '.join(str(m) for m in REPLANNED_METHODS)}")
    n = plan.n_transition_steps
    if plan.from_state is not None or len(plan.steps) != n + 2 or plan.steps[0].role != "initial_orbit":
        raise InvalidInputError("plan must be a whole plan (initial orbit, N transition steps, final orbit), not "
                                "one already re-planned: re-plan the plan it came from")


def measured_z2_plus(plan: TransitionPlan, state: MeasuredState) -> tuple[float, Projection | None]:
    """The post-impact hip speed z2+ of ``state`` at the start of plan step ``state.step`` (given, or projected from
    (q, dq) onto that step's surface), checked against what the projection can absorb.

    Raises:
        InvalidInputError: the projection's output errors beyond :data:`MAX_OUTPUT_ERROR`,
            :data:`MAX_OUTPUT_RATE_ERROR` or :data:`MAX_PHASE_ERROR`, or z2+ outside :data:`Z2_RATIO_RANGE` of the
            plan's prediction, naming the field, the limit and the value.
    """
    step = plan.steps[state.step]
    proj = None
    if state.z2_plus is not None:
        z2 = state.z2_plus
    else:
        proj = project_state(state.q, state.dq, step.surface, plan.params)
        for name, value, limit, unit in (("q", proj.y2_max, MAX_OUTPUT_ERROR, "rad: the output error |y2| (13)"),
                                         ("dq", proj.dy2_max, MAX_OUTPUT_RATE_ERROR,
                                          "rad/s: the output rate error |dy2|"),
                                         ("q", abs(proj.tau), MAX_PHASE_ERROR,
                                          "(the phase (16) at the impact, 0 at z1 = z1+)")):
            if not value <= limit:  # NaN too
                raise InvalidInputError(f"from_state.{name} is off step {state.step}'s surface beyond what the "
                                        f"projection absorbs: {value:.4g} > {limit:g} {unit}")
        z2 = proj.z2
    lo, hi = (r * step.z2_plus for r in Z2_RATIO_RANGE)
    if not lo <= z2 <= hi:
        raise InvalidInputError(f"from_state.z2_plus must be in [{lo:.4g}, {hi:.4g}] m/s ({Z2_RATIO_RANGE[0]:g} to "
                                f"{Z2_RATIO_RANGE[1]:g} times the z2+ = {step.z2_plus:.4g} m/s the plan predicts at "
                                f"step {state.step}), got {z2:.4g}")
    return z2, proj


def replan(plan: TransitionPlan, state: Any, surface: Gait, *, free_start: bool = False) -> TransitionPlan:
    """The rest of ``plan`` planned again from the state measured at the impact that begins step ``state.step``.

    Args:
        plan: a ramp or same_surface plan (N transition steps between its orbit steps).
        state: a :class:`~gaitlib.limits.MeasuredState` or its dict (:func:`~gaitlib.limits.parse_state`).
        surface: the gait whose surface PZ_alpha(v_f) carries the plan (a library's brings its table).
        free_start: for same_surface, optimise v_d entering the first step re-planned too (default: it enters
            with the plan's output error y1 at that impact, as the ramp does; see the module's docstring).

    Returns:
        The plan of steps k..N and the final orbit step, run from the measured z2+, its ``from_state`` set.

    Raises:
        InvalidInputError: a method that is not re-planned, a bad state or step, a plan on another surface.
    """
    check_replannable(plan)
    method, n = plan.method, plan.n_transition_steps
    st = parse_state(state, n, nq=plan.params.nq)
    check_plan_robot(plan, surface.params)
    k = st.step
    S = surface.surface
    if any(s.surface != S for s in plan.steps):
        raise InvalidInputError(f"plan runs on another surface than PZ_alpha(v_f = {surface.speed}) given")
    z2, proj = measured_z2_plus(plan, st)
    left = plan.steps[k:-1]
    # v_d enters with the output error y1 = z2+ - v_d (11) the plan had at this impact: (17) then asks the planned
    # acceleration of the hip there, whatever the push (v_d steps at the impact by the measured z2+'s deviation);
    # with free_start, same_surface optimises it from there
    v_start = float(left[0].profile.coefficients[0]) + (z2 - plan.steps[k].z2_plus)
    v2, eps, m = plan.v2, surface.settings.epsilon, len(left)
    o2 = orbit_on(surface, v2)
    on = evaluator_of(surface, surface.params)
    status: dict[str, str]
    if method == Method.SAME_SURFACE:
        profiles, why = SameSurfaceProblem(surface, steps=m).solve_from(z2, v_start, v2,
                                                                       guess=[s.profile for s in left],
                                                                       free_start=free_start)
        status = {"same_surface_29": why}
    else:
        T_guess = sum(s.duration for s in left)
        profiles = ramp_profiles(S, on.delta, z2, v_start, v2, m, eps, T_guess)
        status = {"ramp": "ok"}
    entries = [("transition", S, p) for p in profiles] + [("final_orbit", S, SpeedProfile.constant(v2, o2.period))]
    origin: dict[str, float] = {"step": k, "z2_plus": z2, "z2_plus_planned": plan.steps[k].z2_plus}
    if proj is not None:
        origin |= {"y2_max": proj.y2_max, "dy2_max": proj.dy2_max, "phase": proj.tau}
    out = finish_plan(method, plan.v1, v2, entries, z2, o2, surface.params, surface.settings, status,
                      v_f=plan.v_f, evaluators=[on] * len(entries))
    warn = (f"re-planned from step {k} of {n + 1}: z2+ = {z2:.4g} m/s measured, {plan.steps[k].z2_plus:.4g} m/s "
            "planned")
    return dataclasses.replace(out, from_state=origin, warnings=out.warnings + (warn,))
