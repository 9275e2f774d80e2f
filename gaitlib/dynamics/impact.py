"""Impact map of the plastic, flat-foot touch-down, eqs. (3)-(6).

The swing foot lands flat; the impact is plastic (the landing sole stops: its position and angle are
held by the impulse delta_lambda of (4)); the trailing foot is released. Joint coordinates are then
relabelled by R, eqs. (3) and (5). The floating-base velocity v+ also tells whether the trailing foot
lifts off and the impulse whether the impact is physical (normal impulse >= 0, inside the friction cone,
centre of pressure inside the landing foot).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .._casadi import spd_solve, sx_function
from .model import POINT_NAMES, SymbolicModel

__all__ = ["R", "relabel_matrix", "ImpactResult", "impact_function", "impact_map"]


def relabel_matrix(nq: int) -> np.ndarray:
    """Relabelling matrix of (3) and (5) for nq pinned coordinates: minus the nq x nq anti-diagonal identity,
    R @ R = I (the legs swap; every link keeps its absolute angle, so each relative angle changes sign)."""
    return -np.fliplr(np.eye(nq))


#: The default (torso-free) robot's relabelling matrix, 5 x 5.
R = relabel_matrix(5)


@dataclass(frozen=True)
class ImpactResult:
    """Everything (4)-(6) tells about one impact, in the pre-impact stance frame unless noted."""

    q_plus: np.ndarray  # relabelled post-impact configuration, eq. (3)
    dq_plus: np.ndarray  # relabelled post-impact joint velocity, eq. (5)
    v_plus: np.ndarray  # floating-base post-impact velocity before relabelling (8)
    impulse: np.ndarray  # delta_lambda = (Px [N s], Py [N s], angular impulse about the landing sole mid-point)
    trailing_toe_heel_vy: np.ndarray  # vertical velocity of the old stance toe and heel after impact [m/s]
    landing_velocity: np.ndarray  # pre-impact (vx, vy) of the landing sole mid-point [m/s]


@functools.lru_cache(maxsize=16)
def impact_function(model: SymbolicModel) -> ca.Function:
    """CasADi Function (q-, dq-) -> (q+, dq+, v+, delta_lambda, trailing (vy_toe, vy_heel)) of (3)-(5).

    The stance foot is flat at the origin and at rest before the impact (pinned pre-impact state).
    """
    q = ca.SX.sym("q_minus", model.nq)
    dq = ca.SX.sym("dq_minus", model.nq)
    qf = ca.vertcat(ca.SX.zeros(3), q)
    dqf = ca.vertcat(ca.SX.zeros(3), dq)
    M = model.M_fb(qf)
    J = model.J_swing_foot(qf)
    # (4): [M -J^T; J 0] [v+; delta_lambda] = [M dq-; 0], solved through its Schur complement
    # v+ = dq- + M^-1 J^T delta_lambda, (J M^-1 J^T) delta_lambda = -J dq-. M is SPD, so this is far better
    # conditioned than a symbolic solve of the indefinite (nq + 6)-square system, and Cholesky needs no pivoting.
    MinvJT = spd_solve(M, J.T)
    impulse = spd_solve(J @ MinvJT, -(J @ dqf))
    v_plus = dqf + MinvJT @ impulse
    Rm = ca.DM(relabel_matrix(model.nq))
    q_plus = Rm @ q
    dq_plus = Rm @ v_plus[3:]
    half = 0.5 * model.params.foot_length
    # old stance foot (flat, th0 = 0): vy of the toe/heel = vy_sole +/- (L/2) dth0
    trailing = ca.vertcat(v_plus[1] + half * v_plus[2], v_plus[1] - half * v_plus[2])
    return sx_function(
        "impact",
        [q, dq],
        [q_plus, dq_plus, v_plus, impulse, trailing],
        ["q_minus", "dq_minus"],
        ["q_plus", "dq_plus", "v_plus", "impulse", "trailing_vy"],
    )


def impact_map(model: SymbolicModel, q_minus: np.ndarray, dq_minus: np.ndarray) -> ImpactResult:
    """Apply the reset map Delta of (6) to a pre-impact state (numpy in and out)."""
    q_plus, dq_plus, v_plus, impulse, trailing = impact_function(model)(q_minus, dq_minus)
    vel = np.array(model.point_velocities(q_minus, dq_minus))
    landing = vel[:, POINT_NAMES.index("swing_sole")]
    return ImpactResult(
        q_plus=np.array(q_plus).ravel(),
        dq_plus=np.array(dq_plus).ravel(),
        v_plus=np.array(v_plus).ravel(),
        impulse=np.array(impulse).ravel(),
        trailing_toe_heel_vy=np.array(trailing).ravel(),
        landing_velocity=landing,
    )

