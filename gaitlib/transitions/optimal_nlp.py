"""The NLP of the optimal transition (:mod:`gaitlib.transitions.optimal`): where each quantity sits in its
decision vector (:class:`OptimalLayout`) and parameter vector (:func:`p_size`), and its solvers, built once per
(robot, settings, N) and held in a bounded cache (:func:`_built`), with the warm-start variant and the exchange
loop's refined builds beside them."""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..dynamics.impact import impact_function, relabel_matrix
from ..dynamics.model import POINT_NAMES
from ..hzd.bezier import BEZIER_DEGREE, subdivision_matrix
from ..hzd.outputs import actual_outputs, actual_outputs_matrix
from ..hzd.profiles import PROFILE_DEGREE, profile_state
from ..hzd.reduced import dz2
from ..optimization.certify import WARM_IPOPT as CERTIFY_WARM_IPOPT
from ..optimization.gait import Q_BOX
from ..optimization.nlp import (
    ALPHA_BOX,
    BuildContext,
    BuiltNLP,
    Constraints,
    clearance_phases,
    clenshaw_curtis,
    ipopt_options,
    ipopt_solver,
    ipopt_variant,
)
from ..optimization.structured import NodeGraph
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions

__all__ = ["OptimalLayout", "build_solver", "build_refined_solver", "p_size", "P_SIZE", "OPTIMAL_OPTIONS",
           "VD_PIECES", "ZMP_MARGIN", "WARM_IPOPT",
           "DQ_BOX", "UNBOUNDED", "K", "M"]

log = logging.getLogger("gaitlib.transitions.optimal")

K = PROFILE_DEGREE
M = BEZIER_DEGREE
UNBOUNDED = (1e-3, 10.0)  # [m/s] the envelope that bounds nothing
# a start that converges takes 20-110 iterations (measured on Table I rows); one that does not wanders off to
# J2 ~ 15 and would run to SolverOptions' 500, so the starts of this problem are capped lower
OPTIMAL_OPTIONS = SolverOptions(max_iter=200, max_cpu_time=120.0)
DQ_BOX = 50.0  # [rad/s] box of the lifted post-impact velocities (never active: walking needs a few rad/s)
VD_PIECES = 8  # de Casteljau sub-curves of v_d for the envelope (certified for every t; gap ~ 1/k^2)
#: The default fraction of the half-sole L/2 by which the transition keeps its ZMP and impulse centre of pressure
#: inside the sole's ends [-]: 0, the design's bound. A margin of 0.1 changes none of the Table I optima measured
#: (their ZMP stays within 0.72 L/2 in the model), and the MuJoCo verdicts those plans fail are not the ZMP bound
#: (README, "The optimal transition").
ZMP_MARGIN = 0.0
#: IPOPT settings of a start next to the optimum (:meth:`OptimalTransitionProblem.solve_near`: continuation from
#: the optimum of a neighbouring pair): a small first barrier parameter and bound push keep the start's active
#: set instead of pushing it into the interior. From the optimum of 0.15 -> v2 - 0.01 every pair 0.15 -> 0.16..0.30
#: converged to the J2 of three default starts or below, in a median of 80 iterations instead of about 110 per start;
#: from the u3 chain or the end orbits these settings stop in dearer optima (README, "The optimal transition").
#: (The dict lives in :mod:`gaitlib.optimization.certify`, whose refinement rounds re-solve with it too.)
WARM_IPOPT = CERTIFY_WARM_IPOPT


