"""One step of the full-order closed loop (9) + (17), integrated to the guard (8), for any robot.

The pieces :func:`gaitlib.simulation.closed_loop.simulate` and the Poincare map
(:mod:`gaitlib.simulation.poincare`) are built from: a step's command (:class:`StepCommand`: the surface PZ_alpha
of (20) and the desired speed v_d of (11) / (T1)), the per-model CasADi Functions of the right-hand side, of the
recorded samples and of the passive (u = 0) motion, the ODE with its guard and contact events
(:class:`StepODE`) and :func:`run_step`, which integrates one step.

Every shape comes from the robot's model (:class:`StepLayout`): the state x = (q, dq) has 2 nq entries (nq = 5
without a torso, 6 with one, :attr:`gaitlib.BipedParams.nq`), alpha is ``alpha_shape(nq)`` = (nq - 1) x 7 (one
Bezier row per output of (14)), and the parameter vector of the Functions is alpha (column-major), z1+, z1-, v_d
and epsilon. The Functions are built once per model (``lru_cache``) and called through CasADi's buffer
interface (a few microseconds per call, against ~50 us for a plain Python call of a Function).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from .._casadi import sx_function
from ..dynamics.biped import Biped
from ..dynamics.model import POINT_NAMES, SymbolicModel
from ..errors import InvalidInputError
from ..hzd.controller import controller_functions
from ..hzd.outputs import phase
from ..hzd.surface import Surface, alpha_shape

__all__ = ["GUARD_PHASE", "GUARD_HEIGHT_TOL", "DEFAULT_METHOD", "SpeedCommand", "StepCommand", "StepLayout",
           "step_layout", "rhs_function", "sample_function", "passive_function", "Buffered", "StepODE", "StepRun",
           "run_step", "evaluate_samples"]

#: The guard (8) is only armed once the phase (16) exceeds this (the trailing sole lifts off at tau = 0).
GUARD_PHASE = 0.5
#: A located guard crossing with |sole height| above this is not a touch-down but the guard being armed
#: with the sole already under the ground (an early contact) [m].
GUARD_HEIGHT_TOL = 1e-7
#: Default integrator; non-stiff closed loop (eigenvalues -epsilon), so explicit 8th order wins (measured).
DEFAULT_METHOD = "DOP853"
CHUNK = 256  # samples per call of the mapped post-processing Function
_SOLE = POINT_NAMES.index("swing_sole")
_TOE = POINT_NAMES.index("swing_toe")
_HEEL = POINT_NAMES.index("swing_heel")
SpeedCommand = float | Callable[[float], float]


# ---------------------------------------------------------------------------------------------------------
# commands


@dataclass(frozen=True)
class StepCommand:
    """What one step runs: the surface PZ_alpha of (20) and the desired speed v_d of (11) / (T1).

    Attributes:
        surface: Bezier coefficients and phase ends of the step, eqs. (15)-(16).
        v_d: desired hip speed [m/s], a number or a function of the time since the start of the step [s].
    """

    surface: Surface
    v_d: SpeedCommand

    def __post_init__(self) -> None:
        if not isinstance(self.surface, Surface):
            raise InvalidInputError(f"StepCommand.surface must be a Surface, got {type(self.surface).__name__}")
        if not callable(self.v_d):
            try:
                v = float(self.v_d)
            except (TypeError, ValueError):
                raise InvalidInputError(
                    f"StepCommand.v_d must be a finite number or a callable of time, got {self.v_d!r}"
                ) from None
            if not math.isfinite(v):
                raise InvalidInputError(f"StepCommand.v_d must be finite, got {self.v_d!r}")
            object.__setattr__(self, "v_d", v)

    def speed(self, s: float) -> float:
        """v_d at time ``s`` since the start of the step [m/s]."""
        return float(self.v_d(s)) if callable(self.v_d) else float(self.v_d)

# ---------------------------------------------------------------------------------------------------------
# shapes and CasADi Functions (built once per model)


@dataclass(frozen=True)
class StepLayout:
    """The shapes of a robot's closed loop: nq pinned coordinates, alpha of (15) ``alpha_shape`` (nq - 1 rows).

    The state x = (q, dq) has ``nx`` = 2 nq entries, the ODE's (x, integral of u^T u) ``nx + 1``; the parameter
    vector p = (alpha column-major, z1+, z1-, v_d, epsilon) has ``n_p`` entries, v_d at ``v_d_index``.
    """

    nq: int
    alpha_shape: tuple[int, int]

    @property
    def nx(self) -> int:
        return 2 * self.nq

    @property
    def n_alpha(self) -> int:
        return self.alpha_shape[0] * self.alpha_shape[1]

    @property
    def n_p(self) -> int:
        return self.n_alpha + 4

    @property
    def v_d_index(self) -> int:
        return self.n_alpha + 2


def step_layout(model: SymbolicModel) -> StepLayout:
    """The shapes of ``model``'s closed loop (nq of the robot, alpha (nq - 1) x 7)."""
    return StepLayout(model.nq, alpha_shape(model.nq))


