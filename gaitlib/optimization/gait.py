"""Gait optimisation (26): min J1 (25) over the surface, on its periodic orbit, s.t. docs/design.md section 4.

Decision variables (23): the pre-impact configuration q- (nq: 5, or 6 with a torso), the interior Bezier columns
alpha_2..alpha_5 (16), the step time T and the post-impact hip velocity z2+ (:class:`GaitLayout`). Everything
else follows:

- alpha_6 = ya(q-), z1- = z1(q-) (the step ends at q-); q+ = R q- (3), alpha_0 = ya(q+), z1+ = z1(q+);
- psi(z1-) = dq/dz1 at the end of the step (23), which depends on alpha_5, alpha_6 only;
- dq- = psi(z1-) z2-(T), the impact (4)-(5) gives dq+, and (N1) at velocity level fixes
  alpha_1 = alpha_0 + d J_ya dq+ / (M z2+), so (N1) holds by construction, position and velocity level;
- periodicity: z1(T) = z1- and z2+ = z2(q+, dq+) (the fixed point of the step-to-step map).

Path constraints are imposed at Chebyshev-Lobatto nodes in time and J1 uses Clenshaw-Curtis quadrature on
the same nodes; the knee bounds hold for every tau through the Bezier convex hull. The solution is then
re-judged on a fine grid by :func:`gaitlib.hzd.orbits.evaluate_orbit`, independently of these formulas' nodes.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import path_margin_rows
from ..dynamics.impact import impact_function, relabel_matrix
from ..dynamics.model import POINT_NAMES, SymbolicModel
from ..errors import GaitOptimizationError, InvalidInputError, OrbitNotFoundError
from ..hzd.bezier import BEZIER_DEGREE
from ..hzd.orbits import Orbit, evaluate_orbit
from ..hzd.outputs import actual_outputs, actual_outputs_matrix
from ..hzd.reduced import dz2, reduced_state
from ..hzd.surface import Surface, pz_functions
from ..limits import check_speed
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .certify import MAX_ROUNDS, WARM_IPOPT, Refinement, refine, violation_phases
from .layout import GaitLayout, initial_guess
from .nlp import (
    ALPHA_BOX,
    BuildContext,
    BuiltNLP,
    Constraints,
    Problem,
    SolveStatus,
    clearance_phases,
    clenshaw_curtis,
    ipopt_solver,
)
from .structured import NodeGraph

__all__ = ["GaitProblem", "GaitSolution", "StartReport", "solve_gait", "solve_gait_global", "solve_gait_strict",
           "COLD_STEP_LENGTHS", "N_PERTURBED", "GaitLayout", "initial_guess"]  # the last two: from .layout

log = logging.getLogger(__name__)

Q_BOX = 1.6  # [rad] box on the pre-impact joint angles (never active at an optimum)


# the deterministic starts of :meth:`GaitProblem.solve_global`
COLD_STEP_LENGTHS = (0.20, 0.25, 0.30, 0.35)  # [m] step lengths of the cold-start postures
N_PERTURBED = 2  # perturbed copies of the best start, re-solved
PERTURBATION = 0.05  # [rad] standard deviation of the perturbation of q- and alpha; T by this fraction
J1_MATCH = 1e-6  # relative: two starts that reach J1 this close found the same minimum


@dataclass(frozen=True)
class StartReport:
    """What one start of a multi-start solve reached.

    Attributes:
        label: where the start came from ("cold d=0.25", "warm from 0.29 m/s", "perturbed 1", ...).
        found: IPOPT converged and the fine-grid re-check passed.
        J1: the cost reached [-] (re-evaluated on the orbit when it exists).
        iterations: IPOPT iterations.
        solve_time: [s] wall time of the IPOPT call.
        status: IPOPT's return status.
    """

    label: str
    found: bool
    J1: float
    iterations: int
    solve_time: float
    status: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def of(cls, label: str, solution: GaitSolution) -> StartReport:
        """The report of one solve started from ``label``."""
        return cls(label, solution.found, solution.J1, solution.iterations, solution.solve_time, solution.status)


#: The default (torso-free) robot's layout and its number of decision variables
LAYOUT = GaitLayout(5)
N_X = LAYOUT.size


@dataclass
class GaitSolution:
    """A solution of (26) that judges itself.

    ``found`` is true only when IPOPT converged *and* the gait passes the fine-grid re-check (every
    constraint of docs/design.md section 4 on 401 points, (N1), periodicity and stability); ``reason`` says why
    not otherwise. ``orbit`` is the independent re-evaluation of O(speed, alpha) (None if it failed).
    """

    speed: float
    found: bool
    status: str
    reason: str
    iterations: int
    solve_time: float  # [s] wall time of the IPOPT call
    alpha: np.ndarray  # (nq - 1) x 7
    z1_plus: float
    z1_minus: float
    z2_plus: float
    z2_minus: float
    period: float
    J1: float  # re-evaluated on the fine quadrature of the orbit
    J1_nlp: float  # the optimiser's own value
    params: BipedParams
    settings: GaitSettings
    orbit: Orbit | None
    violations: dict[str, float]
    x: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    starts: tuple[StartReport, ...] = ()  # every start tried (multi-start solves), in the order tried
    refinement: Refinement | None = None  # the exchange loop's record, when it ran (:meth:`GaitProblem.refine`)

    @property
    def table(self) -> None:
        """A solver's gait carries no library table: plans on it are run on the exact model."""
        return None

    @property
    def n_converged(self) -> int:
        """How many of :attr:`starts` were found (1 or 0 for a single solve)."""
        return sum(s.found for s in self.starts) if self.starts else int(self.found)

    @property
    def J1_spread(self) -> float:
        """Largest minus smallest J1 over the found starts [-] (0 with fewer than two)."""
        J = [s.J1 for s in self.starts if s.found]
        return max(J) - min(J) if len(J) > 1 else 0.0

    @property
    def n_minima(self) -> int:
        """Distinct local minima among the found starts (J1 equal to :data:`J1_MATCH` relative)."""
        J = sorted(s.J1 for s in self.starts if s.found)
        return sum(1 for i, j in enumerate(J) if i == 0 or j > J[i - 1] * (1 + J1_MATCH))

    @property
    def epsilon(self) -> float:
        return self.settings.epsilon

    @property
    def step_length(self) -> float:
        return self.z1_minus - self.z1_plus

    @property
    def surface(self) -> Surface:
        return Surface(alpha=self.alpha, z1_plus=self.z1_plus, z1_minus=self.z1_minus)

    @property
    def periodicity_residual(self) -> float:
        return self.orbit.periodicity_residual if self.orbit is not None else math.inf

    @property
    def multiplier(self) -> float:
        return self.orbit.multiplier if self.orbit is not None else math.nan

    @property
    def margins(self) -> dict[str, float]:
        """Smallest fine-grid margin of every constraint (path and impact)."""
        if self.orbit is None:
            return {}
        return {**self.orbit.path_margins, **self.orbit.impact_margins}

    def summary(self) -> dict[str, Any]:
        return {
            "speed": self.speed, "found": self.found, "status": self.status, "reason": self.reason,
            "iterations": self.iterations, "solve_time": self.solve_time, "J1": self.J1,
            "step_length": self.step_length, "period": self.period, "z1_plus": self.z1_plus,
            "z1_minus": self.z1_minus, "z2_plus": self.z2_plus, "multiplier": self.multiplier,
            "periodicity_residual": self.periodicity_residual, "n_starts": len(self.starts),
            "n_converged": self.n_converged, "J1_spread": self.J1_spread,
        }


