"""Plans for the service: a bounded LRU cache in front of the planner and of a pool of solver processes.

- Plans the library answers (grid speeds) are composed by ``gaitlib.planner.Planner`` in the service process
  itself, on request: composing reads the library's stored plans and runs its tabulated surfaces
  (:mod:`gaitlib.transitions.tables`), a few milliseconds and no CasADi, so there is no queue, no time limit
  and no warm-up (a library-answered request is never a 503 or a 504). They are cached: plans are deterministic
  given the library, so a repeated request is a dictionary look-up.
- Plans solved on demand (speeds off the grid; same-surface plans with another N; optimal plans the library does
  not store, e.g. in another speed envelope than its own) run in a *solver*
  pool of ``max_concurrent_solves`` processes, started by the first such request. A request that finds every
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
import ctypes
import functools
import gc
import itertools
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections import OrderedDict
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from gaitlib.errors import EntryNotFoundError, InvalidInputError
from gaitlib.library.reader import OrbitLibrary
from gaitlib.limits import PlanRequest
from gaitlib.parameters import BipedParams
from gaitlib.planner import Planner
from gaitlib.settings import GaitSettings

from .config import ServiceSettings
from .lifetime import die_with_parent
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
_start_ring: Any = None  # the service's StartLog ring, shared with this process


class StartLog:
    """Which submitted tasks a worker process has begun: a ring of ``SIZE`` slots in shared memory, written by
    the worker as a task starts (:func:`_mark_started`), read by the service when the pool breaks.

    ProcessPoolExecutor fails every pending task with BrokenProcessPool when one of its processes dies, including
    a task that no process had taken yet, e.g. one submitted a moment after an idle process was killed and before
    the pool noticed. Such a task never ran, so it is safe to submit it again; a task that had started may be the
    one that killed its process, and is answered 503 instead of being run again. A token is looked up in slot
    ``token % SIZE``; it could only be overwritten if ``SIZE`` other tasks started while it was in flight."""

    SIZE = 4096

    def __init__(self) -> None:
        self.ring = multiprocessing.get_context("spawn").RawArray(ctypes.c_int64, self.SIZE)
        self._tokens = itertools.count(1)

    def token(self) -> int:
        return next(self._tokens)

    def started(self, token: int) -> bool:
        return bool(self.ring[token % self.SIZE] == token)


def _mark_started(token: int) -> None:
    if _start_ring is not None:
        _start_ring[token % StartLog.SIZE] = token


@dataclass(frozen=True)
class WorkerInit:
    """What a worker process needs to start (plain data: it is pickled to the spawned process)."""

    version_dir: str
    params: dict[str, Any]
    settings: dict[str, Any]
    solver_cache: int  # solvers of each kind ((29), optimal) kept per process
    parent_main_thread: bool  # the service spawned the process from its main thread


def _init_worker(init: WorkerInit, start_ring: Any = None) -> None:
    """End with the service (:func:`service.lifetime.die_with_parent`); cap the built solvers; open (and so
    verify) the library in this worker process. The process is started by the on-demand request that needs it,
    which then builds the solver of its own N (nothing is built in advance: that would cost the same wait for a
    request of the library's N, and a second solver for any other)."""
    global _planner, _start_ring
    die_with_parent(parent_main_thread=init.parent_main_thread)
    _start_ring = start_ring
    from gaitlib.planner import Planner
    from gaitlib.transitions.solvers import limit_built_solvers

    limit_built_solvers(init.solver_cache)
    lib = OrbitLibrary.open(init.version_dir, params=BipedParams.from_dict(init.params),
                            settings=GaitSettings.from_dict(init.settings))
    _planner = Planner(lib)


def _ping() -> int:
    return os.getpid()


def _solvers() -> dict[str, Any]:
    """This process's built solvers: count and builds so far (both kinds), the cap (per kind), and the N held
    of each kind (least recently used first)."""
    from gaitlib.transitions.solvers import built_solvers

    info = built_solvers()
    return {"pid": os.getpid(), "built": sum(i.currsize for i in info.values()),
            "capacity": info["same_surface"].maxsize, "builds": sum(i.misses for i in info.values()),
            "steps": list(_steps_built.get("same_surface", ())),
            "optimal_steps": list(_steps_built.get("optimal", ()))}


def _plan_in_worker(token: int, request: PlanRequest) -> tuple[str, Any, dict[str, Any]]:
    """``Planner.plan`` as plain data: ("ok", record, solvers) or (kind, message, solvers), with
    :func:`_solvers` after it; exceptions never cross the pipe (some gaitlib errors take keyword-only arguments
    and cannot be unpickled). ``token`` is marked started first (:class:`StartLog`)."""
    from gaitlib.transitions.solvers import built_solvers

    _mark_started(token)
    before = built_solvers()
    status, payload = _plan(_planner, request)
    after = built_solvers()
    evicted = False
    for kind, a in after.items():
        b = before[kind]
        if a.hits + a.misses > b.hits + b.misses:  # the solver of this kind and N was used
            held = _steps_built.setdefault(kind, OrderedDict())
            held[request.steps] = None
            held.move_to_end(request.steps)
            while len(held) > (a.maxsize or len(held)):
                held.popitem(last=False)
            evicted |= a.misses > b.misses and b.currsize == b.maxsize
    if evicted:
        _release_freed_memory()
    return status, payload, _solvers()


def _release_freed_memory() -> None:
    """Give the memory of an evicted solver back to the system
    (:func:`gaitlib.transitions.solvers.release_freed_memory`: collect the solver's reference cycles, then glibc's
    ``malloc_trim``; glibc keeps freed heap pages otherwise). The solver caches already do this when they evict,
    before they build; this is the same after the request."""
    from gaitlib.transitions.solvers import release_freed_memory

    release_freed_memory()


def _plan(planner: Planner, request: PlanRequest) -> tuple[str, Any]:
    """``planner.answer(request)`` as ("ok", the plan's record) or (kind of failure, message): the one place that
    turns a plan into what the service sends, for library answers and on-demand solves alike."""
    try:
        plan = planner.answer(request)
    except EntryNotFoundError as exc:
        return "not_found", str(exc.args[0]) if exc.args else str(exc)
    except (InvalidInputError, ValueError) as exc:
        return "invalid", str(exc)
    except Exception as exc:
        log.exception("planning %s failed", request)
        return "error", f"{type(exc).__name__}: {exc}"
    record = plan.to_dict()
    mgd = plan.params.total_mass * plan.params.g * plan.distance
    stored = planner.library.stored_verdict(plan) if planner.library is not None else None
    record.update(ok=plan.ok, n_transition_steps=plan.n_transition_steps,
                  J2_parts=[s.effort / mgd for s in plan.steps],  # (31) split by step; they sum to J2
                  stored_verdict=stored.to_dict() if stored is not None else None)
    return "ok", record


# ------------------------------------------------------------------------------------ service side
def _deaths(pool: ProcessPoolExecutor, wait: float = 2.0) -> str:
    """How the processes of a broken pool ended, e.g. 'process 123 killed by SIGKILL' (ProcessPoolExecutor
    keeps no public record of it). The pool terminates its other processes as it breaks; their exit statuses
    are waited for up to ``wait`` seconds (the pool's own thread may be reaping them at the same moment)."""
    processes = dict(getattr(pool, "_processes", None) or {})
    deadline = time.monotonic() + wait
    while any(p.exitcode is None for p in processes.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    ends = []
    for pid, p in processes.items():
        code = p.exitcode
        if code is not None and code < 0:
            ends.append(f"process {pid} killed by {signal.Signals(-code).name}")
        elif code is not None:
            ends.append(f"process {pid} exited with status {code}")
    return ", ".join(ends) or "a worker process ended abruptly"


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
        self._free_slots = settings.max_concurrent_solves
        self._pools: dict[str, ProcessPoolExecutor] = {}
        self._started: dict[str, list[Future[int]]] = {}
        self._starts = StartLog()  # which submitted plans a solver process has begun
        self._closed = False
        self.hits = 0  # requests answered from the cache
        self.misses = 0  # requests whose plan was composed or solved (or joined one in flight)

    # -------------------------------------------------------------------------------------- planning
    def request(self, v1: Any, v2: Any, *, steps: Any = 3, method: Any = "same_surface", chain: Any = "equal",
                envelope: Any = None) -> PlanRequest:
        """The request parsed once (:meth:`gaitlib.planner.Planner.request`), with the service's step cap.

        Raises:
            InvalidInputError: a field out of range (422), naming it, the range and the value given.
        """
        return self.planner.request(v1, v2, steps=steps, method=method, chain=chain, envelope=envelope,
                                    max_steps=self.settings.max_steps, steps_where=" (the service's max_steps)")

    async def plan(self, v1: float, v2: float, *, steps: int = 3, method: str = "same_surface",
                   chain: str = "equal", envelope: list[float] | tuple[float, float] | None = None) -> CachedPlan:
        """The plan for one request, from the cache, composed from the library, or solved in the solver pool.

        ``envelope`` ([lo, hi] m/s, method optimal only; default the library's speed range): an optimal plan the
        library stores is read from it in the library's own envelope only, and solved on demand in any other.

        Raises:
            InvalidInputError, EntryNotFoundError: the request cannot be planned (422 / 404).
            ServiceBusyError: every on-demand slot is taken (503). SolveTimeoutError: too slow (504).
            WorkerUnavailableError: a worker process died (503). PlanFailedError: a gaitlib fault (500).
        """
        return await self.answer(self.request(v1, v2, steps=steps, method=method, chain=chain, envelope=envelope))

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
            from .served import RELOAD_HINT

            raise LibraryUnavailableError(f"this plan is solved on demand, by solver processes that open the served "
                                          f"library version from disk, and {problem}; {RELOAD_HINT} (plans answered "
                                          "from the library are still served)", self.settings.retry_after)

    def _compose(self, key: PlanRequest) -> CachedPlan:
        """A plan the library answers, composed here and now (milliseconds: no pool, no time limit) and cached."""
        return self._entry(key, *_plan(self.planner, key), on_demand=False)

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
            task = loop.create_task(self._compute(key))
            task.add_done_callback(functools.partial(self._finished, key))
            self._inflight[key] = task
        timeout = self.settings.solve_timeout
        if not self._solver_built(key.steps, key.method):  # a solver process builds the solver first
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
        with self._lock:
            if self._free_slots <= 0:
                n = self.settings.max_concurrent_solves
                raise ServiceBusyError(f"all {n} on-demand solve slot{'s' if n != 1 else ''} are busy; retry after "
                                       f"{self.settings.retry_after} s, or ask for grid speeds "
                                       f"{list(self.library.speeds)}, answered from the library",
                                       self.settings.retry_after)
            self._free_slots -= 1

    def _give_slot(self) -> None:
        with self._lock:
            self._free_slots += 1

    def _finished(self, key: PlanRequest, task: asyncio.Task[CachedPlan]) -> None:
        """Done-callback of a solve: free its slot (the worker process is done with it), forget it, and mark its
        exception as seen (its requesters may all have timed out)."""
        self._give_slot()
        if self._inflight.get(key) is task:
            del self._inflight[key]
        if not task.cancelled():
            task.exception()

    async def _compute(self, key: PlanRequest) -> CachedPlan:
        kind = "solver"
        pool = self._pool(kind)
        token = self._starts.token()
        try:
            try:
                future = pool.submit(_plan_in_worker, token, key)
                outcome = await asyncio.wrap_future(future)
            except (BrokenProcessPool, RuntimeError):  # RuntimeError: submit after shutdown
                if self._closed or self._starts.started(token):
                    raise
                # a process died while idle, or the pool was replaced meanwhile, and the pool failed this
                # request before any process took it: it never ran, so it is safe to run it in a new pool (once)
                log.warning("a %s process stopped before planning %s; planning it in a new pool", kind, key)
                pool = self._replace_pool(kind, pool)
                token = self._starts.token()
                future = pool.submit(_plan_in_worker, token, key)
                outcome = await asyncio.wrap_future(future)
        except (BrokenProcessPool, RuntimeError) as exc:
            if self._closed:
                raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after) from None
            if self.library.disk_problem() is not None:  # its processes cannot open the library: start none
                with self._lock:
                    if self._pools.get(kind) is pool:
                        del self._pools[kind]
                pool.shutdown(wait=False, cancel_futures=True)
                log.error("the %s process planning %s stopped, and the served library is no longer on disk as "
                          "verified (%s): not starting new ones", kind, key, self.library.disk_problem())
                self._check_library_on_disk()
            why = await asyncio.to_thread(_deaths, pool)
            log.error("the %s worker process stopped while planning %s (%s): %r; replacing the pool", kind, key,
                      why, exc)
            self._replace_pool(kind, pool)
            raise WorkerUnavailableError(f"the {kind} process planning this request stopped ({why}); new worker "
                                         f"processes are being started: retry after {self.settings.retry_after} s",
                                         self.settings.retry_after) from None
        status, payload, solvers = outcome
        self._solvers[solvers["pid"]] = solvers
        return self._entry(key, status, payload, on_demand=True)

    def _entry(self, key: PlanRequest, status: str, payload: Any, *, on_demand: bool) -> CachedPlan:
        """The answer to ``key`` from the planner's outcome (:func:`_plan`): the cached plan, or the error to raise."""
        if status == "invalid":
            raise InvalidInputError(payload)
        if status == "not_found":
            raise EntryNotFoundError(payload)
        if status != "ok":
            raise PlanFailedError(f"planning {key} failed inside gaitlib: {payload}")
        record = plain(payload)
        try:
            model = PlanPublic.model_validate({**record, "requested_method": str(key.method),
                                               "source": "on_demand" if on_demand else "library"})
        except ValidationError as exc:  # gaitlib's plan does not fit the schema: a bug, not the user's input
            raise PlanFailedError(f"the plan for {key} does not fit PlanPublic: {exc}") from None
        entry = CachedPlan(body=model.model_dump_json().encode(), plan=model)
        self._cache_put(key, entry)
        return entry

    # ----------------------------------------------------------------------------------------- pools
    def _pool(self, kind: str) -> ProcessPoolExecutor:
        with self._lock:
            if self._closed:
                raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after)
            pool = self._pools.get(kind)
            if pool is None:
                n = self._size(kind)
                # the processes are spawned by submit(), always from the event loop's thread: the kernel's
                # parent-death signal (which watches that thread) is used when it is the main thread
                init = WorkerInit(*self._init, solver_cache=self.settings.solver_cache,
                                  parent_main_thread=threading.current_thread() is threading.main_thread())
                pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                           initializer=_init_worker, initargs=(init, self._starts.ring))
                self._pools[kind] = pool
            return pool

    def _size(self, kind: str) -> int:
        return self.settings.max_concurrent_solves

    def _spawn(self, kind: str, pool: ProcessPoolExecutor) -> None:
        """Start the pool's processes now (they import gaitlib and open the library) instead of on first use."""
        n, t0 = self._size(kind), time.perf_counter()
        log.info("starting %d %s process%s", n, kind, "" if n == 1 else "es")
        self._started[kind] = [pool.submit(_ping) for _ in range(n)]
        left = [n]

        def done(f: Future[int]) -> None:
            if f.exception() is None:
                left[0] -= 1
                if left[0] == 0:
                    log.info("the %s process%s started in %.1f s", kind, "" if n == 1 else "es",
                             time.perf_counter() - t0)
        for f in self._started[kind]:
            f.add_done_callback(done)

    def _replace_pool(self, kind: str, broken: ProcessPoolExecutor) -> ProcessPoolExecutor:
        """A process of ``broken`` died (ProcessPoolExecutor then fails every task): put a new pool in its
        place and start its processes at once, so capacity is back as soon as they have started."""
        with self._lock:
            if self._pools.get(kind) is broken:
                del self._pools[kind]
                if kind == "solver":
                    self._solvers.clear()
        broken.shutdown(wait=False, cancel_futures=True)
        pool = self._pool(kind)
        if not self._started.get(kind) or all(f.done() for f in self._started[kind]):
            self._spawn(kind, pool)
        return pool

    def _solver_built(self, steps: int, method: str) -> bool:
        """Every solver process is known to hold the solver of ``steps`` this method needs (from its last
        answer): the optimal transition's for ``optimal``, else (29)'s (ramp needs none, and is cheap)."""
        pool = self._pools.get("solver")
        pids = set((getattr(pool, "_processes", None) or {}).keys()) if pool is not None else set()
        known = [self._solvers.get(pid) for pid in pids]
        field = "optimal_steps" if method == "optimal" else "steps"
        return len(pids) == self._size("solver") and all(k is not None and steps in k[field] for k in known)

    def solver_processes(self) -> list[dict[str, Any]]:
        """The built solvers of each solver process, as of its last answer (for /v1/ready)."""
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
        """Stop the worker processes (running solves are abandoned)."""
        with self._lock:
            self._closed = True
            pools, self._pools = list(self._pools.values()), {}
        processes = []
        for pool in pools:
            processes += list((getattr(pool, "_processes", None) or {}).values())  # no public handle on them
            pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + SHUTDOWN_GRACE
        for p in processes:  # idle workers exit at once; a running solve is abandoned after the grace period
            await asyncio.to_thread(p.join, max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.terminate()
        # the pools' queues hold multiprocessing semaphores, registered with the resource tracker until they
        # are garbage collected: collect them now. A uvicorn worker of --workers N ends by re-raising SIGTERM,
        # which skips the exit-time clean-up, and the tracker would then report them as leaked
        for pool in pools:
            await asyncio.to_thread(pool.shutdown, wait=True)
        pools.clear()
        processes.clear()
        self._started.clear()
        gc.collect()
