"""Where the tasks run: in this process, or on Dask (a new LocalCluster or an existing scheduler).

An executor takes :class:`~precompute.tasks.Task` objects at any time (also while results are coming
back) and returns outcomes in completion order. The solvers are built once per worker process by
gaitlib's own caches, so a task carries only plain data.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import logging
import uuid
from typing import Any, Protocol

from gaitlib.library.format import LibrarySpec

from ._env import SINGLE_THREAD_ENV
from .errors import JobError
from .interrupt import Interruption
from .tasks import Task, priority, solve_entry, spec_key

__all__ = ["Outcome", "Executor", "SerialExecutor", "DaskExecutor", "make_executor"]

log = logging.getLogger(__name__)


Outcome = tuple[Task, dict[str, Any] | None, BaseException | None]  # (task, record, error): one of them None


class Executor(Protocol):
    """Runs tasks; :meth:`next_completed` blocks until one finishes."""

    description: str

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc: object) -> None: ...

    def submit(self, task: Task, spec: dict[str, Any]) -> None: ...

    def pending(self) -> int: ...

    def next_completed(self) -> Outcome: ...


class SerialExecutor:
    """Runs each task in this process when a result is asked for, highest priority first. A signal noted by
    ``interruption`` keeps interrupting the running solve until it ends (see :mod:`precompute.interrupt`)."""

    def __init__(self, interruption: Interruption | None = None) -> None:
        self.description = "serial, in-process (1 worker)"
        self.interruption = interruption or Interruption()
        self._queue: list[tuple[float, int, Task, dict[str, Any]]] = []
        self._seq = itertools.count()

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self._queue.clear()

    def submit(self, task: Task, spec: dict[str, Any]) -> None:
        heapq.heappush(self._queue, (-priority(task), next(self._seq), task, spec))

    def pending(self) -> int:
        return len(self._queue)

    def next_completed(self) -> Outcome:
        _, _, task, spec = heapq.heappop(self._queue)
        try:
            with self.interruption.solving():
                return task, solve_entry(task.kind, spec, task.args), None
        except Exception as exc:  # an internal fault of one entry: reported by the job, the others go on
            return task, None, exc


PRE_SPAWN_ENVIRON = "distributed.nanny.pre-spawn-environ"
#: Environment variables of Dask's default pre-spawn environment that the job's workers do not get
GLIBC_MALLOC_ENV = ("MALLOC_TRIM_THRESHOLD_",)


def _pre_spawn_environ() -> dict[str, Any]:
    """Dask's pre-spawn environment for the workers of a LocalCluster, without ``MALLOC_TRIM_THRESHOLD_``.

    Dask sets it to 64 KiB so that a worker returns freed memory to the system at once. Setting it also stops
    glibc from adapting its mmap threshold, so every allocation above 128 KiB (MUMPS's work space at each
    factorisation, the derivatives' arrays) is mapped afresh and faulted in page by page: in a build of the
    default grid, 54 million page faults and 195 s of the workers' time in the kernel. The workers keep glibc's
    defaults instead (the largest worker of that build: 851 MB resident with them, 796 MB with Dask's setting).
    A value the user exports is kept: the workers inherit this process's environment."""
    import dask

    environ = dict(dask.config.get(PRE_SPAWN_ENVIRON, default={}) or {})
    for name in GLIBC_MALLOC_ENV:
        environ.pop(name, None)
    return environ


class DaskExecutor:
    """Tasks on Dask: a new ``LocalCluster`` of ``n_workers`` single-threaded processes, or the cluster
    behind ``scheduler``. Before the first task, every worker must compute the same spec key as this
    process (same gaitlib code and schema version), else :class:`JobError`."""

    def __init__(self, *, n_workers: int | None = None, scheduler: str | None = None,
                 spec: LibrarySpec | None = None, connect_timeout: float = 30.0) -> None:
        if (n_workers is None) == (scheduler is None):
            raise ValueError("give exactly one of n_workers and scheduler")
        self.n_workers = n_workers
        self.scheduler = scheduler
        self.spec = spec
        self.connect_timeout = connect_timeout  # [s]
        self.description = (f"Dask LocalCluster ({n_workers} worker processes x 1 thread)" if scheduler is None
                            else f"Dask cluster at {scheduler}")
        self._stack = contextlib.ExitStack()
        self._futures: dict[str, tuple[Any, Task]] = {}
        self._client: Any = None
        self._completed: Any = None
        self._run_id = uuid.uuid4().hex[:8]  # task keys of two jobs sharing a scheduler never collide

    def __enter__(self) -> DaskExecutor:
        import dask
        from distributed import Client, LocalCluster, as_completed

        try:
            if self.scheduler is None:
                with dask.config.set({PRE_SPAWN_ENVIRON: _pre_spawn_environ()}):
                    cluster = self._stack.enter_context(LocalCluster(
                        n_workers=self.n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        env=dict(SINGLE_THREAD_ENV)))
                self._client = self._stack.enter_context(Client(cluster))
            else:
                try:
                    self._client = self._stack.enter_context(Client(self.scheduler, timeout=self.connect_timeout))
                    self._client.wait_for_workers(1, timeout=self.connect_timeout)
                except (OSError, TimeoutError) as exc:
                    raise JobError(f"cannot use the Dask scheduler at {self.scheduler}: {exc}") from exc
                n = len(self._client.scheduler_info().get("workers", {}))
                self.description = f"Dask cluster at {self.scheduler} ({n} workers)"
            if self.spec is not None:
                self._check_workers(self.spec)
        except BaseException:
            self._stack.close()
            raise
        self._completed = as_completed([], with_results=False)
        return self

    def _check_workers(self, spec: LibrarySpec) -> None:
        want = spec.key()
        got = self._client.run(spec_key, spec.to_dict())
        bad = {addr: key for addr, key in got.items() if key != want}
        if bad:
            raise JobError(f"workers {sorted(bad)} compute spec key(s) {sorted(set(bad.values()))} where this "
                           f"process computes {want}: they run another gaitlib or schema version; install the "
                           f"same code on them")
        log.debug("all %d workers run the same gaitlib (spec key %s)", len(got), want)

    def __exit__(self, *exc: object) -> None:
        for fut, _ in self._futures.values():
            fut.cancel()
        self._futures.clear()
        self._stack.close()

    def submit(self, task: Task, spec: dict[str, Any]) -> None:
        fut = self._client.submit(solve_entry, task.kind, spec, task.args, key=f"{task.name}-{self._run_id}",
                                  priority=priority(task), pure=False)
        self._futures[fut.key] = (fut, task)
        self._completed.add(fut)

    def pending(self) -> int:
        return len(self._futures)

    def next_completed(self) -> Outcome:
        fut = next(self._completed)
        _, task = self._futures.pop(fut.key)
        try:
            return task, fut.result(), None
        except Exception as exc:  # the task raised, or its worker died too often (KilledWorker)
            return task, None, exc
        finally:
            fut.release()


def make_executor(*, workers: int, scheduler: str | None = None, spec: LibrarySpec | None = None,
                  interruption: Interruption | None = None) -> Executor:
    """Serial for one worker, else Dask: the scheduler at ``scheduler`` if given, else a new LocalCluster.
    (On Dask the solves run in other processes: a signal to this one ends the wait for them at once.)"""
    if scheduler is not None:
        return DaskExecutor(scheduler=scheduler, spec=spec)
    if workers == 1:
        return SerialExecutor(interruption)
    return DaskExecutor(n_workers=workers, spec=spec)
