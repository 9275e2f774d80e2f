"""Virtual constraints: actual outputs (14) and the phase (16); the desired outputs (15) are the Bezier
polynomials of :mod:`gaitlib.hzd.bezier`.

Actual outputs follow docs/design.md section 2: ya(q) = (th5, q2, q3, q4), the absolute swing-foot angle,
the stance knee, the hip and the swing knee.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

__all__ = ["N_OUTPUTS", "phase", "actual_outputs", "actual_outputs_matrix"]
N_OUTPUTS = 4  # relative-degree-two outputs y2


def phase(z1: Any, z1_plus: Any, z1_minus: Any) -> Any:
    """Phase variable tau of (16): 0 at the start of the step, 1 at its end."""
    return (z1 - z1_plus) / (z1_minus - z1_plus)


def actual_outputs_matrix() -> np.ndarray:
    """The constant 4 x 5 matrix H0 with ya(q) = H0 q, eq. (14) in the coordinates of docs/design.md."""
    H0 = np.zeros((N_OUTPUTS, 5))
    H0[0, :] = 1.0  # th5 = q1 + ... + q5 (stance foot flat, th0 = 0)
    H0[1, 1] = 1.0  # stance knee q2
    H0[2, 2] = 1.0  # hip q3
    H0[3, 3] = 1.0  # swing knee q4
    return H0


def actual_outputs(q: Any) -> Any:
    """Actual outputs ya(q) of (14): (th5, q2, q3, q4)."""
    if isinstance(q, (ca.SX, ca.MX, ca.DM)):
        return ca.DM(actual_outputs_matrix()) @ q
    return actual_outputs_matrix() @ np.asarray(q, dtype=float)
