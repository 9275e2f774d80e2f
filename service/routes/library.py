"""GET /v1/library: what the loaded library was made for and what each method answers from it."""

from __future__ import annotations

from fastapi import APIRouter

from gaitlib.library.reader import OrbitLibrary

from ..deps import LibraryDep, SettingsDep
from ..schemas import LibraryPublic, MethodSupportPublic, plain

router = APIRouter(tags=["library"])


def method_support(library: OrbitLibrary, max_steps: int) -> list[MethodSupportPublic]:
    """Which requests each method answers from the library and which it solves on demand (the policy of
    ``gaitlib.planner.Planner``; see ``service.engine.solved_on_demand``)."""
    grid = list(library.speeds)
    lo, hi = library.speed_range
    n, v_f = library.spec.steps, library.spec.v_f
    any_steps = list(range(1, max_steps + 1))
    span = f"[{lo:g}, {hi:g}] m/s"
    return [
        MethodSupportPublic(
            method="ramp", controller="u1", library_speeds=grid, library_steps=any_steps, on_demand=True,
            description=f"v_d ramps linearly from v1 to v2 over the N steps on PZ_alpha(v_f = {v_f:g})",
            on_demand_speeds=f"v1 or v2 off the grid, anywhere in {span}: evaluated on demand"),
        MethodSupportPublic(
            method="same_surface", controller="u2", library_speeds=grid, library_steps=[n] if n <= max_steps else [],
            on_demand=True, description=f"v_d optimised by (29) on PZ_alpha(v_f = {v_f:g}); stored for grid pairs "
                                        f"v1 != v2 and N = {n}",
            on_demand_speeds=f"v1 or v2 off the grid (anywhere in {span}), v1 == v2, or N != {n}: (29) solved on "
                             "demand (about 0.1 s; the first solve of a new N builds its solver, 1-15 s)"),
        MethodSupportPublic(
            method="connecting", controller="u3", library_speeds=grid, library_steps=any_steps, on_demand=False,
            description=f"connecting surfaces (30) chained through grid speeds (stored for grid pairs at most "
                        f"{library.spec.max_jump:g} m/s apart); chain=equal uses equally spaced intermediate "
                        "speeds when they are on the grid and connected, otherwise the least-J2 grid chain",
            on_demand_speeds="none: off the grid it is refused (422) with the nearest grid speeds named"),
        MethodSupportPublic(
            method="best", controller="least J2 of u1, u2, u3", library_speeds=grid,
            library_steps=[n] if n <= max_steps else [], on_demand=True,
            description="the least J2 of ramp, same_surface and connecting, preferring plans whose constraints hold",
            on_demand_speeds=f"grid speeds with v1 == v2 or N != {n} (its same-surface part is solved on demand); "
                             "off the grid it is refused (422), as connecting is"),
    ]


@router.get("/library", response_model=LibraryPublic, summary="The loaded orbit library")
async def read_library(library: LibraryDep, settings: SettingsDep) -> LibraryPublic:
    """Robot parameters, problem settings, speed grid, max jump, v_f, N, when and with what code it was made,
    and which speeds each method answers from the library or solves on demand."""
    s = library.summary()
    return LibraryPublic(
        version=library.path.name, created=s.get("created"), code_version=s.get("code_version"),
        schema_version=s.get("schema_version"), counts=plain(s.get("counts") or {}), speeds=list(library.speeds),
        speed_range=list(library.speed_range), max_jump=library.spec.max_jump, v_f=library.spec.v_f,
        steps=library.spec.steps, max_steps=settings.max_steps, params=plain(s["params"]),
        settings=plain(s["settings"]), options=plain(s["options"]),
        gait_status={f"{v:g}": status for v, status in library.gait_statuses().items()},
        methods=method_support(library, settings.max_steps))
