"""Constraints of the default problem (docs/design.md section 4) as margins that are >= 0 when satisfied.

One definition serves the optimiser (called on CasADi symbols at its nodes) and the checker (called on
numbers on a fine grid): the served gait is judged by the same formulas that shaped it.

Path margins along a step, in order (:data:`PATH_MARGIN_NAMES`):
(D4) normal force, (D3) friction cone both sides, (D5) ZMP both sides, swing toe and heel clearance
above h(tau) = h_max sin(pi tau), and the knees (stance q2 >= 0, swing knee <= 0). A robot with torque limits
or joint ranges (:attr:`BipedParams.has_limits`) has more rows after these (:func:`limit_margin_names`):
|u_i| <= limit and each joint inside its range; :attr:`ConstraintFunctions.path_names` lists a robot's rows.

Impact margins (:data:`IMPACT_MARGIN_NAMES`): normal impulse, impulse friction cone and centre of
pressure, trailing toe and heel lifting off (and landing toe and heel descending), and the landing sole's
horizontal speed bound. With ``slope_weight = 1`` lift-off and touch-down must also be at least as fast
as the clearance profile h(tau) rises and falls at the ends of the step (the optimisers use this, so that
the foot clears h near tau = 0 and 1 where no node can see it); with ``slope_weight = 0`` they are the
plain physical conditions (vy > 0 after lift-off, vy < 0 at touch-down), which the fine-grid re-check uses
together with the clearance on the fine grid itself.

The fine-grid judge (:func:`path_margins`, :func:`impact_margins`, :func:`violated`) evaluates these same
Functions on numbers: the orbits, the plans and the library's gaits are all judged by it, on
``settings.tolerances.fine_grid`` points per step, with the tolerances of :class:`~gaitlib.settings.Tolerances`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ._casadi import sx_function
from .dynamics.impact import impact_function
from .dynamics.model import POINT_NAMES, SymbolicModel, contact_margins
from .hzd.surface import ResetMap, Surface, alpha_shape, pz_functions
from .parameters import BipedParams
from .settings import GaitSettings, Tolerances

__all__ = ["contact_margins", "PATH_MARGIN_NAMES", "IMPACT_MARGIN_NAMES", "ConstraintFunctions", "constraint_functions",
           "path_margins", "path_margin_rows", "impact_margins", "violated", "MARGIN_KIND", "limit_margin_names",
           "margin_kind"]

PATH_MARGIN_NAMES = (
    "normal_force",  # (D4) [N]
    "friction_pos",  # (D3) mu Fy - Fx [N]
    "friction_neg",  # (D3) mu Fy + Fx [N]
    "zmp_front",  # (D5) L/2 Fy - Mz [N m]
    "zmp_back",  # (D5) L/2 Fy + Mz [N m]
    "toe_clearance",  # swing toe height - h(tau) [m]
    "heel_clearance",  # swing heel height - h(tau) [m]
    "stance_knee",  # q2 >= 0 [rad]
    "swing_knee",  # -(swing knee) >= 0 [rad]: -q4, or -q5 with a torso
)
PATH_KIND = ("force",) * 3 + ("moment",) * 2 + ("height",) * 2 + ("angle",) * 2

IMPACT_MARGIN_NAMES = (
    "impulse_normal",  # Py >= 0 [N s]
    "impulse_friction_pos",  # mu Py - Px [N s]
    "impulse_friction_neg",  # mu Py + Px [N s]
    "impulse_cop_front",  # L/2 Py - Pm [N m s]
    "impulse_cop_back",  # L/2 Py + Pm [N m s]
    "liftoff_toe",  # trailing toe vy - h'(0) dtau/dt [m/s]
    "liftoff_heel",  # trailing heel vy - h'(0) dtau/dt [m/s]
    "touchdown_toe",  # -(landing toe vy) - |h'(1)| dtau/dt [m/s]
    "touchdown_heel",  # -(landing heel vy) - |h'(1)| dtau/dt [m/s]
    "landing_speed_pos",  # v_max - vx [m/s]
    "landing_speed_neg",  # v_max + vx [m/s]
)
IMPACT_KIND = ("impulse",) * 3 + ("angular_impulse",) * 2 + ("speed",) * 6
#: The kind of every margin (its tolerance is ``Tolerances.for_kind(kind)``); "invariance" is (N1)/(TR1).
MARGIN_KIND = dict(zip(PATH_MARGIN_NAMES, PATH_KIND, strict=True)) | dict(
    zip(IMPACT_MARGIN_NAMES, IMPACT_KIND, strict=True))


def limit_margin_names(params: BipedParams) -> tuple[tuple[str, str], ...]:
    """(name, kind) of a robot's limit rows, after the path margins: ``torque_<joint>_upper`` = limit - u_i and
    ``torque_<joint>_lower`` = limit + u_i [N m] for each joint with a torque limit, then
    ``range_<joint>_upper`` / ``_lower`` [rad] for each joint with a range (joints of
    :attr:`BipedParams.joint_names`). Empty for a robot without limits (the default)."""
    rows: list[tuple[str, str]] = []
    for joint, limit in zip(params.joint_names, params.joint_values("torque_limit"), strict=True):
        if limit is not None:
            rows += [(f"torque_{joint}_upper", "torque"), (f"torque_{joint}_lower", "torque")]
    for joint, rng in zip(params.joint_names, params.joint_values("range"), strict=True):
        if rng is not None:
            rows += [(f"range_{joint}_upper", "angle"), (f"range_{joint}_lower", "angle")]
    return tuple(rows)


def margin_kind(name: str) -> str:
    """The kind of any margin, a robot's limit rows included (``step1.`` prefixes and the like stripped)."""
    base = name.rsplit(".", 1)[-1]
    if base in MARGIN_KIND:
        return MARGIN_KIND[base]
    if base.startswith("torque_"):
        return "torque"
    if base.startswith("range_"):
        return "angle"
    raise KeyError(name)


