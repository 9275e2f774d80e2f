"""POST /v1/plans (one transition plan) and POST /v1/compare (every method side by side)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from gaitlib.errors import EntryNotFoundError, InvalidInputError
from gaitlib.limits import Method
from gaitlib.routing import Source
from gaitlib.transitions.plans import improvement

from ..deps import RobotsDep
from ..errors import error_responses
from ..schemas import ComparePublic, CompareRequest, MethodComparisonPublic, PlanPublic, PlanRequest, plain

router = APIRouter(tags=["plans"])

PLAN_ERRORS = error_responses(400, 404, 413, 415, 422, 503, 504)
COMPARED = (Method.RAMP, Method.SAME_SURFACE, Method.CONNECTING, Method.OPTIMAL, Method.BEST)


@router.post("/plans", response_model=PlanPublic, responses=PLAN_ERRORS, summary="Plan a speed transition")
async def create_plan(body: PlanRequest, robots: RobotsDep) -> Response:
    """Per-step controller parameters (surface alpha 4 x 7 with z1+ and z1-, epsilon, the v_d profile) and
    predictions (duration, step length, effort, z2+ and z2-), the predicted J2 (31) with its per-step parts,
    the method and chain used, and whether every constraint holds.

    Grid speeds are answered from the library (cached); ramp and same_surface off the grid are solved on
    demand (bounded in time and concurrency: 503/504 with Retry-After); connecting off the grid is refused (422).
    optimal takes an ``envelope`` [lo, hi] (default: the library's speed range; another method given one is a
    422): a library built with optimal transitions answers its grid pairs at its N in its own envelope, and every
    other optimal request is solved on demand. The plan's ``envelope`` says which envelope was used.

    ``from_state`` re-plans the plan's steps from a measured post-impact state on (``{step, z2_plus}`` or
    ``{step, q, dq}``): same_surface solves (29) again on demand, ramp re-ramps on the library's tables; a state off
    the surface, a step outside [1, N] or another method is a 422 naming the field and the limit.
    """
    engine = robots.engine(body.robot)
    state = body.from_state.model_dump(exclude_none=True) if body.from_state is not None else None
    entry = await engine.plan(body.v1, body.v2, steps=body.steps, method=body.method, chain=body.chain,
                              envelope=body.envelope, from_state=state)
    return Response(content=entry.body, media_type="application/json")


@router.post("/compare", response_model=ComparePublic, responses=PLAN_ERRORS, summary="Compare every method")
async def compare(body: CompareRequest, robots: RobotsDep) -> ComparePublic:
    """ramp (u1), same_surface (u2), connecting (u3), optimal and best for one transition, with the seed's
    improvement percentages 100 (J2(u1) - J2(u2)) / J2(u1) and 100 (J2(u2) - J2(u3)) / J2(u2). A method that
    cannot plan it (connecting off the grid) is listed as unavailable with the reason. optimal is read where the
    library stores it (its grid pairs at its N, in its envelope) and never solved on demand inside a comparison
    (POST /v1/plans does that); best weighs it where stored. A comparison takes no envelope."""
    engine = robots.engine(body.robot)
    engine.request(body.v1, body.v2, steps=body.steps)  # the speeds and steps, judged once for every method
    rows: list[MethodComparisonPublic] = []
    J2: dict[str, float | None] = {}
    lib = engine.planner.library
    for method in COMPARED:  # one after the other: an on-demand slot is enough for all of them
        asked = engine.request(body.v1, body.v2, steps=body.steps, method=method)
        composed = engine.planner.route(asked).source in (Source.STORED, Source.TABLES)
        if method == Method.OPTIMAL and not composed:
            stored = f"at N = {lib.spec.steps}" if lib is not None and lib.spec.optimal else "(built without --optimal)"
            rows.append(MethodComparisonPublic(method=method, available=False, reason=(
                f"the library stores optimal transitions only between grid speeds {stored}; a comparison does not "
                f"solve one on demand: POST /v1/plans with method optimal does")))
            J2[method] = None
            continue
        try:
            p = (await engine.answer(asked)).plan
        except (InvalidInputError, EntryNotFoundError) as exc:
            reason = str(exc.args[0]) if isinstance(exc, EntryNotFoundError) and exc.args else str(exc)
            rows.append(MethodComparisonPublic(method=method, available=False, reason=reason))
            J2[method] = None
            continue
        J2[method] = p.J2
        rows.append(MethodComparisonPublic(
            method=method, available=True, chosen_method=p.method, chain=p.chain, J2=p.J2, ok=p.ok,
            violations=p.violations, warnings=p.warnings, status=p.status,
            final_orbit_residual=p.final_orbit_residual, intermediate_speeds=p.intermediate_speeds,
            distance=p.distance, duration=p.duration, source=p.source))

    def pct(before: float | None, after: float | None) -> float | None:
        if before is None or after is None or before == 0:
            return None
        return plain(improvement(before, after))

    return ComparePublic(v1=body.v1, v2=body.v2, steps=body.steps, methods=rows,
                         improvement_u2_percent=pct(J2["ramp"], J2["same_surface"]),
                         improvement_u3_percent=pct(J2["same_surface"], J2["connecting"]))