def _symbolic_step(model: SymbolicModel, x: ca.SX, v: ca.SX, eps: float) -> dict[str, ca.SX]:
    """The chain of derived quantities listed in the module docstring, from (x, v)."""
    L = GaitLayout(model.nq)
    q_minus = x[L.q_minus]
    mid = ca.reshape(x[L.alpha_mid], L.n_outputs, 4)
    T = x[L.T]
    z2p = x[L.z2_plus]
    z1m = model.z1(q_minus)
    q_plus = ca.DM(relabel_matrix(model.nq)) @ q_minus
    z1p = model.z1(q_plus)
    d = z1m - z1p
    a6 = actual_outputs(q_minus)
    a0 = actual_outputs(q_plus)
    alpha_tmp = ca.horzcat(a0, a0, mid, a6)  # alpha_1 is a placeholder: psi(z1-) ignores it
    _, psi_m, _ = pz_functions(model).reconstruct(z1m, alpha_tmp, z1p, z1m)
    z1_T, z2m = reduced_state(T, z1p, z2p, v, eps)
    dq_minus = psi_m * z2m
    q_plus_i, dq_plus, _, _, _ = impact_function(model)(q_minus, dq_minus)
    z2p_after = model.Jz1(q_plus_i) @ dq_plus
    a1 = a0 + d * (ca.DM(actual_outputs_matrix(model.nq)) @ dq_plus) / (BEZIER_DEGREE * z2p)
    alpha = ca.horzcat(a0, a1, mid, a6)
    return {"q_minus": q_minus, "dq_minus": dq_minus, "alpha": alpha, "z1p": z1p, "z1m": z1m, "d": d,
            "T": T, "z2p": z2p, "z2m": z2m, "z1_T": z1_T, "z2p_after": z2p_after}