def chain_range(params: BipedParams, i: int) -> tuple[float, float] | None:
    """The range of pinned coordinate q_i (its joint's range, flipped on the stance leg: there q_i is minus the
    joint's angle, :attr:`BipedParams.joint_signs`), None if unlimited."""
    rng = params.joint_values("range")[i]
    if rng is None:
        return None
    return (rng[0], rng[1]) if params.joint_signs[i] > 0 else (-rng[1], -rng[0])


def output_combinations(nq: int) -> dict[int, np.ndarray]:
    """The pinned coordinates that are linear combinations of the outputs (14) alone, q_i = c_i . ya: on PZ they are
    Bezier polynomials in tau (15), so their ranges can be bounded for every tau like the knees. The others depend
    on the stance ankle q1, which z1 (10) sets (q1 itself, and the hip or stance hip)."""
    from .hzd.outputs import actual_outputs_matrix

    H = np.vstack([np.eye(nq)[0], actual_outputs_matrix(nq)])  # (q1, ya) = H q
    Hinv = np.linalg.inv(H)
    return {i: Hinv[i, 1:] for i in range(nq) if abs(Hinv[i, 0]) < 1e-12}


def _limit_rows(params: BipedParams, q: ca.SX, u: ca.SX, *, skip_bezier: bool = False) -> list[ca.SX]:
    """The rows of :func:`limit_margin_names`, in its order; with ``skip_bezier`` the ranges of the coordinates
    that :func:`output_combinations` bounds for every tau are left out (the optimisers' dense rows)."""
    rows: list[ca.SX] = []
    for i, limit in enumerate(params.joint_values("torque_limit")):
        if limit is not None:
            rows += [limit - u[i], limit + u[i]]
    linear = output_combinations(params.nq) if skip_bezier else {}
    for i in range(params.nq):
        rng = chain_range(params, i)
        if rng is not None and i not in linear:
            rows += [rng[1] - q[i], q[i] - rng[0]]
    return rows


@dataclass(frozen=True)
class ConstraintFunctions:
    """``path(z1, z2, dz2, alpha, z1p, z1m, h_max) -> margins`` (rows ``path_names``: the 9 of
    :data:`PATH_MARGIN_NAMES`, then the robot's limit rows),
    ``impact(q-, dq-, d_before, d_after, h_max, v_max, slope_weight) -> margins (11)`` and
    ``clearance(tau, alpha, z1p, z1m, h_max) -> (toe, heel, joint ranges...) margins``: the two clearance rows
    of ``path`` alone and the robot's joint-range rows, which depend on the configuration only (no dynamics), so
    that the optimisers can impose them on a dense grid of phases at little cost."""

    path: ca.Function
    impact: ca.Function
    clearance: ca.Function
    path_names: tuple[str, ...] = PATH_MARGIN_NAMES
    path_kinds: tuple[str, ...] = PATH_KIND


