"""GET /v1/health (liveness) and GET /v1/ready (the library is loaded)."""

from __future__ import annotations

from fastapi import APIRouter

from gaitlib import __version__

from ..deps import EngineDep, LibraryDep
from ..schemas import CacheStatusPublic, HealthPublic, ReadyPublic, SolverProcessPublic

router = APIRouter(tags=["health"])


@router.get("/health", response_model=HealthPublic, summary="Liveness")
async def health() -> HealthPublic:
    """The process answers. Says nothing about the library: see /v1/ready."""
    return HealthPublic(version=__version__)


@router.get("/ready", response_model=ReadyPublic, summary="Readiness")
async def ready(library: LibraryDep, engine: EngineDep) -> ReadyPublic:
    """The library is loaded and verified, so plans can be answered (library plans are composed on request in
    milliseconds: nothing is warmed up first)."""
    return ReadyPublic(ready=True, library_version=library.path.name, speeds=len(library.speeds),
                       cache=CacheStatusPublic(entries=engine.cache_entries, capacity=engine.settings.cache_size,
                                               hits=engine.hits, misses=engine.misses),
                       solvers=[SolverProcessPublic(**p) for p in engine.solver_processes()])
