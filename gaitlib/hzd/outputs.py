"""Virtual constraints: actual outputs (14) and the phase (16); the desired outputs (15) are the Bezier
polynomials of :mod:`gaitlib.hzd.bezier`.

Actual outputs follow docs/design.md section 2. Without a torso (nq = 5): ya(q) = (th5, q2, q3, q4), the
absolute swing-foot angle, the stance knee, the hip and the swing knee. With a torso (nq = 6, coordinates
stance ankle, stance knee, stance hip, swing hip, swing knee, swing ankle): ya(q) = (th6, q2, th_torso, q4,
q5), the torso's absolute pitch th_torso = q1 + q2 + q3 one more output. Every joint but the stance ankle is
an output; z1 (10) sets the stance ankle. The number of coordinates tells which robot it is.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..errors import InvalidInputError

__all__ = ["N_OUTPUTS", "phase", "actual_outputs", "actual_outputs_matrix", "output_names", "n_outputs"]
N_OUTPUTS = 4  # relative-degree-two outputs y2 of the default (torso-free) robot; in general nq - 1


def n_outputs(nq: int) -> int:
    """Relative-degree-two outputs of a robot with nq pinned coordinates."""
    return nq - 1


def output_names(nq: int = 5) -> tuple[str, ...]:
    """The rows of ya (14) and of alpha (15) for a robot with nq pinned coordinates."""
    if nq == 5:
        return ("swing_foot", "stance_knee", "hip", "swing_knee")
    if nq == 6:
        return ("swing_foot", "stance_knee", "torso", "swing_hip", "swing_knee")
    raise InvalidInputError(f"a planar biped has 5 (no torso) or 6 (torso) pinned coordinates, got {nq}")


def phase(z1: Any, z1_plus: Any, z1_minus: Any) -> Any:
    """Phase variable tau of (16): 0 at the start of the step, 1 at its end."""
    return (z1 - z1_plus) / (z1_minus - z1_plus)


def actual_outputs_matrix(nq: int = 5) -> np.ndarray:
    """The constant (nq - 1) x nq matrix H0 with ya(q) = H0 q, eq. (14) in the coordinates of docs/design.md."""
    names = output_names(nq)
    H0 = np.zeros((len(names), nq))
    H0[0, :] = 1.0  # swing-foot angle th_nq = q1 + ... + q_nq (stance foot flat, th0 = 0)
    H0[1, 1] = 1.0  # stance knee q2
    if nq == 5:
        H0[2, 2] = 1.0  # hip q3
        H0[3, 3] = 1.0  # swing knee q4
    else:
        H0[2, :3] = 1.0  # torso pitch q1 + q2 + q3
        H0[3, 3] = 1.0  # swing hip q4
        H0[4, 4] = 1.0  # swing knee q5
    return H0


def actual_outputs(q: Any) -> Any:
    """Actual outputs ya(q) of (14) (rows :func:`output_names`)."""
    if isinstance(q, (ca.SX, ca.MX, ca.DM)):
        return ca.DM(actual_outputs_matrix(q.numel())) @ q
    q = np.asarray(q, dtype=float)
    return actual_outputs_matrix(q.shape[0]) @ q
