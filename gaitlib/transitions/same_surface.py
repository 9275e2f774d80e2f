"""u2, problem (29): on PZ_alpha(v_f), v_d optimised over N steps (a cubic Bezier per step in normalised
step time, continuous at impacts (T3)), starting on O(v1, alpha(v_f)) and ending exactly on
O(v2, alpha(v_f)) (T4).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import PATH_KIND, PATH_MARGIN_NAMES
from ..dynamics.model import contact_margins, symbolic_model
from ..errors import InvalidInputError
from ..gait import Gait
from ..hzd.orbits import evaluate_orbit
from ..hzd.profiles import PROFILE_DEGREE, SpeedProfile, profile_state
from ..hzd.reduced import dz2
from ..limits import check_steps
from ..optimization.certify import MAX_ROUNDS, WARM_IPOPT, refine
from ..optimization.chained import ChainStep, StepChain
from ..optimization.nlp import (
    BuildContext,
    BuiltNLP,
    Constraints,
    SolveStatus,
    clenshaw_curtis,
    ipopt_options,
    ipopt_solver,
)
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .plans import TransitionPlan
from .running import OrbitEntry, evaluator_of, finish_plan, orbit_step, plan_violation_phases
from .surrogate import SURROGATE_DEGREE, n_series, surface_series, torque_and_wrench
from .tables import orbit_on

__all__ = ["SameSurfaceProblem", "SameSurfaceLayout", "parameters29"]

log = logging.getLogger(__name__)


N_NODES_PROFILE = 15  # nodes per step in (29): the surface is fixed, only the speed varies
RHO = 100.0  # exact-penalty weight of the elastic slack in (29), per unit of scaled violation
K = PROFILE_DEGREE


@dataclass(frozen=True)
class SameSurfaceLayout:
    """Where each quantity sits in the decision vector x of (29) for ``n`` steps (no positional magic): the
    profiles' K - 1 interior coefficients step by step, the n - 1 junction values of v_d at the impacts, the
    step times T_k, the elastic slack sigma, and with ``free_start`` v_d entering the first step (a re-plan's:
    otherwise it is the parameter v1)."""

    n: int
    free_start: bool = False

    def interior(self, k: int) -> slice:
        """The interior Bezier coefficients of step k's profile (0-based)."""
        return slice(k * (K - 1), (k + 1) * (K - 1))

    def junction(self, k: int) -> int:
        """v_d at the impact ending step k (k < n - 1)."""
        return self.n * (K - 1) + k

    @property
    def profiles(self) -> slice:
        """Every profile coefficient: interiors and junctions."""
        return slice(0, self.n * (K - 1) + self.n - 1)

    @property
    def times(self) -> slice:
        """T_1..T_n."""
        return slice(self.profiles.stop, self.profiles.stop + self.n)

    def T(self, k: int) -> int:
        return self.times.start + k

    @property
    def sigma(self) -> int:
        return self.times.stop

    @property
    def start(self) -> int:
        """v_d entering the first step (``free_start`` only)."""
        if not self.free_start:
            raise InvalidInputError("this layout of (29) has no free v_d at its start")
        return self.sigma + 1

    @property
    def size(self) -> int:
        return self.sigma + 1 + int(self.free_start)


# ------------------------------------------------------------------------------------- u2: problem (29)
def same_surface_plan(surface: Gait, v1: float, v2: float, profiles: list[SpeedProfile], status: dict[str, str],
                      orbits: tuple[OrbitEntry, OrbitEntry] | None = None) -> TransitionPlan:
    """The plan O(v1, alpha) -> transition steps with ``profiles`` -> O(v2, alpha) on one surface, as it runs
    (used for (29)'s solutions and for profiles read from a library; a library's gait brings its table,
    :mod:`gaitlib.transitions.tables`, and the plan is run on it)."""
    o1, o2 = orbits or (orbit_on(surface, v1), orbit_on(surface, v2))
    S = surface.surface
    entries = [("initial_orbit", *orbit_step(o1))] + [("transition", S, p) for p in profiles] + [
        ("final_orbit", S, SpeedProfile.constant(v2, o2.period))]
    on = evaluator_of(surface, surface.params)
    return finish_plan("same_surface", v1, v2, entries, o1.z2_plus, o2, surface.params, surface.settings, status,
                       v_f=surface.speed, evaluators=[on] * len(entries))


