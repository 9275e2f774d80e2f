"""The family of periodic orbits O(v_d, alpha(v_f)) on one surface, against the optimal O(v_d, alpha(v_d)).

Section IV-A of the seed: a surface PZ_alpha(v_f), optimal by (26) at v_f, carries a periodic orbit for
every v_d (the fixed point of the step-to-step map of (22)/(24) with v_d in place of v_f), but only the one
at v_f is optimal. Section V, Fig. 2: J1 (25) of O(v_d, alpha(v_d)) (blue, each speed on its own optimal
surface) and of O(v_d, alpha(v_f)) (red, every speed on the surface of v_f), v_f = 0.30 m/s.

:func:`~gaitlib.optimization.sweep.solve_sweep` solves (26) along a list of speeds (the blue curve);
:func:`orbit_family` evaluates the red curve; :func:`fig2` does both and returns a :class:`FamilyResult`
that writes the figure, a CSV table and a JSON file.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GaitOptimizationError, InvalidInputError, OrbitNotFoundError
from ..hzd.orbits import Orbit, evaluate_orbit
from ..hzd.surface import Surface
from ..limits import SPEED_MATCH, V_F, check_speeds
from ..optimization.gait import GaitSolution
from ..optimization.sweep import ProgressCallback, solve_sweep
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions

__all__ = ["V_F", "FIG2_SPEEDS", "FamilyRow", "FamilyResult", "orbit_family", "fig2"]

log = logging.getLogger(__name__)

FIG2_SPEEDS = np.round(np.arange(0.15, 0.3001, 0.01), 2)  # [m/s] the seed's Table I range, 16 speeds


def _surface_and_context(surface_solution: Any) -> tuple[Surface, BipedParams | None, GaitSettings | None]:
    if isinstance(surface_solution, GaitSolution):
        if not surface_solution.found:
            raise InvalidInputError(
                f"surface_solution must be a found gait (found=True), got one at {surface_solution.speed} m/s "
                f"with status {surface_solution.status!r}: {surface_solution.reason}"
            )
        return surface_solution.surface, surface_solution.params, surface_solution.settings
    if isinstance(surface_solution, Surface):
        return surface_solution, None, None
    raise InvalidInputError(
        f"surface_solution must be a GaitSolution or a Surface, got {type(surface_solution).__name__}"
    )


def orbit_family(surface_solution: GaitSolution | Surface, speeds: Iterable[float], *,
                 params: BipedParams | None = None, settings: GaitSettings | None = None) -> list[Orbit]:
    """The orbits O(v_d, alpha(v_f)) on one fixed surface, one per speed v_d (section IV-A of the seed).

    Args:
        surface_solution: the surface PZ_alpha(v_f): a found :class:`GaitSolution` (which brings its robot
            and settings) or a :class:`Surface`.
        speeds: the speeds v_d [m/s].
        params, settings: robot and the constraints the orbits are judged by; default the solution's own.

    Raises:
        InvalidInputError: bad speeds, or a solution that was not found.
        OrbitNotFoundError: the surface has no periodic orbit at one of the speeds.
    """
    surface, own_params, own_settings = _surface_and_context(surface_solution)
    p, s = params or own_params, settings or own_settings
    return [evaluate_orbit(surface, float(v), params=p, settings=s) for v in check_speeds("speeds", speeds)]


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _float_or_nan(x: Any) -> float:
    return math.nan if x is None else float(x)


@dataclass(frozen=True)
class FamilyRow:
    """One speed of Fig. 2: the optimal orbit O(v, alpha(v)) and the orbit O(v, alpha(v_f)).

    Attributes:
        speed: v [m/s].
        J1_optimal: J1 (25) of O(v, alpha(v)), each speed on its own optimal surface (blue) [-].
        J1_fixed: J1 of O(v, alpha(v_f)) on the fixed surface (red) [-]; NaN if that orbit does not exist.
        optimal_found: (26) converged at v and its gait passed the fine-grid re-check.
        optimal_status: IPOPT's return status at v.
        fixed_feasible: O(v, alpha(v_f)) satisfies every docs/design.md section 4 constraint on the fine grid.
        fixed_violations: the constraints O(v, alpha(v_f)) violates, with their (negative) margins.
        multiplier_optimal, multiplier_fixed: step-to-step multipliers (|.| < 1: stable).
        period_optimal, period_fixed: step durations T [s].
        step_length_optimal, step_length_fixed: step lengths d [m] (the fixed surface's d for every v).
    """

    speed: float
    J1_optimal: float
    J1_fixed: float
    optimal_found: bool
    optimal_status: str
    fixed_feasible: bool
    fixed_violations: dict[str, float]
    multiplier_optimal: float
    multiplier_fixed: float
    period_optimal: float
    period_fixed: float
    step_length_optimal: float
    step_length_fixed: float

    @property
    def excess(self) -> float:
        """J1_fixed / J1_optimal - 1: what staying on the surface of v_f costs at this speed [-]."""
        return self.J1_fixed / self.J1_optimal - 1.0

    def to_dict(self) -> dict[str, Any]:
        """Plain data; non-finite numbers become None (JSON has no NaN)."""
        d: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            d[f.name] = _finite_or_none(value) if isinstance(value, float) else value
        d["fixed_violations"] = {k: float(val) for k, val in self.fixed_violations.items()}
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FamilyRow:
        kinds = {f.name: f.type for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(kinds))
        if unknown:
            raise InvalidInputError(f"unknown FamilyRow fields {unknown}; allowed: {sorted(kinds)}")
        values: dict[str, Any] = {k: (_float_or_nan(v) if kinds[k] == "float" else v) for k, v in data.items()}
        values["fixed_violations"] = {k: float(v) for k, v in data["fixed_violations"].items()}
        return cls(**values)


CSV_COLUMNS = (
    "speed", "J1_optimal", "J1_fixed", "excess", "optimal_found", "optimal_status", "fixed_feasible",
    "fixed_violations", "multiplier_optimal", "multiplier_fixed", "period_optimal", "period_fixed",
    "step_length_optimal", "step_length_fixed",
)


@dataclass(frozen=True, eq=False)
class FamilyResult:
    """Fig. 2 of the seed as data: one :class:`FamilyRow` per speed, and the fixed surface PZ_alpha(v_f).

    Attributes:
        v_f: the speed whose optimal surface is fixed [m/s].
        surface: PZ_alpha(v_f).
        rows: one row per speed, sorted by speed.
        params, settings: the robot and the problem (26) every row was solved and judged with.
    """

    v_f: float
    surface: Surface
    rows: tuple[FamilyRow, ...]
    params: BipedParams
    settings: GaitSettings

    @classmethod
    def from_solutions(cls, solutions: Sequence[GaitSolution], *, v_f: float = V_F) -> FamilyResult:
        """Compare each solution's orbit with O(v, alpha(v_f)); one of ``solutions`` must be at ``v_f``.

        Raises:
            InvalidInputError: no solution at ``v_f``, or solutions of different robots or settings.
            GaitOptimizationError: the solution at ``v_f`` was not found, so there is no surface to fix.
        """
        sols = sorted(solutions, key=lambda s: s.speed)
        if not sols:
            raise InvalidInputError("solutions must hold at least the solution at v_f, got none")
        at_vf = [s for s in sols if abs(s.speed - v_f) < SPEED_MATCH]
        if not at_vf:
            raise InvalidInputError(
                f"v_f must be one of the solved speeds {[s.speed for s in sols]} m/s, got {v_f!r}"
            )
        ref = at_vf[0]
        if any(s.params != ref.params or s.settings != ref.settings for s in sols):
            raise InvalidInputError("solutions must share one robot (params) and one problem (settings)")
        if not ref.found:
            raise GaitOptimizationError(
                f"no optimal surface at v_f = {v_f} m/s to fix: {ref.reason}", status=ref.status, result=ref
            )
        rows = []
        for sol in sols:
            try:
                fixed: Orbit | None = evaluate_orbit(ref.surface, sol.speed, params=ref.params,
                                                     settings=ref.settings)
            except OrbitNotFoundError as exc:
                log.warning("v=%.4g m/s: no orbit on the surface of v_f=%.4g m/s: %s", sol.speed, v_f, exc)
                fixed = None
            violations = fixed.violations() if fixed is not None else {"orbit": -1.0}
            if violations:
                log.info("v=%.4g m/s: O(v, alpha(v_f)) violates %s", sol.speed,
                         ", ".join(f"{k}={x:.3g}" for k, x in violations.items()))
            rows.append(FamilyRow(
                speed=sol.speed,
                J1_optimal=sol.J1,
                J1_fixed=fixed.J1 if fixed is not None else math.nan,
                optimal_found=sol.found,
                optimal_status=sol.status,
                fixed_feasible=not violations,
                fixed_violations=dict(violations),
                multiplier_optimal=sol.multiplier,
                multiplier_fixed=fixed.multiplier if fixed is not None else math.nan,
                period_optimal=sol.orbit.period if sol.orbit is not None else sol.period,
                period_fixed=fixed.period if fixed is not None else math.nan,
                step_length_optimal=sol.step_length,
                step_length_fixed=ref.step_length,
            ))
        return cls(v_f=float(ref.speed), surface=ref.surface, rows=tuple(rows), params=ref.params,
                   settings=ref.settings)

    def __eq__(self, other: object) -> bool:
        # by value: the surface's numpy array makes the generated dataclass __eq__ ambiguous
        return isinstance(other, FamilyResult) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    # -- views ---------------------------------------------------------------------------------------
    @property
    def speeds(self) -> np.ndarray:
        return np.array([r.speed for r in self.rows])

    @property
    def J1_optimal(self) -> np.ndarray:
        return np.array([r.J1_optimal for r in self.rows])

    @property
    def J1_fixed(self) -> np.ndarray:
        return np.array([r.J1_fixed for r in self.rows])

    @property
    def failed(self) -> list[tuple[float, str]]:
        """(speed, IPOPT status) of every speed where (26) found no gait."""
        return [(r.speed, r.optimal_status) for r in self.rows if not r.optimal_found]

    def table(self) -> str:
        """A short plain-text table of the rows."""
        head = (f"{'v [m/s]':>8} {'J1 own':>9} {'J1 fixed':>9} {'excess':>8} {'own':>4} {'fixed':>6}  "
                f"fixed-surface violations")
        lines = [f"Fig. 2: J1 of O(v, alpha(v)) (own) and O(v, alpha({self.v_f:g})) (fixed)", head]
        for r in self.rows:
            viol = ", ".join(f"{k}={x:.3g}" for k, x in r.fixed_violations.items()) or "-"
            lines.append(f"{r.speed:8.3f} {r.J1_optimal:9.5f} {r.J1_fixed:9.5f} {100 * r.excess:7.2f}% "
                         f"{'ok' if r.optimal_found else 'FAIL':>4} {'ok' if r.fixed_feasible else 'viol':>6}  {viol}")
        return "\n".join(lines)

    # -- storage -------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "v_f": self.v_f,
            "surface": self.surface.to_dict(),
            "params": self.params.to_dict(),
            "settings": self.settings.to_dict(),
            "rows": [r.to_dict() for r in self.rows],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FamilyResult:
        return cls(
            v_f=float(data["v_f"]),
            surface=Surface.from_dict(data["surface"]),
            rows=tuple(FamilyRow.from_dict(r) for r in data["rows"]),
            params=BipedParams.from_dict(data["params"]),
            settings=GaitSettings.from_dict(data["settings"]),
        )

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON (NaN written as null); :meth:`from_json` reads it back."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")
        return path

    @classmethod
    def from_json(cls, path: str | Path) -> FamilyResult:
        return cls.from_dict(json.loads(Path(path).read_text()))

    def to_csv(self, path: str | Path) -> Path:
        """One line per speed, columns :data:`CSV_COLUMNS`; violations as ``name=margin;...``."""
        path = Path(path)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(CSV_COLUMNS)
            for r in self.rows:
                d = r.to_dict()
                d["excess"] = _finite_or_none(r.excess)
                d["fixed_violations"] = ";".join(f"{k}={x:.6g}" for k, x in r.fixed_violations.items())
                w.writerow(["" if d[c] is None else d[c] for c in CSV_COLUMNS])
        return path

    def plot(self, path: str | Path) -> Path:
        """Draw Fig. 2 to ``path`` (format from the suffix): J1 against v, blue own optimum, red fixed surface.

        Orbits that violate a constraint, or optimisations that failed, are drawn hollow.

        Raises:
            ImportError: matplotlib is not installed (``pip install gaitlib[figures]``).
        """
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError as exc:
            raise ImportError(
                "FamilyResult.plot needs matplotlib: pip install 'gaitlib[figures]' (or matplotlib>=3.8)"
            ) from exc
        path = Path(path)
        v = self.speeds
        fig = Figure(figsize=(6.0, 4.0), layout="constrained")
        FigureCanvasAgg(fig)  # the Agg canvas, without touching pyplot's global backend
        ax = fig.add_subplot()
        own_ok = np.array([r.optimal_found for r in self.rows])
        fix_ok = np.array([r.fixed_feasible for r in self.rows])
        ax.plot(v, self.J1_optimal, "-", color="tab:blue", label=r"$\mathcal{O}(v_d, \alpha(v_d))$")
        ax.plot(v, self.J1_fixed, "-", color="tab:red",
                label=rf"$\mathcal{{O}}(v_d, \alpha(v_f))$, $v_f$ = {self.v_f:g} m/s")
        for ok, J, color in ((own_ok, self.J1_optimal, "tab:blue"), (fix_ok, self.J1_fixed, "tab:red")):
            ax.plot(v[ok], J[ok], "o", color=color, ms=4)
            ax.plot(v[~ok], J[~ok], "o", mfc="none", color=color, ms=6)
        if (~fix_ok).any() or (~own_ok).any():
            ax.plot([], [], "o", mfc="none", color="gray", label="violates a constraint / not found")
        ax.axvline(self.v_f, color="gray", lw=0.8, ls=":")
        ax.set_xlabel(r"walking speed $v_d$ [m/s]")
        ax.set_ylabel(r"$\mathcal{J}_1$ [-]")
        ax.set_title("Fig. 2: cost of the orbits on their own and on a fixed surface", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.savefig(path, dpi=150)
        return path


def fig2(
    *,
    v_f: float = V_F,
    speeds: Iterable[float] = FIG2_SPEEDS,
    params: BipedParams | None = None,
    settings: GaitSettings | None = None,
    options: SolverOptions | None = None,
    progress: ProgressCallback | None = None,
    solutions: Sequence[GaitSolution] | None = None,
) -> FamilyResult:
    """Fig. 2 of the seed: solve (26) at every speed and compare with the orbits on PZ_alpha(v_f).

    Args:
        v_f: the speed whose optimal surface is fixed [m/s]; within the range of ``speeds`` (added to
            them if it is not one of them).
        speeds: the speeds v_d [m/s].
        params, settings, options: the problem (26).
        progress: see :func:`solve_sweep`.
        solutions: an already solved sweep to reuse (must include ``v_f``); then nothing is solved.

    Raises:
        InvalidInputError: bad ``speeds`` or ``v_f``.
        GaitOptimizationError: (26) found no gait at ``v_f``.
    """
    if solutions is not None:
        return FamilyResult.from_solutions(solutions, v_f=float(v_f))
    v = check_speeds("speeds", speeds)
    try:
        vf = float(v_f)
    except (TypeError, ValueError):
        raise InvalidInputError(f"v_f must be a speed in [{v[0]:g}, {v[-1]:g}] m/s, got {v_f!r}") from None
    if not (v[0] - SPEED_MATCH <= vf <= v[-1] + SPEED_MATCH):
        raise InvalidInputError(f"v_f must be within the speeds, [{v[0]:g}, {v[-1]:g}] m/s, got {v_f!r}")
    near = np.abs(v - vf) < SPEED_MATCH
    if near.any():
        vf = float(v[near][0])
    else:
        v = np.sort(np.append(v, vf))
    sols = solve_sweep(v, params=params, settings=settings, options=options, progress=progress, start=vf)
    return FamilyResult.from_solutions(sols, v_f=vf)
