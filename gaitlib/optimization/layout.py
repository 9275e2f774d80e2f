"""The decision vector of the gait NLP (26): where each quantity sits (:class:`GaitLayout`), and a cold start
(:func:`initial_guess`: a symmetric double-support posture at impact with straight-line outputs)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dynamics.impact import relabel_matrix
from ..errors import InvalidInputError
from ..hzd.bezier import BEZIER_DEGREE
from ..hzd.outputs import actual_outputs
from ..parameters import BipedParams

__all__ = ["GaitLayout", "initial_guess"]


@dataclass(frozen=True)
class GaitLayout:
    """Where each quantity sits in the decision vector of a robot with ``nq`` pinned coordinates."""

    nq: int

    @property
    def n_outputs(self) -> int:
        return self.nq - 1

    @property
    def q_minus(self) -> slice:
        return slice(0, self.nq)

    @property
    def alpha_mid(self) -> slice:
        """alpha[:, 2:6], column-major."""
        return slice(self.nq, self.nq + 4 * self.n_outputs)

    @property
    def T(self) -> int:
        return self.nq + 4 * self.n_outputs

    @property
    def z2_plus(self) -> int:
        return self.T + 1

    @property
    def size(self) -> int:
        return self.T + 2

    @classmethod
    def of(cls, x: np.ndarray) -> GaitLayout:
        """The layout of a decision vector, from its length (5 nq - 2)."""
        nq, rest = divmod(np.size(x) + 2, 5)
        if rest or nq not in (5, 6):
            raise InvalidInputError(f"a decision vector of (26) has 23 (no torso) or 28 (torso) entries, "
                                    f"got {np.size(x)}")
        return cls(nq)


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
    L = GaitLayout(p.nq)
    d = step_length
    ha = p.ankle_height
    hip = np.array([0.5 * d + p.ankle_x, p.leg_length - 0.04])
    ankle_st, ankle_sw = np.array([p.ankle_x, ha]), np.array([d + p.ankle_x, ha])
    knee_st = _two_link_ik(ankle_st, hip, p.shin_length, p.thigh_length)
    knee_sw = _two_link_ik(ankle_sw, hip, p.shin_length, p.thigh_length)
    up = lambda a, b: math.atan2(-(b[0] - a[0]), b[1] - a[1])  # noqa: E731
    down = lambda a, b: math.atan2(b[0] - a[0], -(b[1] - a[1]))  # noqa: E731
    torso = [0.0] if p.has_torso else []  # upright
    th = [0.0, up(ankle_st, knee_st), up(knee_st, hip), *torso, down(hip, knee_sw), down(knee_sw, ankle_sw), 0.0]
    q_minus = np.diff(th)
    a6 = actual_outputs(q_minus)
    a0 = actual_outputs(relabel_matrix(p.nq) @ q_minus)
    mid = np.stack([a0 + (k / BEZIER_DEGREE) * (a6 - a0) for k in range(2, 6)], axis=1)
    mid[-1, :] -= np.array([0.3, 0.45, 0.45, 0.3])  # bend the swing knee to clear the ground
    x = np.zeros(L.size)
    x[L.q_minus] = q_minus
    x[L.alpha_mid] = mid.ravel(order="F")
    x[L.T] = d / speed
    x[L.z2_plus] = speed
    return x