def parameters29(series: Any, z1p: Any, z1m: Any, delta: Any, q_minus: Any, psi_minus: Any, v1: Any, v2: Any,
                 z2_entry: Any, z2_target: Any, e_fixed: Any) -> Any:
    """The parameter vector p of (29), in one order for the symbolic build and the numeric call: the surface's
    torque/wrench series (column-major, :mod:`gaitlib.transitions.surrogate`), its z1+ and z1-, its reset
    (delta, q-, psi(z1-)), v1, v2, z2+ of O(v1, alpha) and of O(v2, alpha), and both orbits' effort."""
    return ca.vertcat(ca.vec(series), z1p, z1m, delta, q_minus, psi_minus, v1, v2, z2_entry, z2_target, e_fixed)


def _profile_matrix(x: Any, v_start: Any, v_end: Any, L: SameSurfaceLayout) -> list[Any]:
    """Per-step coefficient rows [v_d entering, interior, v_d leaving] from the decision vector (see ``L``)."""
    junction = [v_start] + [x[L.junction(k)] for k in range(L.n - 1)] + [v_end]
    return [ca.horzcat(junction[k], x[L.interior(k)].T, junction[k + 1]) for k in range(L.n)]


def _parameter_symbols(params: BipedParams) -> dict[str, Any]:
    """The SX symbols of (29)'s parameter vector p (:func:`parameters29`), by name, and p itself."""
    nq = params.nq
    sym = {"series": ca.SX.sym("series", n_series(nq, damped=any(params.joint_values("damping"))),
                               SURROGATE_DEGREE + 1),
           "z1p": ca.SX.sym("z1p"), "z1m": ca.SX.sym("z1m"), "delta": ca.SX.sym("delta"),
           "q_minus": ca.SX.sym("q_minus", nq), "psi_minus": ca.SX.sym("psi_minus", nq)}
    sym.update({s: ca.SX.sym(s) for s in ("v1", "v2", "z2_entry", "z2_target", "e_fixed")})
    sym["p"] = parameters29(sym["series"], sym["z1p"], sym["z1m"], sym["delta"], sym["q_minus"], sym["psi_minus"],
                            sym["v1"], sym["v2"], sym["z2_entry"], sym["z2_target"], sym["e_fixed"])
    return sym


def _step_rows(ctx: BuildContext, sym: dict[str, Any], row: Any, T: Any, sigma: Any, z2p: Any, cons_g: Constraints,
               prefix: str, extra: tuple[float, ...] = ()) -> tuple[Any, Any, Any]:
    """One transition step of (29) on the surface of ``sym``: its constraint rows added to ``cons_g`` (contact rows
    with the slack ``sigma``, torque limits, the guard, the impact), and (effort, residual, z2 after the reset (24))
    for the profile ``row`` (1 x K + 1) of duration ``T`` entered at z2+ = ``z2p``."""
    params, settings, cons, eps = ctx.params, ctx.settings, ctx.cons, ctx.eps
    series, z1p, z1m, delta = sym["series"], sym["z1p"], sym["z1m"], sym["delta"]
    nq, d, add = params.nq, sym["z1m"] - sym["z1p"], cons_g.add
    scale_path = ctx.scale_path
    contact_rows = [i for i, k in enumerate(PATH_KIND) if k in ("force", "moment")]
    nodes, weights = clenshaw_curtis(N_NODES_PROFILE)
    t = T * ca.DM(nodes).T
    z1n, z2n, vdn = profile_state(t, T, row, z1p, z2p, eps)
    dz2n = dz2(z2n, vdn, eps)
    u, lam = torque_and_wrench(series, (z1n - z1p) / d, z2n, dz2n)
    effort = T * ca.dot(ca.DM(weights), ca.sum1(u * u).T)
    residual = ca.vec(u * ca.repmat(ca.sqrt(T * ca.DM(weights).T), nq, 1))  # effort = |residual|^2

    def contact_and_torque(u: Any, lam: Any, prefix: str) -> None:
        contact = contact_margins(params, lam)
        for i in contact_rows:
            add(contact[i, :] / scale_path[PATH_KIND[i]] + sigma, 0.0, ca.inf, f"{prefix}{PATH_MARGIN_NAMES[i]}")
        for j, limit in enumerate(params.joint_values("torque_limit")):  # |u_j| <= limit, hard (no slack)
            if limit is not None:
                add(u[j, :] / scale_path["torque"], -limit / scale_path["torque"], limit / scale_path["torque"],
                    f"{prefix}torque_{params.joint_names[j]}")

    contact_and_torque(u, lam, prefix)
    if extra:  # the exchange loop's points (gaitlib.optimization.certify): the same rows at t = s T
        z1x, z2x, vdx = profile_state(T * ca.DM(extra).T, T, row, z1p, z2p, eps)
        contact_and_torque(*torque_and_wrench(series, (z1x - z1p) / d, z2x, dz2(z2x, vdx, eps)), f"{prefix}extra.")
    z1e, z2e, _ = profile_state(T, T, row, z1p, z2p, eps)
    add(z1e - z1m, 0.0, 0.0, f"{prefix}step_end")  # the step ends at the guard
    cons_g.add_impact(cons.impact(sym["q_minus"], sym["psi_minus"] * z2e, d, d, settings.clearance,
                                  settings.max_landing_speed, 1.0), params, prefix)
    return effort, residual, delta * z2e  # reset (24)


