"""Where the tasks run: in this process, or on Dask (a new LocalCluster or an existing scheduler).

An executor takes :class:`~precompute.tasks.Task` objects at any time (also while results are coming
back) and returns outcomes in completion order. The solvers are built once per worker process by
gaitlib's own caches, so a task carries only plain data.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import itertools
import logging
import time
import uuid
from typing import Any, Protocol

from gaitlib.library.format import LibrarySpec

from ._env import SINGLE_THREAD_ENV
from .errors import JobError
from .interrupt import Interruption
from .tasks import CodeMismatch, Task, code_identity, describe_code, priority, solve_checked, timed_entry

__all__ = ["Outcome", "Executor", "SerialExecutor", "DaskExecutor", "CodeMismatchError", "make_executor"]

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
                return task, timed_entry(task.kind, spec, task.args), None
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


#: [s] how long the job waits for a scheduler that does not answer before it gives up
CONNECT_TIMEOUT = 20.0
#: [s] while no worker is connected, the warning that says so is repeated this often
NO_WORKER_WARN_EVERY = 10.0
POLL_PERIOD = 0.05  # [s] how often the job looks for a finished task
WORKER_POLL_PERIOD = 2.0  # [s] how often it asks the scheduler how many workers it has while it waits


#: [s] a LocalCluster's worker process has this long to exit at the end of a job before it is killed. Its exit frees
#: every solver it built (hundreds of MB of CasADi graphs and IPOPT instances): on a loaded 2-core machine that
#: took more than the 4 s that closing the cluster allows, and distributed then logged "Worker process still alive
#: after 4.0 seconds, killing" at a normal end.
WORKER_CLOSE_TIMEOUT = 60.0


async def _close_nannies(nannies: list[Any], timeout: float) -> None:
    await asyncio.gather(*(nanny.close(timeout=timeout, reason="precompute-job-done") for nanny in nannies))


def _close_workers(cluster: Any, timeout: float) -> None:
    """Close a LocalCluster's workers (their nannies), each with ``timeout`` seconds to exit, before the cluster is
    closed (which would allow 4 s); a worker that does not exit in time is still killed, with distributed's
    warning."""
    nannies = list(cluster.workers.values())
    if nannies:
        cluster.sync(_close_nannies, nannies, timeout)


class CodeMismatchError(JobError):
    """Workers run another gaitlib (another version or other sources, :func:`precompute.tasks.code_identity`)."""


class DaskExecutor:
    """Tasks on Dask: a new ``LocalCluster`` of ``n_workers`` single-threaded processes, or the cluster
    behind ``scheduler``.

    Before the first task, every worker must run the same gaitlib as this process (version, code hash, spec key:
    :func:`~precompute.tasks.code_identity`), else :class:`CodeMismatchError` naming both; a worker that joins
    later and runs other code is refused by its first task (:func:`~precompute.tasks.solve_checked`). While no
    worker is connected the job waits, warning every ``warn_every`` seconds, and gives up with :class:`JobError`
    after ``worker_timeout`` seconds (None: waits for ever)."""

    def __init__(self, *, n_workers: int | None = None, scheduler: str | None = None,
                 spec: LibrarySpec | None = None, connect_timeout: float = CONNECT_TIMEOUT,
                 worker_timeout: float | None = None, warn_every: float = NO_WORKER_WARN_EVERY) -> None:
        if (n_workers is None) == (scheduler is None):
            raise ValueError("give exactly one of n_workers and scheduler")
        self.n_workers = n_workers
        self.scheduler = scheduler
        self.spec = spec
        self.connect_timeout = connect_timeout  # [s]
        self.worker_timeout = worker_timeout  # [s]
        self.warn_every = warn_every  # [s]
        self.description = (f"Dask LocalCluster ({n_workers} worker processes x 1 thread)" if scheduler is None
                            else f"Dask cluster at {scheduler}")
        self._stack = contextlib.ExitStack()
        self._futures: dict[str, tuple[Any, Task]] = {}
        self._client: Any = None
        self._completed: Any = None
        self._identity: dict[str, str] | None = None
        self._run_id = uuid.uuid4().hex[:8]  # task keys of two jobs sharing a scheduler never collide

    @property
    def where(self) -> str:
        return self.scheduler if self.scheduler is not None else "the local cluster"

    def __enter__(self) -> DaskExecutor:
        import dask
        from distributed import Client, LocalCluster, as_completed

        try:
            if self.scheduler is None:
                with dask.config.set({PRE_SPAWN_ENVIRON: _pre_spawn_environ()}):
                    cluster = self._stack.enter_context(LocalCluster(
                        n_workers=self.n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        env=dict(SINGLE_THREAD_ENV)))
                # closed (last in, first out) after the client: first the workers, each given the time to exit
                self._stack.callback(_close_workers, cluster, WORKER_CLOSE_TIMEOUT)
                self._client = self._stack.enter_context(Client(cluster))
            else:
                try:
                    self._client = self._stack.enter_context(Client(self.scheduler, timeout=self.connect_timeout))
                except (OSError, TimeoutError, ValueError) as exc:  # ValueError: not an address
                    raise JobError(f"cannot reach the Dask scheduler at {self.scheduler} (no answer within "
                                   f"{self.connect_timeout:g} s): {exc}") from exc
            # the workers' sweep lines (one per gait) in this job's log (precompute.forward)
            from .forward import TOPIC, ForwardLogs, subscriber

            self._client.subscribe_topic(TOPIC, subscriber(self._run_id))
            self._client.register_plugin(ForwardLogs())
            self._wait_for_workers()
            if self.scheduler is not None:
                self.description = f"Dask cluster at {self.scheduler} ({self._n_connected()} workers)"
            if self.spec is not None:
                self._identity = code_identity(self.spec.to_dict())
                self._check_workers(self._identity)
        except BaseException:
            self._stack.close()
            raise
        self._completed = as_completed([], with_results=False)
        return self

    def _n_connected(self) -> int:
        return len(self._client.scheduler_info(n_workers=-1).get("workers", {}))

    def _wait_for_workers(self) -> None:
        """Return once a worker is connected; warn every ``warn_every`` s until then, JobError after
        ``worker_timeout`` s."""
        t0 = time.monotonic()
        warned = t0
        while self._n_connected() == 0:
            waited = time.monotonic() - t0
            if self.worker_timeout is not None and waited >= self.worker_timeout:
                raise JobError(f"no Dask worker connected to {self.where} for {waited:.0f} s (--worker-timeout "
                               f"{self.worker_timeout:g}): giving up; nothing is published, the entries staged so "
                               f"far are kept: run the same command again to resume")
            if time.monotonic() - warned >= self.warn_every:
                warned = time.monotonic()
                log.warning("no Dask worker connected to %s for %.0f s; waiting (%d tasks pending%s)", self.where,
                            waited, len(self._futures), "" if self.worker_timeout is None else
                            f"; giving up after {self.worker_timeout:g} s, --worker-timeout")
            time.sleep(min(WORKER_POLL_PERIOD, max(0.1, self.warn_every / 4)))

    def _check_workers(self, want: dict[str, str]) -> None:
        got = self._client.run(code_identity, self.spec.to_dict() if self.spec is not None else {})
        bad = {addr: ident for addr, ident in got.items() if ident != want}
        if bad:
            theirs = "; ".join(f"{addr} runs {describe_code(ident)}" for addr, ident in sorted(bad.items()))
            raise CodeMismatchError(f"refusing the Dask workers that run other code: {theirs}; this job runs "
                                    f"{describe_code(want)}. Install the same gaitlib on every worker")
        log.debug("all %d workers run %s", len(got), describe_code(want))

    def __exit__(self, *exc: object) -> None:
        for fut, _ in self._futures.values():
            fut.cancel()
        self._futures.clear()
        self._stack.close()

    def submit(self, task: Task, spec: dict[str, Any]) -> None:
        fut = self._client.submit(solve_checked, task.kind, spec, task.args, self._identity,
                                  key=f"{task.name}-{self._run_id}", priority=priority(task), pure=False)
        self._futures[fut.key] = (fut, task)
        self._completed.add(fut)

    def pending(self) -> int:
        return len(self._futures)

    def _wait_for_a_result(self) -> None:
        """Block until a task is done, watching that the cluster still has workers."""
        last_check = time.monotonic()
        while not self._completed.has_ready():
            time.sleep(POLL_PERIOD)
            if time.monotonic() - last_check >= WORKER_POLL_PERIOD:
                last_check = time.monotonic()
                if self._n_connected() == 0:
                    self._wait_for_workers()
                    last_check = time.monotonic()

    def next_completed(self) -> Outcome:
        self._wait_for_a_result()
        fut = next(self._completed)
        _, task = self._futures.pop(fut.key)
        try:
            return task, fut.result(), None
        except CodeMismatch as exc:  # a worker of other code joined the cluster
            raise CodeMismatchError(f"refusing a Dask worker that joined with other code: {exc}") from exc
        except Exception as exc:  # the task raised, or its worker died too often (KilledWorker)
            return task, None, exc
        finally:
            fut.release()


def make_executor(*, workers: int, scheduler: str | None = None, spec: LibrarySpec | None = None,
                  interruption: Interruption | None = None, worker_timeout: float | None = None) -> Executor:
    """Serial for one worker, else Dask: the scheduler at ``scheduler`` if given, else a new LocalCluster.
    (On Dask the solves run in other processes: a signal to this one ends the wait for them at once.)"""
    if scheduler is not None:
        return DaskExecutor(scheduler=scheduler, spec=spec, worker_timeout=worker_timeout)
    if workers == 1:
        return SerialExecutor(interruption)
    return DaskExecutor(n_workers=workers, spec=spec, worker_timeout=worker_timeout)
