"""u2, problem (29): on PZ_alpha(v_f), v_d optimised over N steps (a cubic Bezier per step in normalised
step time, continuous at impacts (T3)), starting on O(v1, alpha(v_f)) and ending exactly on
O(v2, alpha(v_f)) (T4).
"""

from __future__ import annotations

import functools
import logging
import time
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import PATH_KIND, constraint_functions
from ..dynamics.model import NQ, contact_margins, symbolic_model
from ..gait import Gait
from ..hzd.orbits import Orbit, evaluate_orbit
from ..hzd.profiles import SpeedProfile, profile_state
from ..limits import check_steps
from ..optimization.nlp import BuiltNLP, Constraints, clenshaw_curtis, impact_scale, ipopt_options, path_scale
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .connecting import K
from .plans import TransitionPlan, finish_plan, orbit_step
from .surrogate import N_SERIES, SURROGATE_DEGREE, surface_series, torque_and_wrench

__all__ = ["SameSurfaceProblem"]

log = logging.getLogger(__name__)


N_NODES_PROFILE = 15  # nodes per step in (29): the surface is fixed, only the speed varies
RHO = 100.0  # exact-penalty weight of the elastic slack in (29), per unit of scaled violation


# ------------------------------------------------------------------------------------- u2: problem (29)
def same_surface_plan(surface: Gait, v1: float, v2: float, profiles: list[SpeedProfile], status: dict[str, str],
                      orbits: tuple[Orbit, Orbit] | None = None) -> TransitionPlan:
    """The plan O(v1, alpha) -> transition steps with ``profiles`` -> O(v2, alpha) on one surface, as it runs
    (used for (29)'s solutions and for profiles read from a library)."""
    o1, o2 = orbits or (evaluate_orbit(surface, v1), evaluate_orbit(surface, v2))
    S = surface.surface
    entries = [("initial_orbit", *orbit_step(o1))] + [("transition", S, p) for p in profiles] + [
        ("final_orbit", S, SpeedProfile.constant(v2, o2.period))]
    return finish_plan("same_surface", v1, v2, entries, o1.z2_plus, o2, surface.params, surface.settings, status,
                   v_f=surface.speed)


def _profile_matrix(free: Any, v_start: Any, v_end: Any, n: int) -> list[Any]:
    """Per-step coefficient rows from the free vector: [interior (K-1) per step, then N-1 junctions]."""
    rows = []
    junction = [v_start] + [free[n * (K - 1) + k] for k in range(n - 1)] + [v_end]
    for k in range(n):
        interior = [free[k * (K - 1) + i] for i in range(K - 1)]
        rows.append(ca.horzcat(junction[k], *interior, junction[k + 1]))
    return rows