def _bounds29(L: SameSurfaceLayout) -> tuple[np.ndarray, np.ndarray]:
    lbx, ubx = np.empty(L.size), np.empty(L.size)
    lbx[L.profiles], ubx[L.profiles] = 0.01, 2.0
    lbx[L.times], ubx[L.times] = 0.05, 10.0
    lbx[L.sigma], ubx[L.sigma] = 0.0, 1.0
    if L.free_start:
        lbx[L.start], ubx[L.start] = 0.01, 2.0
    return lbx, ubx


@functools.lru_cache(maxsize=4)
def _step29(params: BipedParams, settings: GaitSettings) -> tuple[ChainStep, Constraints, ca.Function]:
    """One step of (29) as a Function (a, s, p) -> (rows, effort, z2 after the reset), a = [the profile's K + 1
    coefficients, T, sigma], s = z2+ entering it, with its derivative Functions (:class:`ChainStep`); its rows'
    bounds and names; and p -> (v1, v2, z2 of O(v2), e_fixed, d). Built once per process and shared by the
    solvers of every N."""
    ctx = BuildContext.start(params, settings)
    sym = _parameter_symbols(params)
    a, z2p = ca.SX.sym("a", K + 3), ca.SX.sym("s")
    cons_g = Constraints()
    effort, _, z2_next = _step_rows(ctx, sym, a[0:K + 1].T, a[K + 1], a[K + 2], z2p, cons_g, "")
    step = ca.Function("same_surface_29_step", [a, z2p, sym["p"]], [cons_g.expr, effort, z2_next], ["a", "s", "p"],
                       ["g", "e", "t"], {"cse": True})
    split = ca.Function("parameters29_split", [sym["p"]], [sym[k] for k in ("v1", "v2", "z2_entry", "z2_target",
                                                                              "e_fixed")] + [sym["z1m"] - sym["z1p"]])
    t0 = time.perf_counter()
    chain_step = ChainStep.of(step)
    log.info("(29) step Functions built in %.1f s", time.perf_counter() - t0)
    return chain_step, cons_g, split


