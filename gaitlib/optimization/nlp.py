"""Plumbing shared by the three optimisation problems (26), (29) and (30): the build context (model, margin
Functions, clock), constraint lists with the scaled path, impact and knee rows, IPOPT options and solver (with
the Gauss-Newton Hessian), the built-solver record and the unpacked solver status, the dense swing clearance and
the Clenshaw-Curtis rule."""

from __future__ import annotations

import dataclasses
import functools
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import (
    IMPACT_KIND,
    IMPACT_MARGIN_NAMES,
    PATH_KIND,
    PATH_MARGIN_NAMES,
    ConstraintFunctions,
    chain_range,
    constraint_functions,
    output_combinations,
)
from ..dynamics.model import SymbolicModel, symbolic_model
from ..hzd.bezier import BEZIER_DEGREE, bernstein, subdivision_matrix
from ..hzd.surface import PZFunctions, alpha_shape, pz_functions
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .compiled import compiled_nlpsol
from .structured import NodeGroup

__all__ = ["Constraints", "BuiltNLP", "BuildContext", "SolveStatus", "ipopt_options", "ipopt_solver", "ipopt_variant",
           "path_scale", "impact_scale", "clenshaw_curtis", "clearance_phases", "node_groups"]


@dataclass
class Constraints:
    """lbg <= g <= ubg, assembled one block at a time."""

    g: list[Any] = field(default_factory=list)
    lbg: list[float] = field(default_factory=list)
    ubg: list[float] = field(default_factory=list)
    blocks: list[tuple[str, int, int]] = field(default_factory=list)  # (name, first row, end row)

    def add(self, expr: Any, lo: float, hi: float, name: str = "") -> None:
        start = len(self.lbg)
        self.g.append(ca.vec(expr))
        self.lbg.extend([lo] * expr.numel())
        self.ubg.extend([hi] * expr.numel())
        self.blocks.append((name or f"block{len(self.blocks)}", start, len(self.lbg)))

    def __len__(self) -> int:
        return len(self.lbg)

    @property
    def expr(self) -> Any:
        return ca.vertcat(*self.g)

    def add_path(self, path: Any, scale: Mapping[str, float], prefix: str = "", zmp_inset: float = 0.0,
                 names: tuple[str, ...] = PATH_MARGIN_NAMES, kinds: tuple[str, ...] = PATH_KIND,
                 skip: frozenset[str] = frozenset(), interior: bool = False) -> None:
        """The path margins at the NLP's nodes (rows in :data:`PATH_KIND` order), >= 0, each row divided by its
        kind's scale (:func:`path_scale`). The knee-angle rows are left out (:meth:`add_knees` bounds the knees
        for every tau); the height rows drop both ends, which are on the ground by construction. The two ZMP
        rows (D5) are imposed ``zmp_inset`` [m] inside the sole's ends: L/2 Fy -+ Mz >= zmp_inset Fy (the
        optimal transition's safety margin, :data:`gaitlib.transitions.optimal.ZMP_MARGIN`). ``names`` and
        ``kinds`` are the robot's rows (:attr:`ConstraintFunctions.path_names`): its torque-limit and joint-range
        rows follow the nine of :data:`PATH_MARGIN_NAMES` and are imposed at every node, but for the ranges that
        :meth:`add_ranges` bounds for every tau (named in ``skip``). ``interior``: every column is inside the step
        (the exchange loop's extra points, :mod:`gaitlib.optimization.certify`), so no height row is dropped."""
        for i, kind in enumerate(kinds):
            if kind == "angle" and names[i] in PATH_MARGIN_NAMES:
                continue
            row = path[i, :]
            if zmp_inset and names[i] in ("zmp_front", "zmp_back"):
                row = row - zmp_inset * path[names.index("normal_force"), :]
            row = row / scale[kind]
            lo = RANGE_BACKOFF if names[i].startswith("range_") else 0.0  # inside, as at the dense phases
            if names[i] in skip:
                continue
            self.add(row[:, 1:-1] if kind == "height" and not interior else row, lo, ca.inf, prefix + names[i])

    def add_impact(self, margins: Any, params: BipedParams, prefix: str = "", zmp_inset: float = 0.0) -> None:
        """The physical-impact margins (rows in :data:`IMPACT_KIND` order), >= 0, scaled by :func:`impact_scale`;
        the impulse's centre of pressure ``zmp_inset`` [m] inside the sole's ends, like the ZMP in :meth:`add_path`."""
        scale = impact_scale(params)
        for i, name in enumerate(IMPACT_MARGIN_NAMES):
            row = margins[i]
            if zmp_inset and name in ("impulse_cop_front", "impulse_cop_back"):
                row = row - zmp_inset * margins[IMPACT_MARGIN_NAMES.index("impulse_normal")]
            self.add(row / scale[i], 0.0, ca.inf, prefix + name)

    def add_dense(self, dense: Any, settings: GaitSettings, prefix: str = "", split: bool = False) -> None:
        """The clearance-node outputs at the dense phases (:func:`dense_clearance`): toe and heel clearance
        (scaled by h_max), then the robot's joint-range rows [rad], :data:`RANGE_BACKOFF` inside (none for a robot
        without ranges). ``split``: the toe and heel rows as two blocks (the gait problem's names)."""
        clearance = dense[0:2, :] / settings.clearance
        if split:
            self.add(clearance[0, :], 0.0, ca.inf, prefix + "toe_clearance_dense")
            self.add(clearance[1, :], 0.0, ca.inf, prefix + "heel_clearance_dense")
        else:
            self.add(clearance, 0.0, ca.inf, prefix + "clearance_dense")
        if dense.shape[0] > 2:
            self.add(dense[2:, :], RANGE_BACKOFF, ca.inf, prefix + "joint_ranges_dense")

    def add_ranges(self, alpha: Any, params: BipedParams, settings: GaitSettings, prefix: str = "") -> frozenset[str]:
        """The ranges of the joints that are Bezier polynomials on PZ (:func:`~gaitlib.constraints.output_combinations`)
        for every tau: the control points of their de Casteljau sub-curves (:func:`knee_matrix`), linear in alpha,
        :data:`RANGE_BACKOFF` inside. Returns the path-margin names they certify (left out at the nodes)."""
        S = ca.DM(knee_matrix(settings))
        done = set()
        for i, c in output_combinations(params.nq).items():
            rng = chain_range(params, i)
            if rng is None:
                continue
            points = ca.DM(c).T @ alpha @ S
            joint = params.joint_names[i]
            self.add(points, rng[0] + RANGE_BACKOFF, rng[1] - RANGE_BACKOFF, f"{prefix}range_{joint}")
            done |= {f"range_{joint}_upper", f"range_{joint}_lower"}
        return frozenset(done)

    def add_knees(self, alpha: Any, settings: GaitSettings, prefix: str = "") -> None:
        """Stance knee >= 0 and swing knee <= 0 for every tau (:func:`knee_rows`), :data:`KNEE_BACKOFF` inside."""
        knees = knee_rows(alpha, settings)
        self.add(knees[0, :], KNEE_BACKOFF, ca.inf, prefix + "stance_knee")
        self.add(knees[1, :], -ca.inf, -KNEE_BACKOFF, prefix + "swing_knee")


