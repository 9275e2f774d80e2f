"""u1 of Remark 1: on PZ_alpha(v_f), v_d(t) ramps linearly from v1 to v2 over exactly the N transition
steps; the ramp's end time is the N-th transition impact (a scalar fixed point, solved by root finding).
"""

from __future__ import annotations

from scipy.optimize import brentq

from ..dynamics.model import symbolic_model
from ..gait import Gait
from ..hzd.orbits import evaluate_orbit
from ..hzd.profiles import SpeedProfile
from ..limits import check_steps
from .plans import TransitionPlan, finish_plan, orbit_step, run_step

__all__ = ["ramp_plan"]


# --------------------------------------------------------------------------------------------- u1: ramp
def ramp_plan(surface: Gait, v1: float, v2: float, *, steps: int = 3) -> TransitionPlan:
    """u1 of Remark 1 on ``surface`` = PZ_alpha(v_f): v_d linear from v1 to v2 over exactly ``steps`` steps."""
    n = check_steps(steps)
    params, settings = surface.params, surface.settings
    model = symbolic_model(params)
    eps = settings.epsilon
    o1 = evaluate_orbit(surface, v1)
    o2 = evaluate_orbit(surface, v2)
    S = surface.surface
    delta = o1.reset.delta
    def transition(T_ramp: float) -> tuple[list[SpeedProfile], float]:
        profiles, t0, z2p = [], 0.0, o1.z2_plus
        for _ in range(n):
            remaining = max(T_ramp - t0, 1e-3)
            va = v1 + (v2 - v1) * min(t0 / T_ramp, 1.0)
            prof = SpeedProfile.linear(va, v2, remaining) if t0 < T_ramp else SpeedProfile.constant(v2, 1.0)
            run = run_step(model, S, z2p, prof, eps, quadrature=settings.tolerances.quadrature)
            vb = v1 + (v2 - v1) * min((t0 + run.duration) / T_ramp, 1.0)
            profiles.append(SpeedProfile.linear(va, vb, run.duration))
            t0 += run.duration
            z2p = delta * run.z2_minus
        return profiles, t0

    T_guess = n * 0.5 * (o1.period + o2.period)
    lo, hi = 0.3 * T_guess, 3.0 * T_guess
    T_ramp = float(brentq(lambda T: transition(T)[1] - T, lo, hi, xtol=1e-12, rtol=1e-12))
    profiles, _ = transition(T_ramp)
    entries = [("initial_orbit", *orbit_step(o1))] + [("transition", S, p) for p in profiles] + [
        ("final_orbit", S, SpeedProfile.constant(v2, o2.period))]
    return finish_plan("ramp", v1, v2, entries, o1.z2_plus, o2, params, settings, {"ramp": "ok"}, v_f=surface.speed)
