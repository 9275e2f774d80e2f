"""Transitions between walking speeds: the ramp u1 (Remark 1), the optimal profile on one surface (29) u2,
and chains of one-step connecting surfaces (30) u3; all evaluated by J2 (31) as they run.

- u1: on PZ_alpha(v_f), v_d(t) ramps linearly from v1 to v2 over exactly the N transition steps: the ramp's
  end time is the N-th transition impact (a scalar fixed point, solved by root finding).
- u2, (29): on PZ_alpha(v_f), v_d optimised over N steps (a cubic Bezier per step in normalised step time,
  continuous at impacts (T3)), starting on O(v1, alpha(v_f)) and ending exactly on O(v2, alpha(v_f)) (T4).
- u3, (30): beta(v, v') connects PZ_alpha(v) to PZ_alpha(v') in one step with its own v_d. (TR1) holds by
  construction: beta_0, beta_1 are alpha(v)'s (the post-impact state of O(v, alpha(v)) lands on PZ_beta at
  position and velocity level) and beta_5, beta_6 give beta's end the configuration and velocity direction
  of alpha(v')'s end, whose impact lands on PZ_alpha(v') because alpha(v') satisfies (N1). The free
  quantities are beta_2..beta_4, the profile's interior coefficients and the step time.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from ._nlp import BuiltNLP, Constraints, Problem, impact_scale, ipopt_options, path_scale
from .constraints import PATH_KIND, constraint_functions, contact_margins
from .errors import InvalidInputError, SolverFailedError
from .gait import Gait
from .model import NQ, symbolic_model
from .optimization import ALPHA_BOX, KNEE_BACKOFF, GaitSolution, clenshaw_curtis, dense_clearance, knee_rows
from .orbits import Orbit, evaluate_orbit
from .parameters import BipedParams
from .plans import J2_of, TransitionPlan, run_plan
from .profiles import PROFILE_DEGREE, SpeedProfile, profile_state
from .settings import GaitSettings, SolverOptions
from .surrogate import N_SERIES, SURROGATE_DEGREE, surface_series, torque_and_wrench
from .zero_dynamics import ALPHA_SHAPE, Surface, pz_functions, reset_map

__all__ = ["ramp_plan", "SameSurfaceProblem", "ConnectingProblem", "ConnectingSolution", "chain_plan",
           "optimal_gait", "connection", "beta_boundary", "MAX_STEPS", "TransitionError", "limit_built_solvers",
           "built_solvers"]

log = logging.getLogger(__name__)

MAX_STEPS = 10  # transition steps accepted by the planner
N_NODES_PROFILE = 15  # nodes per step in (29): the surface is fixed, only the speed varies
K = PROFILE_DEGREE
RHO = 100.0  # exact-penalty weight of the elastic slack in (29), per unit of scaled violation


class TransitionError(SolverFailedError):
    """A transition problem failed; ``result`` carries what was found."""


def _check_steps(steps: Any) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 1 <= int(steps) <= MAX_STEPS:
        raise InvalidInputError(f"steps must be an integer in [1, {MAX_STEPS}], got {steps!r}")
    return int(steps)


def _orbit_steps(orbit: Orbit) -> tuple[Surface, SpeedProfile]:
    return orbit.surface, SpeedProfile.constant(orbit.speed, orbit.period)


def _finish(method: str, v1: float, v2: float, entries: list[tuple[str, Surface, SpeedProfile]], z2_entry: float,
            target_orbit: Orbit, params: BipedParams, settings: GaitSettings, status: dict[str, str],
            **kw: Any) -> TransitionPlan:
    steps, bad = run_plan(entries, z2_entry, epsilon=settings.epsilon, params=params, settings=settings)
    # the post-impact speed entering the final orbit step
    residual = abs(steps[-1].z2_plus - target_orbit.z2_plus)
    return TransitionPlan(v1=v1, v2=v2, method=method, steps=tuple(steps), J2=J2_of(steps, params),
                          final_orbit_residual=residual, status=status, violations=bad, params=params, **kw)


# --------------------------------------------------------------------------------------------- u1: ramp
def ramp_plan(surface: Gait, v1: float, v2: float, *, steps: int = 3) -> TransitionPlan:
    """u1 of Remark 1 on ``surface`` = PZ_alpha(v_f): v_d linear from v1 to v2 over exactly ``steps`` steps."""
    n = _check_steps(steps)
    params, settings = surface.params, surface.settings
    model = symbolic_model(params)
    eps = settings.epsilon
    o1 = evaluate_orbit(surface, v1)
    o2 = evaluate_orbit(surface, v2)
    S = surface.surface
    delta = o1.reset.delta
    from .plans import run_step

    def transition(T_ramp: float) -> tuple[list[SpeedProfile], float]:
        profiles, t0, z2p = [], 0.0, o1.z2_plus
        for _ in range(n):
            remaining = max(T_ramp - t0, 1e-3)
            va = v1 + (v2 - v1) * min(t0 / T_ramp, 1.0)
            prof = SpeedProfile.linear(va, v2, remaining) if t0 < T_ramp else SpeedProfile.constant(v2, 1.0)
            run = run_step(model, S, z2p, prof, eps)
            vb = v1 + (v2 - v1) * min((t0 + run.duration) / T_ramp, 1.0)
            profiles.append(SpeedProfile.linear(va, vb, run.duration))
            t0 += run.duration
            z2p = delta * run.z2_minus
        return profiles, t0

    T_guess = n * 0.5 * (o1.period + o2.period)
    lo, hi = 0.3 * T_guess, 3.0 * T_guess
    T_ramp = float(brentq(lambda T: transition(T)[1] - T, lo, hi, xtol=1e-12, rtol=1e-12))
    profiles, _ = transition(T_ramp)
    entries = [("initial_orbit", *_orbit_steps(o1))] + [("transition", S, p) for p in profiles] + [
        ("final_orbit", S, SpeedProfile.constant(v2, o2.period))]
    return _finish("ramp", v1, v2, entries, o1.z2_plus, o2, params, settings, {"ramp": "ok"}, v_f=surface.speed)


# ------------------------------------------------------------------------------------- u2: problem (29)
def same_surface_plan(surface: Gait, v1: float, v2: float, profiles: list[SpeedProfile], status: dict[str, str],
                      orbits: tuple[Orbit, Orbit] | None = None) -> TransitionPlan:
    """The plan O(v1, alpha) -> transition steps with ``profiles`` -> O(v2, alpha) on one surface, as it runs
    (used for (29)'s solutions and for profiles read from a library)."""
    o1, o2 = orbits or (evaluate_orbit(surface, v1), evaluate_orbit(surface, v2))
    S = surface.surface
    entries = [("initial_orbit", *_orbit_steps(o1))] + [("transition", S, p) for p in profiles] + [
        ("final_orbit", S, SpeedProfile.constant(v2, o2.period))]
    return _finish("same_surface", v1, v2, entries, o1.z2_plus, o2, surface.params, surface.settings, status,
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
    # parameters: the surface's torque/wrench series (gaitlib.surrogate), its phase ends, its reset, the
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


def limit_built_solvers(maxsize: int) -> None:
    """Keep at most ``maxsize`` built (29) solvers in this process (one per N, robot, settings and solver
    options), the least recently used evicted; dropping the current cache frees its solvers. Each solver holds
    its CasADi expression graph and IPOPT workspace, more for a larger N (see the service's
    ``benchmarks/bench_service_memory.py``); the default keeps 16."""
    global _build29
    if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 1:
        raise InvalidInputError(f"maxsize must be an integer >= 1, got {maxsize!r}")
    _build29 = functools.lru_cache(maxsize=maxsize)(_build29.__wrapped__)


def built_solvers() -> functools._CacheInfo:
    """How many (29) solvers this process holds (``currsize``), its cap (``maxsize``), and how many it built
    (``misses``) or reused (``hits``)."""
    return _build29.cache_info()


class SameSurfaceProblem:
    """Problem (29) on one surface PZ_alpha(v_f) for N steps; the solver is built once and reused."""

    def __init__(self, surface: Gait, *, steps: int = 3, options: SolverOptions | None = None) -> None:
        self.surface = surface
        self.steps = _check_steps(steps)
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


# ------------------------------------------------------------------------------ u3: problem (30), chains
N_NODES_CONNECTING = 41  # the surface shape is optimised, so as many nodes as (26)


def beta_boundary(alpha_a: Any, z1p_a: Any, z1m_a: Any, alpha_b: Any, z1p_b: Any, z1m_b: Any, mid: Any) -> Any:
    """beta with (TR1) by construction: ends copied from alpha(v) (start) and alpha(v') (end), rescaled to
    beta's step length so that the phase derivatives match; ``mid`` = beta_2..beta_4 (4 x 3)."""
    d_a, d_b = z1m_a - z1p_a, z1m_b - z1p_b
    d = z1m_b - z1p_a
    b0 = alpha_a[:, 0]
    b1 = alpha_a[:, 0] + (alpha_a[:, 1] - alpha_a[:, 0]) * d / d_a
    b6 = alpha_b[:, 6]
    b5 = alpha_b[:, 6] - (alpha_b[:, 6] - alpha_b[:, 5]) * d / d_b
    cat = ca.horzcat if isinstance(mid, (ca.SX, ca.MX)) else (lambda *c: np.column_stack(c))
    return cat(b0, b1, mid, b5, b6) if isinstance(mid, (ca.SX, ca.MX)) else cat(b0, b1, *mid.T, b5, b6)


@functools.lru_cache(maxsize=8)
def _build30(params: BipedParams, settings: GaitSettings, options: SolverOptions) -> BuiltNLP:
    t0 = time.perf_counter()
    model = symbolic_model(params)
    cons = constraint_functions(model)
    pzf = pz_functions(model)
    eps = settings.epsilon
    mg = params.total_mass * params.g
    x = ca.SX.sym("x", 12 + (K - 1) + 1)  # beta_2..beta_4, interior profile coefficients, T
    mid = ca.reshape(x[:12], 4, 3)
    prof_mid = x[12:12 + K - 1]
    T = x[12 + K - 1]
    alpha_a, alpha_b = ca.SX.sym("alpha_a", *ALPHA_SHAPE), ca.SX.sym("alpha_b", *ALPHA_SHAPE)
    z1p_a, z1m_a, z1p_b, z1m_b = (ca.SX.sym(n) for n in ("z1p_a", "z1m_a", "z1p_b", "z1m_b"))
    v, v_next, z2_entry = ca.SX.sym("v"), ca.SX.sym("v_next"), ca.SX.sym("z2_entry")
    p = ca.vertcat(ca.vec(alpha_a), z1p_a, z1m_a, ca.vec(alpha_b), z1p_b, z1m_b, v, v_next, z2_entry)
    beta = beta_boundary(alpha_a, z1p_a, z1m_a, alpha_b, z1p_b, z1m_b, mid)
    z1p, z1m = z1p_a, z1m_b
    coeffs = ca.horzcat(v, prof_mid.T, v_next)
    cons_g = Constraints()
    add = cons_g.add

    m = N_NODES_CONNECTING
    nodes, weights = clenshaw_curtis(m)
    ones = ca.DM.ones(1, m)
    t = T * ca.DM(nodes).T
    z1n, z2n, vdn = profile_state(t, T, coeffs, z1p, z2_entry, eps)
    args = (z1n, z2n, -eps * (z2n - vdn), ca.repmat(beta, 1, m), z1p * ones, z1m * ones)
    u = pzf.torque.map(m)(*args)[0]
    effort = T * ca.dot(ca.DM(weights), ca.sum1(u * u).T)
    path = cons.path.map(m)(*args, settings.clearance * ones)
    scale_path = path_scale(params, settings)
    for i, kind in enumerate(PATH_KIND):
        if kind == "angle":
            continue  # the knees: certified for every tau below
        row = path[i, :] / scale_path[kind]
        add(row[:, 1:-1] if kind == "height" else row, 0.0, ca.inf)
    add(dense_clearance(cons, beta, z1p, z1m, settings) / settings.clearance, 0.0, ca.inf)
    knees = knee_rows(beta, settings)
    add(knees[0, :], KNEE_BACKOFF, ca.inf)
    add(knees[1, :], -ca.inf, -KNEE_BACKOFF)
    z1e, z2e, _ = profile_state(T, T, coeffs, z1p, z2_entry, eps)
    add(z1e - z1m, 0.0, 0.0)
    q_m, psi_m, _ = pzf.reconstruct(z1m, beta, z1p, z1m)
    # the end of beta is alpha(v')'s end (TR1), so its touch-down is judged with alpha(v')'s own step length
    d_b = z1m_b - z1p_b
    imp = cons.impact(q_m, psi_m * z2e, d_b, d_b, settings.clearance, settings.max_landing_speed, 1.0)
    add(imp / impact_scale(params), 0.0, ca.inf)
    J1 = effort / (mg * d_b)  # the foot lands where alpha(v') lands it: d_b, not the hip's travel d
    nlp = {"x": x, "p": p, "f": J1, "g": cons_g.expr}
    solver = ca.nlpsol("connecting_30", "ipopt", nlp, ipopt_options(options, mu_strategy="adaptive"))
    unpack = ca.Function("unpack30", [x, p], [beta, coeffs, T, z2e, J1])
    lbx = np.r_[np.full(12, -ALPHA_BOX), np.full(K - 1, 0.01), 0.05]
    ubx = np.r_[np.full(12, ALPHA_BOX), np.full(K - 1, 2.0), 10.0]
    return BuiltNLP(solver, unpack, np.array(cons_g.lbg), np.array(cons_g.ubg), lbx, ubx, time.perf_counter() - t0)


@dataclass(frozen=True)
class ConnectingSolution:
    """beta(v, v') of (30) with its v_d profile, judged on a fine grid.

    Attributes:
        found: IPOPT converged and every constraint holds on the fine grid with (TR1) <= 1e-8.
        tr1_residual: largest (TR1) residual, position and velocity level, both ends.
    """

    v: float
    v_next: float
    surface: Surface
    profile: SpeedProfile
    J1: float
    z2_plus: float
    z2_minus: float
    status: str
    iterations: int
    solve_time: float
    tr1_residual: float
    violations: dict[str, float]
    step_length: float  # [m] where the foot lands at the end of the step (alpha(v')'s step length)

    @property
    def found(self) -> bool:
        return self.status == "Solve_Succeeded" and not self.violations and self.tr1_residual <= 1e-8


class ConnectingProblem(Problem):
    """Problem (30) for one robot and settings; the solver is built once and reused for every pair."""

    @property
    def built(self) -> BuiltNLP:
        return _build30(self.params, self.settings, self.options)

    def solve(self, a: Gait, b: Gait) -> ConnectingSolution:
        """beta(a.speed, b.speed) from O(a.speed, alpha_a) onto PZ_alpha_b in one step."""
        from .plans import run_step, step_margins, violated

        model = symbolic_model(self.params)
        oa = a.orbit if a.orbit is not None else evaluate_orbit(a, a.speed)
        ob = b.orbit if b.orbit is not None else evaluate_orbit(b, b.speed)
        Sa, Sb = a.surface, b.surface
        p = np.r_[Sa.alpha.ravel(order="F"), Sa.z1_plus, Sa.z1_minus, Sb.alpha.ravel(order="F"), Sb.z1_plus,
                  Sb.z1_minus, a.speed, b.speed, oa.z2_plus]
        prof0 = a.speed + (b.speed - a.speed) * np.arange(1, K) / K
        T0 = 0.5 * (oa.period + ob.period)
        bl = self.built
        # (30) is non-convex: start from the mean of the two surfaces' interior columns, then from each of
        # them, and keep the best converged solution (deterministic, at most three solves).
        t0 = time.perf_counter()
        best: tuple[float, Any, dict[str, Any]] | None = None
        for mid0 in (0.5 * (Sa.alpha[:, 2:5] + Sb.alpha[:, 2:5]), Sb.alpha[:, 2:5], Sa.alpha[:, 2:5]):
            x0 = np.r_[mid0.ravel(order="F"), prof0, T0]
            res, stats = bl(x0, p)
            ok = bool(stats.get("success", False))
            key = float(res["f"]) if ok else math.inf
            if best is None or key < best[0]:
                best = (key, res, stats)
            if ok:
                break
        assert best is not None
        _, res, stats = best
        solve_time = time.perf_counter() - t0
        beta, coeffs, T, _, J1 = bl.unpack(res["x"], p)
        surface = Surface(alpha=np.array(beta), z1_plus=Sa.z1_plus, z1_minus=Sb.z1_minus)
        profile = SpeedProfile(np.array(coeffs).ravel(), float(T))
        run = run_step(model, surface, oa.z2_plus, profile, self.settings.epsilon)
        bad = violated(step_margins(model, surface, run, profile, self.settings.epsilon, self.settings, Sb),
                       self.settings.tolerances)
        into_b = reset_map(model, surface, Sb)
        tr1 = max(reset_map(model, Sa, surface).invariance_residual, into_b.invariance_residual)
        landing = into_b.step_length  # beta ends in alpha(v')'s pre-impact configuration (TR1)
        status = str(stats.get("return_status", "unknown"))
        log.info("(30) %.3f -> %.3f: %s, %d iterations, %.3f s, J1 = %.5f", a.speed, b.speed, status,
                 stats.get("iter_count", -1), solve_time, float(J1))
        return ConnectingSolution(v=a.speed, v_next=b.speed, surface=surface, profile=profile,
                                  J1=run.effort / (self.params.total_mass * self.params.g * landing),
                                  step_length=landing,
                                  z2_plus=oa.z2_plus, z2_minus=run.z2_minus, status=status,
                                  iterations=int(stats.get("iter_count", -1)), solve_time=solve_time,
                                  tr1_residual=tr1, violations=bad)


def chain_plan(gaits: Sequence[Gait], connections: list[ConnectingSolution]) -> TransitionPlan:
    """u3: one step of O(v1, alpha(v1)), the connecting steps as they chain, one step of alpha(v2)'s orbit.

    ``gaits`` are the optimal surfaces at v1, the intermediate speeds and v2; ``connections[k]`` connects
    gaits[k] to gaits[k+1]. Each step enters with the speed the previous one left it with.
    """
    if len(connections) != len(gaits) - 1 or not connections:
        raise InvalidInputError(f"a chain needs len(gaits) - 1 >= 1 connections, got {len(gaits)} gaits and "
                                f"{len(connections)} connections")
    first, last = gaits[0], gaits[-1]
    o1 = first.orbit if first.orbit is not None else evaluate_orbit(first, first.speed)
    o2 = last.orbit if last.orbit is not None else evaluate_orbit(last, last.speed)
    entries = [("initial_orbit", *_orbit_steps(o1))] + [("transition", c.surface, c.profile) for c in connections]
    entries.append(("final_orbit", last.surface, SpeedProfile.constant(last.speed, o2.period)))
    status = {f"gait_26@{g.speed:.4f}": g.status for g in gaits}
    status.update({f"connecting_30@{c.v:.4f}->{c.v_next:.4f}": c.status if c.found else
                   f"{c.status}, rejected by the fine-grid re-check: {c.violations or c.tr1_residual}"
                   for c in connections})
    return _finish("connecting", first.speed, last.speed, entries, o1.z2_plus, o2, first.params, first.settings,
                   status, intermediate_speeds=tuple(g.speed for g in gaits[1:-1]))


# ------------------------------------------------------------------------------------------ entry point
DEFAULT_SPEED_RANGE = (0.15, 0.30)  # [m/s] the speeds the default problem is validated for


@functools.lru_cache(maxsize=64)
def optimal_gait(speed: float, params: BipedParams, settings: GaitSettings) -> GaitSolution:
    """alpha(speed) of (26), the best of the sweep's cold starts (two postures; :meth:`GaitProblem.solve_global`),
    solved once per process and speed; raises TransitionError if not found."""
    from .family import SWEEP_COLD_STEP_LENGTHS
    from .optimization import solve_gait_global

    sol = solve_gait_global(speed, params=params, settings=settings, cold_step_lengths=SWEEP_COLD_STEP_LENGTHS,
                            n_perturbed=0)
    if not sol.found:
        raise TransitionError(f"no optimal gait at {speed} m/s: {sol.reason}", status=sol.status, result=sol)
    return sol


@functools.lru_cache(maxsize=256)
def connection(v: float, v_next: float, params: BipedParams, settings: GaitSettings) -> ConnectingSolution:
    """beta(v, v') of (30) between the optimal surfaces, solved once per process and pair."""
    return ConnectingProblem(params, settings).solve(optimal_gait(v, params, settings),
                                                     optimal_gait(v_next, params, settings))

