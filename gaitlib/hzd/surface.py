"""Partial hybrid zero dynamics surfaces PZ_alpha (20), the reconstruction (23) and the reset on PZ (24).

On PZ_alpha the outputs y2 = ya(q) - yd(tau(q)) and their derivatives vanish, so the state is a function
of (z1, z2): the configuration q = phi(z1) solves ya(q) = yd(tau(z1)) and z1(q) = z1, which for this
robot has a closed form (the stance ankle angle q1 from the hip position, eq. (10)); velocities are
dq = psi(z1) z2 with psi = d phi / d z1, and accelerations ddq = psi' z2^2 + psi dz2. Torques follow from
the inverse dynamics of the pinned model, which on PZ equals the controller (17). The motion along the
surface, (22)/(T1), is in :mod:`gaitlib.hzd.reduced`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .._casadi import sx_function
from ..dynamics.impact import impact_function
from ..dynamics.model import SymbolicModel
from ..errors import InvalidInputError, check_array
from .bezier import BEZIER_DEGREE, bezier, bezier_derivative
from .outputs import N_OUTPUTS, actual_outputs, phase

__all__ = ["Surface", "PZFunctions", "pz_functions", "ResetMap", "reset_map", "alpha_shape"]
#: alpha's shape for the default (torso-free) robot; :func:`alpha_shape` gives any robot's
ALPHA_SHAPE = (N_OUTPUTS, BEZIER_DEGREE + 1)


def alpha_shape(nq: int) -> tuple[int, int]:
    """Shape of alpha (15) for a robot with nq pinned coordinates: one Bezier row per output (nq - 1)."""
    return (nq - 1, BEZIER_DEGREE + 1)


@dataclass(frozen=True, eq=False)
class Surface:
    """A partial zero dynamics surface PZ_alpha of (20): Bezier coefficients and the phase's ends (16).

    Attributes:
        alpha: (nq - 1) x 7 Bezier coefficients of (15), rows :func:`~gaitlib.hzd.outputs.output_names`
            (th5, q2, q3, q4 for the default robot) [rad].
        z1_plus: hip position at the start of the step (tau = 0) [m].
        z1_minus: hip position at the end of the step (tau = 1) [m].
    """

    alpha: np.ndarray
    z1_plus: float
    z1_minus: float

    def __post_init__(self) -> None:
        rows = np.shape(self.alpha)[0] if np.ndim(self.alpha) == 2 else 0
        if rows not in (4, 5):
            raise InvalidInputError(f"alpha must have shape (4, {BEZIER_DEGREE + 1}) (a robot without a torso) or "
                                    f"(5, {BEZIER_DEGREE + 1}) (with a torso), got {np.shape(self.alpha)}")
        a = check_array("alpha", self.alpha, (rows, BEZIER_DEGREE + 1)).copy()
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
    alpha = ca.SX.sym("alpha", *alpha_shape(p.nq))
    z1p = ca.SX.sym("z1_plus")
    z1m = ca.SX.sym("z1_minus")
    tau = phase(z1, z1p, z1m)
    yd = bezier(alpha, tau)  # ya of (14) on PZ: (th5, q2, q3, q4), or (th6, q2, th_torso, q4, q5)
    q2 = yd[1]
    # z1 = x_ankle - ls sin q1 - lt sin(q1 + q2) = x_ankle - r sin(q1 + gamma), eq. (10) with th0 = 0
    a = p.shin_length + p.thigh_length * ca.cos(q2)
    b = p.thigh_length * ca.sin(q2)
    r = ca.sqrt(a**2 + b**2)
    q1 = ca.asin(-(z1 - p.ankle_x if p.ankle_x else z1) / r) - ca.atan2(b, a)
    if p.has_torso:
        q3 = yd[2] - (q1 + q2)  # the torso's pitch is an output
        q4, q5 = yd[3], yd[4]
        q6 = yd[0] - (q1 + q2 + q3 + q4 + q5)
        q = ca.vertcat(q1, q2, q3, q4, q5, q6)
    else:
        q3, q4 = yd[2], yd[3]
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