@dataclass(frozen=True)
class OptimalLayout:
    """Where each quantity sits in the decision vector x of the N-step problem (no positional magic), for a
    robot with ``nq`` pinned coordinates (``nq - 1`` outputs)."""

    n: int
    nq: int = 5

    @property
    def n_outputs(self) -> int:
        return self.nq - 1

    @property
    def per_step(self) -> int:
        return self.nq + 4 * self.n_outputs + 1  # q-_k, alpha_2..alpha_5, T_k

    def q_minus(self, k: int) -> slice:
        """q-_k (k < n - 1; 0-based step index)."""
        b = k * self.per_step
        return slice(b, b + self.nq)

    def mid(self, k: int) -> slice:
        """alpha^k_2..alpha^k_5 for k < n - 1, alpha^k_2..alpha^k_4 for the last step (column-major)."""
        if k < self.n - 1:
            b = k * self.per_step + self.nq
            return slice(b, b + 4 * self.n_outputs)
        b = (self.n - 1) * self.per_step
        return slice(b, b + 3 * self.n_outputs)

    def T(self, k: int) -> int:
        if k < self.n - 1:
            return k * self.per_step + self.nq + 4 * self.n_outputs
        return (self.n - 1) * self.per_step + 3 * self.n_outputs

    @property
    def profile_start(self) -> int:
        return (self.n - 1) * self.per_step + 3 * self.n_outputs + 1

    def profile_interior(self, k: int) -> slice:
        b = self.profile_start + k * (K - 1)
        return slice(b, b + K - 1)

    def junction(self, k: int) -> int:
        """v_d at the impact ending step k (k < n - 1)."""
        return self.profile_start + self.n * (K - 1) + k

    @property
    def lifted_start(self) -> int:
        return self.profile_start + self.n * (K - 1) + (self.n - 1)

    def dq_plus(self, k: int) -> slice:
        """dq+_k, the post-impact velocity entering step k (1 <= k < n), lifted (see :func:`build_solver`)."""
        b = self.lifted_start + (k - 1) * self.nq
        return slice(b, b + self.nq)

    @property
    def lifted(self) -> slice:
        return slice(self.lifted_start, self.size)

    @property
    def size(self) -> int:
        return self.lifted_start + (self.n - 1) * self.nq


def p_size(nq: int) -> int:
    """Length of the parameter vector p = [q-(v1) (nq), dq-(v1) (nq), alpha(v2) ((nq - 1) x 7), q-(v2) (nq), v1,
    v2, effort of both orbits, d(v1) + d(v2), envelope lo, hi of v_d, z2+ of O(v2, alpha(v2)), bounds of the
    mean hip speed]."""
    return 3 * nq + 7 * (nq - 1) + 9


#: the default robot's p
P_SIZE = p_size(5)


def build_solver(params: BipedParams, settings: GaitSettings, options: SolverOptions, n: int, zmp_margin: float,
           warm: bool = False, touchdown_speed: float | None = None) -> tuple[BuiltNLP, ca.Function]:
    """The solver of the optimal ``n``-step transition and its relift Function; ``warm``: the solver with IPOPT's
    warm-start settings :data:`WARM_IPOPT`, built on the same derivatives and held with the default one (one entry
    of the built-solver cache :func:`_built`, so that the two are kept and evicted together); ``touchdown_speed``:
    see :func:`_built`."""
    if options.jit:  # a compiled NLP: the warm-start settings are a problem of their own
        return _built(params, settings, options, n, zmp_margin, warm, (), touchdown_speed)[:2]
    built, relift, variants = _built(params, settings, options, n, zmp_margin, False, (), touchdown_speed)
    if not warm:
        return built, relift
    if not variants:
        # the same NLP and derivatives as the default solver, other IPOPT options: ~1 s instead of a rebuild
        variants.append(ipopt_variant(f"optimal_transition_{n}_warm", built, options, mu_strategy="adaptive",
                                      **WARM_IPOPT))
        log.info("built the optimal %d-step transition (warm-start settings) on its derivatives in %.1f s", n,
                 variants[0].build_time)
    return variants[0], relift


@functools.lru_cache(maxsize=2)
def build_refined_solver(params: BipedParams, settings: GaitSettings, options: SolverOptions, n: int, zmp_margin: float,
                   extra: tuple[tuple[float, ...], ...], touchdown_speed: float | None = None) -> BuiltNLP:
    """The NLP with extra constraint points (phases s = t / T_k per transition step, :mod:`..optimization.certify`),
    built with IPOPT's warm-start settings: a refinement round re-solves from the last solution. Its own cache, so
    that the refinements never evict the default solvers."""
    return _built.__wrapped__(params, settings, options, n, zmp_margin, True, extra, touchdown_speed)[0]


