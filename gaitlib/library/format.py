"""The orbit library's format: its name and schema version, the spec of what a library holds
(:class:`LibrarySpec`), the plain-data records of its three kinds of entry, and its errors.

Two records are shared by several kinds of entry:

- a surface's table (:meth:`~gaitlib.transitions.tables.SurfaceTable.to_record`, under ``"table"`` of a gait or a
  connection record): what composing a plan that walks on the surface needs, so that chains and ramps are composed
  without the CasADi model;
- a plan's steps (:func:`plan_record`): every step's surface, v_d and predictions with the plan's J2, status and
  violations, stored for the plans that are fixed once the pair of grid speeds is (:data:`STORED_PLANS`), so that
  they are read, not run.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import (
    InvalidInputError,
)
from ..limits import MAX_JUMP_RANGE, MAX_STEPS, SPEED_RANGE, V_F, Method
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions

__all__ = ["SCHEMA_VERSION", "LibrarySpec", "gait_record", "connection_record", "same_surface_record", "plan_record",
           "optimal_record", "PLAN_STEP_FIELDS", "STORED_PLANS", "LATER_PLANS"]
FORMAT = "gaitlib-orbit-library"
SCHEMA_VERSION = 3  # 2: per-file manifest, connections/step_length; 3: surface tables, same_surface/plan,
# optimal transitions (spec.optimal)
SPEED_DECIMALS = 6  # speeds are keys: rounded to a micrometre per second
#: The whole plans a library stores, by the planner's method: (the group of entries keyed by (v1, v2) that holds
#: them, the subgroup and record field of their :func:`plan_record`). All are fixed once the pair is: u2's (29)
#: solution and u1's ramp, on PZ_alpha(v_f) with the library's N, for every ordered pair of distinct grid speeds,
#: and the optimal transition's plan with the library's N and envelope (a library built with ``spec.optimal``).
STORED_PLANS: dict[str, tuple[str, str]] = {Method.SAME_SURFACE: ("same_surface", "plan"),
                                             Method.RAMP: ("same_surface", "ramp"), Method.OPTIMAL: ("optimal", "plan")}
#: The methods whose stored plans a schema-3 library may lack because its writer predates them: ``optimal/plan``
#: is written since optimal plans are stored whole, and the libraries written before (the shipped one among them)
#: have an ``optimal/`` group without it. The reader opens such a library and the planner re-runs its entries'
#: stored steps instead (the same plan to round-off, tens of milliseconds instead of a read); no schema bump.
LATER_PLANS = frozenset({Method.OPTIMAL})


def speed_key(v: float) -> float:
    return round(float(v), SPEED_DECIMALS)


def code_version() -> str:
    return __version__


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (16 hex digits) of gaitlib's Python sources, every subpackage included: staged entries of
    one code never mix with another's, even between releases."""
    h = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class LibrarySpec:
    """What a library contains and how it was made.

    Attributes:
        speeds: the speed grid [m/s], ascending.
        max_jump: connecting surfaces (30) are stored for ordered pairs with |v - v'| <= max_jump [m/s].
        v_f: the speed whose surface carries the same-surface profiles (29) [m/s], on the grid.
        steps: N of the stored same-surface profiles and optimal transitions.
        optimal: whether the library stores the optimal N-step transition (:mod:`gaitlib.transitions.optimal`)
            for every ordered pair of grid speeds, in the envelope of the grid's range (tens of seconds a pair).
    """

    speeds: tuple[float, ...]
    max_jump: float = 0.05
    v_f: float = V_F
    steps: int = 3
    optimal: bool = False
    params: BipedParams = field(default_factory=BipedParams)
    settings: GaitSettings = field(default_factory=GaitSettings)
    options: SolverOptions = field(default_factory=SolverOptions)

    def __post_init__(self) -> None:
        try:
            speeds = tuple(speed_key(v) for v in self.speeds)
        except (TypeError, ValueError):
            raise InvalidInputError(f"speeds must be numbers, got {self.speeds!r}") from None
        lo, hi = SPEED_RANGE
        if len(speeds) < 2 or any(not (lo <= v <= hi) for v in speeds):
            raise InvalidInputError(f"speeds must be at least two values in [{lo:g}, {hi:g}] m/s, got {self.speeds!r}")
        if list(speeds) != sorted(set(speeds)):
            raise InvalidInputError(f"speeds must be strictly increasing, got {self.speeds!r}")
        object.__setattr__(self, "speeds", speeds)
        lo, hi = MAX_JUMP_RANGE
        if not (isinstance(self.max_jump, (int, float)) and lo < self.max_jump < hi):
            raise InvalidInputError(f"max_jump must be in ({lo:g}, {hi:g}) m/s, got {self.max_jump!r}")
        object.__setattr__(self, "max_jump", float(self.max_jump))
        if speed_key(self.v_f) not in speeds:
            raise InvalidInputError(f"v_f must be one of the grid speeds {list(speeds)}, got {self.v_f!r}")
        object.__setattr__(self, "v_f", speed_key(self.v_f))
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or not 1 <= self.steps <= MAX_STEPS:
            raise InvalidInputError(f"steps must be an integer in [1, {MAX_STEPS}], got {self.steps!r}")
        if not isinstance(self.optimal, bool):
            raise InvalidInputError(f"optimal must be true or false, got {self.optimal!r}")

    def connection_pairs(self) -> list[tuple[float, float]]:
        """Ordered pairs (v, v') of grid speeds, v != v', |v - v'| <= max_jump."""
        tol = 1e-9
        return [(a, b) for a in self.speeds for b in self.speeds if a != b and abs(a - b) <= self.max_jump + tol]

    def same_surface_pairs(self) -> list[tuple[float, float]]:
        """All ordered pairs of distinct grid speeds."""
        return [(a, b) for a in self.speeds for b in self.speeds if a != b]

    def optimal_pairs(self) -> list[tuple[float, float]]:
        """The ordered pairs whose optimal transition is stored: all of them if ``optimal``, else none."""
        return self.same_surface_pairs() if self.optimal else []

    def optimal_starts(self, pair: tuple[float, float]) -> tuple[tuple[float, float], ...]:
        """The ordered pairs whose optimal transitions start the solve of ``pair`` (continuation,
        :func:`~gaitlib.library.build.solve_optimal_entry`), nearest first: ``near`` and, where the grid has it,
        ``before``, one grid step further back on the same line of pairs (the secant predictor through the two).

        - v1 -> v2 at least two grid steps apart: along v2, v1 -> v2' and v1 -> v2'', v2' and v2'' the grid speeds
          one and two steps from v2 towards v1 (v1 -> v2'' only if v2'' != v1).
        - Neighbouring speeds: along v1, v1' -> v2 and v1'' -> v2, v1' and v1'' the grid speeds one and two steps
          from v1 away from v2. The two pairs at the ends of the grid with no v1' (slowest -> next, fastest ->
          next) have no start pair: they are solved from the end orbits; those with no v1'' from near alone.

        Every start pair comes before ``pair`` in an order that solves each line outwards from the neighbouring
        pairs, and the neighbouring pairs outwards from the grid's ends, so the dependencies have no cycle. Measured
        on the 28 pairs of neighbouring speeds of the default grid that have a start pair: all walkable, a median of
        38.5 iterations and 93 s in all, against 173 iterations and 390 s from the end orbits (README)."""
        v1, v2 = pair
        S = self.speeds
        i, j = S.index(v1), S.index(v2)
        s = 1 if j > i else -1  # the direction from v1 to v2
        if abs(j - i) >= 2:
            line = [(v1, S[j - s])] + ([(v1, S[j - 2 * s])] if abs(j - i) >= 3 else [])
        else:
            line = [(S[k], v2) for k in (i - s, i - 2 * s) if 0 <= k < len(S)]
        return tuple(line)

    @property
    def envelope(self) -> tuple[float, float]:
        """The speed envelope of the stored optimal transitions: the grid's range [m/s]."""
        return self.speeds[0], self.speeds[-1]

    def to_dict(self) -> dict[str, Any]:
        return {"speeds": list(self.speeds), "max_jump": self.max_jump, "v_f": self.v_f, "steps": self.steps,
                "optimal": self.optimal, "params": self.params.to_dict(), "settings": self.settings.to_dict(),
                "options": self.options.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LibrarySpec:
        return cls(speeds=tuple(d["speeds"]), max_jump=d["max_jump"], v_f=d["v_f"], steps=d["steps"],
                   optimal=bool(d.get("optimal", False)), params=BipedParams.from_dict(d["params"]),
                   settings=GaitSettings.from_dict(d["settings"]), options=SolverOptions.from_dict(d["options"]))

    def key(self) -> str:
        """A short content hash: staging of one spec never mixes with another's."""
        blob = json.dumps({**self.to_dict(), "schema": SCHEMA_VERSION, "code": code_version(),
                           "source": code_hash()}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def attrs_digest(attrs: dict[str, Any]) -> str:
    return hashlib.sha256(canonical_json({k: v for k, v in attrs.items() if k != "digest"}).encode()).hexdigest()


ROOT_METADATA = "zarr.json"  # the version's own metadata: covered by the digest, not by the manifest
# ----------------------------------------------------------------------------------------------- records
def gait_record(sol: Any, table: Any = None) -> dict[str, Any]:
    """Plain-data record of a :class:`~gaitlib.optimization.gait.GaitSolution` (failed ones included) and of its
    surface's :class:`~gaitlib.transitions.tables.SurfaceTable` (None for a failed gait)."""
    o = sol.orbit
    return {
        "speed": speed_key(sol.speed), "found": bool(sol.found), "status": sol.status, "reason": sol.reason,
        "iterations": int(sol.iterations), "solve_time": float(sol.solve_time), "alpha": sol.alpha.tolist(),
        "z1_plus": sol.z1_plus, "z1_minus": sol.z1_minus, "z2_plus": sol.z2_plus, "z2_minus": sol.z2_minus,
        "period": sol.period, "step_length": sol.step_length, "J1": sol.J1,
        "effort": o.effort if o is not None else float("nan"),
        "multiplier": o.multiplier if o is not None else float("nan"),
        "margins": {k: float(v) for k, v in sol.margins.items()},
        "starts": [r.to_dict() for r in getattr(sol, "starts", ())],
        "table": table.to_record() if table is not None else None,
    }


def connection_record(c: Any, table: Any = None) -> dict[str, Any]:
    """Plain-data record of a :class:`~gaitlib.transitions.connecting.ConnectingSolution` and of its surface's
    :class:`~gaitlib.transitions.tables.SurfaceTable` (None if it was not found)."""
    return {
        "v": speed_key(c.v), "v_next": speed_key(c.v_next), "found": bool(c.found), "status": c.status,
        "iterations": int(c.iterations), "solve_time": float(c.solve_time), "beta": c.surface.alpha.tolist(),
        "z1_plus": c.surface.z1_plus, "z1_minus": c.surface.z1_minus,
        "profile": c.profile.coefficients.tolist(), "duration": c.profile.duration, "J1": c.J1,
        "z2_plus": c.z2_plus, "z2_minus": c.z2_minus, "tr1_residual": c.tr1_residual,
        "step_length": c.step_length,
        "table": table.to_record() if table is not None else None,
    }


def same_surface_record(plan: Any, solve_time: float = float("nan"), ramp: Any = None) -> dict[str, Any]:
    """Plain-data record of a same-surface (29) :class:`~gaitlib.transitions.plans.TransitionPlan`, with the plan
    records of it and of ``ramp``, the ramp u1 of the same pair on the same surface in as many steps."""
    steps = [s for s in plan.steps if s.role == "transition"]
    return {
        "v1": speed_key(plan.v1), "v2": speed_key(plan.v2), "ok": bool(plan.ok),
        "status": plan.status.get("same_surface_29", "unknown"), "J2": plan.J2,
        "final_orbit_residual": plan.final_orbit_residual, "solve_time": float(solve_time),
        "profile": [s.profile.coefficients.tolist() for s in steps], "duration": [s.profile.duration for s in steps],
        "plan": plan_record(plan), "ramp": plan_record(ramp) if ramp is not None else None,
    }


def optimal_record(plan: Any, solve_time: float = float("nan"), iterations: int = -1) -> dict[str, Any]:
    """Plain-data record of an optimal-transition :class:`~gaitlib.transitions.plans.TransitionPlan` as the library
    answers it (:func:`~gaitlib.library.build.solve_optimal_entry`): the N transition steps' surfaces and v_d
    profiles (the end orbits are the library's gaits), how it was solved and how it was judged, and under
    ``"plan"`` the whole plan (:func:`plan_record`, N + 2 steps), read back instead of re-running the steps."""
    steps = [s for s in plan.steps if s.role == "transition"]
    return {
        "v1": speed_key(plan.v1), "v2": speed_key(plan.v2), "ok": bool(plan.ok),
        "status": plan.status.get("optimal_transition", "unknown"), "start": plan.chain, "J2": plan.J2,
        "final_orbit_residual": plan.final_orbit_residual, "solve_time": float(solve_time),
        "iterations": int(iterations), "envelope": list(plan.envelope or (float("nan"), float("nan"))),
        "alpha": [s.surface.alpha.tolist() for s in steps], "z1_plus": [s.surface.z1_plus for s in steps],
        "z1_minus": [s.surface.z1_minus for s in steps], "profile": [s.profile.coefficients.tolist() for s in steps],
        "duration": [s.profile.duration for s in steps],
        "violations": json.dumps(plan.violations, sort_keys=True, allow_nan=True),
        "plan": plan_record(plan),
    }


#: The per-step predictions a plan record stores (the :class:`~gaitlib.transitions.plans.PlanStep` fields).
PLAN_STEP_FIELDS = ("z2_plus", "z2_minus", "duration", "effort", "step_length")


def plan_record(plan: Any) -> dict[str, Any]:
    """The "plan steps" record of a :class:`~gaitlib.transitions.plans.TransitionPlan` whose steps are fixed (an
    entry solved for one pair of grid speeds): per step its surface (alpha, z1+, z1-), its v_d (coefficients and
    duration) and the predictions :data:`PLAN_STEP_FIELDS`, and for the plan J2, the final orbit residual and
    ``meta`` (method, roles, status, violations, warnings, chain, intermediate speeds, envelope, v_f). The plan
    read back (:meth:`~gaitlib.library.OrbitLibrary.stored_plan`) is the plan stored, number for number."""
    steps = plan.steps
    record: dict[str, Any] = {
        "alpha": [s.surface.alpha.tolist() for s in steps], "z1_plus": [s.surface.z1_plus for s in steps],
        "z1_minus": [s.surface.z1_minus for s in steps], "profile": [s.profile.coefficients.tolist() for s in steps],
        "profile_duration": [s.profile.duration for s in steps],
        "J2": plan.J2, "final_orbit_residual": plan.final_orbit_residual,
        "meta": {"method": plan.method, "roles": [s.role for s in steps], "epsilon": [s.epsilon for s in steps],
                 "status": dict(plan.status), "violations": dict(plan.violations), "warnings": list(plan.warnings),
                 "chain": plan.chain, "intermediate_speeds": list(plan.intermediate_speeds),
                 "envelope": list(plan.envelope) if plan.envelope else None, "v_f": plan.v_f},
    }
    record.update({name: [getattr(s, name) for s in steps] for name in PLAN_STEP_FIELDS})
    return record
