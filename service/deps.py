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

__all__ = ["LibraryDep", "SettingsDep", "EngineDep", "ReplaysDep", "ServedDep", "RobotsDep", "Robots", "get_library",
           "get_settings", "get_engine", "get_replays", "get_served", "get_robots"]


class Robots:
    """The robots served, by name, each with its :class:`~service.served.ServedLibrary` (library, plan engine,
    readiness); the first is the default one."""

    def __init__(self, entries: dict[str, ServedLibrary]) -> None:
        self.entries = entries
        self.default = next(iter(entries))

    def names(self) -> list[str]:
        return list(self.entries)

    def served(self, robot: str | None) -> ServedLibrary:
        """The served library of ``robot`` (None: the only one); a 422 naming the robots otherwise."""
        from gaitlib.errors import InvalidInputError

        if robot is None:
            if len(self.entries) > 1:
                raise InvalidInputError(f"robot: this service serves {len(self.entries)} robots, name one of "
                                        f"{self.names()}")
            return self.entries[self.default]
        if robot not in self.entries:
            raise InvalidInputError(f"robot must be one of {self.names()}, got {robot!r}")
        return self.entries[robot]

    def library(self, robot: str | None) -> OrbitLibrary:
        return self.served(robot).library

    def engine(self, robot: str | None) -> PlanEngine:
        return self.served(robot).engine


async def get_library(request: Request) -> OrbitLibrary:
    """The orbit library served (loaded and verified at start-up, or by the last reload: service.served)."""
    return request.app.state.served.library


async def get_settings(request: Request) -> ServiceSettings:
    """The service's settings."""
    return request.app.state.settings


async def get_engine(request: Request) -> PlanEngine:
    """The plan engine (cache and worker pools) of the library this process serves."""
    return request.app.state.served.engine


async def get_served(request: Request) -> ServedLibrary:
    """The served library, its engine and its readiness."""
    return request.app.state.served


async def get_replays(request: Request) -> ReplayPool:
    """The pool of MuJoCo replays (POST /v1/plans/validate) of this process."""
    return request.app.state.replays


async def get_robots(request: Request) -> Robots:
    """The robots served (one library and engine each)."""
    return request.app.state.robots


LibraryDep = Annotated[OrbitLibrary, Depends(get_library)]
RobotsDep = Annotated[Robots, Depends(get_robots)]
SettingsDep = Annotated[ServiceSettings, Depends(get_settings)]
EngineDep = Annotated[PlanEngine, Depends(get_engine)]
ReplaysDep = Annotated[ReplayPool, Depends(get_replays)]
ServedDep = Annotated[ServedLibrary, Depends(get_served)]