@functools.lru_cache(maxsize=8)
def _build(params: BipedParams, settings: GaitSettings, options: SolverOptions) -> BuiltNLP:
    return _build_nlp(params, settings, options)


@functools.lru_cache(maxsize=2)
def _build_refined(params: BipedParams, settings: GaitSettings, options: SolverOptions,
                   extra: tuple[float, ...]) -> BuiltNLP:
    """(26) with extra constraint points at the phases ``extra`` of the period (the exchange loop,
    :mod:`gaitlib.optimization.certify`), with IPOPT's warm-start settings; its own cache."""
    return _build_nlp(params, settings, options, extra)


def _build_nlp(params: BipedParams, settings: GaitSettings, options: SolverOptions,
               extra: tuple[float, ...] = ()) -> BuiltNLP:
    ctx = BuildContext.start(params, settings)
    model, cons, pzf, eps = ctx.model, ctx.cons, ctx.pzf, ctx.eps
    # SX or MX (options.graph): the same code builds either graph; casadi's stubs overload each function per
    # type, which cannot express that, so the symbols are typed Any
    sym: Any = ca.MX if options.graph == "mx" else ca.SX
    L = GaitLayout(params.nq)
    x = sym.sym("x", L.size)
    v = sym.sym("v")
    s = _symbolic_step(model, x, v, eps)
    alpha, z1p, z1m, T, z2p, d = s["alpha"], s["z1p"], s["z1m"], s["T"], s["z2p"], s["d"]

    nodes, weights = clenshaw_curtis(settings.n_nodes)
    cons_g = Constraints()
    add = cons_g.add

    # landing flat on the ground (N3): swing sole height and angle zero at q-
    P_m = model.points(s["q_minus"])
    add(P_m[1, POINT_NAMES.index("swing_sole")], 0.0, 0.0, "landing_height")
    add(ca.sum1(s["q_minus"]), 0.0, 0.0, "landing_angle")
    # periodic orbit: the step ends at z1- and z2+ is the fixed point of the step-to-step map
    add(s["z1_T"] - z1m, 0.0, 0.0, "step_end")
    add(z2p - s["z2p_after"], 0.0, 0.0, "periodicity")
    # step length, and the knees for every tau (see knee_rows)
    add(d, settings.min_step_length, ca.inf, "step_length")
    cons_g.add_knees(alpha, settings)
    # physical impact
    zmp_inset = settings.zmp_margin * 0.5 * params.foot_length  # [m] inside the toe and the heel (0 by default)
    cons_g.add_impact(cons.impact(s["q_minus"], s["dq_minus"], d, d, settings.clearance,
                                  settings.max_landing_speed, 1.0), params, zmp_inset=zmp_inset)
    # path constraints and J1 at the nodes
    t_nodes = T * ca.DM(nodes)
    z1_n, z2_n = reduced_state(t_nodes, z1p, z2p, v, eps)
    dz2_n = dz2(z2_n, v, eps)
    n = settings.n_nodes
    ones = ca.DM.ones(1, n)
    args = (z1_n.T, z2_n.T, dz2_n.T, ca.repmat(alpha, 1, n), z1p * ones, z1m * ones)
    u_n = pzf.torque.map(n)(*args)[0]
    # the node Functions enter as symbols of their outputs (the structured Hessian's chain rule)
    graph = NodeGraph(sym)
    dynamics_nodes, clearance_nodes = ctx.nodes
    shared = ca.vertcat(ca.vec(alpha), z1p, z1m)
    o = graph.evaluate(dynamics_nodes, ca.vertcat(z1_n.T, z2_n.T, dz2_n.T), shared)
    certified = cons_g.add_ranges(alpha, params, settings)
    cons_g.add_path(o[1:, :], ctx.scale_path, names=cons.path_names, kinds=cons.path_kinds, skip=certified,
                    zmp_inset=zmp_inset)
    if extra:  # the exchange loop's points: every path row at t = s T
        z1_x, z2_x = reduced_state(T * ca.DM(extra), z1p, z2p, v, eps)
        ox = graph.evaluate(dynamics_nodes, ca.vertcat(z1_x.T, z2_x.T, dz2(z2_x, v, eps).T), shared)
        cons_g.add_path(ox[1:, :], ctx.scale_path, "extra.", names=cons.path_names, kinds=cons.path_kinds,
                        skip=certified, zmp_inset=zmp_inset, interior=True)
    # swing-foot clearance also on a dense grid of phases (kinematics only): between the time nodes the
    # optimum otherwise dips under h(tau) where the foot comes down
    cons_g.add_dense(graph.evaluate(clearance_nodes, ca.DM(clearance_phases(settings)).T, shared), settings,
                     split=True)
    # J1 = r^T r with r_k = sqrt(w_k T / (m g d)) u_k: a least-squares objective (the Gauss-Newton Hessian's r);
    # the same J1 on the node outputs |u_k|^2 for the exact Hessian
    r = ca.vec(u_n * ca.repmat(ca.sqrt(ca.DM(weights).T * T / (ctx.mg * d)), params.nq, 1))
    J1 = ca.dot(r, r)
    J1_nodes = ca.dot(ca.DM(weights) * T / (ctx.mg * d), o[0, :].T)
    (g_plain,) = graph.substitute([cons_g.expr])
    structured = sym is ca.SX and not options.jit  # the MX graph (for jit) keeps CasADi's derivatives
    hess = graph.hessian("gait_26", x, v, J1_nodes, cons_g.expr) if structured and options.hessian == "exact" else None
    jac = graph.jacobian("gait_26", x, v, cons_g.expr) if structured else None
    nlp = {"x": x, "p": v, "f": J1, "g": g_plain}
    solver = ipopt_solver("gait_26" + ("_refined" if extra else ""), nlp, options, residual=r,
                          hessian=hess.function if hess else None, jacobian=jac.function if jac else None,
                          mu_strategy="adaptive", **(WARM_IPOPT if extra else {}))
    unpack = ca.Function("unpack", [x, v], [alpha, z1p, z1m, T, z2p, s["z2m"], J1],
                         ["x", "v"], ["alpha", "z1p", "z1m", "T", "z2p", "z2m", "J1"])
    lbx = np.full(L.size, -Q_BOX)  # joint angles of q-: a box that only keeps IPOPT in the physical range
    ubx = np.full(L.size, Q_BOX)
    lbx[L.alpha_mid], ubx[L.alpha_mid] = -ALPHA_BOX, ALPHA_BOX
    lbx[L.T], ubx[L.T] = 0.05, 10.0
    lbx[L.z2_plus], ubx[L.z2_plus] = 1e-3, 5.0
    built = dataclasses.replace(ctx.finish(solver, unpack, cons_g, lbx, ubx), keep=(hess, jac))
    log.info("built gait problem (26): %d variables, %d constraints in %.2f s", L.size, len(cons_g), built.build_time)
    return built