@functools.lru_cache(maxsize=16)
def _build29(params: BipedParams, settings: GaitSettings, options: SolverOptions, n: int,
             free_start: bool = False) -> BuiltNLP:
    """The solver of (29) for ``n`` steps. With the exact Hessian (the default) the NLP is a chain of one step
    Function (:mod:`gaitlib.optimization.chained`): its derivatives are the step's, shared by every N, so a solver
    holds a few MB instead of CasADi's expanded derivatives of the whole NLP (their Hessian grows like N^2: 7.9
    million instructions, about 800 MB, for N = 10). The Gauss-Newton option, and a re-plan whose v_d entering the
    first step is free (``free_start``), keep the expanded SX graph."""
    if options.hessian != "exact" or free_start:
        return _build29_expanded(params, settings, options, n, free_start=free_start)
    t0 = time.perf_counter()
    chain_step, step_g, split = _step29(params, settings)
    L = SameSurfaceLayout(n)
    x = ca.MX.sym("x", L.size)
    p = ca.MX.sym("p", chain_step.step.nnz_in(2))
    v1, v2, z2_entry, _, _, _ = split(p)
    rows = _profile_matrix(x, v1, v2, L)
    Ts = [x[L.T(k)] for k in range(n)]
    a = ca.horzcat(*[ca.vertcat(rows[k].T, Ts[k], x[L.sigma]) for k in range(n)])
    xs, ps, Es, ts = ca.SX.sym("x", L.size), ca.SX.sym("p", p.numel()), ca.SX.sym("E", n), ca.SX.sym("t")
    _, _, _, z2_target, e_fixed, d = split(ps)
    mg = params.total_mass * params.g
    effort = Es[0]
    for k in range(1, n):
        effort = effort + Es[k]
    # J2 = (e_fixed + effort) / (m g (N + 2) d), plus the linear RHO sigma; (T4): the last impact lands exactly on
    # O(v2, alpha)
    outer = ca.Function("same_surface_29_outer", [xs, ps, Es, ts],
                        [(e_fixed + effort) / (mg * (n + 2) * d) + RHO * xs[L.sigma], ts - z2_target])
    chain = StepChain("same_surface_29", chain_step, x, p, (a, z2_entry), outer)
    nlp = {"x": x, "p": p, "f": chain.f, "g": chain.g}
    solver = ca.nlpsol("same_surface_29", "ipopt", nlp, {"grad_f": chain.grad_f, "jac_g": chain.jac_g,
                                                         "hess_lag": chain.hess_lag, **ipopt_options(options)})
    _, _, _, z2_target_mx, e_fixed_mx, d_mx = split(p)
    E = chain.E
    effort_mx = E[0]
    for k in range(1, n):
        effort_mx = effort_mx + E[k]
    unpack = ca.Function("unpack29", [x, p], [ca.vertcat(*rows), ca.vertcat(*Ts),
                                               (e_fixed_mx + effort_mx) / (mg * (n + 2) * d_mx)])
    lbg = np.r_[np.tile(step_g.lbg, n), 0.0]
    ubg = np.r_[np.tile(step_g.ubg, n), 0.0]
    r = len(step_g)
    blocks = tuple((f"step{k}.{name}", k * r + i, k * r + j) for k in range(n) for name, i, j in step_g.blocks)
    blocks += (("final_orbit_z2", n * r, n * r + 1),)
    lbx, ubx = _bounds29(L)
    return BuiltNLP(solver, unpack, lbg, ubg, lbx, ubx, time.perf_counter() - t0, blocks, keep=(chain,))


@functools.lru_cache(maxsize=2)
def _build29_refined(params: BipedParams, settings: GaitSettings, options: SolverOptions, n: int,
                     extra: tuple[tuple[float, ...], ...]) -> BuiltNLP:
    """(29) with extra constraint points at phases of each step's T_k (the exchange loop,
    :mod:`gaitlib.optimization.certify`), with IPOPT's warm-start settings; its own cache."""
    return _build29_expanded(params, settings, options, n, extra)


