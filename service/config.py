"""Service settings, read from the environment (prefix ``GAITLIB_``) or given on the command line.

Every field below is also an environment variable: ``library_path`` is ``GAITLIB_LIBRARY_PATH``,
``max_concurrent_solves`` is ``GAITLIB_MAX_CONCURRENT_SOLVES`` and so on.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from pydantic import Field, ValidationInfo, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from gaitlib.library.reader import default_library_path
from gaitlib.library.root import LibraryRoot
from gaitlib.limits import MAX_STEPS
from gaitlib.parameters import BipedParams
from gaitlib.settings import GaitSettings

from .protocol import REQUEST_TIMEOUT

__all__ = ["ServiceSettings", "REMOVED"]


def _expand(path: Path) -> list[Path]:
    """``path`` if it is a library (or does not exist: opening it says why), else the libraries inside it."""
    if not path.is_dir() or LibraryRoot(path).is_library():
        return [path]
    inside = sorted(p for p in path.iterdir() if p.is_dir() and LibraryRoot(p).is_library())
    return inside or [path]


SHUTDOWN_TIMEOUT = 20  # [s] default grace period at shutdown: within the 30 s orchestrators commonly allow
#: Settings removed in 0.3.0, by environment variable, with their flag (deprecated, without effect, since the
#: start-up warm-up was removed: library plans take milliseconds). A flag is a usage error; a variable is ignored
#: with a warning (:meth:`ServiceSettings.removed_set`).
REMOVED = {"GAITLIB_WARM_CACHE": "--no-warm-cache", "GAITLIB_WARM_BUDGET": "--warm-budget"}


class ServiceSettings(BaseSettings):
    """How the service runs and what it serves.

    Attributes:
        library_path: the orbit library (a library directory or one version directory); default: the
            library shipped inside the package. A folder holding libraries serves each of them.
        extra_libraries: more libraries, each for its own robot (``--library`` given more than once; env
            ``GAITLIB_EXTRA_LIBRARIES`` as a JSON list); each is verified, and a request names its robot.
        params_file: JSON robot parameters (``BipedParams.to_file``) the library must have been made for;
            default: the default robot of docs/design.md.
        settings_file: JSON problem settings (``GaitSettings.to_dict``) the library must have been made for;
            default: the default problem.
        host, port: where to listen.
        workers: uvicorn worker processes (each loads the library and keeps its own plan cache).
        max_concurrent_solves: on-demand solves running at once per worker process; beyond it 503.
        solve_timeout: seconds a request waits for a plan before 504 [s].
        solver_cache: built solvers of each kind, (29) and the optimal transition (one per number of steps N),
            kept in each solver process, the least recently used evicted before another is built. A (29) solver
            is a few MB and builds in under 0.1 s (its step Functions are shared by every N); an optimal one takes
            about 30 MB per step (320 MB for N = 10) and 10-45 s to build. With the default of 1 a solver process
            stays under 0.6 GB for any N <= 10 of any method (benchmarks/bench_solver_memory.py); a larger cache
            saves the optimal rebuilds of requests that alternate N, at about 0.3 GB more per solver held.
        build_timeout: added to ``solve_timeout`` while a solver process may still have to build the solver of
            the request's N (it has not answered for that N since it started, or evicted it): a (29) solver builds
            in under 0.1 s (the first on a machine compiles its step's derivatives once, 1-2.5 min, cached on disk),
            an optimal one in 3 s (N = 1) to 45 s (N = 10) on a loaded 2-core machine [s].
        max_body_bytes: largest request body accepted; beyond it 413.
        request_timeout: seconds a client has to send a request's head (from the connection's opening or the
            previous response; beyond it 408 and the connection is closed, see :mod:`service.protocol`) and
            then its body (beyond it 408) [s].
        max_steps: largest number of transition steps a request may ask for.
        cache_size: plans kept in the per-process LRU cache.
        shutdown_timeout: on SIGTERM/SIGINT, the seconds the requests in flight have to finish (new connections are
            refused at once); then they are cancelled and the worker processes stopped [s].
        retry_after: the Retry-After of a 503/504 [s].
        log_level: uvicorn's log level.
    """

    model_config = SettingsConfigDict(env_prefix="GAITLIB_", extra="ignore", frozen=True)

    library_path: Path = Field(default_factory=default_library_path)
    extra_libraries: tuple[Path, ...] = ()
    params_file: Path | None = None
    settings_file: Path | None = None
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    workers: int = Field(default=1, ge=1, le=64)
    max_concurrent_solves: int = Field(default=2, ge=1, le=64)
    solve_timeout: float = Field(default=5.0, gt=0, le=3600)
    solver_cache: int = Field(default=1, ge=1, le=MAX_STEPS)
    build_timeout: float = Field(default=60.0, ge=0, le=3600)
    max_body_bytes: int = Field(default=16 * 1024, ge=64, le=16 * 1024 * 1024)
    request_timeout: float = Field(default=REQUEST_TIMEOUT, gt=0, le=3600)
    max_steps: int = Field(default=MAX_STEPS, ge=1, le=MAX_STEPS)
    cache_size: int = Field(default=4096, ge=0, le=1_000_000)
    shutdown_timeout: int = Field(default=SHUTDOWN_TIMEOUT, ge=1, le=3600)
    retry_after: int = Field(default=1, ge=1, le=600)
    log_level: str = "info"

    @field_validator("params_file", "settings_file")
    @classmethod
    def _readable(cls, path: Path | None, info: ValidationInfo) -> Path | None:
        """The file is read now, so that a missing or bad one is a settings error (exit status 2) naming it,
        not a library that seems not to match."""
        if path is None:
            return None
        params = info.field_name == "params_file"
        what = "robot parameters (BipedParams JSON)" if params else "problem settings (GaitSettings JSON)"
        try:
            if params:
                BipedParams.from_file(path)
            else:
                GaitSettings.from_dict(json.loads(Path(path).read_text()))
        except FileNotFoundError:
            raise ValueError(f"no such file: {str(path)!r} (it should hold the {what})") from None
        except (OSError, ValueError, TypeError, AttributeError) as exc:  # unreadable, bad JSON, unknown fields
            raise ValueError(f"cannot read the {what} from {str(path)!r}: {exc}") from None
        return path

    def library_paths(self) -> list[Path]:
        """Every library to serve, the first one the default robot's: ``library_path`` then ``extra_libraries``,
        a folder that holds libraries (no ``current`` and no manifest of its own) standing for all of them."""
        out: list[Path] = []
        for path in (self.library_path, *self.extra_libraries):
            out += _expand(Path(path))
        return out

    @staticmethod
    def removed_set(environ: Mapping[str, str]) -> list[str]:
        """The removed settings (:data:`REMOVED`) that ``environ`` still sets: they are ignored."""
        return sorted(name for name in REMOVED if name in environ)

    def robot_params(self) -> BipedParams:
        """The robot parameters the library must match."""
        return BipedParams.from_file(self.params_file) if self.params_file else BipedParams()

    def gait_settings(self) -> GaitSettings:
        """The problem settings the library must match."""
        if self.settings_file is None:
            return GaitSettings()
        settings: GaitSettings = GaitSettings.from_dict(json.loads(Path(self.settings_file).read_text()))
        return settings

    def to_env(self) -> dict[str, str]:
        """These settings as ``GAITLIB_*`` environment variables (for worker processes started by uvicorn)."""
        out = {}
        for name, value in self.model_dump().items():
            if value is None:
                continue
            if isinstance(value, (tuple, list)):  # a complex field: pydantic-settings reads it as JSON
                out[f"GAITLIB_{name.upper()}"] = json.dumps([str(v) for v in value])
            else:
                out[f"GAITLIB_{name.upper()}"] = str(value).lower() if isinstance(value, bool) else str(value)
        return out