class GaitProblem(Problem):
    """Problem (26) for one robot and one set of settings; the CasADi/IPOPT solver is built once.

    Args:
        params: robot parameters (default robot if None).
        settings: problem settings (docs/design.md section 4 defaults if None).
        options: IPOPT options.
    """

    @property
    def built(self) -> BuiltNLP:
        return _build(self.params, self.settings, self.options)

    @property
    def build_time(self) -> float:
        """Seconds spent building the solver (once per process and problem)."""
        return self.built.build_time

    def solve(self, speed: float, *, warm_start: GaitSolution | None = None) -> GaitSolution:
        """Solve (26) at ``speed`` [m/s] from one start: cold, or warm from a neighbouring solution."""
        v = check_speed("speed", speed)
        if warm_start is not None and not isinstance(warm_start, GaitSolution):
            raise InvalidInputError(f"warm_start must be a GaitSolution or None, got {type(warm_start).__name__}")
        x0 = rescaled_start(warm_start, v) if warm_start is not None else initial_guess(self.params, v)
        return self.refine(self.solve_from(v, x0))

    def refine(self, solution: GaitSolution, *, max_rounds: int = MAX_ROUNDS) -> GaitSolution:
        """Certified between the nodes (:func:`gaitlib.optimization.certify.refine`): if IPOPT converged and the
        fine-grid judge finds path margins violated, their phases of the period become extra constraint points and
        (26) is re-solved warm, until the judge passes or ``max_rounds``. A solution the judge passes (or one IPOPT
        did not converge to) is returned as it is; otherwise the last one, with ``refinement`` set."""
        if solution.found or solution.status != "Solve_Succeeded":
            return solution
        v = solution.speed

        def locate(sol: GaitSolution, bad: Any) -> dict[str, list[float]]:
            if sol.orbit is None:
                return {}
            o = sol.orbit
            t = np.linspace(0.0, o.period, self.settings.tolerances.fine_grid)
            z1, z2 = reduced_state(t, o.surface.z1_plus, o.z2_plus, v, self.settings.epsilon)
            rows = path_margin_rows(o.model, o.surface, z1, z2, dz2(z2, v, self.settings.epsilon),
                                    self.settings.clearance)
            phases = violation_phases({k: rows[k] for k in bad if k in rows}, self.settings.tolerances)
            return {"step": phases} if phases else {}

        def resolve(points: dict[str, tuple[float, ...]], x0: np.ndarray) -> tuple[GaitSolution, np.ndarray, str]:
            built = _build_refined(self.params, self.settings, self.options, points["step"])
            t0 = time.perf_counter()
            sol, stats = built(np.clip(x0, built.lbx, built.ubx), v)
            out = self._judge(v, sol, stats, time.perf_counter() - t0)
            return out, out.x, out.status

        out, info = refine(solution, solution.x, violations=lambda s: s.violations if s.status == "Solve_Succeeded"
                           else {}, locate=locate, resolve=resolve, max_rounds=max_rounds)
        return dataclasses.replace(out, refinement=info, starts=solution.starts)

    def solve_from(self, speed: float, x0: np.ndarray, label: str = "") -> GaitSolution:
        """Solve (26) at ``speed`` [m/s] from the decision vector ``x0`` (see :class:`GaitLayout`)."""
        v = check_speed("speed", speed)
        built = self.built  # built (once) before the clock starts: solve_time is the solve alone
        t0 = time.perf_counter()
        sol, stats = built(np.clip(x0, built.lbx, built.ubx), v)
        solve_time = time.perf_counter() - t0
        out = self._judge(v, sol, stats, solve_time)
        log.debug("v=%.4g m/s, start %s: %s (%s, %d iterations, %.2f s), J1=%.6g", v, label or "given",
                  "found" if out.found else "not found", out.status, out.iterations, solve_time, out.J1)
        return out

    def multipliers(self, solution: GaitSolution) -> dict[str, float]:
        """Largest |Lagrange multiplier| of each named constraint block and of the variable boxes at
        ``solution`` (0 for a constraint that is not active). A multiplier is the rate dJ1/d(bound) in the
        NLP's scaled rows, so it says which constraints shape the optimum and by how much."""
        lam = np.abs(solution.lam_g)
        out = {name: float(lam[a:b].max()) if b > a else 0.0 for name, a, b in self.built.blocks}
        lam_x = np.abs(solution.lam_x)
        L = GaitLayout(self.params.nq)
        for name in ("q_minus", "alpha_mid"):
            out[f"box {name}"] = float(lam_x[getattr(L, name)].max())
        out["box T"] = float(lam_x[L.T])
        out["box z2_plus"] = float(lam_x[L.z2_plus])
        return out

    def solve_global(self, speed: float, *, neighbours: Sequence[GaitSolution] = (),
                     cold_step_lengths: Sequence[float] = COLD_STEP_LENGTHS, n_perturbed: int = N_PERTURBED,
                     seed: int = 0) -> GaitSolution:
        """The best found gait of (26) at ``speed`` over a small deterministic set of starts.

        The starts, in order: a cold posture for each of ``cold_step_lengths``; each of ``neighbours``
        (solutions at other speeds) rescaled to ``speed`` (same step length, period scaled); then
        ``n_perturbed`` copies of the best so far with a seeded perturbation of q-, alpha and T. The
        result is the found start of least J1 (or, if none is found, the first start's result), with
        every start reported in :attr:`GaitSolution.starts`.

        Raises:
            InvalidInputError: speed out of range, or a neighbour that is not a :class:`GaitSolution`.
        """
        v = check_speed("speed", speed)
        for nb in neighbours:
            if not isinstance(nb, GaitSolution):
                raise InvalidInputError(f"neighbours must be GaitSolutions, got {type(nb).__name__}")
        tried: list[tuple[str, GaitSolution]] = []
        for d in cold_step_lengths:
            label = f"cold d={d:g}"
            tried.append((label, self.solve_from(v, initial_guess(self.params, v, step_length=d), label)))
        for nb in neighbours:
            label = f"warm from {nb.speed:g} m/s"
            tried.append((label, self.solve_from(v, rescaled_start(nb, v), label)))
        rng = np.random.default_rng([seed, int(round(v * 1e6))])
        for k in range(n_perturbed):
            base = _best(tried) or tried[0][1]
            label = f"perturbed {k + 1}"
            tried.append((label, self.solve_from(v, perturbed_start(base.x, rng), label)))
        least = _least_converged(tried) if _best(tried) is None else None
        if least is not None:  # no start found: certify the least-J1 converged one between the nodes
            tried.append(("certified", self.refine(least)))
        return merge_starts(tried)

    def _judge(self, v: float, sol: dict[str, Any], stats: dict[str, Any], solve_time: float) -> GaitSolution:
        b = self.built
        x = np.array(sol["x"]).ravel()
        alpha, z1p, z1m, T, z2p, z2m, J1 = b.unpack(x, v)
        st = SolveStatus.of(stats)
        status, ok = st.status, st.success
        reason = "" if ok else f"IPOPT did not converge: {status}"
        orbit = None
        violations: dict[str, float] = {}
        try:
            surface = Surface(alpha=np.array(alpha), z1_plus=float(z1p), z1_minus=float(z1m))
            orbit = evaluate_orbit(surface, v, params=self.params, settings=self.settings)
            violations = orbit.violations()
        except (OrbitNotFoundError, InvalidInputError) as exc:
            violations = {"orbit": -1.0}
            reason = reason or f"re-evaluation failed: {exc}"
        if ok and violations:
            reason = "fine-grid re-check failed: " + ", ".join(f"{k}={val:.3g}" for k, val in violations.items())
        found = ok and not violations
        return GaitSolution(
            speed=v, found=found, status=status, reason=reason, iterations=st.iterations,
            solve_time=solve_time, alpha=np.array(alpha), z1_plus=float(z1p), z1_minus=float(z1m),
            z2_plus=float(z2p), z2_minus=float(z2m), period=float(T),
            J1=orbit.J1 if orbit is not None else float(J1), J1_nlp=float(J1), params=self.params,
            settings=self.settings, orbit=orbit, violations=violations, x=x,
            lam_g=np.array(sol["lam_g"]).ravel(), lam_x=np.array(sol["lam_x"]).ravel(),
        )