def _symbols(model: SymbolicModel) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, tuple[ca.SX, ...]]:
    """x, p, q, dq and the unpacked p = (alpha, z1+, z1-, v_d, epsilon) of ``model``'s layout."""
    lay = step_layout(model)
    x, p = ca.SX.sym("x", lay.nx), ca.SX.sym("p", lay.n_p)
    n = lay.n_alpha
    alpha = ca.reshape(p[:n], *lay.alpha_shape)  # column-major, matches alpha.ravel(order="F")
    return x, p, x[:lay.nq], x[lay.nq:], (alpha, p[n], p[n + 1], p[n + 2], p[n + 3])


@functools.lru_cache(maxsize=16)
def rhs_function(model: SymbolicModel) -> ca.Function:
    """(x, p) -> (dx/dt of (9) under (17) augmented with u^T u (11), (sole height, tau, lambda) (5))."""
    x, p, q, dq, (alpha, z1p, z1m, v_d, eps) = _symbols(model)
    ddq, u = controller_functions(model).closed_loop(q, dq, alpha, z1p, z1m, v_d, eps)
    lam = model.contact_wrench(q, dq, ddq)
    sole_y = model.points(q)[1, _SOLE]
    tau = phase(model.z1(q), z1p, z1m)
    return sx_function("closed_loop_rhs", [x, p], [ca.vertcat(dq, ddq, ca.dot(u, u)), ca.vertcat(sole_y, tau, lam)],
                       ["x", "p"], ["dx", "aux"])


@functools.lru_cache(maxsize=16)
def sample_function(model: SymbolicModel) -> ca.Function:
    """(x, p) -> (u, lambda, y2, dy2, tau, z1, z2, heights of sole/toe/heel), mapped over CHUNK samples."""
    x, p, q, dq, (alpha, z1p, z1m, v_d, eps) = _symbols(model)
    cf = controller_functions(model)
    ddq, u = cf.closed_loop(q, dq, alpha, z1p, z1m, v_d, eps)
    lam = model.contact_wrench(q, dq, ddq)
    y2, dy2, tau = cf.outputs(q, dq, alpha, z1p, z1m)
    P = model.points(q)
    heights = ca.vertcat(P[1, _SOLE], P[1, _TOE], P[1, _HEEL])
    f = sx_function("simulation_samples", [x, p],
                    [u, lam, y2, dy2, tau, model.z1(q), model.Jz1(q) @ dq, heights],
                    ["x", "p"], ["u", "lam", "y2", "dy2", "tau", "z1", "z2", "heights"])
    return f.map(CHUNK)


@functools.lru_cache(maxsize=16)
def passive_function(model: SymbolicModel) -> ca.Function:
    """x -> dx/dt of the pinned model with u = 0 (``forward_dynamics``)."""
    nq = model.nq
    x = ca.SX.sym("x", 2 * nq)
    ddq = model.forward_dynamics(x[:nq], x[nq:], ca.DM.zeros(nq))
    return sx_function("passive_rhs", [x], [ca.vertcat(x[nq:], ddq)], ["x"], ["dx"])


