"""Plans for the service: a bounded LRU cache in front of the planner and of a pool of solver processes.

- Plans the library answers (grid speeds) are composed by ``gaitlib.planner.Planner`` in the service process
  itself, on request: composing reads the library's stored plans and runs its tabulated surfaces
  (:mod:`gaitlib.transitions.tables`), a few milliseconds and no CasADi, so there is no queue, no time limit
  and no warm-up (a library-answered request is never a 503 or a 504). They are cached: plans are deterministic
  given the library, so a repeated request is a dictionary look-up.
- Plans solved on demand (speeds off the grid; same-surface plans with another N; optimal plans the library does
  not store, e.g. in another speed envelope than its own) run in a *solver* pool (:class:`service.pool.WorkerPool`)
  of ``max_concurrent_solves`` processes, started as on-demand requests need them. A request that finds every
  slot taken is answered 503 with Retry-After at once, never queued; a request whose plan takes longer than
  ``solve_timeout`` is answered 504, while the solve finishes in the background and its plan is cached for the
  retry.

Why processes and not threads for the solves: gaitlib builds one CasADi/IPOPT solver per problem size and
shares it (``gaitlib.transitions.same_surface._build29`` is an lru_cache), and two same-surface solves running at
once in two threads of one process crash it (NaNs, then a segmentation fault; measured with casadi 3.8.2). Each
solver process holds its own solver.

Which requests are solved on demand the planner decides, by its one routing decision
(:meth:`gaitlib.planner.Planner.route`): exactly the requests routed ``on_demand`` go to the solver pool.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import os
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from gaitlib.errors import EntryNotFoundError, InvalidInputError
from gaitlib.library.reader import OrbitLibrary
from gaitlib.limits import PlanRequest
from gaitlib.parameters import BipedParams
from gaitlib.planner import Planner
from gaitlib.settings import GaitSettings
from gaitlib.transitions.solvers import built_solvers, limit_built_solvers

from .config import ServiceSettings
from .lifetime import die_with_parent
from .loading import RELOAD_HINT
from .pool import PoolBusyError, PoolClosedError, RemoteError, WorkerDiedError, WorkerPool
from .schemas import PlanPublic, plain

__all__ = [
    "PlanEngine",
    "CachedPlan",
    "ServiceBusyError",
    "SolveTimeoutError",
    "WorkerUnavailableError",
    "LibraryUnavailableError",
    "PlanFailedError",
    "WorkerInit",
]

log = logging.getLogger("service.engine")

SHUTDOWN_GRACE = 2.0  # [s] worker processes get this long to finish before they are terminated


class ServiceBusyError(Exception):
    """Every on-demand slot is taken: answer 503 with Retry-After."""

    def __init__(self, message: str, retry_after: int) -> None:
        super().__init__(message)
        self.retry_after = retry_after


class SolveTimeoutError(Exception):
    """The plan did not come within the time limit: answer 504 (the solve goes on; its plan will be cached)."""

    def __init__(self, message: str, retry_after: int) -> None:
        super().__init__(message)
        self.retry_after = retry_after


class WorkerUnavailableError(Exception):
    """A worker process died or the pool is shut down: answer 503."""

    def __init__(self, message: str, retry_after: int) -> None:
        super().__init__(message)
        self.retry_after = retry_after


class LibraryUnavailableError(WorkerUnavailableError):
    """The served library version is no longer on disk as verified, so no solver process can open it: answer 503
    at once with the reason (see :mod:`service.served`)."""


class PlanFailedError(Exception):
    """gaitlib raised something that is not the user's fault: answer 500, logged with its context."""


# --------------------------------------------------------------------------------- worker-process side
# One Planner per worker process, set by the pool's initializer (each process owns its CasADi solvers), and per
# kind of solver the N of those it holds, least recently used first (mirrors gaitlib's LRU caches).
_planner: Any = None
_steps_built: dict[str, OrderedDict[int, None]] = {}


