"""A gait as the library stores it (:class:`StoredGait`): what the transition solvers and the planner read of it."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..hzd.orbits import Orbit, evaluate_orbit
from ..hzd.surface import Surface
from ..parameters import BipedParams
from ..settings import GaitSettings
from ..transitions.tables import SurfaceTable

__all__ = ["StoredGait"]


@dataclass(frozen=True)
class StoredGait:
    """An optimal surface as stored: a :class:`~gaitlib.gait.Gait`, as is the solver's GaitSolution, so it
    serves wherever a gait is read (surface, speed, params, settings, epsilon, found, status, orbit)."""

    speed: float
    found: bool
    status: str
    reason: str
    surface: Surface
    J1: float
    period: float
    z2_plus: float
    multiplier: float
    iterations: int
    solve_time: float
    margins: dict[str, float]
    params: BipedParams
    settings: GaitSettings
    table: SurfaceTable | None = None  # the surface's stored table (None: plans on it run on the exact model)

    @property
    def epsilon(self) -> float:
        return self.settings.epsilon

    @property
    def alpha(self) -> np.ndarray:
        return self.surface.alpha

    @property
    def z1_plus(self) -> float:
        return self.surface.z1_plus

    @property
    def z1_minus(self) -> float:
        return self.surface.z1_minus

    @property
    def step_length(self) -> float:
        return self.surface.step_length

    @functools.cached_property
    def orbit(self) -> Orbit:
        return evaluate_orbit(self.surface, self.speed, params=self.params, settings=self.settings)
