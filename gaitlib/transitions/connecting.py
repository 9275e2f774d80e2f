"""u3: chains of one-step connecting surfaces (30), evaluated by J2 (31) as they run.

beta(v, v') connects PZ_alpha(v) to PZ_alpha(v') in one step with its own v_d. (TR1) holds by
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

from ..constraints import PATH_KIND, constraint_functions, violated
from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError, TransitionError
from ..gait import Gait
from ..hzd.orbits import Orbit, evaluate_orbit
from ..hzd.profiles import PROFILE_DEGREE, SpeedProfile, profile_state
from ..hzd.surface import ALPHA_SHAPE, Surface, pz_functions, reset_map
from ..optimization.gait import GaitSolution, solve_gait_global
from ..optimization.nlp import (
    ALPHA_BOX,
    KNEE_BACKOFF,
    BuiltNLP,
    Constraints,
    Problem,
    clenshaw_curtis,
    dense_clearance,
    impact_scale,
    ipopt_options,
    knee_rows,
    path_scale,
)
from ..optimization.sweep import SWEEP_COLD_STEP_LENGTHS
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .plans import TransitionPlan, finish_plan, orbit_step, run_step, step_margins

__all__ = ["OrbitStep", "ChainLink", "ConnectingProblem", "ConnectingSolution", "chain_plan", "optimal_gait",
           "connection", "beta_boundary"]

log = logging.getLogger(__name__)

K = PROFILE_DEGREE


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
        run = run_step(model, surface, oa.z2_plus, profile, self.settings.epsilon,
                       quadrature=self.settings.tolerances.quadrature)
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


@dataclass(frozen=True)
class OrbitStep:
    """One step of the optimal orbit O(v, alpha(v)) as the link v -> v of a chain.

    Nothing is solved for it: the gait's own orbit is walked once, so it has no solver status of its own;
    it is as good as the gait (``found``) and holds (TR1) as the gait holds (N1).
    """

    gait: Gait
    orbit: Orbit

    @classmethod
    def of(cls, gait: Gait) -> OrbitStep:
        return cls(gait=gait, orbit=gait.orbit if gait.orbit is not None else evaluate_orbit(gait, gait.speed))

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


def chain_plan(gaits: Sequence[Gait], connections: Sequence[ChainLink]) -> TransitionPlan:
    """u3: one step of O(v1, alpha(v1)), the connecting steps as they chain, one step of alpha(v2)'s orbit.

    ``gaits`` are the optimal surfaces at v1, the intermediate speeds and v2; ``connections[k]`` connects
    gaits[k] to gaits[k+1] (an :class:`OrbitStep` where the two speeds are the same). Each step enters with
    the speed the previous one left it with.
    """
    if len(connections) != len(gaits) - 1 or not connections:
        raise InvalidInputError(f"a chain needs len(gaits) - 1 >= 1 connections, got {len(gaits)} gaits and "
                                f"{len(connections)} connections")
    first, last = gaits[0], gaits[-1]
    o1 = first.orbit if first.orbit is not None else evaluate_orbit(first, first.speed)
    o2 = last.orbit if last.orbit is not None else evaluate_orbit(last, last.speed)
    entries = [("initial_orbit", *orbit_step(o1))] + [("transition", c.surface, c.profile) for c in connections]
    entries.append(("final_orbit", last.surface, SpeedProfile.constant(last.speed, o2.period)))
    status = {f"gait_26@{g.speed:.4f}": g.status for g in gaits}
    status.update(_link_status(c) for c in connections)
    return finish_plan("connecting", first.speed, last.speed, entries, o1.z2_plus, o2, first.params, first.settings,
                   status, intermediate_speeds=tuple(g.speed for g in gaits[1:-1]))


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