@dataclass(frozen=True)
class WorkerInit:
    """What a worker process needs to start (plain data: it is pickled to the spawned process)."""

    version_dir: str
    params: dict[str, Any]
    settings: dict[str, Any]
    solver_cache: int  # solvers of each kind ((29), optimal) kept per process
    parent_main_thread: bool  # the service spawned the process from its main thread


def _init_worker(init: WorkerInit) -> None:
    """End with the service (:func:`service.lifetime.die_with_parent`); cap the built solvers; open (and so
    verify) the library in this worker process. The process is started by the on-demand request that needs it,
    which then builds the solver of its own N (nothing is built in advance: that would cost the same wait for a
    request of the library's N, and a second solver for any other)."""
    global _planner
    die_with_parent(parent_main_thread=init.parent_main_thread)

    limit_built_solvers(init.solver_cache)
    lib = OrbitLibrary.open(init.version_dir, params=BipedParams.from_dict(init.params),
                            settings=GaitSettings.from_dict(init.settings), lazy=True)
    _planner = Planner(lib)


def _solvers() -> dict[str, Any]:
    """This process's built solvers: count and builds so far (both kinds), the cap (per kind), and the N held
    of each kind (least recently used first)."""
    info = built_solvers()
    return {"pid": os.getpid(), "built": sum(i.currsize for i in info.values()),
            "capacity": info["same_surface"].maxsize, "builds": sum(i.misses for i in info.values()),
            "steps": list(_steps_built.get("same_surface", ())),
            "optimal_steps": list(_steps_built.get("optimal", ()))}


def _plan_in_worker(request: PlanRequest) -> tuple[dict[str, Any], dict[str, Any]]:
    """The plan's record (:func:`_plan`) and :func:`_solvers` after it; what :func:`_plan` raises crosses the
    pipe as itself (:mod:`service.pool`)."""
    before = built_solvers()
    try:
        record = _plan(_planner, request)
    finally:
        after = built_solvers()
        _note_solvers(request.solve_steps, before, after)
    return record, _solvers()


def _note_solvers(steps: int, before: dict[str, Any], after: dict[str, Any]) -> None:
    """Record which N each kind of solver holds after a plan, and give an evicted solver's memory back."""
    evicted = False
    for kind, a in after.items():
        b = before[kind]
        if a.hits + a.misses > b.hits + b.misses:  # the solver of this kind and N was used
            held = _steps_built.setdefault(kind, OrderedDict())
            held[steps] = None
            held.move_to_end(steps)
            while len(held) > (a.maxsize or len(held)):
                held.popitem(last=False)
            evicted |= a.misses > b.misses and b.currsize == b.maxsize
    if evicted:
        _release_freed_memory()


def _release_freed_memory() -> None:
    """Give the memory of an evicted solver back to the system
    (:func:`gaitlib.transitions.solvers.release_freed_memory`: collect the solver's reference cycles, then glibc's
    ``malloc_trim``; glibc keeps freed heap pages otherwise). The solver caches already do this when they evict,
    before they build; this is the same after the request."""
    from gaitlib.transitions.solvers import release_freed_memory

    release_freed_memory()


def _plan(planner: Planner, request: PlanRequest) -> dict[str, Any]:
    """``planner.answer(request)`` as the record the service sends: the one place that turns a plan into it, for
    library answers and on-demand solves alike.

    Raises:
        InvalidInputError (also for a ValueError of gaitlib's checks), EntryNotFoundError: the user's request
        (422 / 404). PlanFailedError: anything else, logged here with its context (500).
    """
    try:
        plan = planner.answer(request)
    except (InvalidInputError, EntryNotFoundError):
        raise
    except ValueError as exc:
        raise InvalidInputError(str(exc)) from None
    except Exception as exc:
        log.exception("planning %s failed", request)
        raise PlanFailedError(f"planning {request} failed inside gaitlib: {type(exc).__name__}: {exc}") from None
    record = plan.to_dict()
    mgd = plan.params.total_mass * plan.params.g * plan.distance
    stored = planner.library.stored_verdict(plan) if planner.library is not None else None
    record.update(ok=plan.ok, n_transition_steps=plan.n_transition_steps,
                  J2_parts=[s.effort / mgd for s in plan.steps],  # (31) split by step; they sum to J2
                  stored_verdict=stored.to_dict() if stored is not None else None)
    return record


