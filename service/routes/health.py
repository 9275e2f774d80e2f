"""GET/HEAD /v1/health (liveness: the process answers) and GET/HEAD /v1/ready (readiness: the library is open and
verified, and still on disk as verified; 503 with the reason otherwise)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from fastapi.responses import JSONResponse, Response

from gaitlib import __version__

from ..deps import Robots, RobotsDep, ServedDep
from ..schemas import CacheStatusPublic, HealthPublic, ReadyPublic, SolverProcessPublic

router = APIRouter(tags=["health"])

NOT_READY: dict[int | str, dict[str, Any]] = {503: {
    "model": ReadyPublic, "description": "Not ready: the served library version is gone or was changed on disk "
                                         "(reason says which); send SIGHUP to serve the library's current version"}}


@router.get("/health", response_model=HealthPublic, summary="Liveness")
async def health() -> HealthPublic:
    """The process answers (200 as long as it runs). Says nothing about the library: see /v1/ready."""
    return HealthPublic(version=__version__)


@router.head("/health", include_in_schema=False)
async def health_head() -> Response:
    """HEAD /v1/health, as load balancers probe: 200, no body."""
    return Response(status_code=200, media_type="application/json")


def _problem(robots: Robots) -> str | None:
    """None if every robot's library is served as verified, else why not (by robot when there are several)."""
    several = len(robots.entries) > 1
    problems = [f"robot {name!r}: {p}" if several else p for name, each in robots.entries.items()
                if (p := each.problem()) is not None]
    return "; ".join(problems) if problems else None


def _readiness(served: ServedDep, robots: Robots) -> ReadyPublic:
    library, engine = served.library, served.engine
    reason = _problem(robots)
    return ReadyPublic(ready=reason is None, reason=reason, library_version=library.path.name,
                       speeds=len(library.speeds),
                       cache=CacheStatusPublic(entries=engine.cache_entries, capacity=engine.settings.cache_size,
                                               hits=engine.hits, misses=engine.misses),
                       solvers=[SolverProcessPublic(**p) for p in engine.solver_processes()])


@router.get("/ready", response_model=ReadyPublic, responses=NOT_READY, summary="Readiness")
async def ready(served: ServedDep, robots: RobotsDep) -> JSONResponse:
    """200 when the library (every robot's) is open and verified and the version served is still on disk as it was
    verified
    (nothing is warmed up first: library plans are composed on request in milliseconds); 503 with ``ready``
    false and the ``reason`` when that version is gone (e.g. removed by ``precompute --keep``) or was changed,
    which the solver processes of on-demand plans would read."""
    body = _readiness(served, robots)
    return JSONResponse(body.model_dump(mode="json"), status_code=200 if body.ready else 503)


@router.head("/ready", include_in_schema=False)
async def ready_head(robots: RobotsDep) -> Response:
    """HEAD /v1/ready: the status of GET /v1/ready (200 or 503), no body."""
    return Response(status_code=200 if _problem(robots) is None else 503, media_type="application/json")