@functools.lru_cache(maxsize=16)
def constraint_functions(model: SymbolicModel) -> ConstraintFunctions:
    """Build the margin Functions of one robot."""
    p = model.params
    fns = pz_functions(model)
    z1, z2, dz2 = ca.SX.sym("z1"), ca.SX.sym("z2"), ca.SX.sym("dz2")
    alpha = ca.SX.sym("alpha", *alpha_shape(p.nq))
    z1p, z1m, h_max = ca.SX.sym("z1_plus"), ca.SX.sym("z1_minus"), ca.SX.sym("h_max")
    u, lam, q, dq, ddq, tau = fns.torque(z1, z2, dz2, alpha, z1p, z1m)
    P = model.points(q)
    idx = {n: i for i, n in enumerate(POINT_NAMES)}
    h = h_max * ca.sin(ca.pi * tau)
    limits = limit_margin_names(p)
    path = ca.vertcat(
        contact_margins(p, lam),
        P[1, idx["swing_toe"]] - h,
        P[1, idx["swing_heel"]] - h,
        q[1],
        -q[p.nq - 2],
        *_limit_rows(p, q, u),
    )
    path_fn = sx_function(
        "path_margins",
        [z1, z2, dz2, alpha, z1p, z1m, h_max],
        [path],
        ["z1", "z2", "dz2", "alpha", "z1_plus", "z1_minus", "h_max"],
        ["margins"],
    )

    tau_c = ca.SX.sym("tau")
    q_c = fns.reconstruct(z1p + tau_c * (z1m - z1p), alpha, z1p, z1m)[0]
    P_c = model.points(q_c)
    h_c = h_max * ca.sin(ca.pi * tau_c)
    # the joint ranges depend on the configuration alone too: the optimisers impose them on the dense phases
    ranges = [row for row in _limit_rows(p, q_c, ca.SX.zeros(p.nq), skip_bezier=True) if not row.is_constant()]
    clearance_fn = sx_function(
        "clearance_margins",
        [tau_c, alpha, z1p, z1m, h_max],
        [ca.vertcat(P_c[1, idx["swing_toe"]] - h_c, P_c[1, idx["swing_heel"]] - h_c, *ranges)],
        ["tau", "alpha", "z1_plus", "z1_minus", "h_max"],
        ["margins"],
    )

    qm, dqm = ca.SX.sym("q_minus", p.nq), ca.SX.sym("dq_minus", p.nq)
    d_before, d_after, v_max = ca.SX.sym("d_before"), ca.SX.sym("d_after"), ca.SX.sym("v_max")
    slope = ca.SX.sym("slope_weight")
    q_plus, dq_plus, v_plus, imp, trailing = impact_function(model)(qm, dqm)
    z2_minus = model.Jz1(qm) @ dqm
    z2_plus = model.Jz1(q_plus) @ dq_plus
    V = model.point_velocities(qm, dqm)
    vy_toe, vy_heel = V[1, idx["swing_toe"]], V[1, idx["swing_heel"]]
    vx_land = V[0, idx["swing_sole"]]
    # |h'(tau)| = pi h_max at both ends; dtau/dt = z2 / d
    rise = slope * ca.pi * h_max * z2_plus / d_after
    fall = slope * ca.pi * h_max * z2_minus / d_before
    Px, Py, Pm = imp[0], imp[1], imp[2]
    half = 0.5 * p.foot_length
    impact = ca.vertcat(
        Py,
        p.mu * Py - Px,
        p.mu * Py + Px,
        half * Py - Pm,
        half * Py + Pm,
        trailing[0] - rise,
        trailing[1] - rise,
        -vy_toe - fall,
        -vy_heel - fall,
        v_max - vx_land,
        v_max + vx_land,
    )
    impact_fn = sx_function(
        "impact_margins",
        [qm, dqm, d_before, d_after, h_max, v_max, slope],
        [impact],
        ["q_minus", "dq_minus", "d_before", "d_after", "h_max", "v_max", "slope_weight"],
        ["margins"],
    )
    return ConstraintFunctions(path=path_fn, impact=impact_fn, clearance=clearance_fn,
                               path_names=PATH_MARGIN_NAMES + tuple(n for n, _ in limits),
                               path_kinds=PATH_KIND + tuple(k for _, k in limits))


# ------------------------------------------------------------------------------------- the fine-grid judge
def path_margins(model: SymbolicModel, surface: Surface, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray,
                 h_max: float) -> dict[str, float]:
    """Smallest value of every path margin over the samples (z1, z2, dz2) of one step on ``surface``."""
    return {name: float(row.min()) for name, row in path_margin_rows(model, surface, z1, z2, dz2, h_max).items()}


def path_margin_rows(model: SymbolicModel, surface: Surface, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray,
                     h_max: float) -> dict[str, np.ndarray]:
    """Every path margin at every sample (z1, z2, dz2) of one step on ``surface``: where the judge finds a
    violation (:func:`gaitlib.optimization.certify.violation_phases`)."""
    cons = constraint_functions(model)
    m = np.array(cons.path.map(len(z1))(z1, z2, dz2, surface.alpha, surface.z1_plus, surface.z1_minus, h_max))
    return {name: m[i] for i, name in enumerate(cons.path_names)}


def impact_margins(model: SymbolicModel, reset: ResetMap, z2_minus: float, d_before: float, d_after: float,
                   settings: GaitSettings) -> dict[str, float]:
    """Every impact margin of the step that ends in ``reset`` with hip velocity ``z2_minus``: the plain
    physical conditions (``slope_weight = 0``), the clearance being judged on the fine grid itself."""
    m = np.array(constraint_functions(model).impact(
        reset.q_minus, reset.psi_minus * z2_minus, d_before, d_after, settings.clearance,
        settings.max_landing_speed, 0.0)).ravel()
    return {name: float(m[i]) for i, name in enumerate(IMPACT_MARGIN_NAMES)}


def violated(margins: dict[str, float], tol: Tolerances) -> dict[str, float]:
    """The margins violated beyond their tolerance (in the order given); "invariance" is judged by
    ``tol.invariance``, every other margin by the tolerance of its kind (:data:`MARGIN_KIND`)."""
    out = {}
    for name, value in margins.items():
        limit = tol.invariance if name == "invariance" else tol.for_kind(margin_kind(name))
        if value < -limit:
            out[name] = value
    return out
