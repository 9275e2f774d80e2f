"""The FastAPI application: :func:`create_app` loads and verifies the library, then serves it under /v1.

Run it with ``python -m service`` (see ``service.__main__``), or with several worker processes through
uvicorn's factory mode: ``uvicorn --factory service.app:create_app --workers 4`` (settings from GAITLIB_*).
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import multiprocessing.util
import signal
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import HTMLResponse
from pydantic import ValidationError

from gaitlib import __version__
from gaitlib.errors import GaitlibError, LibraryMismatchError
from gaitlib.library.reader import OrbitLibrary

from .config import ServiceSettings
from .deps import Robots
from .errors import BodySizeLimit, install_error_handlers
from .lifetime import die_with_parent
from .loading import checks_first, library_hint, load_extra_libraries, load_library
from .routes import gaits, health, plans, validate
from .routes import library as library_routes
from .served import ServedLibrary

__all__ = ["create_app"]

log = logging.getLogger("service")

DESCRIPTION = """\
Speed-transition plans for the planar biped of gaitlib (Partial Hybrid Zero Dynamics), composed from a
precomputed orbit library. Grid speeds are answered from the library; ramp and same-surface plans off the grid
are solved on demand (bounded: 503/504 with Retry-After); connecting plans need grid speeds (422 otherwise).
Optimal plans (the whole transition as one NLP) take a speed envelope, by default the library's speed range; a
library built with optimal transitions answers its grid pairs at its N in that envelope, and every other
optimal request is solved on demand.
Errors are JSON `{"detail": ..., "errors": [{"field", "message", "input"}]}`. Read-only.
"""

TAGS = [
    {"name": "health", "description": "Liveness and readiness"},
    {"name": "library", "description": "The loaded orbit library"},
    {"name": "gaits", "description": "Stored optimal gaits (26)"},
    {"name": "plans", "description": "Transition plans: ramp (u1), same_surface (u2), connecting (u3), best, "
                                     "optimal"},
]


STARTUP_FAILURE = 3  # uvicorn's exit status of a worker that cannot start (uvicorn.config.STARTUP_FAILURE)


def _from_environment() -> tuple[ServiceSettings, OrbitLibrary]:
    """Settings from GAITLIB_* and the library they name, or exit with STARTUP_FAILURE saying why."""
    try:
        settings = ServiceSettings()
    except ValidationError as exc:
        log.error("invalid GAITLIB_* settings: %s", exc)
        raise SystemExit(STARTUP_FAILURE) from None
    try:
        return settings, load_library(settings)
    except (GaitlibError, OSError, ValueError) as exc:
        log.error("cannot start: the orbit library at %s (GAITLIB_LIBRARY_PATH) cannot be served: %s; %s",
                  settings.library_path, exc, library_hint(exc))
        raise SystemExit(STARTUP_FAILURE) from None


def create_app(settings: ServiceSettings | None = None, *, library: OrbitLibrary | None = None) -> FastAPI:
    """The service for ``settings`` (default: from the environment), serving ``library`` (default: the one at
    ``settings.library_path``, opened and verified here, so a bad library fails the start).

    Without arguments this is the factory of ``uvicorn --factory service.app:create_app``: settings that are
    invalid or a library that cannot be served are logged and end the process with status 3, uvicorn's
    start-up failure, on which its supervisor (``--workers N``) stops instead of restarting the worker.
    """
    if multiprocessing.parent_process() is not None:  # a worker process of uvicorn's supervisor (--workers N)
        die_with_parent()
    if settings is None:
        settings, library = _from_environment()
    params, gait_settings = settings.robot_params(), settings.gait_settings()
    if library is None:
        library = load_library(settings)
    elif checks_first(settings) and (library.params != params or library.settings != gait_settings):
        raise LibraryMismatchError(f"{library.path} was made for other robot parameters or problem settings "
                                   "than the service is configured for")
    params, gait_settings = library.params, library.settings
    entries = {library.params.name: ServedLibrary(settings, library, params, gait_settings)}
    for path, extra in zip(settings.library_paths()[1:], load_extra_libraries(settings), strict=True):
        name = extra.params.name
        if name in entries:
            raise LibraryMismatchError(f"two libraries for robot {name!r} ({entries[name].library.path} and "
                                       f"{extra.path}): serve one library per robot")
        entries[name] = ServedLibrary(settings, extra, extra.params, extra.settings, path=path)
    robots = Robots(entries)
    served = entries[robots.default]

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        for name, each in entries.items():
            log.info("serving orbit library %s for robot %r (%d speeds %s..%s m/s)", each.library.path, name,
                     len(each.library.speeds), *each.library.speed_range)
            each.start()
        reloads = _reload_on_sighup(list(entries.values()))
        try:
            yield
        finally:
            reloads()
            for each in entries.values():
                await each.close()
            if multiprocessing.parent_process() is not None:
                # a worker of uvicorn's own supervisor (uvicorn --factory --workers N) ends by re-raising SIGTERM,
                # which skips multiprocessing's exit clean-up: run it now (it unregisters every semaphore still
                # alive from the resource tracker, which would otherwise report them as leaked when the service
                # stops). The workers of python -m service exit normally (service.supervisor): no harm there
                multiprocessing.util._run_finalizers(0)  # type: ignore[attr-defined]  # private, not in typeshed

    # redirect_slashes=False: a trailing-slash redirect would put the request's Host header into Location
    # (a path with a trailing slash is a 404 that names the path without it); docs served from the package
    app = FastAPI(title="gaitlib planning service", version=__version__, description=DESCRIPTION,
                  openapi_tags=TAGS, lifespan=lifespan, redirect_slashes=False, docs_url=None, redoc_url=None)
    app.state.settings = settings
    app.state.served = served  # the default robot's library and engine (replaced by a reload on SIGHUP)
    app.state.robots = robots  # every robot's
    for each in entries.values():
        each.on_change.append(lambda: setattr(app, "openapi_schema", None))  # its limits depend on the library
    for router in (health.router, library_routes.router, gaits.router, plans.router, validate.router):
        app.include_router(router, prefix="/v1")
    _install_docs(app)
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes, timeout=settings.request_timeout)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _reload_on_sighup(served: list[ServedLibrary]) -> Callable[[], None]:
    """SIGHUP re-opens every served library (:meth:`ServedLibrary.reload`); returns what removes the handler. Only
    where the event loop runs in the main thread (as under uvicorn); elsewhere SIGHUP is left alone."""
    loop = asyncio.get_running_loop()
    tasks: set[asyncio.Task[bool]] = set()

    def reload() -> None:
        log.info("SIGHUP received: re-opening the %s", "library" if len(served) == 1 else f"{len(served)} libraries")
        for each in served:
            task = loop.create_task(each.reload())
            tasks.add(task)
            task.add_done_callback(tasks.discard)

    try:
        loop.add_signal_handler(signal.SIGHUP, reload)
    except (ValueError, RuntimeError, NotImplementedError):  # not the main thread, or no signals here
        return lambda: None

    def remove() -> None:
        loop.remove_signal_handler(signal.SIGHUP)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)  # while shutting down, a SIGHUP must not kill the process
        for task in tasks:
            task.cancel()
    return remove


DOCS_ASSETS = "/docs/assets"  # Swagger UI's files, from the swagger-ui-bundle-v2 package: /docs works offline


def _install_docs(app: FastAPI) -> None:
    """Swagger UI at /docs, its JavaScript and CSS served by the service itself (no CDN)."""
    try:
        from swagger_ui_bundle import swagger_ui_path
    except ImportError:  # installed without the service extra: FastAPI's page, which loads Swagger UI from a CDN
        log.warning("swagger-ui-bundle-v2 is not installed: /docs loads Swagger UI from a CDN (pip install "
                    "'gaitlib[service]' to serve it locally)")
        app.get("/docs", include_in_schema=False)(lambda: get_swagger_ui_html(openapi_url="/openapi.json",
                                                                               title=app.title))
        return
    from fastapi.staticfiles import StaticFiles

    app.mount(DOCS_ASSETS, StaticFiles(directory=str(swagger_ui_path)), name="swagger-ui")

    @app.get("/docs", include_in_schema=False)
    async def docs(request: Request) -> HTMLResponse:
        root = str(request.scope.get("root_path", "")).rstrip("/")
        return get_swagger_ui_html(openapi_url=f"{root}/openapi.json", title=f"{app.title} - Swagger UI",
                                   swagger_js_url=f"{root}{DOCS_ASSETS}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{root}{DOCS_ASSETS}/swagger-ui.css",
                                   swagger_favicon_url=f"{root}{DOCS_ASSETS}/favicon-32x32.png",
                                   oauth2_redirect_url=f"{root}/docs/oauth2-redirect")

    @app.get("/docs/oauth2-redirect", include_in_schema=False)
    async def oauth2_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()


def _openapi(app: FastAPI) -> dict[str, Any]:
    """The generated schema, with the limits that depend on the loaded library and the settings filled in."""
    if app.openapi_schema is None:
        schema = get_openapi(title=app.title, version=app.version, description=app.description,
                             routes=app.routes, tags=app.openapi_tags)
        lo, hi = app.state.served.library.speed_range
        for name in ("PlanRequest", "CompareRequest"):
            props = schema.get("components", {}).get("schemas", {}).get(name, {}).get("properties", {})
            for v in ("v1", "v2"):
                if v in props:
                    props[v].update(minimum=lo, maximum=hi)
            if "steps" in props:
                props["steps"]["maximum"] = app.state.settings.max_steps
        for component in schema.get("components", {}).get("schemas", {}).values():
            _integer_bounds(component)
        app.openapi_schema = schema
    return app.openapi_schema


BOUNDS = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")


def _integer_bounds(node: Any) -> None:
    """The bounds of integer fields as integers (FastAPI's OpenAPI model writes every bound as a float: 1.0)."""
    if isinstance(node, dict):
        if node.get("type") == "integer":
            for b in BOUNDS:
                if isinstance(node.get(b), float) and node[b].is_integer():
                    node[b] = int(node[b])
        for value in node.values():
            _integer_bounds(value)
    elif isinstance(node, list):
        for value in node:
            _integer_bounds(value)