def _build29_expanded(params: BipedParams, settings: GaitSettings, options: SolverOptions, n: int,
                      extra: tuple[tuple[float, ...], ...] = (), *, free_start: bool = False) -> BuiltNLP:
    """(29) for ``n`` steps as one SX graph (the Gauss-Newton Hessian needs its residual), with the exchange loop's
    ``extra`` constraint points per step and, with ``free_start``, v_d entering the first step a variable."""
    ctx = BuildContext.start(params, settings)
    L = SameSurfaceLayout(n, free_start)
    # profile coefficients, the step times T_k, and one elastic slack sigma >= 0 on the contact constraints:
    # with the exact penalty RHO sigma, sigma = 0 whenever the hard problem is feasible; when it is not
    # (e.g. the initial orbit itself violates the ZMP), the plan is the least-violating one and says so.
    x = ca.SX.sym("x", L.size)
    sigma = x[L.sigma]
    # parameters: the surface's torque/wrench series (gaitlib.transitions.surrogate), its phase ends, its reset, the
    # orbits at both ends and their fixed efforts
    sym = _parameter_symbols(params)
    p = sym["p"]
    rows = _profile_matrix(x, x[L.start] if free_start else sym["v1"], sym["v2"], L)  # free: v1 is its guess only
    Ts = [x[L.T(k)] for k in range(n)]
    cons_g = Constraints()
    effort: Any = 0
    residuals = []
    z2p = sym["z2_entry"]
    for k in range(n):
        e_k, r_k, z2p = _step_rows(ctx, sym, rows[k], Ts[k], sigma, z2p, cons_g, f"step{k}.",
                                   extra[k] if extra else ())
        effort += e_k
        residuals.append(r_k)
    cons_g.add(z2p - sym["z2_target"], 0.0, 0.0, "final_orbit_z2")  # (T4)
    d = sym["z1m"] - sym["z1p"]
    J2 = (sym["e_fixed"] + effort) / (ctx.mg * (n + 2) * d)
    nlp = {"x": x, "p": p, "f": J2 + RHO * sigma, "g": cons_g.expr}
    solver = ipopt_solver("same_surface_29" + ("_refined" if extra else ""), nlp, options,
                          residual=ca.vertcat(*residuals), residual_scale=ctx.mg * (n + 2) * d,
                          **(WARM_IPOPT if extra else {}))
    unpack = ca.Function("unpack29", [x, p], [ca.vertcat(*rows), ca.vertcat(*Ts), J2])
    lbx, ubx = _bounds29(L)
    return ctx.finish(solver, unpack, cons_g, lbx, ubx)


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
        sol, n = self.surface, self.steps
        o1, o2 = evaluate_orbit(sol, v1), evaluate_orbit(sol, v2)
        # initial guess: the ramp's shape, per-step durations interpolated between the orbits'
        vs = v1 + (v2 - v1) * np.arange(n + 1) / n
        L = SameSurfaceLayout(n)
        x0 = np.zeros(L.size)  # sigma = 0
        for k in range(n):
            x0[L.interior(k)] = vs[k] + (vs[k + 1] - vs[k]) * np.arange(1, K) / K
            if k < n - 1:
                x0[L.junction(k)] = vs[k + 1]
            x0[L.T(k)] = o1.period + (o2.period - o1.period) * (k + 0.5) / n
        profiles, status, x, p = self._solve(v1, v2, o1.z2_plus, o2, o1.effort + o2.effort, x0,
                                             f"{v1:.3f} -> {v2:.3f}")
        plan = same_surface_plan(sol, v1, v2, profiles, {"same_surface_29": status}, orbits=(o1, o2))
        return self.refine(plan, x, p, orbits=(o1, o2))

    def solve_from(self, z2_entry: float, v_start: float, v2: float, guess: list[SpeedProfile] | None = None, *,
                   free_start: bool = False) -> tuple[list[SpeedProfile], str]:
        """(29) from a measured post-impact hip speed: the N profiles from (z1+, ``z2_entry``) [m/s] on the surface,
        the last impact landing exactly on O(v2, alpha) (T4). v_d enters at ``v_start`` [m/s], or with
        ``free_start`` v_d entering is optimised too, from ``v_start``: a push calls for another v_d at the impact
        than the one before it, which (T3) would keep. ``guess``: N profiles to start from (e.g. the remaining steps
        of the plan being re-planned), default the ramp's shape. Returns the profiles and IPOPT's status."""
        sol, n = self.surface, self.steps
        o2 = evaluate_orbit(sol, v2)
        L = SameSurfaceLayout(n, free_start)
        x0 = np.zeros(L.size)
        if free_start:
            x0[L.start] = v_start
        for k in range(n):
            if guess is not None:
                c = np.asarray(guess[k].coefficients, dtype=float)
                x0[L.interior(k)], x0[L.T(k)] = c[1:K], guess[k].duration
                if k < n - 1:
                    x0[L.junction(k)] = c[K]
                continue
            va, vb = v_start + (v2 - v_start) * k / n, v_start + (v2 - v_start) * (k + 1) / n
            x0[L.interior(k)] = va + (vb - va) * np.arange(1, K) / K
            if k < n - 1:
                x0[L.junction(k)] = vb
            x0[L.T(k)] = o2.period
        profiles, status, _, _ = self._solve(v_start, v2, z2_entry, o2, o2.effort, x0,
                                             f"from z2+ = {z2_entry:.4f} -> {v2:.3f}", free_start=free_start)
        return profiles, status

    def _solve(self, v_start: float, v2: float, z2_entry: float, o2: Any, e_fixed: float, x0: np.ndarray,
               label: str, *, free_start: bool = False) -> tuple[list[SpeedProfile], str, np.ndarray, np.ndarray]:
        """(29)'s profiles from the post-impact hip speed ``z2_entry`` onto O(v2, alpha) = ``o2``, from ``x0``, with
        IPOPT's status, the solution vector and the parameters (for the exchange loop, :meth:`refine`)."""
        sol, params = self.surface, self.surface.params
        n = self.steps
        r = o2.reset  # one surface: every impact of the transition has this reset
        S = sol.surface
        series = surface_series(symbolic_model(params), S)
        p = np.array(parameters29(ca.DM(series), S.z1_plus, S.z1_minus, r.delta, ca.DM(r.q_minus),
                                  ca.DM(r.psi_minus), v_start, v2, z2_entry, o2.z2_plus, e_fixed)).ravel()
        b = _build29(params, sol.settings, self.options, n, free_start) if free_start else self.built
        t0 = time.perf_counter()
        res, stats = b(x0, p)
        solve_time = time.perf_counter() - t0
        st = SolveStatus.of(stats)
        C, Ts, J2 = b.unpack(res["x"], p)
        C, Ts = np.array(C), np.array(Ts).ravel()
        log.info("(29) %s: %s, %d iterations, %.3f s, J2 = %.5f", label, st.status, st.iterations, solve_time,
                 float(J2))
        return [SpeedProfile(C[k], Ts[k]) for k in range(n)], st.status, np.array(res["x"]).ravel(), p

    def refine(self, plan: TransitionPlan, x: np.ndarray, p: np.ndarray, *, orbits: tuple[Any, Any],
               max_rounds: int = MAX_ROUNDS) -> TransitionPlan:
        """Certified between the nodes (:func:`gaitlib.optimization.certify.refine`): if (29) converged and the
        fine-grid judge finds path margins of its transition steps violated, their phases become extra constraint
        points and (29) is re-solved warm from ``x``, until the judge passes or ``max_rounds``. A plan the judge
        passes is returned as it is; otherwise the last one, with ``plan.refinement`` and its warning."""
        if plan.status.get("same_surface_29") != "Solve_Succeeded" or not plan.violations:
            return plan
        sol, n = self.surface, self.steps
        v1, v2 = plan.v1, plan.v2

        def locate(pl: TransitionPlan, bad: Any) -> dict[str, list[float]]:
            found = plan_violation_phases(pl, sol.settings, dict(bad))
            return {k: v for k, v in found.items() if 1 <= int(k[4:]) <= n}  # transition steps only

        def resolve(points: dict[str, tuple[float, ...]], x0: np.ndarray) -> tuple[TransitionPlan, np.ndarray, str]:
            extra = tuple(points.get(f"step{k + 1}", ()) for k in range(n))
            built = _build29_refined(sol.params, sol.settings, self.options, n, extra)
            res, stats = built(np.clip(x0, built.lbx, built.ubx), p)
            status = SolveStatus.of(stats).status
            C, Ts, _ = built.unpack(res["x"], p)
            C, Ts = np.array(C), np.array(Ts).ravel()
            new = same_surface_plan(sol, v1, v2, [SpeedProfile(C[k], Ts[k]) for k in range(n)],
                                    {"same_surface_29": status}, orbits=orbits)
            return new, np.array(res["x"]).ravel(), status

        out, info = refine(plan, x, violations=lambda pl: pl.violations, locate=locate, resolve=resolve,
                           max_rounds=max_rounds)
        line = info.warning
        return dataclasses.replace(out, refinement=info, warnings=out.warnings + ((line,) if line else ()))
