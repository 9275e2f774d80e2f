"""Partial hybrid zero dynamics: surfaces, reconstruction (23), reduced dynamics (22)/(T1), reset (24).

On PZ_alpha the outputs y2 = ya(q) - yd(tau(q)) and their derivatives vanish, so the state is a function
of (z1, z2): the configuration q = phi(z1) solves ya(q) = yd(tau(z1)) and z1(q) = z1, which for this
robot has a closed form (the stance ankle angle q1 from the hip position, eq. (10)); velocities are
dq = psi(z1) z2 with psi = d phi / d z1, and accelerations ddq = psi' z2^2 + psi dz2. Torques follow from
the inverse dynamics of the pinned model, which on PZ equals the controller (17).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from ._casadi import sx_function
from .errors import InvalidInputError, check_array, check_finite_positive
from .impact import impact_function
from .model import SymbolicModel
from .outputs import (
    BEZIER_DEGREE,
    N_OUTPUTS,
    actual_outputs,
    bezier,
    bezier_derivative,
    phase,
)

__all__ = [
    "Surface",
    "PZFunctions",
    "pz_functions",
    "reduced_state",
    "step_time",
    "ResetMap",
    "reset_map",
    "ReducedStep",
    "reduced_step",
]

ALPHA_SHAPE = (N_OUTPUTS, BEZIER_DEGREE + 1)


@dataclass(frozen=True, eq=False)
class Surface:
    """A partial zero dynamics surface PZ_alpha of (20): Bezier coefficients and the phase's ends (16).

    Attributes:
        alpha: 4 x 7 Bezier coefficients of (15), rows (th5, q2, q3, q4) [rad].
        z1_plus: hip position at the start of the step (tau = 0) [m].
        z1_minus: hip position at the end of the step (tau = 1) [m].
    """

    alpha: np.ndarray
    z1_plus: float
    z1_minus: float

    def __post_init__(self) -> None:
        a = check_array("alpha", self.alpha, ALPHA_SHAPE).copy()
        a.setflags(write=False)
        object.__setattr__(self, "alpha", a)
        zp = float(self.z1_plus)
        zm = float(self.z1_minus)
        if not (np.isfinite(zp) and np.isfinite(zm)) or not zm > zp:
            raise InvalidInputError(
                f"a surface needs finite z1_plus < z1_minus, got z1_plus={self.z1_plus!r}, "
                f"z1_minus={self.z1_minus!r}"
            )
        object.__setattr__(self, "z1_plus", zp)
        object.__setattr__(self, "z1_minus", zm)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Surface):
            return NotImplemented
        return (bool(np.array_equal(self.alpha, other.alpha)) and self.z1_plus == other.z1_plus
                and self.z1_minus == other.z1_minus)

    def __hash__(self) -> int:
        return hash((self.alpha.tobytes(), self.z1_plus, self.z1_minus))

    @property
    def step_length(self) -> float:
        """The hip's travel over the step, z1- - z1+ [m] (the phase rate is z2 / this). On a periodic orbit it
        is the step length d of (25); on a connecting surface the foot lands at
        :attr:`ResetMap.step_length` instead."""
        return self.z1_minus - self.z1_plus

    def to_dict(self) -> dict[str, Any]:
        return {"alpha": self.alpha.tolist(), "z1_plus": self.z1_plus, "z1_minus": self.z1_minus}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Surface:
        return cls(alpha=np.asarray(data["alpha"], dtype=float), z1_plus=data["z1_plus"], z1_minus=data["z1_minus"])


@dataclass(frozen=True)
class PZFunctions:
    """CasADi Functions on PZ_alpha for one robot (built once per model by :func:`pz_functions`)."""

    model: SymbolicModel
    reconstruct: ca.Function  # (z1, alpha, z1p, z1m) -> (q, psi, dpsi), eq. (23)
    state: ca.Function  # (z1, z2, dz2, alpha, z1p, z1m) -> (q, dq, ddq, tau)
    torque: ca.Function  # (z1, z2, dz2, alpha, z1p, z1m) -> (u, lam, q, dq, ddq, tau)
    _maps: dict[tuple[str, int], ca.Function] = field(default_factory=dict, compare=False, repr=False)

    def mapped(self, name: str, n: int) -> ca.Function:
        """``getattr(self, name).map(n)``, built once per (name, n)."""
        key = (name, n)
        if key not in self._maps:
            self._maps[key] = getattr(self, name).map(n)
        return self._maps[key]


@functools.lru_cache(maxsize=16)
def pz_functions(model: SymbolicModel) -> PZFunctions:
    """Build the state reconstruction (23) and the torques on PZ (inverse dynamics = controller (17))."""
    p = model.params
    z1 = ca.SX.sym("z1")
    z2 = ca.SX.sym("z2")
    dz2 = ca.SX.sym("dz2")
    alpha = ca.SX.sym("alpha", *ALPHA_SHAPE)
    z1p = ca.SX.sym("z1_plus")
    z1m = ca.SX.sym("z1_minus")
    tau = phase(z1, z1p, z1m)
    yd = bezier(alpha, tau)  # (th5, q2, q3, q4) on PZ
    q2, q3, q4 = yd[1], yd[2], yd[3]
    # z1 = -ls sin q1 - lt sin(q1 + q2) = -r sin(q1 + gamma), eq. (10) with th0 = 0
    a = p.shin_length + p.thigh_length * ca.cos(q2)
    b = p.thigh_length * ca.sin(q2)
    r = ca.sqrt(a**2 + b**2)
    q1 = ca.asin(-z1 / r) - ca.atan2(b, a)
    q5 = yd[0] - (q1 + q2 + q3 + q4)
    q = ca.vertcat(q1, q2, q3, q4, q5)
    psi = ca.jacobian(q, z1)
    dpsi = ca.jacobian(psi, z1)
    reconstruct = sx_function(
        "reconstruct", [z1, alpha, z1p, z1m], [q, psi, dpsi], ["z1", "alpha", "z1_plus", "z1_minus"],
        ["q", "psi", "dpsi"],
    )
    dq = psi * z2
    ddq = dpsi * z2**2 + psi * dz2
    args = [z1, z2, dz2, alpha, z1p, z1m]
    names = ["z1", "z2", "dz2", "alpha", "z1_plus", "z1_minus"]
    state = sx_function("pz_state", args, [q, dq, ddq, tau], names, ["q", "dq", "ddq", "tau"])
    u = model.inverse_dynamics(q, dq, ddq)
    lam = model.contact_wrench(q, dq, ddq)
    torque = sx_function(
        "pz_torque", args, [u, lam, q, dq, ddq, tau], names, ["u", "lam", "q", "dq", "ddq", "tau"]
    )
    return PZFunctions(model=model, reconstruct=reconstruct, state=state, torque=torque)


def _exp(x: Any) -> Any:
    return ca.exp(x) if isinstance(x, (ca.SX, ca.MX)) else np.exp(x)


def reduced_state(t: Any, z1_plus: Any, z2_plus: Any, v: Any, epsilon: Any) -> tuple[Any, Any]:
    """Closed-form solution of (22) with constant v: (z1(t), z2(t)) from (z1+, z2+) at t = 0.

    z2(t) = v + (z2+ - v) e^{-eps t},  z1(t) = z1+ + v t + (z2+ - v)(1 - e^{-eps t}) / eps.
    Works on numpy arrays and CasADi symbols.
    """
    e = _exp(-epsilon * t)
    z2 = v + (z2_plus - v) * e
    z1 = z1_plus + v * t + (z2_plus - v) * (1 - e) / epsilon
    return z1, z2


def step_time(step_length: float, z2_plus: float, v: float, epsilon: float) -> float:
    """Time T at which (22) from z1+ reaches z1- = z1+ + d; z1 is strictly increasing for z2+, v > 0."""

    def gap(T: float) -> float:
        return float(reduced_state(T, 0.0, z2_plus, v, epsilon)[0]) - step_length

    hi = 2.0 * step_length / min(v, z2_plus)
    while gap(hi) < 0.0:
        hi *= 2.0
    return float(brentq(gap, 0.0, hi, xtol=1e-15, rtol=1e-14))


@dataclass(frozen=True)
class ResetMap:
    """The reset on PZ (24) of one surface, linear in z2: z2+ = delta z2-.

    Attributes:
        delta: the ratio z2+ / z2- [-].
        q_minus: pre-impact configuration phi(z1-).
        psi_minus: d q / d z1 at z1- (so dq- = psi_minus z2-).
        q_plus: post-impact relabelled configuration.
        dq_plus_per_z2: post-impact joint velocity per unit z2-.
        z1_plus_after: z1(q+), which must equal ``z1_plus_target``, the next surface's z1+.
        step_length: where the swing sole lands, x in the stance frame [m]: z1- - z1(q+). For a step that
            starts where the previous one ended on the same surface this equals z1- - z1+; on a connecting
            surface the hip's travel z1- - z1+ differs from it.
        position_residual: ya(q+) - yd(0) (N1 at position level) [rad].
        velocity_residual: dy2/dt just after impact per unit z2- (N1 at velocity level) [rad/m].
    """

    delta: float
    q_minus: np.ndarray
    psi_minus: np.ndarray
    q_plus: np.ndarray
    dq_plus_per_z2: np.ndarray
    z1_plus_after: float
    position_residual: np.ndarray
    velocity_residual: np.ndarray
    z1_plus_target: float
    step_length: float

    @property
    def invariance_residual(self) -> float:
        """Largest violation of (N1) and of z1(q+) = z1+ (max norm)."""
        return float(
            max(
                np.max(np.abs(self.position_residual)),
                np.max(np.abs(self.velocity_residual)),
                abs(self.z1_plus_after - self.z1_plus_target),
            )
        )


def reset_map(model: SymbolicModel, surface: Surface, next_surface: Surface | None = None) -> ResetMap:
    """Reset (24) from ``surface`` at z1- into ``next_surface`` (default: the same surface).

    The impact (3)-(6) is applied to the state reconstructed by (23) at tau = 1; the residuals say how
    far the post-impact state is from ``next_surface`` (they vanish when (N1) or (TR1) holds).
    """
    fns = pz_functions(model)
    nxt = next_surface or surface
    q_m, psi_m, _ = fns.reconstruct(surface.z1_minus, surface.alpha, surface.z1_plus, surface.z1_minus)
    q_minus = np.array(q_m).ravel()
    psi_minus = np.array(psi_m).ravel()
    q_plus, dq_plus, *_ = impact_function(model)(q_minus, psi_minus)
    q_plus = np.array(q_plus).ravel()
    dq_plus = np.array(dq_plus).ravel()
    Jz1 = np.array(model.Jz1(q_plus)).ravel()
    delta = float(Jz1 @ dq_plus)
    z1_after = float(model.z1(q_plus))
    pos_res = actual_outputs(q_plus) - nxt.alpha[:, 0]
    # dy2/dt = J_ya dq - yd'(0) z2 / d, per unit z2-; J_ya is the constant output matrix
    d_next = nxt.step_length
    vel_res = actual_outputs(dq_plus) - bezier_derivative(nxt.alpha, 0.0) * delta / d_next
    return ResetMap(
        delta=delta,
        q_minus=q_minus,
        psi_minus=psi_minus,
        q_plus=q_plus,
        dq_plus_per_z2=dq_plus,
        z1_plus_after=z1_after,
        position_residual=pos_res,
        velocity_residual=vel_res,
        z1_plus_target=nxt.z1_plus,
        step_length=surface.z1_minus - z1_after,
    )


@dataclass(frozen=True)
class ReducedStep:
    """One step of (T1) on a surface with a time-varying v_d(t): duration, exit speed and effort."""

    period: float  # [s] time at which z1 reaches z1-
    z2_minus: float  # [m/s] hip velocity just before impact
    effort: float  # integral of u^T u over the step
    t: np.ndarray  # [s] samples of the step
    z1: np.ndarray  # [m]
    z2: np.ndarray  # [m/s]


def reduced_step(
    model: SymbolicModel,
    surface: Surface,
    z2_plus: float,
    v_d: Callable[[float], float] | float,
    epsilon: float,
    *,
    max_time: float = 10.0,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> ReducedStep:
    """Integrate (T1), dz1 = z2, dz2 = -eps (z2 - v_d(t)), from (z1+, z2+) until z1 = z1- (the guard on PZ).

    The integral of u^T u rides along as a third state, u from (23) and inverse dynamics. With a constant
    v_d this reproduces the closed form of :func:`reduced_state`; it exists for profiles v_d(t) of (29)-(30).

    Raises:
        InvalidInputError: z2_plus or epsilon not finite and positive.
        OrbitNotFoundError-like ``InvalidInputError``: z1- not reached within ``max_time``.
    """
    from scipy.integrate import solve_ivp

    z2p = check_finite_positive("z2_plus", z2_plus)
    eps = check_finite_positive("epsilon", epsilon)
    vd = (lambda t, c=float(v_d): c) if not callable(v_d) else v_d
    torque = pz_functions(model).torque
    a, zp, zm = surface.alpha, surface.z1_plus, surface.z1_minus

    def rhs(t: float, x: np.ndarray) -> list[float]:
        dz2 = -eps * (x[1] - vd(t))
        u = np.array(torque(x[0], x[1], dz2, a, zp, zm)[0]).ravel()
        return [x[1], dz2, float(u @ u)]

    def guard(t: float, x: np.ndarray) -> float:
        return x[0] - zm

    guard.terminal = True  # type: ignore[attr-defined]
    guard.direction = 1.0  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (0.0, max_time), [zp, z2p, 0.0], method="DOP853", events=guard, rtol=rtol, atol=atol)
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        raise InvalidInputError(
            f"the step does not reach z1- = {zm:.4g} m within max_time = {max_time} s (z2+ = {z2p}, epsilon = {eps})"
        )
    x_end = sol.y_events[0][0]
    return ReducedStep(period=float(sol.t_events[0][0]), z2_minus=float(x_end[1]), effort=float(x_end[2]),
                       t=sol.t, z1=sol.y[0], z2=sol.y[1])
