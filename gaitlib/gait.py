"""One notion of a gait: an optimal surface alpha(speed) of (26) as the transition solvers read it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from .hzd.orbits import Orbit
    from .hzd.surface import Surface
    from .parameters import BipedParams
    from .settings import GaitSettings
    from .transitions.tables import SurfaceTable

__all__ = ["Gait"]


class Gait(Protocol):
    """What the transition solvers read of a gait: the solver's result
    (:class:`~gaitlib.optimization.gait.GaitSolution`) and the library's stored record
    (:class:`~gaitlib.library.StoredGait`) both satisfy it structurally.

    Attributes:
        surface: the surface PZ_alpha(speed).
        speed: the speed it was optimised for [m/s].
        params, settings: the robot and the problem settings it was solved for.
        epsilon: gain of (17), (22) [1/s] (the settings').
        found: converged and passed the fine-grid re-check.
        status: the solver's status.
        orbit: the periodic orbit O(speed, alpha), None if its evaluation failed.
        table: the surface tabulated for composing plans (:mod:`gaitlib.transitions.tables`): a library's
            stored gait carries one, a solver's result None (plans on it are run on the exact model).
    """

    @property
    def surface(self) -> Surface: ...

    @property
    def speed(self) -> float: ...

    @property
    def params(self) -> BipedParams: ...

    @property
    def settings(self) -> GaitSettings: ...

    @property
    def epsilon(self) -> float: ...

    @property
    def found(self) -> bool: ...

    @property
    def status(self) -> str: ...

    @property
    def orbit(self) -> Orbit | None: ...

    @property
    def table(self) -> SurfaceTable | None: ...
