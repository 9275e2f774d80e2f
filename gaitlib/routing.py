"""Where a plan comes from: the one routing decision of the planner, the service and the library's description.

A request (:class:`~gaitlib.limits.PlanRequest`, parsed once by :meth:`gaitlib.planner.Planner.request`) is
routed to one :class:`Source`:

- ``stored``: the library stores the whole plan; it is read back as stored (about 0.1 ms);
- ``tables``: composed from what the library stores without solving (its tabulated surfaces, (29) profiles,
  connections or optimal steps; milliseconds);
- ``on_demand``: solved (or, for ramp, evaluated on the exact model) off the library: (29) about 0.1 s, the
  optimal transition tens of seconds;
- ``refused``: the request cannot be planned here (e.g. a method that chains grid speeds, asked off the grid);
  the route's reason says why and what to ask instead.

A re-plan from a measured state (the request's ``from_state``, :mod:`gaitlib.transitions.replan`) is routed as
its plan is (refused if that is), then: same_surface ``on_demand`` ((29) is solved again), ramp ``tables`` from a
library (``on_demand`` without one); connecting, best and optimal are refused.

:meth:`Planner.plan <gaitlib.planner.Planner.plan>` answers by its route, the service solves in its solver
processes exactly the requests routed ``on_demand``, and :func:`method_support` (what ``GET /v1/library`` says
each method answers) is generated from the same routes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

from .library.format import speed_key
from .library.reader import Holding
from .limits import Chain, Method, PlanRequest

if TYPE_CHECKING:  # the library's reader is only an argument here
    from .library.reader import OrbitLibrary

__all__ = ["Source", "Route", "route", "MethodSupport", "method_support", "equal_chain", "stores_equal_chain"]


class Source(StrEnum):
    """Where a plan comes from (see the module's docstring)."""

    STORED = "stored"
    TABLES = "tables"
    ON_DEMAND = "on_demand"
    REFUSED = "refused"


@dataclass(frozen=True)
class Route:
    """The routing decision for one request: its source and, in words, why (a refusal's reason is the error
    message the user sees)."""

    source: Source
    reason: str

    @property
    def on_demand(self) -> bool:
        return self.source == Source.ON_DEMAND

    @property
    def refused(self) -> bool:
        return self.source == Source.REFUSED


def equal_chain(v1: float, v2: float, steps: int) -> list[float]:
    """The seed's u3 chain: v1, the N - 1 equally spaced intermediate speeds, v2 [m/s] (rounded as grid keys)."""
    return [speed_key(v1 + (v2 - v1) * k / steps) for k in range(steps + 1)]


def stores_equal_chain(library: OrbitLibrary, speeds: list[float]) -> bool:
    """Whether every speed of the chain is on the grid and every hop of it is a stored connection."""
    return all(library.on_grid(v) for v in speeds) and all(
        library.has_connection(a, b) for a, b in zip(speeds[:-1], speeds[1:], strict=True))


def route(library: OrbitLibrary | None, request: PlanRequest, *, recompute: bool = False) -> Route:
    """The source of ``request``'s plan, from ``library`` (None: every plan is solved on demand).

    ``recompute`` (:class:`~gaitlib.planner.Planner`'s reference mode) composes stored plans again from their
    parts, so a ``stored`` route becomes ``tables``.
    """
    m = request.method
    if request.from_state is not None:  # a re-plan: the plan's own route, then how its rest is planned again
        if m not in (Method.RAMP, Method.SAME_SURFACE):
            return Route(Source.REFUSED, f"from_state re-plans methods ramp and same_surface only (the others' "
                                         f"surfaces were solved for the planned speeds), got method {str(m)!r}")
        base = route(library, dataclasses.replace(request, from_state=None), recompute=recompute)
        if base.refused:
            return base
        if m == Method.SAME_SURFACE:
            return Route(Source.ON_DEMAND, "re-planned from the measured state: (29) solved again from it")
        if library is not None:
            return Route(Source.TABLES, "re-planned from the measured state: the ramp run on the library's tables")
        return Route(Source.ON_DEMAND, "re-planned from the measured state: the ramp evaluated on the exact model")
    if library is None:
        if m == Method.CONNECTING and request.chain == Chain.BEST:
            return Route(Source.REFUSED, "chain='best' picks intermediate speeds on an orbit library's grid: pass "
                                         "library=...")
        return Route(Source.ON_DEMAND, "no library: solved on demand")
    if m in (Method.RAMP, Method.SAME_SURFACE, Method.BEST) and not library.on_grid(request.v_f):
        return Route(Source.REFUSED, f"v_f must be a grid speed of the library {list(library.speeds)}, got "
                                     f"{request.v_f}")
    if m in (Method.CONNECTING, Method.BEST, Method.OPTIMAL):
        for name, v in (("v1", request.v1), ("v2", request.v2)):
            if not library.on_grid(v):
                a, b = library.nearest_grid_speeds(v)
                off = f"{name}={v} m/s is off the grid, nearest grid speeds: {a} and {b} m/s"
                if m == Method.OPTIMAL:
                    why = f"optimal plans from a library need grid speeds (its optimal gaits); {off}"
                else:
                    why = f"connecting plans from a library need grid speeds; {off}"
                    if m == Method.BEST:
                        why = f"method 'best' weighs the connecting plan, which is refused here: {why}"
                return Route(Source.REFUSED, why)
    found = library.lookup(request)
    if found is Holding.PLAN:
        return (Route(Source.TABLES, "stored whole; recomposed from its parts (recompute)") if recompute
                else Route(Source.STORED, "stored whole in the library"))
    if found is Holding.PARTS:
        return Route(Source.TABLES, "composed from the library's stored entries")
    return Route(Source.ON_DEMAND, "not stored in the library: solved on demand")


# ------------------------------------------------------------------------ what each method answers, in words
@dataclass(frozen=True)
class MethodSupport:
    """What one method answers from a library and what it solves on demand (GET /v1/library says it)."""

    method: str
    controller: str
    library_speeds: tuple[float, ...]
    library_steps: tuple[int, ...]
    on_demand: bool
    description: str
    on_demand_speeds: str


def _probes(library: OrbitLibrary, method: Method, max_steps: int) -> tuple[tuple[int, ...], bool]:
    """The step counts at which ``method`` answers a grid pair from ``library`` (stored or composed), and
    whether any request of it is solved on demand: routed for a grid pair at every N up to ``max_steps``, for
    v1 == v2, off the grid, and (optimal) in another envelope."""
    grid = library.speeds
    a, b = grid[0], grid[-1]
    off = (a + grid[1]) / 2 if len(grid) > 1 else a
    base = PlanRequest(v1=a, v2=b, steps=library.spec.steps, method=method, chain=Chain.EQUAL, v_f=library.spec.v_f,
                       envelope=tuple(library.spec.envelope) if method == Method.OPTIMAL else None)  # type: ignore[arg-type]
    answered = tuple(n for n in range(1, max_steps + 1)
                     if route(library, dataclasses.replace(base, steps=n)).source in (Source.STORED, Source.TABLES))
    probes = [dataclasses.replace(base, steps=n) for n in range(1, max_steps + 1)]
    probes += [dataclasses.replace(base, v2=a), dataclasses.replace(base, v1=off)]
    if method == Method.OPTIMAL:
        lo, hi = library.spec.envelope
        probes.append(dataclasses.replace(base, envelope=(lo / 2, hi)))
    return answered, any(route(library, r).on_demand for r in probes)


def method_support(library: OrbitLibrary, max_steps: int) -> list[MethodSupport]:
    """Which requests each method answers from ``library`` and which it solves on demand, for requests of at
    most ``max_steps`` steps: the step counts and the on-demand flag are those of :func:`route` itself (probed
    with grid pairs at every N, v1 == v2, off-grid speeds and another envelope); the words describe them."""
    grid = tuple(library.speeds)
    lo, hi = library.speed_range
    n, v_f = library.spec.steps, library.spec.v_f
    span = f"[{lo:g}, {hi:g}] m/s"
    probed = {m: _probes(library, m, max_steps) for m in Method}

    def support(method: Method, controller: str, description: str, on_demand_speeds: str) -> MethodSupport:
        steps, on_demand = probed[method]
        return MethodSupport(method=str(method), controller=controller, library_speeds=grid if steps else (),
                             library_steps=steps, on_demand=on_demand, description=description,
                             on_demand_speeds=on_demand_speeds)

    optimal = library.spec.optimal
    return [
        support(Method.RAMP, "u1",
                f"v_d ramps linearly from v1 to v2 over the N steps on PZ_alpha(v_f = {v_f:g}); stored for grid pairs "
                f"v1 != v2 and N = {n}, run on the library's tables for other grid speeds and N",
                f"v1 or v2 off the grid, anywhere in {span}: evaluated on demand"),
        support(Method.SAME_SURFACE, "u2",
                f"v_d optimised by (29) on PZ_alpha(v_f = {v_f:g}); stored for grid pairs v1 != v2 and N = {n}",
                f"v1 or v2 off the grid (anywhere in {span}), v1 == v2, or N != {n}: (29) solved on demand (about "
                "0.1 s; the first solve of a new N builds its solver, 1-15 s)"),
        support(Method.CONNECTING, "u3",
                f"connecting surfaces (30) chained through grid speeds (stored for grid pairs at most "
                f"{library.spec.max_jump:g} m/s apart); chain=equal uses equally spaced intermediate speeds when they "
                "are on the grid and connected, otherwise the least-J2 grid chain",
                "none: off the grid it is refused (422) with the nearest grid speeds named"),
        support(Method.BEST, "least J2 of u1, u2, u3" + (" and optimal" if optimal else ""),
                "the least J2 of ramp, same_surface, connecting" + (
                    " and the stored optimal transition (where stored; never solved on demand inside best)"
                    if optimal else "") + ", preferring plans whose constraints hold",
                f"grid speeds with v1 == v2 or N != {n} (its same-surface part is solved on demand); off the grid it "
                "is refused (422), as connecting is"),
        support(Method.OPTIMAL, "the whole transition as one NLP",
                "every transition step on its own surface with its own v_d, J2 (31) minimised over the whole "
                "transition, speeds kept in an envelope (default the library's range); "
                + (f"stored for every ordered grid pair with N = {n} and the default envelope" if optimal
                   else "this library stores none (built without --optimal)")
                + "; solved on demand from the u3 chain and from both end orbits",
                "grid speeds, " + (f"N != {n} or another envelope" if optimal else "any N")
                + ": solved on demand (tens of seconds; the first request of an N builds its solver, about 15-30 s "
                  "for N = 3); off the grid it is refused (422)"),
    ]