def rescaled_start(solution: GaitSolution, speed: float) -> np.ndarray:
    """``solution``'s decision vector as a start at ``speed``: same step length, period scaled by speed."""
    x0 = solution.x.copy()
    L = GaitLayout.of(x0)
    x0[L.T] *= solution.speed / speed
    x0[L.z2_plus] *= speed / solution.speed
    return x0


def perturbed_start(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``x`` with q- and the interior Bezier columns moved by N(0, PERTURBATION) rad and T by that fraction."""
    x0 = x.copy()
    L = GaitLayout.of(x0)
    n = L.alpha_mid.stop
    x0[:n] += PERTURBATION * rng.standard_normal(n)
    x0[L.T] *= 1.0 + PERTURBATION * rng.standard_normal()
    return x0


def _best(tried: Sequence[tuple[str, GaitSolution]]) -> GaitSolution | None:
    found = [sol for _, sol in tried if sol.found]
    return min(found, key=lambda s: s.J1) if found else None


def merge_starts(tried: Sequence[tuple[str, GaitSolution]]) -> GaitSolution:
    """The found solution of least J1 among ``tried`` (or the first one), carrying a report of them all."""
    reports = tuple(StartReport.of(label, sol) for label, sol in tried)
    prior = tuple(r for _, sol in tried for r in sol.starts)  # starts merged from earlier rounds
    best = _best(tried) or tried[0][1]
    return dataclasses.replace(best, starts=prior + reports)


def _least_converged(tried: Sequence[tuple[str, GaitSolution]]) -> GaitSolution | None:
    """The converged start of least J1 (when none was found: the one the exchange loop may certify)."""
    conv = [sol for _, sol in tried if sol.status == "Solve_Succeeded"]
    return min(conv, key=lambda s: s.J1) if conv else None


def solve_gait_global(speed: float, *, params: BipedParams | None = None, settings: GaitSettings | None = None,
                      neighbours: Sequence[GaitSolution] = (), options: SolverOptions | None = None,
                      **starts: Any) -> GaitSolution:
    """(26) at ``speed`` [m/s] from several deterministic starts, the best found kept
    (:meth:`GaitProblem.solve_global`); never raises on solver failure (see ``found``)."""
    return GaitProblem(params, settings, options).solve_global(speed, neighbours=neighbours, **starts)


def solve_gait(speed: float, *, params: BipedParams | None = None, settings: GaitSettings | None = None,
               warm_start: GaitSolution | None = None, options: SolverOptions | None = None) -> GaitSolution:
    """Solve the gait optimisation (26) at ``speed`` [m/s]; never raises on solver failure (see ``found``)."""
    return GaitProblem(params, settings, options).solve(speed, warm_start=warm_start)


def solve_gait_strict(speed: float, **kwargs: Any) -> GaitSolution:
    """Like :func:`solve_gait` but raises :class:`GaitOptimizationError` (with the status) unless found."""
    sol = solve_gait(speed, **kwargs)
    if not sol.found:
        raise GaitOptimizationError(f"gait optimisation at {sol.speed} m/s failed: {sol.reason}",
                                    status=sol.status, result=sol)
    return sol
