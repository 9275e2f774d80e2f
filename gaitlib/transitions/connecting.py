"""u3: chains of one-step connecting surfaces (30), evaluated by J2 (31) as they run.

beta(v, v') connects PZ_alpha(v) to PZ_alpha(v') in one step with its own v_d. (TR1) holds by
  construction: beta_0, beta_1 are alpha(v)'s (the post-impact state of O(v, alpha(v)) lands on PZ_beta at
  position and velocity level) and beta_5, beta_6 give beta's end the configuration and velocity direction
  of alpha(v')'s end, whose impact lands on PZ_alpha(v') because alpha(v') satisfies (N1). The free
  quantities are beta_2..beta_4, the profile's interior coefficients and the step time.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import path_margin_rows, violated
from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError, TransitionError
from ..gait import Gait
from ..hzd.orbits import Orbit, gait_orbit
from ..hzd.profiles import PROFILE_DEGREE, SpeedProfile, profile_state
from ..hzd.reduced import dz2
from ..hzd.surface import Surface, alpha_shape, reset_map
from ..optimization.certify import MAX_ROUNDS, WARM_IPOPT, Refinement, refine, violation_phases
from ..optimization.gait import GaitSolution, solve_gait_global
from ..optimization.nlp import (
    ALPHA_BOX,
    BuildContext,
    BuiltNLP,
    Constraints,
    Problem,
    SolveStatus,
    clenshaw_curtis,
    dense_clearance,
    ipopt_solver,
)
from ..optimization.sweep import SWEEP_COLD_STEP_LENGTHS
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .evaluation import ExactSurface, StepEvaluator, StepRun, grid_samples, run_step, step_end, step_margins
from .plans import TransitionPlan
from .running import PlanToRun, evaluator_of, finish_plans, orbit_step, plan_violations
from .tables import SurfaceTable, TabulatedOrbit, orbit_on

__all__ = ["OrbitStep", "ChainLink", "ConnectingProblem", "ConnectingSolution", "ConnectingLayout", "chain_plan",
           "chain_plans", "checked_chain",
           "optimal_gait", "connection", "beta_boundary", "parameters30"]

log = logging.getLogger(__name__)

K = PROFILE_DEGREE


# ------------------------------------------------------------------------------ u3: problem (30), chains
N_NODES_CONNECTING = 41  # the surface shape is optimised, so as many nodes as (26)


@dataclass(frozen=True)
class ConnectingLayout:
    """Where each quantity sits in the decision vector x of (30) (no positional magic): the free columns
    beta_2..beta_4 (column-major), the profile's K - 1 interior coefficients, the step time T; ``n_outputs`` rows
    of beta (nq - 1)."""

    n_outputs: int = 4

    @property
    def mid_columns(self) -> slice:
        """The columns of beta (and of a gait's alpha, for a start) that are free; the others are (TR1)'s."""
        return slice(2, 5)

    @property
    def n_mid(self) -> int:
        return self.n_outputs * (self.mid_columns.stop - self.mid_columns.start)

    @property
    def mid(self) -> slice:
        return slice(0, self.n_mid)

    @property
    def profile_interior(self) -> slice:
        return slice(self.n_mid, self.n_mid + K - 1)

    @property
    def T(self) -> int:
        return self.n_mid + K - 1

    @property
    def size(self) -> int:
        return self.T + 1

    def mid_matrix(self, x: Any) -> Any:
        """beta_2..beta_4 as an n_outputs x 3 matrix from the symbolic x."""
        return ca.reshape(x[self.mid], self.n_outputs, self.n_mid // self.n_outputs)


LAYOUT30 = ConnectingLayout()


def parameters30(alpha_a: Any, z1p_a: Any, z1m_a: Any, alpha_b: Any, z1p_b: Any, z1m_b: Any, v: Any, v_next: Any,
                 z2_entry: Any) -> Any:
    """The parameter vector p of (30), in one order for the symbolic build and the numeric call: PZ_alpha(v)
    (alpha column-major, z1+, z1-), PZ_alpha(v') likewise, v, v' and z2+ of O(v, alpha(v))."""
    return ca.vertcat(ca.vec(alpha_a), z1p_a, z1m_a, ca.vec(alpha_b), z1p_b, z1m_b, v, v_next, z2_entry)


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
    return _build30_nlp(params, settings, options)


@functools.lru_cache(maxsize=2)
def _build30_refined(params: BipedParams, settings: GaitSettings, options: SolverOptions,
                     extra: tuple[float, ...]) -> BuiltNLP:
    """(30) with extra constraint points at the phases ``extra`` of T (the exchange loop,
    :mod:`gaitlib.optimization.certify`), with IPOPT's warm-start settings; its own cache."""
    return _build30_nlp(params, settings, options, extra)


def _build30_nlp(params: BipedParams, settings: GaitSettings, options: SolverOptions,
                 extra: tuple[float, ...] = ()) -> BuiltNLP:
    ctx = BuildContext.start(params, settings)
    cons, pzf, eps = ctx.cons, ctx.pzf, ctx.eps
    L = ConnectingLayout(params.n_outputs)
    x = ca.SX.sym("x", L.size)
    mid = L.mid_matrix(x)
    prof_mid = x[L.profile_interior]
    T = x[L.T]
    shape = alpha_shape(params.nq)
    alpha_a, alpha_b = ca.SX.sym("alpha_a", *shape), ca.SX.sym("alpha_b", *shape)
    z1p_a, z1m_a, z1p_b, z1m_b = (ca.SX.sym(n) for n in ("z1p_a", "z1m_a", "z1p_b", "z1m_b"))
    v, v_next, z2_entry = ca.SX.sym("v"), ca.SX.sym("v_next"), ca.SX.sym("z2_entry")
    p = parameters30(alpha_a, z1p_a, z1m_a, alpha_b, z1p_b, z1m_b, v, v_next, z2_entry)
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
    args = (z1n, z2n, dz2(z2n, vdn, eps), ca.repmat(beta, 1, m), z1p * ones, z1m * ones)
    u = pzf.torque.map(m)(*args)[0]
    effort = T * ca.dot(ca.DM(weights), ca.sum1(u * u).T)
    certified = cons_g.add_ranges(beta, params, settings)
    zmp_inset = settings.zmp_margin * 0.5 * params.foot_length  # [m] (GaitSettings.zmp_margin; 0 by default)
    cons_g.add_path(cons.path.map(m)(*args, settings.clearance * ones), ctx.scale_path, names=cons.path_names,
                    kinds=cons.path_kinds, skip=certified, zmp_inset=zmp_inset)
    if extra:  # the exchange loop's points: every path row at t = s T
        k = len(extra)
        z1x, z2x, vdx = profile_state(T * ca.DM(extra).T, T, coeffs, z1p, z2_entry, eps)
        ones_x = ca.DM.ones(1, k)
        args_x = (z1x, z2x, dz2(z2x, vdx, eps), ca.repmat(beta, 1, k), z1p * ones_x, z1m * ones_x)
        cons_g.add_path(cons.path.map(k)(*args_x, settings.clearance * ones_x), ctx.scale_path, "extra.",
                        names=cons.path_names, kinds=cons.path_kinds, skip=certified, zmp_inset=zmp_inset,
                        interior=True)
    cons_g.add_dense(dense_clearance(cons, beta, z1p, z1m, settings), settings)
    cons_g.add_knees(beta, settings)
    z1e, z2e, _ = profile_state(T, T, coeffs, z1p, z2_entry, eps)
    add(z1e - z1m, 0.0, 0.0, "step_end")
    q_m, psi_m, _ = pzf.reconstruct(z1m, beta, z1p, z1m)
    # the end of beta is alpha(v')'s end (TR1), so its touch-down is judged with alpha(v')'s own step length
    d_b = z1m_b - z1p_b
    cons_g.add_impact(cons.impact(q_m, psi_m * z2e, d_b, d_b, settings.clearance, settings.max_landing_speed, 1.0),
                      params, zmp_inset=zmp_inset)
    J1 = effort / (ctx.mg * d_b)  # the foot lands where alpha(v') lands it: d_b, not the hip's travel d
    nlp = {"x": x, "p": p, "f": J1, "g": cons_g.expr}
    solver = ipopt_solver("connecting_30" + ("_refined" if extra else ""), nlp, options, mu_strategy="adaptive",
                          **(WARM_IPOPT if extra else {}))  # exact Hessian
    unpack = ca.Function("unpack30", [x, p], [beta, coeffs, T, z2e, J1])
    lbx, ubx = np.empty(L.size), np.empty(L.size)
    lbx[L.mid], ubx[L.mid] = -ALPHA_BOX, ALPHA_BOX
    lbx[L.profile_interior], ubx[L.profile_interior] = 0.01, 2.0
    lbx[L.T], ubx[L.T] = 0.05, 10.0
    return ctx.finish(solver, unpack, cons_g, lbx, ubx)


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
    table: SurfaceTable | None = None  # the library's tabulated surface (None for a solver's result)
    refinement: Refinement | None = None  # the exchange loop's record, when it ran (:meth:`ConnectingProblem.refine`)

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
        oa = gait_orbit(a)
        ob = gait_orbit(b)
        Sa, Sb = a.surface, b.surface
        p = np.array(parameters30(ca.DM(Sa.alpha), Sa.z1_plus, Sa.z1_minus, ca.DM(Sb.alpha), Sb.z1_plus, Sb.z1_minus,
                                  a.speed, b.speed, oa.z2_plus)).ravel()
        prof0 = a.speed + (b.speed - a.speed) * np.arange(1, K) / K
        T0 = 0.5 * (oa.period + ob.period)
        bl = self.built
        # (30) is non-convex: start from the mean of the two surfaces' interior columns, then from each of
        # them, and keep the best converged solution (deterministic, at most three solves).
        t0 = time.perf_counter()
        best: tuple[float, Any, dict[str, Any]] | None = None
        L = ConnectingLayout(self.params.n_outputs)
        mid_a, mid_b = Sa.alpha[:, L.mid_columns], Sb.alpha[:, L.mid_columns]
        for mid0 in (0.5 * (mid_a + mid_b), mid_b, mid_a):
            x0 = np.empty(L.size)
            x0[L.mid], x0[L.profile_interior], x0[L.T] = mid0.ravel(order="F"), prof0, T0
            res, stats = bl(x0, p)
            ok = SolveStatus.of(stats).success
            key = float(res["f"]) if ok else math.inf
            if best is None or key < best[0]:
                best = (key, res, stats)
            if ok:
                break
        assert best is not None
        _, res, stats = best
        first = self._judged(a, b, bl, res, stats, p, time.perf_counter() - t0)
        return self.refine(a, b, first, np.array(res["x"]).ravel(), p)

    def refine(self, a: Gait, b: Gait, solution: ConnectingSolution, x: np.ndarray, p: np.ndarray, *,
               max_rounds: int = MAX_ROUNDS) -> ConnectingSolution:
        """Certified between the nodes (:func:`gaitlib.optimization.certify.refine`): if IPOPT converged and the
        fine-grid judge finds path margins violated, their phases of the step become extra constraint points and
        (30) is re-solved warm from ``x``, until the judge passes or ``max_rounds``. A solution the judge passes
        is returned as it is."""
        if solution.status != "Solve_Succeeded" or not solution.violations:
            return solution
        model = symbolic_model(self.params)
        settings = self.settings

        def locate(sol: ConnectingSolution, bad: Any) -> dict[str, list[float]]:
            on = ExactSurface(model, sol.surface)
            run = StepRun(duration=step_end(sol.surface, sol.z2_plus, sol.profile, settings.epsilon)[0],
                          z2_plus=sol.z2_plus, z2_minus=sol.z2_minus, effort=math.nan)
            z1, z2, d2 = grid_samples([on.surface], [run], [sol.profile], settings.epsilon,
                                      settings.tolerances.fine_grid)
            rows = path_margin_rows(model, sol.surface, z1[0], z2[0], d2[0], settings.clearance)
            phases = violation_phases({k: rows[k] for k in bad if k in rows}, settings.tolerances)
            return {"step": phases} if phases else {}

        def resolve(points: dict[str, tuple[float, ...]], x0: np.ndarray
                    ) -> tuple[ConnectingSolution, np.ndarray, str]:
            built = _build30_refined(self.params, settings, self.options, points["step"])
            t0 = time.perf_counter()
            res, stats = built(np.clip(x0, built.lbx, built.ubx), p)
            out = self._judged(a, b, built, res, stats, p, time.perf_counter() - t0)
            return out, np.array(res["x"]).ravel(), out.status

        out, info = refine(solution, x, violations=lambda s: s.violations, locate=locate, resolve=resolve,
                           max_rounds=max_rounds)
        return dataclasses.replace(out, refinement=info)

    def _judged(self, a: Gait, b: Gait, bl: BuiltNLP, res: dict[str, Any], stats: dict[str, Any], p: np.ndarray,
                solve_time: float) -> ConnectingSolution:
        """The solution of one IPOPT call, re-run and judged on the fine grid."""
        model = symbolic_model(self.params)
        oa = gait_orbit(a)
        Sa, Sb = a.surface, b.surface
        beta, coeffs, T, _, J1 = bl.unpack(res["x"], p)
        surface = Surface(alpha=np.array(beta), z1_plus=Sa.z1_plus, z1_minus=Sb.z1_minus)
        profile = SpeedProfile(np.array(coeffs).ravel(), float(T))
        on = ExactSurface(model, surface)
        run = run_step(on, oa.z2_plus, profile, self.settings.epsilon, quadrature=self.settings.tolerances.quadrature)
        bad = violated(step_margins(on, run, profile, self.settings.epsilon, self.settings, Sb),
                       self.settings.tolerances)
        into_b = reset_map(model, surface, Sb)
        tr1 = max(reset_map(model, Sa, surface).invariance_residual, into_b.invariance_residual)
        landing = into_b.step_length  # beta ends in alpha(v')'s pre-impact configuration (TR1)
        st = SolveStatus.of(stats)
        log.info("(30) %.3f -> %.3f: %s, %d iterations, %.3f s, J1 = %.5f", a.speed, b.speed, st.status,
                 st.iterations, solve_time, float(J1))
        return ConnectingSolution(v=a.speed, v_next=b.speed, surface=surface, profile=profile,
                                  J1=run.effort / (self.params.total_mass * self.params.g * landing),
                                  step_length=landing,
                                  z2_plus=oa.z2_plus, z2_minus=run.z2_minus, status=st.status,
                                  iterations=st.iterations, solve_time=solve_time,
                                  tr1_residual=tr1, violations=bad)


@dataclass(frozen=True)
class OrbitStep:
    """One step of the optimal orbit O(v, alpha(v)) as the link v -> v of a chain.

    Nothing is solved for it: the gait's own orbit is walked once, so it has no solver status of its own;
    it is as good as the gait (``found``) and holds (TR1) as the gait holds (N1).
    """

    gait: Gait
    orbit: Orbit | TabulatedOrbit

    @classmethod
    def of(cls, gait: Gait) -> OrbitStep:
        return cls(gait=gait, orbit=orbit_on(gait, gait.speed))

    @property
    def table(self) -> SurfaceTable | None:
        return self.gait.table

    @property
    def v(self) -> float:
        return self.gait.speed

    @property
    def v_next(self) -> float:
        return self.gait.speed

    @property
    def surface(self) -> Surface:
        return self.gait.surface

    @property
    def profile(self) -> SpeedProfile:
        return SpeedProfile.constant(self.v, self.orbit.period)

    @property
    def J1(self) -> float:
        return self.orbit.J1

    @property
    def step_length(self) -> float:
        """Where the swing sole lands (the reset's step length)."""
        table = self.gait.table
        if table is not None:
            return table.step_length
        assert isinstance(self.orbit, Orbit)  # orbit_on evaluates the orbit of a gait without a table
        return self.orbit.reset.step_length

    @property
    def found(self) -> bool:
        return self.gait.found


#: A link of a chain: a connecting surface beta(v, v') of (30), or one step of an orbit (v -> v).
ChainLink = ConnectingSolution | OrbitStep


def _link_status(c: ChainLink) -> tuple[str, str]:
    """The plan's status entry of one link of a chain."""
    if isinstance(c, OrbitStep):
        return f"orbit_step@{c.v:.4f}", "ok"  # nothing solved: the gait's own orbit (its status is gait_26@v)
    return f"connecting_30@{c.v:.4f}->{c.v_next:.4f}", c.status if c.found else \
        f"{c.status}, rejected by the fine-grid re-check: {c.violations or c.tr1_residual}"


def chain_plan(gaits: Sequence[Gait], connections: Sequence[ChainLink], *, check: bool = True) -> TransitionPlan:
    """u3: one step of O(v1, alpha(v1)), the connecting steps as they chain, one step of alpha(v2)'s orbit.

    ``gaits`` are the optimal surfaces at v1, the intermediate speeds and v2; ``connections[k]`` connects
    gaits[k] to gaits[k+1] (an :class:`OrbitStep` where the two speeds are the same). Each step enters with
    the speed the previous one left it with. Gaits and links that carry a library's tables
    (:mod:`gaitlib.transitions.tables`) are run on them, the others on the exact model. ``check=False`` leaves out
    the fine-grid check (``violations`` is then empty whatever the plan: only to rank candidates by J2).
    """
    return chain_plans([(gaits, connections)], check=check)[0]


def chain_plans(chains: Sequence[tuple[Sequence[Gait], Sequence[ChainLink]]], *, check: bool = True
                ) -> list[TransitionPlan]:
    """:func:`chain_plan` of several chains (gaits, connections) of one robot, run at once (what ranking candidate
    chains costs)."""
    todo = []
    for gaits, connections in chains:
        if len(connections) != len(gaits) - 1 or not connections:
            raise InvalidInputError(f"a chain needs len(gaits) - 1 >= 1 connections, got {len(gaits)} gaits and "
                                    f"{len(connections)} connections")
        first, last = gaits[0], gaits[-1]
        o1 = orbit_on(first, first.speed)
        o2 = orbit_on(last, last.speed)
        entries = [("initial_orbit", *orbit_step(o1))] + [("transition", c.surface, c.profile) for c in connections]
        entries.append(("final_orbit", last.surface, SpeedProfile.constant(last.speed, o2.period)))
        status = {f"gait_26@{g.speed:.4f}": g.status for g in gaits}
        status.update(_link_status(c) for c in connections)
        todo.append(PlanToRun("connecting", first.speed, last.speed, entries, o1.z2_plus, o2, status,
                              _chain_evaluators(gaits, connections),
                              {"intermediate_speeds": tuple(g.speed for g in gaits[1:-1])}))
    return finish_plans(todo, chains[0][0][0].params, chains[0][0][0].settings, check=check)


def _chain_evaluators(gaits: Sequence[Gait], connections: Sequence[ChainLink]) -> list[StepEvaluator]:
    """How each step of a chain is run: the initial orbit on gaits[0], the links, the final orbit on gaits[-1]."""
    params = gaits[0].params
    return [evaluator_of(gaits[0], params), *(evaluator_of(c, params) for c in connections),
            evaluator_of(gaits[-1], params)]


def checked_chain(plan: TransitionPlan, gaits: Sequence[Gait], connections: Sequence[ChainLink]) -> TransitionPlan:
    """A chain composed with ``check=False`` (:func:`chain_plan` of the same gaits and links) with its fine-grid check
    done now, from its steps' predictions: the plan ``chain_plan`` with ``check`` gives."""
    evaluators = _chain_evaluators(gaits, connections)
    violations = plan_violations(plan.steps, settings=gaits[0].settings, evaluators=evaluators)
    return dataclasses.replace(plan, violations=violations)


@functools.lru_cache(maxsize=64)
def optimal_gait(speed: float, params: BipedParams, settings: GaitSettings) -> GaitSolution:
    """alpha(speed) of (26), the best of the sweep's cold starts (two postures; :meth:`GaitProblem.solve_global`),
    solved once per process and speed; raises TransitionError if not found."""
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