@functools.lru_cache(maxsize=16)
def _build29(params: BipedParams, settings: GaitSettings, options: SolverOptions, n: int) -> BuiltNLP:
    t0 = time.perf_counter()
    model = symbolic_model(params)
    cons = constraint_functions(model)
    eps = settings.epsilon
    mg = params.total_mass * params.g
    n_free = n * (K - 1) + (n - 1)
    # profile coefficients, the step times T_k, and one elastic slack sigma >= 0 on the contact constraints:
    # with the exact penalty RHO sigma, sigma = 0 whenever the hard problem is feasible; when it is not
    # (e.g. the initial orbit itself violates the ZMP), the plan is the least-violating one and says so.
    x = ca.SX.sym("x", n_free + n + 1)
    sigma = x[n_free + n]
    # parameters: the surface's torque/wrench series (gaitlib.transitions.surrogate), its phase ends, its reset, the
    # orbits at both ends and their fixed efforts
    series = ca.SX.sym("series", N_SERIES, SURROGATE_DEGREE + 1)
    z1p, z1m, delta = ca.SX.sym("z1p"), ca.SX.sym("z1m"), ca.SX.sym("delta")
    q_minus, psi_minus = ca.SX.sym("q_minus", NQ), ca.SX.sym("psi_minus", NQ)
    v1, v2, z2_entry, z2_target, e_fixed = (ca.SX.sym(s) for s in ("v1", "v2", "z2_entry", "z2_target", "e_fixed"))
    p = ca.vertcat(ca.vec(series), z1p, z1m, delta, q_minus, psi_minus, v1, v2, z2_entry, z2_target, e_fixed)
    rows = _profile_matrix(x, v1, v2, n)
    Ts = [x[n_free + k] for k in range(n)]
    d = z1m - z1p
    nodes, weights = clenshaw_curtis(N_NODES_PROFILE)
    cons_g = Constraints()
    add = cons_g.add

    scale_path = path_scale(params, settings)
    contact_rows = [i for i, k in enumerate(PATH_KIND) if k in ("force", "moment")]
    effort = 0
    residuals = []  # effort = |r|^2
    z2p = z2_entry
    for k in range(n):
        t = Ts[k] * ca.DM(nodes).T
        z1n, z2n, vdn = profile_state(t, Ts[k], rows[k], z1p, z2p, eps)
        dz2n = -eps * (z2n - vdn)
        u, lam = torque_and_wrench(series, (z1n - z1p) / d, z2n, dz2n)
        effort += Ts[k] * ca.dot(ca.DM(weights), ca.sum1(u * u).T)
        residuals.append(ca.vec(u * ca.repmat(ca.sqrt(Ts[k] * ca.DM(weights).T), NQ, 1)))
        contact = contact_margins(params, lam)
        for i in contact_rows:
            add(contact[i, :] / scale_path[PATH_KIND[i]] + sigma, 0.0, ca.inf)
        z1e, z2e, _ = profile_state(Ts[k], Ts[k], rows[k], z1p, z2p, eps)
        add(z1e - z1m, 0.0, 0.0)  # the step ends at the guard
        imp = cons.impact(q_minus, psi_minus * z2e, d, d, settings.clearance, settings.max_landing_speed, 1.0)
        add(imp / impact_scale(params), 0.0, ca.inf)
        z2p = delta * z2e  # reset (24)
    add(z2p - z2_target, 0.0, 0.0)  # (T4): the last impact lands exactly on O(v2, alpha)
    J2 = (e_fixed + effort) / (mg * (n + 2) * d)
    nlp = {"x": x, "p": p, "f": J2 + RHO * sigma, "g": cons_g.expr}
    extra = {}
    if options.hessian == "gauss-newton":
        # J2 = (e_fixed + |r|^2) / (m g (N + 2) d): Gauss-Newton 2 Jr^T Jr / (m g (N + 2) d)
        r = ca.vertcat(*residuals)
        Jr = ca.jacobian(r, x)
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", len(cons_g))
        H = 2.0 * lam_f * (Jr.T @ Jr) / (mg * (n + 2) * d)
        extra["hess_lag"] = ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(H)],
                                        ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    solver = ca.nlpsol("same_surface_29", "ipopt", nlp, {**extra, **ipopt_options(options)})
    unpack = ca.Function("unpack29", [x, p], [ca.vertcat(*rows), ca.vertcat(*Ts), J2])
    lbx = np.r_[np.full(n_free, 0.01), np.full(n, 0.05), 0.0]
    ubx = np.r_[np.full(n_free, 2.0), np.full(n, 10.0), 1.0]
    return BuiltNLP(solver, unpack, np.array(cons_g.lbg), np.array(cons_g.ubg), lbx, ubx, time.perf_counter() - t0)


class SameSurfaceProblem:
    """Problem (29) on one surface PZ_alpha(v_f) for N steps; the solver is built once and reused."""

    def __init__(self, surface: Gait, *, steps: int = 3, options: SolverOptions | None = None) -> None:
        self.surface = surface
        self.steps = check_steps(steps)
        self.options = options or SolverOptions()

    @property
    def built(self) -> BuiltNLP:
        return _build29(self.surface.params, self.surface.settings, self.options, self.steps)

    def solve(self, v1: float, v2: float) -> TransitionPlan:
        """u2 from O(v1, alpha) to O(v2, alpha); the plan's status says whether IPOPT converged."""
        sol, params = self.surface, self.surface.params
        n = self.steps
        o1, o2 = evaluate_orbit(sol, v1), evaluate_orbit(sol, v2)
        r = o1.reset
        S = sol.surface
        series = surface_series(symbolic_model(params), S)
        p = np.r_[series.ravel(order="F"), S.z1_plus, S.z1_minus, r.delta, r.q_minus, r.psi_minus, v1, v2,
                  o1.z2_plus, o2.z2_plus, o1.effort + o2.effort]
        # initial guess: the ramp's shape, per-step durations interpolated between the orbits'
        vs = v1 + (v2 - v1) * np.arange(n + 1) / n
        interior = [vs[k] + (vs[k + 1] - vs[k]) * i / K for k in range(n) for i in range(1, K)]
        T0 = [o1.period + (o2.period - o1.period) * (k + 0.5) / n for k in range(n)]
        x0 = np.r_[interior, vs[1:-1], T0, 0.0]
        b = self.built
        t0 = time.perf_counter()
        res, stats = b(x0, p)
        solve_time = time.perf_counter() - t0
        status = str(stats.get("return_status", "unknown"))
        C, Ts, _ = b.unpack(res["x"], p)
        C, Ts = np.array(C), np.array(Ts).ravel()
        plan = same_surface_plan(sol, v1, v2, [SpeedProfile(C[k], Ts[k]) for k in range(n)],
                                 {"same_surface_29": status}, orbits=(o1, o2))
        log.info("(29) %.3f -> %.3f: %s, %d iterations, %.3f s, J2 = %.5f", v1, v2, status,
                 stats.get("iter_count", -1), solve_time, plan.J2)
        return plan
