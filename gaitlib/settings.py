"""Problem settings and solver options as frozen, validated, serialisable data."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .errors import InvalidInputError

__all__ = ["GaitSettings", "SolverOptions", "Tolerances", "KNEE_BOUNDS"]

KNEE_BOUNDS = ("subdivision", "hull", "points")


def _validate(obj: Any, positive: tuple[str, ...], ints: tuple[str, ...] = ()) -> None:
    for name in positive:
        value = getattr(obj, name)
        kind = "an integer" if name in ints else "a number"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be {kind} > 0, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be finite and > 0, got {value!r}")
        if name in ints and value != int(value):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be an integer, got {value!r}")
        object.__setattr__(obj, name, int(value) if name in ints else float(value))


class _Data:
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidInputError(f"unknown {cls.__name__} fields {unknown}; allowed: {sorted(known)}")
        return cls(**data)


#: Which tolerance of :class:`Tolerances` judges each kind of margin.
_TOLERANCE_OF_KIND = {"force": "force", "moment": "force", "impulse": "force", "angular_impulse": "force",
                      "angle": "angle", "height": "height", "speed": "speed", "torque": "force"}


@dataclasses.dataclass(frozen=True)
class Tolerances(_Data):
    """How far below zero a constraint margin may be on the fine grid and still count as satisfied, and how
    fine that grid (and the effort quadrature) is.

    The one place these numbers live: :meth:`gaitlib.hzd.orbits.Orbit.violations` and the plan checks apply
    them, and the benchmark prints them beside the margins. Each is a measured or derived gap, not slack
    to hide a violation:

    Attributes:
        force: [N] normal force and friction cone; also [N m] ZMP moments and torque limits, [N s], [N m s]
            impulses.
            IPOPT's constraint tolerance (1e-9 on O(1)-scaled rows) times the row scale m g ~ 100 N,
            with margin for the re-evaluation's rounding.
        angle: [rad] knees and the landing foot angle; the knee bound is certified for every tau (de
            Casteljau sub-curves, 1e-6 rad inside the limit), so the fine grid sees 0 or more.
        height: [m] swing toe and heel above the clearance profile h(tau). The profile is imposed at
            finitely many points (the time nodes plus ``n_clearance`` phases): between them the foot may
            dip under h(tau) by the curvature of its path times the squared spacing, measured at most
            1.6e-5 m at the default settings (3.4e-5 m with 41 time nodes alone). 0.1 mm under a profile
            that is 20 mm at mid-step is still clear of the floor; at the ends of the step the impact's
            lift-off and touch-down margins, not this tolerance, keep the foot off the floor.
        speed: [m/s] the landing sole's horizontal speed bound (IPOPT leaves ~1e-11).
        invariance: impact invariance (N1) residual [rad], [rad/m].
        periodicity: |P(z2+) - z2+| [m/s].
        fine_grid: equally spaced times per step at which every path constraint is re-checked (orbits,
            plans, the library's gaits), by :mod:`gaitlib.constraints`.
        quadrature: Gauss-Legendre nodes per smooth piece of a step for the effort integral of u^T u
            (J1 (25), J2 (31)); the integrand is smooth, so 48 nodes are exact to round-off (40 and 48
            agree to 2e-15 relative on J2).
    """

    force: float = 1e-6
    angle: float = 1e-6
    height: float = 1e-4
    speed: float = 1e-6
    invariance: float = 1e-6
    periodicity: float = 1e-8
    fine_grid: int = 401
    quadrature: int = 48

    def __post_init__(self) -> None:
        _validate(self, ("force", "angle", "height", "speed", "invariance", "periodicity", "fine_grid", "quadrature"),
                  ints=("fine_grid", "quadrature"))
        if self.fine_grid < 2:
            raise InvalidInputError(f"Tolerances.fine_grid must be >= 2, got {self.fine_grid}")

    def for_kind(self, kind: str) -> float:
        """The tolerance of a kind of margin (``PATH_KIND`` / ``IMPACT_KIND`` of :mod:`gaitlib.constraints`)."""
        return float(getattr(self, _TOLERANCE_OF_KIND[kind]))


@dataclasses.dataclass(frozen=True)
class GaitSettings(_Data):
    """The default gait problem (26) of docs/design.md section 4.

    Attributes:
        epsilon: gain of (17) and (22) [1/s].
        n_nodes: nodes in time at which the path constraints are imposed (Chebyshev-Lobatto).
        clearance: h_max of the swing-foot clearance h(tau) = h_max sin(pi tau) [m].
        min_step_length: lower bound on d [m].
        max_landing_speed: bound on the landing sole's horizontal speed [m/s].
        knee_bound: how the knee bounds q2 >= 0, q4 <= 0 are imposed for every tau: ``"subdivision"``
            (control points of ``knee_resolution`` de Casteljau sub-curves; certified and tight),
            ``"hull"`` (the raw Bezier coefficients; certified, far from tight) or ``"points"`` (values
            at ``knee_resolution`` phases; tight, not certified between them).
        knee_resolution: sub-curves (``"subdivision"``) or phases (``"points"``) of the knee bound.
        n_clearance: equally spaced interior phases at which the optimisers also impose the swing-foot
            clearance (it depends on the configuration only, so these points are cheap).
        tolerances: how far below zero a margin may be on the fine grid (:class:`Tolerances`).
        zmp_margin: the ZMP and the impulse's centre of pressure are kept this fraction of the half sole inside
            the sole's ends in (26) (0: at the ends themselves, the default robot's problem); the fine-grid judge
            checks the ends. A robot whose optimum puts the ZMP at its heel rolls on it in MuJoCo.
    """

    def to_dict(self) -> dict[str, Any]:
        """Plain data; ``zmp_margin`` only when set (so the default problem's dict, and its hashes, stay as
        they were before it existed)."""
        d = dataclasses.asdict(self)
        if not d["zmp_margin"]:
            del d["zmp_margin"]
        return d

    epsilon: float = 8.0
    n_nodes: int = 41
    clearance: float = 0.02
    min_step_length: float = 0.20
    max_landing_speed: float = 0.10
    knee_bound: str = "subdivision"
    knee_resolution: int = 16
    n_clearance: int = 100
    tolerances: Tolerances = Tolerances()
    zmp_margin: float = 0.0

    def __post_init__(self) -> None:
        _validate(self, ("epsilon", "n_nodes", "clearance", "min_step_length", "max_landing_speed",
                         "knee_resolution", "n_clearance"),
                  ints=("n_nodes", "knee_resolution", "n_clearance"))
        z = self.zmp_margin
        if isinstance(z, bool) or not isinstance(z, (int, float)) or not 0.0 <= z < 1.0:
            raise InvalidInputError(f"GaitSettings.zmp_margin must be a number in [0, 1) (a fraction of the half "
                                    f"sole), got {z!r}")
        object.__setattr__(self, "zmp_margin", float(z))
        if isinstance(self.tolerances, dict):
            object.__setattr__(self, "tolerances", Tolerances.from_dict(self.tolerances))
        if not isinstance(self.tolerances, Tolerances):
            raise InvalidInputError(f"GaitSettings.tolerances must be Tolerances, got {self.tolerances!r}")
        if self.knee_bound not in KNEE_BOUNDS:
            raise InvalidInputError(f"GaitSettings.knee_bound must be one of {KNEE_BOUNDS}, got {self.knee_bound!r}")
        if self.n_nodes < 5:
            raise InvalidInputError(f"GaitSettings.n_nodes must be >= 5, got {self.n_nodes}")


@dataclasses.dataclass(frozen=True)
class SolverOptions(_Data):
    """IPOPT options (MUMPS or SPRAL only: ma97 crashes the process, docs/design.md section 7).

    Attributes:
        hessian: ``"exact"`` (second derivatives of the whole NLP, quadratic convergence) or
            ``"gauss-newton"`` (2 Jr^T Jr of the least-squares objective J1 = r^T r: cheaper iterations,
            more of them).
        graph: ``"sx"`` (expanded scalar graph: slower to build, faster to evaluate) or ``"mx"``, for the gait
            problem (26) and the optimal transition; (29) and (30) are always built as SX graphs.
        jit: evaluate the NLP's functions and derivatives as compiled C (:mod:`gaitlib.optimization.compiled`):
            needs ``graph="mx"`` and a C compiler; compiled once per machine and problem (2-7 min for (26)),
            cached on disk, then loaded in milliseconds; each IPOPT iteration of (26) about 2x faster than the
            SX graph in CasADi's virtual machine, the same optimum. Made for (26): the SX problems (29), (30)
            ignore it. The optimal transition's MX graph compiles too (86 MB of C for N = 3: 14 min here, once),
            but gained only 1.3x per iteration over its SX graph with CasADi's derivatives (Hessian 44 vs 64 ms),
            and the SX graph's derivatives by the chain rule (:mod:`gaitlib.optimization.structured`, the default
            with ``jit=False``) are several times faster than either.
    """

    tol: float = 1e-8
    constr_viol_tol: float = 1e-9
    max_iter: int = 500
    max_cpu_time: float = 60.0
    linear_solver: str = "mumps"
    print_level: int = 0
    hessian: str = "exact"
    graph: str = "sx"
    jit: bool = False

    def __post_init__(self) -> None:
        _validate(self, ("tol", "constr_viol_tol", "max_iter", "max_cpu_time"), ints=("max_iter",))
        if self.linear_solver not in ("mumps", "spral"):
            raise InvalidInputError(
                f"SolverOptions.linear_solver must be 'mumps' or 'spral', got {self.linear_solver!r}"
            )
        if self.hessian not in ("exact", "gauss-newton"):
            raise InvalidInputError(f"SolverOptions.hessian must be 'exact' or 'gauss-newton', got {self.hessian!r}")
        if self.graph not in ("sx", "mx"):
            raise InvalidInputError(f"SolverOptions.graph must be 'sx' or 'mx', got {self.graph!r}")
        if not isinstance(self.jit, bool):
            raise InvalidInputError(f"SolverOptions.jit must be true or false, got {self.jit!r}")
        if self.jit and self.graph != "mx":
            raise InvalidInputError("SolverOptions.jit compiles the MX graph of the NLP: set graph='mx' "
                                    f"(got graph={self.graph!r})")
        if not (isinstance(self.print_level, int) and 0 <= self.print_level <= 12):
            raise InvalidInputError(f"SolverOptions.print_level must be an int in [0, 12], got {self.print_level!r}")
