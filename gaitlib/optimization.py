"""Gait optimisation (26): min J1 (25) over the surface, on its periodic orbit, s.t. DESIGN.md section 4.

Decision variables (23): the pre-impact configuration q- (5), the interior Bezier columns alpha_2..alpha_5
(16), the step time T and the post-impact hip velocity z2+. Everything else follows:

- alpha_6 = ya(q-), z1- = z1(q-) (the step ends at q-); q+ = R q- (3), alpha_0 = ya(q+), z1+ = z1(q+);
- psi(z1-) = dq/dz1 at the end of the step (23), which depends on alpha_5, alpha_6 only;
- dq- = psi(z1-) z2-(T), the impact (4)-(5) gives dq+, and (N1) at velocity level fixes
  alpha_1 = alpha_0 + d J_ya dq+ / (M z2+), so (N1) holds by construction, position and velocity level;
- periodicity: z1(T) = z1- and z2+ = z2(q+, dq+) (the fixed point of the step-to-step map).

Path constraints are imposed at Chebyshev-Lobatto nodes in time and J1 uses Clenshaw-Curtis quadrature on
the same nodes; the knee bounds hold for every tau through the Bezier convex hull. The solution is then
re-judged on a fine grid by :func:`gaitlib.orbits.evaluate_orbit`, independently of these formulas' nodes.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ._nlp import BuiltNLP, Constraints, Problem, impact_scale, ipopt_options, path_scale
from .constraints import (
    PATH_KIND,
    constraint_functions,
)
from .errors import InvalidInputError, SolverFailedError, check_range
from .impact import R, impact_function
from .model import NQ, POINT_NAMES, SymbolicModel, symbolic_model
from .orbits import Orbit, OrbitNotFoundError, evaluate_orbit
from .outputs import BEZIER_DEGREE, actual_outputs, actual_outputs_matrix
from .parameters import BipedParams
from .settings import GaitSettings, SolverOptions
from .zero_dynamics import Surface, pz_functions, reduced_state

__all__ = ["GaitProblem", "GaitSolution", "solve_gait", "solve_gait_strict", "GaitOptimizationError",
           "clenshaw_curtis"]

log = logging.getLogger(__name__)

N_X = 5 + 16 + 2  # decision variables
SPEED_RANGE = (0.01, 2.0)  # [m/s] speeds the problem accepts


class GaitOptimizationError(SolverFailedError):
    """(26) did not produce a gait that passes its own checks; ``result`` is the :class:`GaitSolution`."""


def clenshaw_curtis(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev-Lobatto nodes on [0, 1] (ascending) and their Clenshaw-Curtis weights (sum 1)."""
    N = n - 1
    theta = np.pi * np.arange(n) / N
    x = -np.cos(theta)  # ascending on [-1, 1]
    w = np.zeros(n)
    v = np.ones(N - 1)
    if N % 2 == 0:
        w[0] = w[N] = 1.0 / (N**2 - 1)
        for k in range(1, N // 2):
            v -= 2.0 * np.cos(2 * k * theta[1:-1]) / (4 * k**2 - 1)
        v -= np.cos(N * theta[1:-1]) / (N**2 - 1)
    else:
        w[0] = w[N] = 1.0 / N**2
        for k in range(1, (N - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * k * theta[1:-1]) / (4 * k**2 - 1)
    w[1:-1] = 2.0 * v / N
    return 0.5 * (x + 1.0), 0.5 * w


class LAYOUT:
    """Where each quantity sits in the decision vector."""

    q_minus = slice(0, 5)
    alpha_mid = slice(5, 21)  # alpha[:, 2:6], column-major
    T = 21
    z2_plus = 22


@dataclass
class GaitSolution:
    """A solution of (26) that judges itself.

    ``found`` is true only when IPOPT converged *and* the gait passes the fine-grid re-check (every
    constraint of DESIGN.md section 4 on 401 points, (N1), periodicity and stability); ``reason`` says why
    not otherwise. ``orbit`` is the independent re-evaluation of O(speed, alpha) (None if it failed).
    """

    speed: float
    found: bool
    status: str
    reason: str
    iterations: int
    solve_time: float  # [s] wall time of the IPOPT call
    alpha: np.ndarray  # 4 x 7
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
            "periodicity_residual": self.periodicity_residual,
        }


def _two_link_ik(base: np.ndarray, end: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Knee position of a two-link chain from ``base`` to ``end``, the knee forward (+x)."""
    r = end - base
    D = float(np.linalg.norm(r))
    D = min(D, l1 + l2 - 1e-6)
    c = (l1**2 + D**2 - l2**2) / (2 * l1 * D)
    beta = math.acos(max(-1.0, min(1.0, c)))
    phi = math.atan2(r[1], r[0])
    cands = [base + l1 * np.array([math.cos(phi + s * beta), math.sin(phi + s * beta)]) for s in (1, -1)]
    return max(cands, key=lambda k: k[0])


def initial_guess(params: BipedParams, speed: float, step_length: float = 0.25) -> np.ndarray:
    """A cold-start decision vector: a symmetric double-support posture at impact, straight-line outputs."""
    p = params
    d = step_length
    ha = p.ankle_height
    hip = np.array([0.5 * d, p.leg_length - 0.04])
    ankle_st, ankle_sw = np.array([0.0, ha]), np.array([d, ha])
    knee_st = _two_link_ik(ankle_st, hip, p.shin_length, p.thigh_length)
    knee_sw = _two_link_ik(ankle_sw, hip, p.shin_length, p.thigh_length)
    up = lambda a, b: math.atan2(-(b[0] - a[0]), b[1] - a[1])  # noqa: E731
    down = lambda a, b: math.atan2(b[0] - a[0], -(b[1] - a[1]))  # noqa: E731
    th = [0.0, up(ankle_st, knee_st), up(knee_st, hip), down(hip, knee_sw), down(knee_sw, ankle_sw), 0.0]
    q_minus = np.diff(th)
    a6 = actual_outputs(q_minus)
    a0 = actual_outputs(R @ q_minus)
    mid = np.stack([a0 + (k / BEZIER_DEGREE) * (a6 - a0) for k in range(2, 6)], axis=1)
    mid[3, :] -= np.array([0.3, 0.45, 0.45, 0.3])  # bend the swing knee to clear the ground
    x = np.zeros(N_X)
    x[LAYOUT.q_minus] = q_minus
    x[LAYOUT.alpha_mid] = mid.ravel(order="F")
    x[LAYOUT.T] = d / speed
    x[LAYOUT.z2_plus] = speed
    return x


def _symbolic_step(model: SymbolicModel, x: ca.SX, v: ca.SX, eps: float) -> dict[str, ca.SX]:
    """The chain of derived quantities listed in the module docstring, from (x, v)."""
    q_minus = x[LAYOUT.q_minus]
    mid = ca.reshape(x[LAYOUT.alpha_mid], 4, 4)
    T = x[LAYOUT.T]
    z2p = x[LAYOUT.z2_plus]
    z1m = model.z1(q_minus)
    q_plus = ca.DM(R) @ q_minus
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
    a1 = a0 + d * (ca.DM(actual_outputs_matrix()) @ dq_plus) / (BEZIER_DEGREE * z2p)
    alpha = ca.horzcat(a0, a1, mid, a6)
    return {"q_minus": q_minus, "dq_minus": dq_minus, "alpha": alpha, "z1p": z1p, "z1m": z1m, "d": d,
            "T": T, "z2p": z2p, "z2m": z2m, "z1_T": z1_T, "z2p_after": z2p_after}


@functools.lru_cache(maxsize=8)
def _build(params: BipedParams, settings: GaitSettings, options: SolverOptions) -> BuiltNLP:
    t0 = time.perf_counter()
    model = symbolic_model(params)
    cons = constraint_functions(model)
    pzf = pz_functions(model)
    eps = settings.epsilon
    sym = ca.MX if options.graph == "mx" else ca.SX
    x = sym.sym("x", N_X)
    v = sym.sym("v")
    s = _symbolic_step(model, x, v, eps)
    alpha, z1p, z1m, T, z2p, d = s["alpha"], s["z1p"], s["z1m"], s["T"], s["z2p"], s["d"]
    mg = params.total_mass * params.g

    nodes, weights = clenshaw_curtis(settings.n_nodes)
    cons_g = Constraints()
    add = cons_g.add

    # landing flat on the ground (N3): swing sole height and angle zero at q-
    P_m = model.points(s["q_minus"])
    add(P_m[1, POINT_NAMES.index("swing_sole")], 0.0, 0.0)
    add(ca.sum1(s["q_minus"]), 0.0, 0.0)
    # periodic orbit: the step ends at z1- and z2+ is the fixed point of the step-to-step map
    add(s["z1_T"] - z1m, 0.0, 0.0)
    add(z2p - s["z2p_after"], 0.0, 0.0)
    # step length and knees for every tau (Bezier convex hull)
    add(d, settings.min_step_length, ca.inf)
    add(alpha[1, :], 0.0, ca.inf)
    add(alpha[3, :], -ca.inf, 0.0)
    # physical impact
    imp = cons.impact(s["q_minus"], s["dq_minus"], d, d, settings.clearance, settings.max_landing_speed, 1.0)
    add(imp / impact_scale(params), 0.0, ca.inf)
    # path constraints and J1 at the nodes
    t_nodes = T * ca.DM(nodes)
    z1_n, z2_n = reduced_state(t_nodes, z1p, z2p, v, eps)
    dz2_n = -eps * (z2_n - v)
    n = settings.n_nodes
    ones = ca.DM.ones(1, n)
    args = (z1_n.T, z2_n.T, dz2_n.T, ca.repmat(alpha, 1, n), z1p * ones, z1m * ones)
    u_n = pzf.torque.map(n)(*args)[0]
    path = cons.path.map(n)(*args, settings.clearance * ones)
    scale_path = path_scale(params, settings)
    keep = [i for i, k in enumerate(PATH_KIND) if k != "angle"]
    for i in keep:
        row = path[i, :] / scale_path[PATH_KIND[i]]
        if PATH_KIND[i] == "height":
            row = row[:, 1:-1]  # both ends are on the ground by construction
        add(row, 0.0, ca.inf)
    # J1 = r^T r with r_k = sqrt(w_k T / (m g d)) u_k: a least-squares objective
    r = ca.vec(u_n * ca.repmat(ca.sqrt(ca.DM(weights).T * T / (mg * d)), NQ, 1))
    J1 = ca.dot(r, r)

    nlp = {"x": x, "p": v, "f": J1, "g": cons_g.expr}
    extra: dict[str, Any] = {}
    if options.hessian == "gauss-newton":
        lam_f = ca.MX.sym("lam_f") if isinstance(x, ca.MX) else ca.SX.sym("lam_f")
        lam_g = (ca.MX if isinstance(x, ca.MX) else ca.SX).sym("lam_g", len(cons_g))
        # Gauss-Newton: 2 Jr^T Jr for the objective, constraint curvature left out. Cheap iterations (no
        # second derivatives of the dynamics) but linear convergence; see benchmarks/bench_gait.py.
        Jr = ca.jacobian(r, x)
        H = 2.0 * lam_f * (Jr.T @ Jr)
        extra["hess_lag"] = ca.Function("nlp_hess_l", [x, v, lam_f, lam_g], [ca.triu(H)],
                                        ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    solver = ca.nlpsol("gait_26", "ipopt", nlp, {**extra, **ipopt_options(options, mu_strategy="adaptive")})
    unpack = ca.Function("unpack", [x, v], [alpha, z1p, z1m, T, z2p, s["z2m"], J1],
                         ["x", "v"], ["alpha", "z1p", "z1m", "T", "z2p", "z2m", "J1"])
    lbx = np.full(N_X, -1.6)
    ubx = np.full(N_X, 1.6)
    lbx[LAYOUT.T], ubx[LAYOUT.T] = 0.05, 10.0
    lbx[LAYOUT.z2_plus], ubx[LAYOUT.z2_plus] = 1e-3, 5.0
    built = BuiltNLP(solver=solver, unpack=unpack, lbg=np.array(cons_g.lbg), ubg=np.array(cons_g.ubg), lbx=lbx,
                     ubx=ubx, build_time=time.perf_counter() - t0)
    log.info("built gait problem (26): %d variables, %d constraints in %.2f s", N_X, len(cons_g), built.build_time)
    return built


class GaitProblem(Problem):
    """Problem (26) for one robot and one set of settings; the CasADi/IPOPT solver is built once.

    Args:
        params: robot parameters (default robot if None).
        settings: problem settings (DESIGN.md section 4 defaults if None).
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
        """Solve (26) at ``speed`` [m/s], optionally warm-started from a neighbouring solution."""
        v = check_range("speed", speed, SPEED_RANGE[0], SPEED_RANGE[1], " m/s")
        if warm_start is not None and not isinstance(warm_start, GaitSolution):
            raise InvalidInputError(f"warm_start must be a GaitSolution or None, got {type(warm_start).__name__}")
        if warm_start is not None:
            x0 = warm_start.x.copy()
            x0[LAYOUT.T] *= warm_start.speed / v  # same step length at the new speed
        else:
            x0 = initial_guess(self.params, v)
        built = self.built  # built (once) before the clock starts: solve_time is the solve alone
        t0 = time.perf_counter()
        sol, stats = built(x0, v)
        solve_time = time.perf_counter() - t0
        return self._judge(v, sol, stats, solve_time)

    def _judge(self, v: float, sol: dict[str, Any], stats: dict[str, Any], solve_time: float) -> GaitSolution:
        b = self.built
        x = np.array(sol["x"]).ravel()
        alpha, z1p, z1m, T, z2p, z2m, J1 = b.unpack(x, v)
        status = str(stats.get("return_status", "unknown"))
        ok = bool(stats.get("success", False))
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
            speed=v, found=found, status=status, reason=reason, iterations=int(stats.get("iter_count", -1)),
            solve_time=solve_time, alpha=np.array(alpha), z1_plus=float(z1p), z1_minus=float(z1m),
            z2_plus=float(z2p), z2_minus=float(z2m), period=float(T),
            J1=orbit.J1 if orbit is not None else float(J1), J1_nlp=float(J1), params=self.params,
            settings=self.settings, orbit=orbit, violations=violations, x=x,
            lam_g=np.array(sol["lam_g"]).ravel(), lam_x=np.array(sol["lam_x"]).ravel(),
        )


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