# ------------------------------------------------------------------------------------ service side
@dataclass(frozen=True)
class CachedPlan:
    """A plan as the service sends it (JSON bytes) and as /v1/compare reads it."""

    body: bytes
    plan: PlanPublic


class PlanEngine:
    """Answers plan requests for one loaded library (one instance per service process)."""

    def __init__(self, library: OrbitLibrary, settings: ServiceSettings, params: BipedParams,
                 gait_settings: GaitSettings) -> None:
        self.library = library
        self.settings = settings
        self.planner = Planner(library)  # composes what the library answers, in this process
        self._init = (str(library.path), params.to_dict(), gait_settings.to_dict())
        self._solvers: dict[int, dict[str, Any]] = {}  # solver pid -> its built solvers (after its last plan)
        self._cache: OrderedDict[PlanRequest, CachedPlan] = OrderedDict()
        self._inflight: dict[PlanRequest, asyncio.Task[CachedPlan]] = {}
        self._lock = threading.Lock()
        self._pool: WorkerPool | None = None  # the solver processes, made by the first on-demand request
        self._closed = False
        self.hits = 0  # requests answered from the cache
        self.misses = 0  # requests whose plan was composed or solved (or joined one in flight)

    # -------------------------------------------------------------------------------------- planning
    def request(self, v1: Any, v2: Any, *, steps: Any = 3, method: Any = "same_surface", chain: Any = "equal",
                envelope: Any = None, from_state: Any = None) -> PlanRequest:
        """The request parsed once (:meth:`gaitlib.planner.Planner.request`), with the service's step cap.

        Raises:
            InvalidInputError: a field out of range (422), naming it, the range and the value given.
        """
        return self.planner.request(v1, v2, steps=steps, method=method, chain=chain, envelope=envelope,
                                    max_steps=self.settings.max_steps, steps_where=" (the service's max_steps)",
                                    speed_tol=0.0, from_state=from_state)

    async def plan(self, v1: float, v2: float, *, steps: int = 3, method: str = "same_surface",
                   chain: str = "equal", envelope: list[float] | tuple[float, float] | None = None,
                   from_state: dict[str, Any] | None = None) -> CachedPlan:
        """The plan for one request, from the cache, composed from the library, or solved in the solver pool.

        ``envelope`` ([lo, hi] m/s, method optimal only; default the library's speed range): an optimal plan the
        library stores is read from it in the library's own envelope only, and solved on demand in any other.

        Raises:
            InvalidInputError, EntryNotFoundError: the request cannot be planned (422 / 404).
            ServiceBusyError: every on-demand slot is taken (503). SolveTimeoutError: too slow (504).
            WorkerUnavailableError: a worker process died (503). PlanFailedError: a gaitlib fault (500).
        """
        return await self.answer(self.request(v1, v2, steps=steps, method=method, chain=chain, envelope=envelope,
                                              from_state=from_state))

    async def answer(self, request: PlanRequest) -> CachedPlan:
        """The plan of a parsed request, by its route (:meth:`gaitlib.planner.Planner.route`): refused (422),
        composed here (stored or tables), or solved in the solver pool (on demand)."""
        hit = self._cache_get(request)
        if hit is not None:
            self.hits += 1
            return hit
        self.misses += 1
        route = self.planner.route(request)
        if route.refused:
            raise InvalidInputError(route.reason)
        if not route.on_demand:
            return self._compose(request)
        self._check_library_on_disk()
        return await self._get(request)

    def _check_library_on_disk(self) -> None:
        """Solver processes open the served version from disk: raise 503 at once if they could not."""
        problem = self.library.disk_problem()
        if problem is not None:
            raise LibraryUnavailableError(f"this plan is solved on demand, by solver processes that open the served "
                                          f"library version from disk, and {problem}; {RELOAD_HINT} (plans answered "
                                          "from the library are still served)", self.settings.retry_after)

    def _compose(self, key: PlanRequest) -> CachedPlan:
        """A plan the library answers, composed here and now (milliseconds: no pool, no time limit) and cached."""
        return self._entry(key, _plan(self.planner, key), on_demand=False)

    def _cache_get(self, key: PlanRequest) -> CachedPlan | None:
        with self._lock:
            hit = self._cache.get(key)
            if hit is not None:
                self._cache.move_to_end(key)
            return hit

    def _cache_put(self, key: PlanRequest, value: CachedPlan) -> None:
        if self.settings.cache_size <= 0:
            return
        with self._lock:
            self._cache[key] = value
            self._cache.move_to_end(key)
            while len(self._cache) > self.settings.cache_size:
                self._cache.popitem(last=False)

    @property
    def cache_entries(self) -> int:
        return len(self._cache)

    async def _get(self, key: PlanRequest) -> CachedPlan:
        """A plan solved on demand in the solver pool (joining a solve of the same plan in flight), within the
        time limit (plus the build time limit while a solver process may still build the solver of its N)."""
        hit = self._cache_get(key)
        if hit is not None:
            return hit
        loop = asyncio.get_running_loop()
        task = self._inflight.get(key)
        if task is None or task.done() or task.get_loop() is not loop:
            self._take_slot()
            pool = self._solver_pool()
            task = loop.create_task(self._compute(key, pool))
            task.add_done_callback(functools.partial(self._finished, key, pool))
            self._inflight[key] = task
        timeout = self.settings.solve_timeout
        if not self._solver_built(key.solve_steps, key.method):  # a solver process builds the solver first
            timeout += self.settings.build_timeout
        try:
            return await asyncio.wait_for(asyncio.shield(task), timeout)
        except TimeoutError:
            env = key.envelope
            inside = f" in the envelope [{env[0]:g}, {env[1]:g}] m/s" if env is not None else ""
            raise SolveTimeoutError(
                f"the on-demand solve of the {key.method} plan {key.v1} -> {key.v2} m/s in {key.steps} steps{inside} "
                "did not finish "
                f"within {timeout:g} s; it goes on in the background and its plan will be cached: repeat the same "
                "request in a few seconds", self.settings.retry_after) from None

    def _take_slot(self) -> None:
        """Reserve a solver process, or raise 503."""
        try:
            self._solver_pool().reserve()
        except PoolBusyError:
            n = self.settings.max_concurrent_solves
            raise ServiceBusyError(f"all {n} on-demand solve slot{'s' if n != 1 else ''} are busy; retry after "
                                   f"{self.settings.retry_after} s, or ask for grid speeds "
                                   f"{list(self.library.speeds)}, answered from the library",
                                   self.settings.retry_after) from None
        except PoolClosedError:
            raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after) from None

    def _finished(self, key: PlanRequest, pool: WorkerPool, task: asyncio.Task[CachedPlan]) -> None:
        """Done-callback of a solve: free its slot (the worker process is done with it), forget it, and mark its
        exception as seen (its requesters may all have timed out)."""
        pool.release()
        if self._inflight.get(key) is task:
            del self._inflight[key]
        if not task.cancelled():
            task.exception()

    async def _compute(self, key: PlanRequest, pool: WorkerPool) -> CachedPlan:
        try:
            record, solvers = await pool.run(_plan_in_worker, key)
        except PoolClosedError:
            raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after) from None
        except (WorkerDiedError, RemoteError) as exc:
            if self._closed:
                raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after) from None
            problem = self.library.disk_problem()
            if problem is not None:  # its processes cannot open the library: start no more
                log.error("the solver process planning %s stopped (%s), and the served library is no longer on disk "
                          "as verified (%s): not starting new ones", key, exc, problem)
                self._check_library_on_disk()
            log.error("the solver process planning %s stopped: %s", key, exc)
            raise WorkerUnavailableError(f"the solver process planning this request stopped ({exc}); new worker "
                                         f"processes are started for the next requests: retry after "
                                         f"{self.settings.retry_after} s", self.settings.retry_after) from None
        self._solvers[solvers["pid"]] = solvers
        return self._entry(key, record, on_demand=True)

    def _entry(self, key: PlanRequest, record: dict[str, Any], *, on_demand: bool) -> CachedPlan:
        """The answer to ``key`` from the planner's record (:func:`_plan`), cached."""
        record = plain(record)
        try:
            model = PlanPublic.model_validate({**record, "requested_method": str(key.method),
                                               "source": "on_demand" if on_demand else "library"})
        except ValidationError as exc:  # gaitlib's plan does not fit the schema: a bug, not the user's input
            raise PlanFailedError(f"the plan for {key} does not fit PlanPublic: {exc}") from None
        entry = CachedPlan(body=model.model_dump_json().encode(), plan=model)
        self._cache_put(key, entry)
        return entry

    # ------------------------------------------------------------------------------------------ pool
    def _solver_pool(self) -> WorkerPool:
        with self._lock:
            if self._closed:
                raise PoolClosedError("the solver pool is closed")
            if self._pool is None:
                # the processes are spawned by the pool from the event loop's thread: the kernel's parent-death
                # signal (which watches that thread) is used when it is the main thread
                init = WorkerInit(*self._init, solver_cache=self.settings.solver_cache,
                                  parent_main_thread=threading.current_thread() is threading.main_thread())
                self._pool = WorkerPool("solver", self.settings.max_concurrent_solves, _init_worker, (init,),
                                        grace=SHUTDOWN_GRACE)
            return self._pool

    def _solver_built(self, steps: int, method: str) -> bool:
        """Every solver process is known to hold the solver of ``steps`` this method needs (from its last
        answer): the optimal transition's for ``optimal``, else (29)'s (ramp needs none, and is cheap)."""
        pids = self._pool.pids() if self._pool is not None else []
        known = [self._solvers.get(pid) for pid in pids]
        field = "optimal_steps" if method == "optimal" else "steps"
        return (len(pids) == self.settings.max_concurrent_solves
                and all(k is not None and steps in k[field] for k in known))

    def solver_processes(self) -> list[dict[str, Any]]:
        """The built solvers of each live solver process, as of its last answer (for /v1/ready)."""
        live = set(self._pool.pids()) if self._pool is not None else set()
        for pid in set(self._solvers) - live:  # a process that ended holds nothing
            del self._solvers[pid]
        return [self._solvers[pid] for pid in sorted(self._solvers)]

    def start(self) -> None:
        """Open for requests (call from inside the running event loop; after :meth:`close`, opens again). Nothing
        is started: library plans are composed on request, and the solver processes start with the first
        on-demand solves (each imports gaitlib, opens the library and builds the solver of its request's N, seconds
        of CPU that would otherwise slow down every answer of a freshly started service, most of all with several
        uvicorn workers on a small machine; the first on-demand request's time limit includes the build,
        ``build_timeout``)."""
        with self._lock:
            self._closed = False

    async def drain(self, timeout: float) -> None:
        """Wait up to ``timeout`` seconds for the on-demand solves in flight (an engine being replaced)."""
        tasks = [t for t in self._inflight.values() if not t.done()]
        if tasks:
            await asyncio.wait(tasks, timeout=timeout)

    async def close(self) -> None:
        """Stop the worker processes (running solves are abandoned after ``SHUTDOWN_GRACE`` seconds)."""
        with self._lock:
            self._closed = True
            pool, self._pool = self._pool, None
        if pool is not None:
            await pool.close()