@dataclass(frozen=True)
class BuiltNLP:
    """A solver built once, its unpacking Function and the bounds it is called with."""

    solver: ca.Function
    unpack: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    build_time: float  # [s]
    blocks: tuple[tuple[str, int, int], ...] = ()  # named row ranges of g (Constraints.blocks)
    # one IPOPT instance is not safe to call from two threads at once (NaNs, then a crash): serialise calls
    lock: threading.Lock = field(default_factory=threading.Lock, compare=False, repr=False)
    # Python objects the solver calls back into (a structured Hessian's Callback): alive as long as the solver
    keep: tuple[Any, ...] = field(default=(), compare=False, repr=False)

    def __call__(self, x0: np.ndarray, p: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """Solve from ``x0`` with parameters ``p``; returns (result, IPOPT statistics). Thread-safe."""
        with self.lock:
            res = self.solver(x0=x0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
            return res, dict(self.solver.stats())


@dataclass(frozen=True)
class SolveStatus:
    """What IPOPT's statistics say about one solve.

    Attributes:
        status: IPOPT's return status ("Solve_Succeeded", "Infeasible_Problem_Detected", ...).
        success: IPOPT converged.
        iterations: IPOPT iterations (-1 if not reported).
    """

    status: str
    success: bool
    iterations: int

    @classmethod
    def of(cls, stats: Mapping[str, Any]) -> SolveStatus:
        return cls(status=str(stats.get("return_status", "unknown")), success=bool(stats.get("success", False)),
                   iterations=int(stats.get("iter_count", -1)))


@dataclass(frozen=True)
class BuildContext:
    """What every build of (26), (29) and (30) starts from: the robot's model and Functions, and the clock.

    Attributes:
        params, settings: the problem's robot and settings.
        model: the robot's symbolic model.
        cons: the margin Functions of docs/design.md section 4 (:func:`gaitlib.constraints.constraint_functions`).
        t0: [s] ``time.perf_counter()`` when the build started.
    """

    params: BipedParams
    settings: GaitSettings
    model: SymbolicModel
    cons: ConstraintFunctions
    t0: float

    @classmethod
    def start(cls, params: BipedParams, settings: GaitSettings) -> BuildContext:
        """Start the clock and build (or fetch) the model and margin Functions."""
        t0 = time.perf_counter()
        model = symbolic_model(params)
        return cls(params=params, settings=settings, model=model, cons=constraint_functions(model), t0=t0)

    @property
    def pzf(self) -> PZFunctions:
        """The Functions of the surface PZ (reconstruction (23), torques (17))."""
        return pz_functions(self.model)

    @property
    def eps(self) -> float:
        """epsilon of (22)/(T1) [1/s]."""
        return self.settings.epsilon

    @property
    def mg(self) -> float:
        """m g [N], the normalisation of J1 (25) and J2 (31)."""
        return self.params.total_mass * self.params.g

    @property
    def scale_path(self) -> dict[str, float]:
        return path_scale(self.params, self.settings)

    @property
    def nodes(self) -> tuple[NodeGroup, NodeGroup]:
        """The node groups of the structured Hessian (:func:`node_groups`): dynamics, clearance."""
        return node_groups(self.model, self.settings.clearance)

    def finish(self, solver: ca.Function, unpack: ca.Function, cons_g: Constraints, lbx: np.ndarray,
               ubx: np.ndarray) -> BuiltNLP:
        """The built solver, with the bounds of ``cons_g`` and the time since :meth:`start`."""
        return BuiltNLP(solver=solver, unpack=unpack, lbg=np.array(cons_g.lbg), ubg=np.array(cons_g.ubg),
                        lbx=lbx, ubx=ubx, build_time=time.perf_counter() - self.t0, blocks=tuple(cons_g.blocks))


#: MUMPS's work space above its own estimate [%] (:func:`ipopt_options`)
MUMPS_MEM_PERCENT = 100


class Problem:
    """Base of the problems (26) and (30): one robot, one set of settings, one set of solver options."""

    def __init__(self, params: BipedParams | None = None, settings: GaitSettings | None = None,
                 options: SolverOptions | None = None) -> None:
        self.params = params or BipedParams()
        self.settings = settings or GaitSettings()
        self.options = options or SolverOptions()


def ipopt_options(options: SolverOptions, **ipopt: Any) -> dict[str, Any]:
    """nlpsol options for IPOPT from :class:`SolverOptions` (plus problem-specific IPOPT options).

    With MUMPS, its work space is the estimate plus 100% (IPOPT's default is plus 1000%): MUMPS allocates it at
    every factorisation, and above glibc's mmap threshold each allocation came fresh from the kernel, page by
    page (about 1,000 page faults an iteration of the optimal transition, 10% of its solve time in the kernel).
    If the estimate is ever short, IPOPT enlarges the work space and factorises again."""
    mumps = {"mumps_mem_percent": MUMPS_MEM_PERCENT} if options.linear_solver == "mumps" else {}
    return {
        "ipopt": {
            "tol": options.tol, "constr_viol_tol": options.constr_viol_tol, "max_iter": options.max_iter,
            "max_cpu_time": options.max_cpu_time, "linear_solver": options.linear_solver,
            "print_level": options.print_level, "sb": "yes", **mumps, **ipopt,
        },
        "print_time": False,
    }


def ipopt_solver(name: str, nlp: dict[str, Any], options: SolverOptions, *, residual: Any = None,
                 residual_scale: Any = None, hessian: ca.Function | None = None, jacobian: ca.Function | None = None,
                 **ipopt: Any) -> ca.Function:
    """IPOPT on ``nlp`` (keys x, p, f, g) with :func:`ipopt_options`.

    ``hessian``, if given, is the exact Hessian of the Lagrangian as nlpsol's ``hess_lag`` (e.g. a structured one,
    :mod:`gaitlib.optimization.structured`), used with ``options.hessian == "exact"`` instead of CasADi's own;
    ``jacobian``, if given, the constraints' Jacobian as nlpsol's ``jac_g`` (x, p) -> (g, dg/dx).

    With ``options.hessian == "gauss-newton"`` and the residual r of an objective f = |r|^2 / residual_scale
    (plus terms linear in x), IPOPT is given the Gauss-Newton Hessian of the Lagrangian 2 lam_f Jr^T Jr /
    residual_scale: the constraints' curvature left out. Cheap iterations (no second derivatives of the
    dynamics) but linear convergence; see benchmarks/bench_gait.py. Without a residual the exact Hessian is used.
    """
    x, p = nlp["x"], nlp["p"]
    if isinstance(x, ca.SX):
        # a node's torques enter the objective and, again inside the path margins, the contact wrench: the
        # same subgraph inlined twice. Common-subexpression elimination merges the copies (the same numbers;
        # the exact Hessian ~1.5-1.8x cheaper, measured on (26) and the optimal transition)
        fg = ca.cse(ca.vertcat(nlp["f"], nlp["g"]))
        nlp = {**nlp, "f": fg[0], "g": fg[1:]}
    extra: dict[str, Any] = {}
    if options.hessian == "exact" and hessian is not None:
        extra["hess_lag"] = hessian
    if jacobian is not None:
        extra["jac_g"] = jacobian
    if options.hessian == "gauss-newton" and residual is not None:
        sym: Any = ca.MX if isinstance(x, ca.MX) else ca.SX  # x's type
        lam_f, lam_g = sym.sym("lam_f"), sym.sym("lam_g", nlp["g"].numel())
        Jr = ca.jacobian(residual, x)
        H = 2.0 * lam_f * (Jr.T @ Jr)
        if residual_scale is not None:
            H = H / residual_scale
        extra["hess_lag"] = ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(H)],
                                        ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    if options.jit and isinstance(x, ca.MX):  # problems built as SX graphs ((29), (30)) run in the VM
        return compiled_nlpsol(name, nlp, ipopt_options(options, **ipopt), extra)
    return ca.nlpsol(name, "ipopt", nlp, {**extra, **ipopt_options(options, **ipopt)})


def ipopt_variant(name: str, built: BuiltNLP, options: SolverOptions, **ipopt: Any) -> BuiltNLP:
    """The NLP of ``built`` with other IPOPT options: a second IPOPT instance on the same problem Function and the
    same derivative Functions (gradient, constraint Jacobian, Hessian of the Lagrangian), so that nothing is
    differentiated again. Building the N = 3 optimal transition's warm-start solver this way takes about 1 s
    instead of 18 s, and it solves bit for bit as one built from scratch (measured: the same 52 iterations, the
    same x). The variant shares ``built``'s lock: the two instances call the same Functions, so they never run at
    once."""
    solver = built.solver
    derivatives = {"hess_lag": solver.get_function("nlp_hess_l"), "jac_g": solver.get_function("nlp_jac_g"),
                   "grad_f": solver.get_function("nlp_grad_f")}
    t0 = time.perf_counter()
    variant = ca.nlpsol(name, "ipopt", solver.oracle(), {**derivatives, **ipopt_options(options, **ipopt)})
    return dataclasses.replace(built, solver=variant, build_time=time.perf_counter() - t0, lock=built.lock)


def path_scale(params: BipedParams, settings: GaitSettings) -> dict[str, float]:
    """Scale of each kind of path margin, so that the NLP's constraint rows are O(1)."""
    mg = params.total_mass * params.g
    return {"force": mg, "moment": mg * 0.5 * params.foot_length, "height": settings.clearance, "angle": 1.0,
            "torque": mg * 0.5 * params.foot_length}


def impact_scale(params: BipedParams) -> ca.DM:
    """Scale of the impact margins (impulses of a robot at ~0.3 m/s, speeds of ~0.1 m/s), in order."""
    p0 = params.total_mass * 0.3
    scale = {"impulse": p0, "angular_impulse": p0 * 0.1, "speed": 0.1}
    return ca.DM([scale[k] for k in IMPACT_KIND])


# [rad] the knee bounds are imposed this far inside 0, so that IPOPT's bound relaxation (1e-8) and
# constraint tolerance (1e-9) cannot leave the served knee a hair past straight; costs nothing measurable
KNEE_BACKOFF = 1e-6


# [rad] the joint ranges are imposed this far inside at the dense phases (:meth:`Constraints.add_dense`), so that
# the fine-grid judge (1e-6 rad) never sees a joint a hair past its range between the phases
RANGE_BACKOFF = 1e-4


# [rad] box on the interior Bezier coefficients. They are not angles the robot takes (the curve stays
# far inside its hull): a box of 1.6 was active at every optimum below 0.25 m/s, costing up to 7% of J1
ALPHA_BOX = 6.0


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


def knee_matrix(settings: GaitSettings) -> np.ndarray:
    """The linear map from a Bezier row of alpha to the values the knee bounds are imposed on.

    ``"subdivision"`` (default): the control points of the row split into ``knee_resolution`` sub-curves
    by de Casteljau; bounding them bounds the curve for every tau, and the hull's gap to the curve falls
    like 1/k^2. ``"hull"``: the seven raw coefficients (certified, but far from tight). ``"points"``: the
    curve's values at ``knee_resolution`` equally spaced phases (tight, not certified between them; the
    relaxation the benchmark measures the certified forms against).
    """
    k = settings.knee_resolution
    if settings.knee_bound == "hull":
        return np.eye(BEZIER_DEGREE + 1)
    if settings.knee_bound == "subdivision":
        return subdivision_matrix(k)
    return np.array(bernstein(np.linspace(0.0, 1.0, k)))


def knee_rows(alpha: Any, settings: GaitSettings) -> Any:
    """Stance-knee (row 0, >= 0) and swing-knee (row 1, <= 0) values the knee bounds apply to, linear in
    alpha: q2 = yd_2(tau) and the swing knee (the last row of alpha: q4, or q5 with a torso) on PZ_alpha
    (eq. (15), docs/design.md section 4)."""
    S = ca.DM(knee_matrix(settings))
    return ca.vertcat(alpha[1, :] @ S, alpha[alpha.shape[0] - 1, :] @ S)


@functools.lru_cache(maxsize=16)
def node_groups(model: SymbolicModel, clearance: float) -> tuple[NodeGroup, NodeGroup]:
    """The two kinds of node of the optimisers, for :mod:`gaitlib.optimization.structured`:

    - ``dynamics``: z = (z1, z2, dz2, vec(alpha), z1+, z1-) (33 for the default robot) -> (|u|^2, the path
      margins of the robot, :attr:`ConstraintFunctions.path_names`) (10), at the time nodes;
    - ``clearance``: z = (tau, vec(alpha), z1+, z1-) (31) -> (toe, heel) clearance margins, at the dense phases.

    ``clearance`` [m] is the swing foot's bump height h_max of both.
    """
    cons, fns = constraint_functions(model), pz_functions(model)
    rows, cols = alpha_shape(model.nq)
    na = rows * cols
    z = ca.SX.sym("z", 3 + na + 2)
    alpha = ca.reshape(z[3:3 + na], rows, cols)
    args = (z[0], z[1], z[2], alpha, z[3 + na], z[4 + na])
    u = fns.torque(*args)[0]
    dynamics = ca.Function("dynamics_node", [z], [ca.vertcat(ca.sum1(u * u), cons.path(*args, clearance))],
                           {"cse": True})
    zc = ca.SX.sym("z", 1 + na + 2)
    margins = cons.clearance(zc[0], ca.reshape(zc[1:1 + na], rows, cols), zc[1 + na], zc[2 + na], clearance)
    clear = ca.Function("clearance_node", [zc], [margins], {"cse": True})
    return NodeGroup("dynamics", dynamics, dv=3), NodeGroup("clearance", clear, dv=1)


def clearance_phases(settings: GaitSettings) -> np.ndarray:
    """The ``settings.n_clearance`` equally spaced interior phases of the dense swing-foot clearance."""
    return np.linspace(0.0, 1.0, settings.n_clearance + 2)[1:-1]


def dense_clearance(cons: Any, alpha: Any, z1p: Any, z1m: Any, settings: GaitSettings) -> Any:
    """Toe and heel clearance margins at the phases of :func:`clearance_phases`."""
    n = settings.n_clearance
    tau = clearance_phases(settings)
    ones = ca.DM.ones(1, n)
    return cons.clearance.map(n)(ca.DM(tau).T, ca.repmat(alpha, 1, n), z1p * ones, z1m * ones,
                                 settings.clearance * ones)
