"""POST /v1/plans/validate: walk a plan in MuJoCo under its controller and answer the verdict."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import APIRouter, FastAPI

from gaitlib.commands import parse_plan

from ..deps import LibraryDep, ReplaysDep
from ..errors import error_responses
from ..schemas import ValidateRequest, VerdictPublic, plain
from ..validation import ReplayPool


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """The replay pool lives as long as the service (its worker processes start with the first replay)."""
    app.state.replays = ReplayPool(app.state.settings)
    try:
        yield
    finally:
        await app.state.replays.close()


router = APIRouter(tags=["plans"], lifespan=lifespan)


@router.post("/plans/validate", response_model=VerdictPublic, responses=error_responses(400, 413, 415, 422, 503, 504),
             summary="Walk a plan in MuJoCo")
async def validate_plan(body: ValidateRequest, library: LibraryDep, replays: ReplaysDep) -> VerdictPublic:
    """Replay the plan's N + 2 steps and then ``steps`` steps of its final orbit in MuJoCo (an independent
    engine with real contact: box feet on a solid floor), the controller (17) computed from the measured
    state, the step switching at the real touch-down; answer each step's duration, effort and post-impact
    speed against the prediction, stance-foot pitch and slip, friction ratio and centre of pressure.

    A plan that falls is a verdict (``fell``: true, ``reason`` says how), not an error. A malformed plan, or a
    plan for other robot parameters than the library's, is refused (422 naming what is wrong). Replays run in
    worker processes, bounded like on-demand solves (503/504 with Retry-After).
    """
    plan = parse_plan(body.plan, library.params, source="plan",
                      remedy="this service validates plans for its library's robot (GET /v1/library: params)")
    verdict = await replays.validate(plan, len(plan.steps) + body.steps)
    return VerdictPublic.model_validate(plain(verdict))
