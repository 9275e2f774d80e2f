"""GET /v1/library: what the loaded library was made for and what each method answers from it."""

from __future__ import annotations

import dataclasses
from typing import Annotated

from fastapi import APIRouter, Query

from gaitlib.planner import method_support

from ..deps import RobotsDep, SettingsDep
from ..errors import error_responses
from ..schemas import LibraryPublic, MethodSupportPublic, RobotPublic, RobotsPublic, plain

router = APIRouter(tags=["library"])


RobotQuery = Annotated[str | None, Query(description="the robot (GET /v1/robots); default: the only one")]


@router.get("/robots", response_model=RobotsPublic, summary="The robots served")
async def read_robots(robots: RobotsDep) -> RobotsPublic:
    """Every robot the service serves, by name, with its structure, torque limits and its library's version and
    speed range; a request's ``robot`` names one of them."""
    out = []
    for name in robots.names():
        lib = robots.library(name)
        p = lib.params
        out.append(RobotPublic(name=name, default=name == robots.default and len(robots.names()) == 1, nq=p.nq,
                               torso=p.has_torso, outputs=p.n_outputs, total_mass=p.total_mass,
                               torque_limits={k: getattr(p, f"{k}_torque_limit") for k in ("hip", "knee", "ankle")},
                               library_version=lib.path.name, speed_range=list(lib.speed_range)))
    return RobotsPublic(robots=out)


@router.get("/library", response_model=LibraryPublic, responses=error_responses(422),
            summary="The loaded orbit library")
async def read_library(robots: RobotsDep, settings: SettingsDep, robot: RobotQuery = None) -> LibraryPublic:
    """Robot parameters, problem settings, speed grid, max jump, v_f, N, when and with what code it was made,
    which speeds each method answers from the library or solves on demand, and how many of its plans were
    replayed in MuJoCo and passed (``validation``; null if it was built without ``--validate``). ``robot``: whose
    library (GET /v1/robots), needed when the service serves several."""
    library = robots.library(robot)
    s = library.summary()
    return LibraryPublic(
        version=library.path.name, created=s.get("created"), code_version=s.get("code_version"),
        schema_version=s.get("schema_version"), counts=plain(s.get("counts") or {}), speeds=list(library.speeds),
        speed_range=list(library.speed_range), max_jump=library.spec.max_jump, v_f=library.spec.v_f,
        steps=library.spec.steps, max_steps=settings.max_steps, params=plain(s["params"]),
        settings=plain(s["settings"]), options=plain(s["options"]),
        gait_status={f"{v:g}": status for v, status in library.gait_statuses().items()},
        methods=[MethodSupportPublic(**dataclasses.asdict(m)) for m in method_support(library, settings.max_steps)],
        validation=plain(library.validation_summary()))
