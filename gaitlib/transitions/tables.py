"""Tabulated surfaces: what running and judging a plan step on one fixed surface needs, as plain arrays, so that
a library's plans are composed without evaluating the CasADi model.

On PZ_alpha the state is a function of (z1, z2, dz2) (23), and everything a step of a plan needs from the model is
one of three kinds of function (:mod:`gaitlib.transitions.surrogate` shows why the first is exact):

- affine in (dz2, z2^2) with coefficients that are functions of the phase tau alone: the torques u (the effort of
  J1 (25) and J2 (31)) and the contact wrench lambda, hence the contact margins (D3)-(D5), which are linear in it;
- functions of tau alone: the swing toe and heel clearance above h(tau) (at the settings' h_max) and the knees;
- affine in z2-: every impact margin (the impact (3)-(6) is linear in the pre-impact velocity psi(z1-) z2-, and the
  fine-grid judge uses the plain physical conditions, ``slope_weight = 0``), next to the reset (24) z2+ = delta z2-,
  the landing step length and the (N1)/(TR1) residual into the surface the step lands on.

A :class:`SurfaceTable` holds the phase functions as Chebyshev series of degree :data:`TABLE_DEGREE` (within 4e-13
of the model, relative to each row's scale, on every surface of the shipped library; :attr:`SurfaceTable.error`
records it per surface), the impact margins as
(c, s) with m = c + s z2-, and
for a gait's own surface the orbits O(v, alpha) at the library's grid speeds (z2+, period, J1, as
:func:`~gaitlib.hzd.orbits.evaluate_orbit` gives them). :func:`tabulate_surface` builds one from the model (the
precompute job stores them in the library); :class:`SurfaceTable` is a
:class:`~gaitlib.transitions.plans.StepEvaluator`, the reference being
:class:`~gaitlib.transitions.plans.ExactSurface`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.polynomial import chebyshev as cheb

from ..constraints import IMPACT_MARGIN_NAMES, PATH_MARGIN_NAMES, constraint_functions, impact_margins
from ..dynamics.model import SymbolicModel, contact_margins, symbolic_model
from ..errors import InvalidInputError, OrbitNotFoundError
from ..hzd.orbits import Orbit, cached_reset, evaluate_orbit, gait_orbit
from ..hzd.outputs import phase
from ..hzd.surface import Surface, reset_map
from ..parameters import BipedParams
from ..settings import GaitSettings
from .evaluation import ExactSurface, Samples
from .surrogate import chebyshev_basis, n_series, series_layout, surface_series

if TYPE_CHECKING:
    from ..gait import Gait

__all__ = ["TABLE_DEGREE", "GEOMETRY_MARGINS", "SurfaceTable", "TabulatedOrbit", "tabulate_surface", "orbit_on",
           "evaluate_tabulated"]

TABLE_DEGREE = 48  # Chebyshev degree of the tabulated phase functions (see the module docstring)
#: The path margins that depend on the phase alone, in the order of the rows of :attr:`SurfaceTable.geometry`.
GEOMETRY_MARGINS = PATH_MARGIN_NAMES[5:]
N_CONTACT = len(PATH_MARGIN_NAMES) - len(GEOMETRY_MARGINS)  # contact margins (D3)-(D5): from lambda
N_CHECK = 97  # phases (between the interpolation nodes) at which a new table's error is measured


@dataclass(frozen=True)
class _Rows:
    """How a robot's path margins (:attr:`ConstraintFunctions.path_names`) come out of a table: the contact
    rows from lambda, the torque-limit rows from u, every other row (clearance, knees, joint ranges) from the
    phase alone (the table's ``geometry``)."""

    names: tuple[str, ...]
    geometry: tuple[int, ...]  # indices into names of the phase-only rows, in the order of the geometry rows
    torque: tuple[tuple[int, int, float, float], ...]  # (index into names, joint, sign, limit): limit + sign u_j
    nq: int

    @property
    def u(self) -> np.ndarray:
        return np.arange(0, self.nq)

    @property
    def lam(self) -> np.ndarray:
        return np.arange(self.nq, self.nq + 3)

    def assemble(self, contact: np.ndarray, geometry: np.ndarray, u: np.ndarray | None) -> np.ndarray:
        """Rows in ``names`` order from contact margins, geometry rows and torques (first axis the rows)."""
        out = np.empty((len(self.names), *contact.shape[1:]))
        out[:N_CONTACT] = contact
        out[list(self.geometry)] = geometry
        for i, j, sign, limit in self.torque:
            assert u is not None
            out[i] = limit + sign * u[j]
        return out


@functools.lru_cache(maxsize=16)
def _rows_of(params: BipedParams) -> _Rows:
    cons = constraint_functions(symbolic_model(params))
    names, kinds = cons.path_names, cons.path_kinds
    geometry = tuple(i for i in range(N_CONTACT, len(names)) if kinds[i] != "torque")
    limits = dict(zip(params.joint_names, params.joint_values("torque_limit"), strict=True))
    torque = []
    for i, name in enumerate(names):
        if kinds[i] == "torque":
            joint = name[len("torque_"):].rsplit("_", 1)[0]
            sign = -1.0 if name.endswith("_upper") else 1.0
            torque.append((i, params.joint_names.index(joint), sign, float(limits[joint])))
    return _Rows(names=names, geometry=geometry, torque=tuple(torque), nq=params.nq)


def geometry_margin_names(params: BipedParams) -> tuple[str, ...]:
    """The rows of a table's ``geometry`` for this robot (:data:`GEOMETRY_MARGINS` and its joint ranges)."""
    r = _rows_of(params)
    return tuple(r.names[i] for i in r.geometry)


@dataclass(frozen=True)
class TabulatedOrbit:
    """O(speed, alpha) on a tabulated surface, as a plan needs it: where it enters and how long it steps."""

    surface: Surface
    speed: float  # [m/s]
    z2_plus: float  # [m/s]
    period: float  # [s]
    J1: float  # (25) [-]


@dataclass(frozen=True, eq=False)
class SurfaceTable:
    """One surface's tabulated step physics (module docstring); a :class:`~gaitlib.transitions.plans.StepEvaluator`.

    Attributes:
        surface: the surface PZ_alpha.
        params: the robot (its friction and foot length turn lambda into contact margins).
        h_max: the clearance h_max [m] the geometry rows were made with (the settings').
        series: N_SERIES x (degree + 1) Chebyshev coefficients in x = 2 tau - 1 of the rows [A_u, A_l, B_u, B_l,
            G_u, G_l] of :func:`~gaitlib.transitions.surrogate.surface_series`.
        geometry: 4 x (degree + 1) coefficients of the path margins :data:`GEOMETRY_MARGINS`.
        delta: z2+ / z2- of the reset (24). landing: where the swing sole lands [m].
        impact: 11 x 2: the impact margins :data:`~gaitlib.constraints.IMPACT_MARGIN_NAMES` are
            impact[:, 0] + impact[:, 1] z2-.
        invariance: the (N1)/(TR1) residual of the impact into the surface the step lands on (the gait's own for a
            gait, alpha(v') for a connection beta(v, v'); any surface that starts as that one does).
        error: the largest error of the table against the model at phases between its nodes, relative to the
            scale of each row (recorded when it was made).
        orbit_speeds, orbit_z2_plus, orbit_period, orbit_J1: O(v, alpha) at these speeds (a gait's table).
    """

    surface: Surface
    params: BipedParams
    h_max: float
    series: np.ndarray
    geometry: np.ndarray
    delta: float
    landing: float
    impact: np.ndarray
    invariance: float
    error: float
    orbit_speeds: tuple[float, ...] = ()
    orbit_z2_plus: np.ndarray = field(default_factory=lambda: np.zeros(0))
    orbit_period: np.ndarray = field(default_factory=lambda: np.zeros(0))
    orbit_J1: np.ndarray = field(default_factory=lambda: np.zeros(0))

    # ------------------------------------------------------------------------------------- evaluation
    def _phase(self, z1: np.ndarray) -> np.ndarray:
        s = self.surface
        return np.asarray(phase(np.asarray(z1, dtype=float), s.z1_plus, s.z1_minus))  # (16)

    @functools.cached_property
    def _rows(self) -> dict[int, np.ndarray]:
        """The series of A, B, G of u (key 0) and of lambda (key nq), stacked: what :meth:`_affine` multiplies."""
        r, blocks = series_layout(self.series.shape[0])
        return {rows[0]: self.series[np.concatenate([rows + k * r for k in range(blocks)])]
                for rows in (self._layout.u, self._layout.lam)}

    @functools.cached_property
    def _layout(self) -> _Rows:
        return _rows_of(self.params)

    def _affine(self, basis: np.ndarray, rows: np.ndarray, z2: np.ndarray, dz2: np.ndarray) -> np.ndarray:
        """A dz2 + B z2^2 + G for the rows ``rows`` (u or lambda, of the nq + 3 of each of A, B, G)."""
        n = rows.size
        S = self._rows[int(rows[0])] @ basis
        out = S[:n] * dz2 + S[n:2 * n] * (z2 * z2) + S[2 * n:3 * n]
        return out + S[3 * n:] * z2 if S.shape[0] > 3 * n else out  # the damping's E z2

    def torque(self, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray) -> np.ndarray:
        """u (nq x n) at the samples (z1, z2, dz2) of a step on this surface."""
        basis = chebyshev_basis(self._phase(z1), self.series.shape[1] - 1)
        return self._affine(basis, self._layout.u, z2, dz2)

    def path_margins(self, z1: np.ndarray, z2: np.ndarray, dz2: np.ndarray, h_max: float) -> dict[str, float]:
        """Smallest value of every path margin over the samples; ``h_max`` is the table's own (checked)."""
        if h_max != self.h_max:
            raise InvalidInputError(f"this table was made for the clearance h_max = {self.h_max} m, not {h_max} m")
        return self._path_margins(chebyshev_basis(self._phase(z1), self.series.shape[1] - 1), z2, dz2)

    def _path_margins(self, basis: np.ndarray, z2: np.ndarray, dz2: np.ndarray) -> dict[str, float]:
        """The path margins' smallest values over samples whose Chebyshev basis is ``basis``."""
        L = self._layout
        contact = contact_margins(self.params, self._affine(basis, L.lam, z2, dz2))
        u = self._affine(basis, L.u, z2, dz2) if L.torque else None
        lowest = L.assemble(contact, self.geometry @ basis, u).min(axis=1)
        return dict(zip(L.names, lowest.tolist(), strict=True))

    @property
    def step_length(self) -> float:
        """Where the swing sole lands, z1- - z1(q+) [m] (:attr:`~gaitlib.hzd.surface.ResetMap.step_length`)."""
        return self.landing

    def impact_margins(self, z2_minus: float, d_before: float, d_after: float,
                       settings: GaitSettings) -> dict[str, float]:
        """The impact margins of the step ending with hip velocity ``z2_minus`` (d_before, d_after and the
        settings enter the reference only through the slope terms, which the fine-grid judge leaves out)."""
        m = self.impact[:, 0] + self.impact[:, 1] * z2_minus
        return {name: float(m[i]) for i, name in enumerate(IMPACT_MARGIN_NAMES)}

    def invariance_into(self, next_surface: Surface | None) -> float:
        """The (N1)/(TR1) residual into ``next_surface``; a table knows only the surface its step lands on, which
        every step that may follow it in a library plan starts as (see :attr:`invariance`)."""
        return self.invariance

    # ----------------------------------------------------------------------------------------- orbits
    def orbit(self, speed: float) -> TabulatedOrbit | None:
        """O(speed, alpha) if tabulated at ``speed``, else None."""
        try:
            i = self.orbit_speeds.index(speed)
        except ValueError:
            return None
        if not np.isfinite(self.orbit_z2_plus[i]):
            return None  # evaluate_orbit found no orbit there when the table was made
        return TabulatedOrbit(surface=self.surface, speed=speed, z2_plus=float(self.orbit_z2_plus[i]),
                              period=float(self.orbit_period[i]), J1=float(self.orbit_J1[i]))

    # ------------------------------------------------------------------------------------- plain data
    def to_record(self) -> dict[str, Any]:
        """The table as JSON-able data (the surface itself is stored beside it by the library)."""
        return {"h_max": self.h_max, "series": self.series.tolist(), "geometry": self.geometry.tolist(),
                "delta": self.delta, "landing": self.landing, "impact": self.impact.tolist(),
                "invariance": self.invariance, "error": self.error, "orbit_z2_plus": self.orbit_z2_plus.tolist(),
                "orbit_period": self.orbit_period.tolist(), "orbit_J1": self.orbit_J1.tolist()}

    @classmethod
    def from_record(cls, record: dict[str, Any], surface: Surface, params: BipedParams,
                    orbit_speeds: Sequence[float] = ()) -> SurfaceTable:
        return cls(surface=surface, params=params, h_max=float(record["h_max"]),
                   series=np.asarray(record["series"], dtype=float),
                   geometry=np.asarray(record["geometry"], dtype=float), delta=float(record["delta"]),
                   landing=float(record["landing"]), impact=np.asarray(record["impact"], dtype=float),
                   invariance=float(record["invariance"]), error=float(record["error"]),
                   orbit_speeds=tuple(float(v) for v in orbit_speeds) if len(record["orbit_z2_plus"]) else (),
                   orbit_z2_plus=np.asarray(record["orbit_z2_plus"], dtype=float),
                   orbit_period=np.asarray(record["orbit_period"], dtype=float),
                   orbit_J1=np.asarray(record["orbit_J1"], dtype=float))


def _geometry_values(model: SymbolicModel, surface: Surface, tau: np.ndarray, h_max: float) -> np.ndarray:
    """The path margins of :func:`geometry_margin_names` at phases ``tau`` (exact model; they ignore z2 and dz2)."""
    n = tau.size
    z1 = surface.z1_plus + tau * surface.step_length
    m = np.array(constraint_functions(model).path.map(n)(z1, np.zeros(n), np.zeros(n), surface.alpha,
                                                          surface.z1_plus, surface.z1_minus, h_max))
    return m[list(_rows_of(model.params).geometry)]


def _table_error(model: SymbolicModel, table: SurfaceTable, h_max: float) -> float:
    """Largest error of ``table`` against the model at N_CHECK phases between its nodes, over two hip states
    (z2, dz2) of a slow and a fast step, relative to each row's scale (u, then every path margin)."""
    s = table.surface
    tau = (np.arange(N_CHECK) + 0.5) / N_CHECK
    z1 = s.z1_plus + tau * s.step_length
    exact = ExactSurface(model, s)
    worst = 0.0
    for z2v, dz2v in ((0.12, -0.4), (0.45, 0.6)):
        z2, dz2 = np.full(N_CHECK, z2v), np.full(N_CHECK, dz2v)
        ref_u = exact.torque(z1, z2, dz2)
        got_u = table.torque(z1, z2, dz2)
        ref_m = np.array(constraint_functions(model).path.map(N_CHECK)(z1, z2, dz2, s.alpha, s.z1_plus, s.z1_minus,
                                                                        h_max))
        basis = chebyshev_basis(tau, table.series.shape[1] - 1)
        L = table._layout
        got_m = L.assemble(contact_margins(table.params, table._affine(basis, L.lam, z2, dz2)), table.geometry @ basis,
                           table._affine(basis, L.u, z2, dz2))
        for ref, got in ((ref_u, got_u), (ref_m, got_m)):
            scale = np.maximum(np.max(np.abs(ref), axis=1), 1e-3)
            worst = max(worst, float(np.max(np.max(np.abs(got - ref), axis=1) / scale)))
    return worst


def tabulate_surface(model: SymbolicModel, surface: Surface, settings: GaitSettings, *,
                     lands_on: Surface | None = None, orbit_speeds: Sequence[float] = (),
                     degree: int = TABLE_DEGREE) -> SurfaceTable:
    """The :class:`SurfaceTable` of ``surface`` from the exact model (about 10 ms, and 5 ms per orbit).

    Args:
        lands_on: the surface the step lands on (default ``surface`` itself: a gait).
        orbit_speeds: speeds at which to tabulate O(v, alpha) (a gait's table: the library's grid) [m/s].
    """
    series = surface_series(model, surface, degree)
    x = np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1))
    values = _geometry_values(model, surface, 0.5 * (x + 1.0), settings.clearance)
    geometry = np.array([cheb.chebfit(x, row, degree) for row in values])
    reset = cached_reset(model, surface)
    c = impact_margins(model, reset, 0.0, surface.step_length, surface.step_length, settings)
    one = impact_margins(model, reset, 1.0, surface.step_length, surface.step_length, settings)
    impact = np.array([[c[k], one[k] - c[k]] for k in IMPACT_MARGIN_NAMES])
    invariance = reset.invariance_residual if lands_on is None else reset_map(model, surface, lands_on
                                                                               ).invariance_residual
    n = len(orbit_speeds)
    z2p, period, J1 = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    for i, v in enumerate(orbit_speeds):
        try:
            o = evaluate_orbit(surface, v, params=model.params, settings=settings)
        except OrbitNotFoundError:
            continue
        z2p[i], period[i], J1[i] = o.z2_plus, o.period, o.J1
    assert series.shape[0] == n_series(model.nq, damped=any(model.params.joint_values("damping")))
    table = SurfaceTable(surface=surface, params=model.params, h_max=settings.clearance, series=series,
                         geometry=geometry, delta=reset.delta, landing=reset.step_length, impact=impact,
                         invariance=invariance, error=0.0, orbit_speeds=tuple(float(v) for v in orbit_speeds),
                         orbit_z2_plus=z2p, orbit_period=period, orbit_J1=J1)
    return dataclasses.replace(table, error=_table_error(model, table, settings.clearance))