class Buffered:
    """A CasADi Function evaluated in place through ``Function.buffer()`` (no per-call conversions).

    Not thread-safe: every simulation makes its own.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # size comes from the view
        for i, r in enumerate(self.res):
            self._buf.set_res(i, memoryview(r))  # type: ignore[call-arg, arg-type]

    def __call__(self) -> None:
        self._eval()


class _NonFinite(Exception):
    """The closed loop produced a non-finite value (singular decoupling matrix, bad v_d(t), ...)."""


class StepODE:
    """Right-hand side and events of one step, sharing one buffered evaluation of :func:`rhs_function`."""

    def __init__(self, model: SymbolicModel, biped: Biped, contact_limit: float) -> None:
        self.layout = step_layout(model)
        self.f = Buffered(rhs_function(model))
        self.x, self.p = self.f.args
        self.dx, self.aux = self.f.res
        self.biped = biped
        self.contact_limit = contact_limit  # [N], > 0
        self.command: StepCommand | None = None
        self._last_s = math.nan
        self.last_finite: tuple[float, np.ndarray] | None = None  # last point evaluated without NaN/inf
        self.n_evals = 0
        half = 0.5 * biped.params.foot_length
        self._scale = {"normal_force": 1.0, "friction": 1.0, "zmp": 1.0 / half}  # to N

        def guard(s: float, y: np.ndarray) -> float:
            return self.guard(s, y)

        def contact(s: float, y: np.ndarray) -> float:
            return self.contact_violation(s, y)

        for ev in (guard, contact):
            ev.terminal, ev.direction = True, -1.0  # type: ignore[attr-defined]
        self.events = [guard, contact]  # for solve_ivp: terminal, downward crossings

    def set_command(self, command: StepCommand, epsilon: float) -> None:
        s, n = command.surface, self.layout.n_alpha
        if s.alpha.shape != self.layout.alpha_shape:
            raise InvalidInputError(f"the surface's alpha is {s.alpha.shape[0]} x {s.alpha.shape[1]}, but this robot "
                                    f"(nq = {self.layout.nq}) has alpha {self.layout.alpha_shape[0]} x "
                                    f"{self.layout.alpha_shape[1]}: a surface of another robot")
        self.p[:n] = s.alpha.ravel(order="F")
        self.p[n:] = (s.z1_plus, s.z1_minus, command.speed(0.0), epsilon)
        self.command = command
        self._last_s = math.nan
        self.last_finite = None

    def evaluate(self, s: float, y: np.ndarray) -> None:
        """Evaluate the closed loop at time ``s`` into the step and state ``y`` (cached for one point)."""
        nx = self.layout.nx
        if s == self._last_s and np.array_equal(self.x, y[:nx]):
            return  # events at the end of a step reuse the FSAL evaluation
        self.x[:] = y[:nx]
        if callable(self.command.v_d):  # type: ignore[union-attr]
            self.p[self.layout.v_d_index] = self.command.speed(s)  # type: ignore[union-attr]
        self.f()
        self.n_evals += 1
        if not math.isfinite(float(self.dx.sum()) + float(self.aux.sum())):  # NaN and inf propagate
            self._last_s = math.nan
            raise _NonFinite(f"non-finite closed loop at t = {s:.6g} s into the step "
                             f"(v_d = {float(self.p[self.layout.v_d_index])!r})")
        self._last_s = s
        self.last_finite = (s, np.asarray(y, dtype=float).copy())

    def rhs(self, s: float, y: np.ndarray) -> np.ndarray:
        self.evaluate(s, y)
        return self.dx.copy()

    def guard(self, s: float, y: np.ndarray) -> float:
        """Sole height (8) once tau > GUARD_PHASE, else +1 (disarmed)."""
        self.evaluate(s, y)
        return float(self.aux[0]) if self.aux[1] > GUARD_PHASE else 1.0

    def contact_violation(self, s: float, y: np.ndarray) -> float:
        """Smallest (D3)-(D5) margin in N (the ZMP margin divided by L/2) plus the allowed violation."""
        self.evaluate(s, y)
        return self.worst_margin(self.aux[2:5]) + self.contact_limit

    def worst_margin(self, lam: np.ndarray) -> float:
        m = self.biped.contact_margins(lam)
        return float(min(m[k] * self._scale[k] for k in m))



# ---------------------------------------------------------------------------------------------------------
# integration


@dataclass
class StepRun:
    s: np.ndarray  # local times
    Y: np.ndarray  # (nx + 1) x n: q, dq, the integral of u^T u
    p: np.ndarray  # n_p x n (v_d per sample)
    q_minus: np.ndarray | None
    dq_minus: np.ndarray | None
    effort: float
    failure: str  # "" if the impact was reached


def run_step(ode: StepODE, command: StepCommand, epsilon: float, q: np.ndarray, dq: np.ndarray, *,
              method: str, rtol: float, atol: float, max_step_time: float,
              record_dt: float | None, record: bool = True) -> StepRun:
    """Integrate one step from (q, dq) until the guard (8), a contact violation or ``max_step_time``."""
    ode.set_command(command, epsilon)
    nq, nx = ode.layout.nq, ode.layout.nx
    y0 = np.concatenate([q, dq, [0.0]])
    t_eval = np.arange(0.0, max_step_time, record_dt) if record and record_dt is not None else None
    check_contact = math.isfinite(ode.contact_limit)
    events = ode.events if check_contact else ode.events[:1]

    def stopped(failure: str, s: np.ndarray, Y: np.ndarray) -> StepRun:
        return StepRun(s=s, Y=Y, p=sample_params(ode, command, s), q_minus=None, dq_minus=None,
                       effort=float(Y[nx, -1]), failure=failure)

    try:
        if check_contact and (c0 := ode.contact_violation(0.0, y0)) < 0.0:
            return stopped(f"contact constraints violated at the start of the step (worst margin "
                           f"{c0 - ode.contact_limit:.4g} N)", np.zeros(1), y0[:, None])
        sol = solve_ivp(ode.rhs, (0.0, max_step_time), y0, method=method, rtol=rtol, atol=atol,
                        events=events, t_eval=t_eval)
    except _NonFinite as exc:
        s_ok, y_ok = ode.last_finite if ode.last_finite is not None else (0.0, y0)
        return stopped(str(exc), np.array([s_ok]), y_ok[:, None])
    s, Y = sol.t, sol.y
    if sol.status == -1:
        return stopped(f"integration failed: {sol.message}", s, Y)
    if sol.status == 0:
        return stopped(f"no impact within max_step_time = {max_step_time:g} s", s, Y)
    hit = 0 if len(sol.t_events[0]) else 1
    s_e, y_e = float(sol.t_events[hit][0]), sol.y_events[hit][0]
    if t_eval is not None:  # t_eval holds the samples up to the event, not the event itself
        s, Y = np.append(s, s_e), np.column_stack([Y, y_e])
    if hit == 1:
        return stopped(f"contact constraints violated by more than {ode.contact_limit:.4g} N at "
                       f"t = {s_e:.6g} s into the step", s, Y)
    ode.evaluate(s_e, y_e)
    if abs(ode.aux[0]) > GUARD_HEIGHT_TOL:  # the 'crossing' is the guard being armed with the sole below
        return stopped(f"swing sole under the ground ({ode.aux[0]:.4g} m) when the guard was armed at "
                       f"tau = {GUARD_PHASE}: early touch-down", s, Y)
    return StepRun(s=s, Y=Y, p=sample_params(ode, command, s), q_minus=y_e[:nq].copy(),
                  dq_minus=y_e[nq:nx].copy(), effort=float(y_e[nx]), failure="")


def sample_params(ode: StepODE, command: StepCommand, s: np.ndarray) -> np.ndarray:
    P = np.repeat(ode.p[:, None], len(s), axis=1)
    if callable(command.v_d):
        P[ode.layout.v_d_index] = [command.speed(float(si)) for si in s]
    return P


def evaluate_samples(model: SymbolicModel, X: np.ndarray, P: np.ndarray) -> list[np.ndarray]:
    """The mapped :func:`sample_function` over all samples, in chunks; rows are samples."""
    fn = sample_function(model)
    n = X.shape[1]
    outs: list[list[np.ndarray]] = [[] for _ in range(fn.n_out())]
    for i in range(0, n, CHUNK):
        x, p = X[:, i:i + CHUNK], P[:, i:i + CHUNK]
        m = x.shape[1]
        if m < CHUNK:
            x = np.pad(x, ((0, 0), (0, CHUNK - m)), mode="edge")
            p = np.pad(p, ((0, 0), (0, CHUNK - m)), mode="edge")
        for k, r in enumerate(fn(x, p)):
            outs[k].append(np.array(r)[:, :m])
    return [np.concatenate(o, axis=1).T for o in outs]

