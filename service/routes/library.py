"""GET /v1/library: what the loaded library was made for and what each method answers from it."""

from __future__ import annotations

import dataclasses

from fastapi import APIRouter

from gaitlib.planner import method_support

from ..deps import LibraryDep, SettingsDep
from ..schemas import LibraryPublic, MethodSupportPublic, plain

router = APIRouter(tags=["library"])


@router.get("/library", response_model=LibraryPublic, summary="The loaded orbit library")
async def read_library(library: LibraryDep, settings: SettingsDep) -> LibraryPublic:
    """Robot parameters, problem settings, speed grid, max jump, v_f, N, when and with what code it was made,
    which speeds each method answers from the library or solves on demand, and how many of its plans were
    replayed in MuJoCo and passed (``validation``; null if it was built without ``--validate``)."""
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
