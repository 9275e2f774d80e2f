"""GET /v1/gaits/{speed}: the stored optimal gait alpha(v) of (26) at one grid speed."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query

from gaitlib.errors import EntryNotFoundError

from ..deps import RobotsDep
from ..errors import error_responses
from ..schemas import GaitPublic, plain

router = APIRouter(tags=["gaits"])


@router.get("/gaits/{speed}", response_model=GaitPublic, responses=error_responses(404, 422),
            summary="The optimal gait at a grid speed")
async def read_gait(speed: Annotated[float, Path(allow_inf_nan=False, description="a grid speed [m/s]",
                                                 examples=[0.3])],
                    robots: RobotsDep,
                    robot: Annotated[str | None, Query(description="the robot (GET /v1/robots)")] = None
                    ) -> GaitPublic:
    """alpha (4 x 7), z1+, z1-, period, step length, J1, stability multiplier and solver status of the stored
    gait. A speed off the grid is a 404 naming the nearest grid speeds."""
    library = robots.library(robot)
    if not library.on_grid(speed):
        a, b = library.nearest_grid_speeds(speed)
        near = f"{a:g} m/s" if a == b else f"{a:g} and {b:g} m/s"
        raise EntryNotFoundError(f"no gait at {speed:g} m/s: it is off the library's grid; nearest grid speeds: "
                                 f"{near} (grid: {', '.join(f'{v:g}' for v in library.speeds)} m/s)")
    g = library.gait(speed)  # EntryNotFoundError if its solve failed when the library was made
    return GaitPublic(speed=g.speed, alpha=plain(g.alpha), z1_plus=g.z1_plus, z1_minus=g.z1_minus,
                      z2_plus=plain(g.z2_plus), period=plain(g.period), step_length=g.step_length, J1=plain(g.J1),
                      multiplier=plain(g.multiplier), status=g.status, iterations=g.iterations,
                      margins=plain(g.margins))