def orbit_on(gait: Gait, speed: float) -> Orbit | TabulatedOrbit:
    """O(speed, alpha(gait)) as a plan starts or ends on it: from the gait's table if it has that speed, else
    the gait's own orbit (``speed == gait.speed``) or :func:`~gaitlib.hzd.orbits.evaluate_orbit`."""
    table = gait.table
    tabulated = table.orbit(speed) if table is not None else None
    if tabulated is not None:
        return tabulated
    return gait_orbit(gait) if speed == gait.speed else evaluate_orbit(gait, speed)


def evaluate_tabulated(effort_tables: Sequence[SurfaceTable], grid_tables: Sequence[SurfaceTable],
                       efforts: Samples | None, grids: Samples | None, h_max: float
                       ) -> tuple[list[np.ndarray], list[dict[str, float]] | None]:
    """The torques u (5 x n) at every row of ``efforts`` (on the surface of its table in ``effort_tables``) and the
    path margins over every row of ``grids`` (likewise ``grid_tables``), from one Chebyshev basis over all their
    phases and one stacked product per kind of row: the numbers of :meth:`SurfaceTable.torque` and
    :meth:`SurfaceTable.path_margins`, row by row, in a fraction of the time
    (:func:`~gaitlib.transitions.plans.evaluate_steps` calls it)."""
    tables = [*effort_tables, *grid_tables]
    if grids is not None and any(t.h_max != h_max for t in grid_tables):
        raise InvalidInputError(f"tables made for the clearance h_max = {[t.h_max for t in tables]} m, not {h_max} m")
    params, degree = tables[0].params, tables[0].series.shape[1] - 1
    if any(t.params != params or t.series.shape[1] != degree + 1 for t in tables):
        raise InvalidInputError("a batch of tables needs one robot and one series degree")
    blocks = [(ts, x) for ts, x in ((effort_tables, efforts), (grid_tables, grids)) if x is not None]
    phases = [phase(x[0], np.array([t.surface.z1_plus for t in ts])[:, None],
                    np.array([t.surface.z1_minus for t in ts])[:, None]) for ts, x in blocks]  # (16), a row each
    flat = chebyshev_basis(np.concatenate([tau.ravel() for tau in phases]), degree)
    ends = np.cumsum([0] + [tau.size for tau in phases])
    basis = [flat[:, a:e].reshape(degree + 1, *tau.shape).transpose(1, 0, 2)
             for a, e, tau in zip(ends[:-1], ends[1:], phases, strict=True)]

    def affine(ts: Sequence[SurfaceTable], rows: np.ndarray, B: np.ndarray, z2: np.ndarray,
               dz2: np.ndarray) -> np.ndarray:
        """A dz2 + B z2^2 + G of the rows ``rows`` of every sample row: rows x len(rows) x n."""
        n = rows.size
        S = np.matmul(np.stack([t._rows[int(rows[0])] for t in ts]), B)
        out = S[:, :n] * dz2[:, None, :] + S[:, n:2 * n] * (z2 * z2)[:, None, :] + S[:, 2 * n:3 * n]
        return out + S[:, 3 * n:] * z2[:, None, :] if S.shape[1] > 3 * n else out  # the damping's E z2

    L = _rows_of(params)
    us = [] if efforts is None else list(affine(effort_tables, L.u, basis[0], efforts[1], efforts[2]))
    if grids is None:
        return us, None
    B = basis[-1]
    lam = affine(grid_tables, L.lam, B, grids[1], grids[2])  # k x 3 x n
    contact = contact_margins(params, lam.transpose(1, 0, 2))  # 5 x k x n
    geometry = np.matmul(np.stack([t.geometry for t in grid_tables]), B).transpose(1, 0, 2)  # rows x k x n
    u = affine(grid_tables, L.u, B, grids[1], grids[2]).transpose(1, 0, 2) if L.torque else None
    lowest = L.assemble(contact, geometry, u).min(axis=2).T.tolist()  # k x rows
    return us, [dict(zip(L.names, row, strict=True)) for row in lowest]
