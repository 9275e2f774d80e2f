"""The library a service process serves, whether it is ready, and re-opening a newer version on SIGHUP.

What the service answers from the library it composes from what it read and verified at start-up (held in
memory: :meth:`gaitlib.library.OrbitLibrary.open`), so those answers stay right whatever happens on disk. The
solver processes of on-demand requests open the version from disk, though, each time one starts; so the service
is *ready* only while the version it serves is still on disk as it was verified
(:meth:`~gaitlib.library.OrbitLibrary.disk_problem`). When it is gone (``precompute --keep 1`` removes the versions
it does not keep, the served one among them once a newer one is published) or was changed, ``/v1/ready`` is a 503
saying so, and on-demand requests are answered at once with a 503 giving the same reason instead of starting
solver processes that cannot open it.

SIGHUP (:meth:`ServedLibrary.reload`) opens the configured library again: its ``current`` version now (for a
library directory), verified in full like at start-up, for the same robot parameters and problem settings. If it
verifies, the service serves it from then on (a new plan cache and new solver processes; the old ones finish the
on-demand solves they are running, then stop); if it does not, the service goes on serving what it served, and
says why the reload failed in the log and, while it is not ready, in ``/v1/ready``.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from pathlib import Path

from gaitlib.errors import GaitlibError
from gaitlib.library.reader import OrbitLibrary
from gaitlib.parameters import BipedParams
from gaitlib.settings import GaitSettings

from .config import ServiceSettings
from .engine import PlanEngine
from .loading import RELOAD_HINT, load_library

__all__ = ["ServedLibrary", "RELOAD_HINT"]

log = logging.getLogger("service")



class ServedLibrary:
    """The library and the plan engine of one service process (one instance per process; event loop only)."""

    def __init__(self, settings: ServiceSettings, library: OrbitLibrary, params: BipedParams,
                 gait_settings: GaitSettings, path: Path | None = None) -> None:
        self.settings = settings
        self.path = path  # None: the configured first library (load_library); else another robot's library
        self.params = params
        self.gait_settings = gait_settings
        self.library = library
        self.engine = PlanEngine(library, settings, params, gait_settings)
        self.reload_error: str | None = None  # why the last reload failed (None: it did not, or none was asked)
        self.on_change: list[Callable[[], None]] = []  # called when another version is served
        self._lock: asyncio.Lock | None = None
        self._retiring: dict[asyncio.Task[None], PlanEngine] = {}  # replaced engines finishing their solves

    def problem(self) -> str | None:
        """None if the service is ready (the served version is on disk as verified), else why not."""
        problem = self.library.disk_problem()
        if problem is None:
            return None
        failed = f"; the last reload failed: {self.reload_error}" if self.reload_error else ""
        return f"{problem}{failed}; {RELOAD_HINT}"

    def start(self) -> None:
        """Open for requests (from inside the running event loop)."""
        self.engine.start()

    async def reload(self) -> bool:
        """Open the configured library again, verified, and serve it (see the module's docstring); True if the
        service now serves a verified version that is on disk (the new one, or the same one still intact)."""
        if self._lock is None:
            self._lock = asyncio.Lock()
        async with self._lock:

            t0 = time.perf_counter()
            where = self.path or self.settings.library_path
            log.info("reloading: opening and verifying the orbit library at %s", where)
            try:
                if self.path is None:
                    new = await asyncio.to_thread(load_library, self.settings)
                else:  # another robot's library: the same robot and settings again
                    new = await asyncio.to_thread(OrbitLibrary.open, self.path, params=self.params,
                                                  settings=self.gait_settings, lazy=True)
            except (GaitlibError, OSError, ValueError) as exc:
                self.reload_error = f"{where}: {exc}"
                log.error("reload failed, still serving version %s (%s): the library at %s cannot be served: %s",
                          self.library.path.name, "intact" if self.library.disk_problem() is None else
                          "no longer intact on disk", where, exc)
                return False
            self.reload_error = None
            if new.path == self.library.path and self.library.disk_problem() is None:
                log.info("reload: version %s is still the current one, and intact: nothing to change",
                         new.path.name)
                return True
            old, self.library = self.engine, new
            self.engine = PlanEngine(new, self.settings, self.params, self.gait_settings)
            self.engine.start()
            for callback in self.on_change:
                callback()
            task = asyncio.get_running_loop().create_task(self._retire(old))
            self._retiring[task] = old
            task.add_done_callback(lambda t: self._retiring.pop(t, None))
            log.info("reload: now serving library version %s (verified in %.1f s; was %s)", new.path.name,
                     time.perf_counter() - t0, old.library.path.name)
            return True

    async def _retire(self, engine: PlanEngine) -> None:
        """Stop a replaced engine once the on-demand solves it runs are done (within their time limit)."""
        await engine.drain(self.settings.solve_timeout + self.settings.build_timeout)
        await engine.close()

    async def close(self) -> None:
        """Stop every engine's worker processes (the served one and any being retired)."""
        retiring = dict(self._retiring)
        for task in retiring:
            task.cancel()
        await asyncio.gather(*retiring, return_exceptions=True)
        for engine in (*retiring.values(), self.engine):
            await engine.close()
