"""Dependencies of the routes, as ``Annotated`` aliases (the objects live on ``app.state``).

They are ``async def``: FastAPI runs plain ``def`` dependencies in its thread pool, a hop that cost a cached
plan about a third of its time.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from gaitlib.library.reader import OrbitLibrary

from .config import ServiceSettings
from .engine import PlanEngine
from .served import ServedLibrary
from .validation import ReplayPool

__all__ = ["LibraryDep", "SettingsDep", "EngineDep", "ReplaysDep", "ServedDep", "get_library", "get_settings",
           "get_engine", "get_replays", "get_served"]


async def get_library(request: Request) -> OrbitLibrary:
    """The orbit library served (loaded and verified at start-up, or by the last reload: service.served)."""
    return request.app.state.served.library  # type: ignore[no-any-return]


async def get_settings(request: Request) -> ServiceSettings:
    """The service's settings."""
    return request.app.state.settings  # type: ignore[no-any-return]


async def get_engine(request: Request) -> PlanEngine:
    """The plan engine (cache and worker pools) of the library this process serves."""
    return request.app.state.served.engine  # type: ignore[no-any-return]


async def get_served(request: Request) -> ServedLibrary:
    """The served library, its engine and its readiness."""
    return request.app.state.served  # type: ignore[no-any-return]


async def get_replays(request: Request) -> ReplayPool:
    """The pool of MuJoCo replays (POST /v1/plans/validate) of this process."""
    return request.app.state.replays  # type: ignore[no-any-return]


LibraryDep = Annotated[OrbitLibrary, Depends(get_library)]
SettingsDep = Annotated[ServiceSettings, Depends(get_settings)]
EngineDep = Annotated[PlanEngine, Depends(get_engine)]
ReplaysDep = Annotated[ReplayPool, Depends(get_replays)]
ServedDep = Annotated[ServedLibrary, Depends(get_served)]
