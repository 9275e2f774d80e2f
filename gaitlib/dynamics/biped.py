"""Numeric facade of the hybrid model (section II): kinematics, dynamics, contact and the impact
map (6) of one robot as numpy calls on the named CasADi Functions of :mod:`gaitlib.dynamics.model`
and :mod:`gaitlib.dynamics.impact`."""

from __future__ import annotations

import numpy as np

from ..errors import check_array
from ..parameters import BipedParams
from .impact import impact_map
from .model import POINT_NAMES, contact_margins, symbolic_model

__all__ = ["Biped"]



class Biped:
    """Numpy interface to the pinned single-support model of one robot (docs/design.md section 2).

    Args:
        params: robot parameters; ``None`` means the default robot.
    """

    def __init__(self, params: BipedParams | None = None) -> None:
        self.params = params or BipedParams()
        self.model = symbolic_model(self.params)

    @property
    def nq(self) -> int:
        """Pinned coordinates (5, or 6 with a torso)."""
        return self.params.nq

    def _vec(self, name: str, value: object) -> np.ndarray:
        return check_array(name, value, (self.params.nq,))

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) of the pinned model (nq x nq), eq. (D1) restricted to the joints."""
        return np.array(self.model.M(self._vec("q", q)))

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """C(q, dq) dq + G(q) (5)."""
        return np.array(self.model.h(self._vec("q", q), self._vec("dq", dq))).ravel()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) (5)."""
        return np.array(self.model.G(self._vec("q", q))).ravel()

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Joint torques u = M(q) ddq + C(q, dq) dq + G(q) with the stance foot flat (B = I)."""
        args = self._vec("q", q), self._vec("dq", dq), self._vec("ddq", ddq)
        return np.array(self.model.inverse_dynamics(*args)).ravel()

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Joint accelerations ddq = M^-1 (u - C dq - G), the drift and input of (9)."""
        return np.array(self.model.forward_dynamics(self._vec("q", q), self._vec("dq", dq), self._vec("u", u))).ravel()

    def contact_wrench(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Ground wrench lambda = (Fx [N], Fy [N], moment about the sole mid-point [N m]), (D1)-(D2)."""
        args = self._vec("q", q), self._vec("dq", dq), self._vec("ddq", ddq)
        return np.array(self.model.contact_wrench(*args)).ravel()

    def contact_margins(self, lam: np.ndarray) -> dict[str, np.ndarray]:
        """Margins of (D3)-(D5), each >= 0 when satisfied (forces in N, moment in N m): those of
        :func:`~gaitlib.dynamics.model.contact_margins`, the friction cone and the ZMP on their nearer side."""
        lam = np.asarray(lam, dtype=float)
        m = contact_margins(self.params, np.moveaxis(lam, -1, 0))  # lam[..., (Fx, Fy, Mz)]
        return {"normal_force": m[0], "friction": np.minimum(m[1], m[2]), "zmp": np.minimum(m[3], m[4])}

    def points(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Named points (joints, hip, toe and heel of both feet) in the stance-sole frame [m]."""
        P = np.array(self.model.points(self._vec("q", q)))
        return {name: P[:, i] for i, name in enumerate(POINT_NAMES)}

    def point_velocities(self, q: np.ndarray, dq: np.ndarray) -> dict[str, np.ndarray]:
        """Velocities of the named points [m/s]."""
        V = np.array(self.model.point_velocities(self._vec("q", q), self._vec("dq", dq)))
        return {name: V[:, i] for i, name in enumerate(POINT_NAMES)}

    def z1(self, q: np.ndarray) -> float:
        """Hip x relative to the stance sole mid-point, eq. (10) [m]."""
        return float(self.model.z1(self._vec("q", q)))

    def z2(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Hip forward velocity, eq. (12) [m/s]."""
        return float((np.array(self.model.Jz1(self._vec("q", q))) @ self._vec("dq", dq))[0])

    def energy(self, q: np.ndarray, dq: np.ndarray) -> tuple[float, float]:
        """(kinetic, potential) energy of the pinned model [J]."""
        T, V = self.model.energy(self._vec("q", q), self._vec("dq", dq))
        return float(T), float(V)

    def swing_foot_heights(self, q: np.ndarray) -> tuple[float, float]:
        """Heights of the swing toe and heel, the domain functions of (7) [m]."""
        P = self.points(q)
        return float(P["swing_toe"][1]), float(P["swing_heel"][1])

    def in_domain(self, q: np.ndarray) -> bool:
        """(7): both ends of the swing foot at or above the ground."""
        toe, heel = self.swing_foot_heights(q)
        return toe >= 0.0 and heel >= 0.0

    def guard(self, q: np.ndarray, dq: np.ndarray) -> tuple[float, float]:
        """(8): height of the swing sole mid-point and its vertical velocity; impact when (0, < 0)."""
        P = self.points(q)
        V = self.point_velocities(q, dq)
        return float(P["swing_sole"][1]), float(V["swing_sole"][1])

    def impact(self, q_minus: np.ndarray, dq_minus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reset map (6): post-impact, relabelled (q+, dq+) from the pre-impact state, eqs. (3)-(5)."""
        result = impact_map(self.model, self._vec("q_minus", q_minus), self._vec("dq_minus", dq_minus))
        return result.q_plus, result.dq_plus