@functools.lru_cache(maxsize=4)
def _built(params: BipedParams, settings: GaitSettings, options: SolverOptions, n: int, zmp_margin: float,
           warm: bool = False, extra: tuple[tuple[float, ...], ...] = (),
           touchdown_speed: float | None = None) -> tuple[BuiltNLP, ca.Function, list[BuiltNLP]]:
    """The built solver (``warm``: with :data:`WARM_IPOPT`, for a compiled NLP, or a refined one, only), its relift
    Function and the list that holds its warm-start variant once :func:`build_solver` made it; ``extra``: constraint
    points added by the exchange loop (:func:`build_refined_solver`); ``touchdown_speed`` [m/s]: if given, the landing
    toe's and heel's downward speed at every impact between two transition steps is at most this (rows
    ``step<k>.touchdown_speed_toe`` / ``_heel``; the last impact lands on O(v2), whose landing is the gait's)."""
    ctx = BuildContext.start(params, settings)
    t0, model, cons, pzf, eps, mg = ctx.t0, ctx.model, ctx.cons, ctx.pzf, ctx.eps, ctx.mg
    impact = impact_function(model)
    zmp_inset = zmp_margin * 0.5 * params.foot_length  # [m] how far inside the toe and the heel
    nq, no = params.nq, params.n_outputs
    L = OptimalLayout(n, nq)
    sym: Any = ca.MX if options.graph == "mx" else ca.SX  # see gaitlib.optimization.gait.build_solver
    x = sym.sym("x", L.size)
    p = sym.sym("p", p_size(nq))
    q_m1, dq_m1 = p[0:nq], p[nq:2 * nq]
    alpha_v2 = ca.reshape(p[2 * nq:2 * nq + 7 * no], no, 7)
    q_m2 = p[2 * nq + 7 * no:3 * nq + 7 * no]
    v1, v2, e_fixed, d_fixed, lo, hi, z2_target, mean_lo, mean_hi = (p[3 * nq + 7 * no + i] for i in range(9))
    Rm = ca.DM(relabel_matrix(nq))

    nodes, weights = clenshaw_curtis(settings.n_nodes)
    graph = NodeGraph(sym)
    dynamics_nodes, clearance_nodes = ctx.nodes
    scale_path = ctx.scale_path
    Jya = ca.DM(actual_outputs_matrix(nq))
    S_vd = ca.DM(subdivision_matrix(VD_PIECES, K)[:, 1:-1])  # the ends are v1, v2 or junctions
    cons_g = Constraints()
    add, add_path = cons_g.add, cons_g.add_path
    junction = [v1] + [x[L.junction(k)] for k in range(n - 1)] + [v2]

    q_prev, dq_prev = q_m1, dq_m1
    effort: Any = 0
    distance: Any = 0
    ends = []  # (q-_k, dq-_k, D_k) for the impact constraints, once D_{k+1} is known
    unpack_out = []
    # hip travel of O(v2, alpha(v2)) on its own surface, for the slope terms of the last impact
    q_plus2 = Rm @ q_m2
    D_v2 = model.z1(q_m2) - model.z1(q_plus2)
    lifted_residual = []  # the impact map (4) of each step's end, against the lifted dq+ of the next step
    for k in range(n):
        last = k == n - 1
        q_plus, dq_plus, *_ = impact(q_prev, dq_prev)  # (3)-(5) from the end of the previous step
        if k > 0:
            # lifted: dq+_k is a variable and the impact map an equality, so that step k's constraints depend
            # on step k - 1 only through q+_k = R q-_{k-1} (linear) and their second derivatives stay local
            lifted_residual.append(dq_plus)
            dq_plus = x[L.dq_plus(k)]
        z1p = model.z1(q_plus)
        z2p = model.Jz1(q_plus) @ dq_plus
        q_minus = q_m2 if last else x[L.q_minus(k)]
        z1m = model.z1(q_minus)
        D = z1m - z1p
        a0 = actual_outputs(q_plus)
        a1 = a0 + D * (Jya @ dq_plus) / (M * z2p)  # (TR1) at velocity level into surface k
        a6 = actual_outputs(q_minus)
        if last:
            mid = ca.reshape(x[L.mid(k)], no, 3)
            d2 = alpha_v2[:, 6] - alpha_v2[:, 5]
            a5 = a6 - d2 * D / D_v2  # the end direction of alpha(v2): its impact lands on PZ_alpha(v2)
            alpha = ca.horzcat(a0, a1, mid, a5, a6)
        else:
            mid = ca.reshape(x[L.mid(k)], no, 4)
            alpha = ca.horzcat(a0, a1, mid, a6)
        T = x[L.T(k)]
        coeffs = ca.horzcat(junction[k], x[L.profile_interior(k)].T, junction[k + 1])
        # (T1) in closed form at the nodes, the torques (17) and the path constraints
        t = T * ca.DM(nodes).T
        z1n, z2n, vdn = profile_state(t, T, coeffs, z1p, z2p, eps)
        # the node Functions enter as symbols of their outputs (the structured Hessian's chain rule)
        shared = ca.vertcat(ca.vec(alpha), z1p, z1m)
        o = graph.evaluate(dynamics_nodes, ca.vertcat(z1n, z2n, dz2(z2n, vdn, eps)), shared)
        effort += T * ca.dot(ca.DM(weights), o[0, :].T)
        certified = cons_g.add_ranges(alpha, params, settings, f"step{k}.")
        add_path(o[1:, :], scale_path, f"step{k}.", zmp_inset=zmp_inset, names=cons.path_names,
                 kinds=cons.path_kinds, skip=certified)
        if extra and extra[k]:
            # the exchange loop's points (gaitlib.optimization.certify): every path row at t = s T_k
            tx = T * ca.DM(extra[k]).T
            z1x, z2x, vdx = profile_state(tx, T, coeffs, z1p, z2p, eps)
            ox = graph.evaluate(dynamics_nodes, ca.vertcat(z1x, z2x, dz2(z2x, vdx, eps)), shared)
            add_path(ox[1:, :], scale_path, f"step{k}.extra.", zmp_inset=zmp_inset, names=cons.path_names,
                     kinds=cons.path_kinds, skip=certified, interior=True)
        cons_g.add_dense(graph.evaluate(clearance_nodes, ca.DM(clearance_phases(settings)).T, shared), settings,
                         f"step{k}.")
        cons_g.add_knees(alpha, settings, f"step{k}.")
        # the step ends at the guard
        z1e, z2e, _ = profile_state(T, T, coeffs, z1p, z2p, eps)
        add(z1e - z1m, 0.0, 0.0, f"step{k}.step_end")
        # where the swing foot lands: d of (31); flat-foot landing (N3) and the step-length bound
        d_land = z1m - model.z1(Rm @ q_minus)
        if not last:
            P_m = model.points(q_minus)
            add(P_m[1, POINT_NAMES.index("swing_sole")], 0.0, 0.0, f"step{k}.landing_height")
            add(ca.sum1(q_minus), 0.0, 0.0, f"step{k}.landing_angle")
            add(d_land, settings.min_step_length, ca.inf, f"step{k}.step_length")
        distance += d_land
        # speed envelope: the mean hip speed, and v_d through its sub-curves' control points
        add(D - mean_lo * T, 0.0, ca.inf, f"step{k}.mean_speed_lo")
        add(mean_hi * T - D, 0.0, ca.inf, f"step{k}.mean_speed_hi")
        vd_points = coeffs @ S_vd  # control points of v_d's sub-curves: bound v_d for every t, tightly
        add(vd_points - lo, 0.0, ca.inf, f"step{k}.vd_lo")
        add(hi - vd_points, 0.0, ca.inf, f"step{k}.vd_hi")
        _, psi_m, _ = pzf.reconstruct(z1m, alpha, z1p, z1m)
        dq_minus = psi_m * z2e
        ends.append((q_minus, dq_minus, D))
        unpack_out += [alpha, z1p, z1m, coeffs.T, T]
        q_prev, dq_prev = q_minus, dq_minus
    # the impact at the end of every transition step; the slope terms use the hip travel before and after
    for k, (q_minus, dq_minus, D) in enumerate(ends):
        D_after = ends[k + 1][2] if k + 1 < n else D_v2
        imp = cons.impact(q_minus, dq_minus, D, D_after, settings.clearance, settings.max_landing_speed, 1.0)
        cons_g.add_impact(imp, params, f"step{k}.", zmp_inset=zmp_inset)
        if touchdown_speed is not None and k < n - 1:
            V = model.point_velocities(q_minus, dq_minus)
            for point in ("toe", "heel"):  # touchdown_speed + vy >= 0, scaled like the impact's speeds (0.1 m/s)
                add((touchdown_speed + V[1, POINT_NAMES.index(f"swing_{point}")]) / 0.1, 0.0, ca.inf,
                    f"step{k}.touchdown_speed_{point}")
    for k, dq_impact in enumerate(lifted_residual, start=1):
        add(dq_impact - x[L.dq_plus(k)], 0.0, 0.0, f"step{k}.lifted_impact")
    # the last impact lands on O(v2, alpha(v2)): z2+ equals the orbit's (position and velocity level hold
    # by construction)
    q_plus, dq_plus, *_ = impact(q_prev, dq_prev)
    z2_after = model.Jz1(q_plus) @ dq_plus
    J2 = (e_fixed + effort) / (mg * (d_fixed + distance))
    add(z2_after - z2_target, 0.0, 0.0, "final_orbit_z2")
    name = f"optimal_transition_{n}{'_warm' if warm else ''}{'_refined' if extra else ''}"
    # the exact Hessian by the chain rule through the nodes (~10x cheaper than CasADi's own on this NLP);
    # the MX graph (for jit) and the Gauss-Newton option keep CasADi's
    structured = sym is ca.SX and not options.jit
    hess = graph.hessian(name, x, p, J2, cons_g.expr) if structured and options.hessian == "exact" else None
    jac = graph.jacobian(name, x, p, cons_g.expr, J2) if structured else None
    if hess is not None and jac is not None:
        # IPOPT's values as an MX graph that calls the mapped node Functions, and the objective's gradient by the
        # chain rule (with the Jacobian): no SX copy of the NLP with every node inlined (for N = 4 that copy and
        # CasADi's gradient of it held about 100 MB, half the solver)
        fg = graph.mx_function(f"{name}_fg", x, p, [J2, cons_g.expr], ["f", "g"])
        xm, pm = ca.MX.sym("x", x.sparsity()), ca.MX.sym("p", p.sparsity())
        f_mx, g_mx = fg(xm, pm)
        nlp = {"x": xm, "p": pm, "f": f_mx, "g": g_mx}
        ipopt = ipopt_options(options, mu_strategy="adaptive", **(WARM_IPOPT if warm else {}))
        solver = ca.nlpsol(name, "ipopt", nlp, {"jac_g": jac.function, "grad_f": jac.gradient,
                                                "hess_lag": hess.function, **ipopt})
        unpack = graph.mx_function("unpack_optimal", x, p, [*unpack_out, J2, z2_after])
    else:
        J2_plain, g_plain = graph.substitute([J2, cons_g.expr])
        nlp = {"x": x, "p": p, "f": J2_plain, "g": g_plain}
        solver = ipopt_solver(name, nlp, options, mu_strategy="adaptive", hessian=hess.function if hess else None,
                              jacobian=jac.function if jac else None, **(WARM_IPOPT if warm else {}))
        unpack = ca.Function("unpack_optimal", [x, p], [*unpack_out, J2_plain, z2_after])
    # the lifted dq+ that the impact map gives at x: iterated n - 1 times from any x it makes x consistent
    relift = ca.Function("relift_optimal", [x, p], [ca.vertcat(*lifted_residual) if lifted_residual
                                                    else sym.zeros(0, 1)])
    lbx = np.full(L.size, -np.inf)
    ubx = np.full(L.size, np.inf)
    for k in range(n):
        if k < n - 1:
            lbx[L.q_minus(k)], ubx[L.q_minus(k)] = -Q_BOX, Q_BOX
            lbx[L.junction(k)], ubx[L.junction(k)] = 0.01, 2.0
        lbx[L.mid(k)], ubx[L.mid(k)] = -ALPHA_BOX, ALPHA_BOX
        lbx[L.T(k)], ubx[L.T(k)] = 0.05, 10.0
        lbx[L.profile_interior(k)], ubx[L.profile_interior(k)] = 0.01, 2.0
    lbx[L.lifted], ubx[L.lifted] = -DQ_BOX, DQ_BOX
    lbg, ubg, blocks = np.array(cons_g.lbg), np.array(cons_g.ubg), tuple(cons_g.blocks)
    built = BuiltNLP(solver, unpack, lbg, ubg, lbx, ubx, time.perf_counter() - t0, blocks, keep=(hess, jac))
    log.info("built the optimal %d-step transition%s: %d variables, %d constraints in %.1f s", n,
             " (warm-start settings)" if warm else "", L.size, len(lbg), built.build_time)
    return built, relift, []


