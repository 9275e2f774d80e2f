"""u1 of Remark 1: on PZ_alpha(v_f), v_d(t) ramps linearly from v1 to v2 over exactly the N transition
steps; the ramp's end time is the N-th transition impact (a scalar fixed point, solved by root finding).
"""

from __future__ import annotations

from scipy.optimize import brentq

from ..gait import Gait
from ..hzd.profiles import PROFILE_DEGREE, SpeedProfile, closed_form, linear_coefficients
from ..hzd.surface import Surface
from ..limits import check_steps
from .evaluation import profile_end
from .plans import TransitionPlan
from .running import evaluator_of, finish_plan, orbit_step
from .tables import orbit_on

__all__ = ["ramp_plan", "ramp_profiles"]


# --------------------------------------------------------------------------------------------- u1: ramp
def ramp_plan(surface: Gait, v1: float, v2: float, *, steps: int = 3) -> TransitionPlan:
    """u1 of Remark 1 on ``surface`` = PZ_alpha(v_f): v_d linear from v1 to v2 over exactly ``steps`` steps.

    A gait from a library brings its table (:mod:`gaitlib.transitions.tables`): the plan is then run on it, and
    its orbits at grid speeds read from it; otherwise everything is evaluated on the exact model.
    """
    n = check_steps(steps)
    params, settings = surface.params, surface.settings
    eps = settings.epsilon
    o1 = orbit_on(surface, v1)
    o2 = orbit_on(surface, v2)
    S = surface.surface
    on = evaluator_of(surface, params)
    delta = on.delta

    profiles = ramp_profiles(S, delta, o1.z2_plus, v1, v2, n, eps, n * 0.5 * (o1.period + o2.period))
    entries = [("initial_orbit", *orbit_step(o1))] + [("transition", S, p) for p in profiles] + [
        ("final_orbit", S, SpeedProfile.constant(v2, o2.period))]
    return finish_plan("ramp", v1, v2, entries, o1.z2_plus, o2, params, settings, {"ramp": "ok"}, v_f=surface.speed,
                       evaluators=[on] * len(entries))


def ramp_profiles(S: Surface, delta: float, z2_plus: float, v1: float, v2: float, n: int, eps: float,
                  T_guess: float) -> list[SpeedProfile]:
    """The ``n`` profiles of a ramp of v_d from v1 to v2 on the surface ``S`` (reset z2+ = ``delta`` z2-) entered
    at the hip speed ``z2_plus``: v_d linear in time from v1 at the first step's impact to v2 at the n-th step's
    impact (the ramp's end time T_ramp, a scalar fixed point found by root finding near ``T_guess`` [s])."""
    durations: list[float | None] = [None] * n  # the last evaluation's step durations: where the next one starts

    def transition(T_ramp: float) -> tuple[list[tuple[float, float, float]], float]:
        """Each step's (v_d at its start, at its end, duration) and the N-th impact's time, for a ramp ending at
        T_ramp (each step's v_d runs on along the ramp until its impact, then holds v2)."""
        ramps, t0, z2p = [], 0.0, z2_plus
        for k in range(n):
            remaining = max(T_ramp - t0, 1e-3)
            va = v1 + (v2 - v1) * min(t0 / T_ramp, 1.0)
            line = linear_coefficients(va, v2) if t0 < T_ramp else (v2,) * (PROFILE_DEGREE + 1)
            duration, z2m = profile_end(S, z2p, closed_form(line, remaining if t0 < T_ramp else 1.0, eps),
                                        durations[k])
            durations[k] = duration
            vb = v1 + (v2 - v1) * min((t0 + duration) / T_ramp, 1.0)
            ramps.append((va, vb, duration))
            t0 += duration
            z2p = delta * z2m
        return ramps, t0

    # the ramp's end is near T_guess (N times the orbits' mean period): bracket it within 10% of that first (the
    # same root as in the wide bracket, in fewer evaluations), else within [0.3, 3] times it
    gap = {T: transition(T)[1] - T for T in (0.9 * T_guess, 1.1 * T_guess)}
    lo, hi = (0.9 * T_guess, 1.1 * T_guess) if gap[0.9 * T_guess] * gap[1.1 * T_guess] < 0 else (0.3 * T_guess,
                                                                                                  3.0 * T_guess)
    T_ramp = float(brentq(lambda T: gap[T] if T in gap else transition(T)[1] - T, lo, hi, xtol=1e-12, rtol=1e-12))
    return [SpeedProfile.linear(va, vb, duration) for va, vb, duration in transition(T_ramp)[0]]
