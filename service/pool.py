"""The service's one bounded pool of worker processes, for on-demand plans and MuJoCo replays alike.

A :class:`WorkerPool` owns at most ``size`` spawned processes (``multiprocessing.Process`` with one ``Pipe``
each: public API only), started when first needed. Each runs one task at a time. The pool counts the tasks it
has accepted: a task that would exceed ``size`` is refused at once (:class:`PoolBusyError`, the service's 503),
never queued. Because the pool sends a task to a process itself, it knows which process runs what:

- a process that ended before it took its task (found dead when the task was sent, or killed before it read it:
  each process acknowledges a task as it takes it) never ran it, and the task goes to a fresh process, once;
- a process that dies while it runs a task fails that task alone with :class:`WorkerDiedError`, which says how
  it ended (killed by which signal, or its exit status); the other processes carry on;
- an exception raised by the task crosses the pipe as itself (gaitlib's errors pickle), so callers catch what
  gaitlib raised; one that cannot be pickled arrives as :class:`RemoteError` with its type and message.

Tasks are plain functions of picklable arguments, run as ``fn(*args)`` in the worker after ``initializer``.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import pickle
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

__all__ = ["WorkerPool", "PoolBusyError", "PoolClosedError", "WorkerDiedError", "RemoteError"]

log = logging.getLogger("service.pool")


class PoolBusyError(Exception):
    """Every process of the pool is running a task."""


class PoolClosedError(Exception):
    """The pool is closed (the service is stopping)."""


class WorkerDiedError(Exception):
    """The process running the task ended before it answered (``how`` says how, e.g. 'killed by SIGKILL')."""

    def __init__(self, how: str) -> None:
        super().__init__(how)
        self.how = how


class RemoteError(Exception):
    """A task raised an exception that could not be pickled: its type and message, as text."""


_READY, _STARTED = "ready", "started"


class _NeverStarted(Exception):
    """The process ended before it took the task (it never ran: safe to give to another process)."""


def _worker_main(conn: Connection, initializer: Callable[..., None] | None, initargs: tuple[Any, ...]) -> None:
    """A worker process: run ``initializer``, say ready, then answer tasks until the pipe closes or a None
    arrives. Answers are ("ok", value) or ("raised", exception)."""
    if initializer is not None:
        try:
            initializer(*initargs)
        except BaseException as exc:
            _send(conn, ("raised", exc))
            return
    conn.send((_READY, os.getpid()))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        conn.send((_STARTED, None))  # from here on the task may have had effects: it is never sent again
        fn, args = task
        try:
            answer: tuple[str, Any] = ("ok", fn(*args))
        except BaseException as exc:  # noqa: BLE001 - every failure of the task is its answer
            answer = ("raised", exc)
        _send(conn, answer)


def _send(conn: Connection, answer: tuple[str, Any]) -> None:
    """Send an answer; an exception that does not pickle (or unpickle) is sent as a RemoteError."""
    kind, value = answer
    if kind == "raised":
        try:
            pickle.loads(pickle.dumps(value))
        except Exception:
            value = RemoteError(f"{type(value).__name__}: {value}")
    conn.send((kind, value))


def _how(process: multiprocessing.process.BaseProcess) -> str:
    code = process.exitcode
    if code is None:
        return f"process {process.pid} stopped answering"
    if code < 0:
        return f"process {process.pid} killed by {signal.Signals(-code).name}"
    return f"process {process.pid} exited with status {code}"


@dataclass
class _Worker:
    process: multiprocessing.process.BaseProcess
    conn: Connection
    ready: bool = False  # its initializer ran
    started: bool = False  # it took the task it was sent


class WorkerPool:
    """At most ``size`` worker processes of one kind (see the module's docstring).

    Args:
        kind: what the processes do, for the log ("solver", "replay").
        size: processes, and tasks accepted at once.
        initializer, initargs: run once in every process before its first task (picklable).
        grace: [s] a closing pool lets running tasks finish this long before it terminates their processes.
    """

    def __init__(self, kind: str, size: int, initializer: Callable[..., None] | None = None,
                 initargs: tuple[Any, ...] = (), *, grace: float = 2.0) -> None:
        self.kind, self.size = kind, int(size)
        self._initializer, self._initargs = initializer, initargs
        self.grace = grace
        self._context = multiprocessing.get_context("spawn")
        self._idle: list[_Worker] = []
        self._busy: dict[int, _Worker] = {}  # the workers running a task, by id
        self._accepted = 0  # tasks accepted and not yet answered
        self._lock = threading.Lock()
        self._closed = False

    # ------------------------------------------------------------------------------------------ state
    @property
    def free(self) -> int:
        """Tasks the pool would accept now."""
        return 0 if self._closed else self.size - self._accepted

    def pids(self) -> list[int]:
        """The pids of the live processes (idle and running)."""
        with self._lock:
            workers = [*self._idle, *self._busy.values()]
        return sorted(w.process.pid for w in workers if w.process.pid is not None and w.process.is_alive())

    # ------------------------------------------------------------------------------------------- tasks
    def reserve(self) -> None:
        """Accept one task, or raise PoolBusyError / PoolClosedError. The caller runs it (:meth:`run`) and then,
        also if it never got to run it, calls :meth:`release` once."""
        with self._lock:
            if self._closed:
                raise PoolClosedError(f"the {self.kind} pool is closed")
            if self._accepted >= self.size:
                raise PoolBusyError(f"all {self.size} {self.kind} process{'es' if self.size != 1 else ''} are busy")
            self._accepted += 1

    def release(self) -> None:
        """The task accepted by :meth:`reserve` is done (answered, failed, or abandoned before it ran)."""
        with self._lock:
            self._accepted -= 1

    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` in a worker process, for a task accepted by :meth:`reserve`, and return its value.

        Raises:
            whatever ``fn`` raised (or RemoteError); WorkerDiedError; PoolClosedError.
        """
        for attempt in (1, 2):  # a task no process took goes to a fresh process, once
            worker = self._take()
            worker.started = False
            try:
                worker.conn.send((fn, args))
            except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
                how = _how(self._reap(worker))
            else:
                with self._lock:
                    self._busy[id(worker)] = worker
                try:
                    # the thread hands the process back when it answers, even if the caller stopped waiting
                    kind, value = await asyncio.to_thread(self._exchange, worker)
                    break
                except _NeverStarted as exc:
                    how = str(exc)
            if attempt == 2:
                raise WorkerDiedError(how)
            log.warning("a %s process ended before it took a task (%s); giving the task to another", self.kind, how)
        if kind == "raised":
            raise value
        return value

    def _take(self) -> _Worker:
        """An idle live process, or a new one."""
        with self._lock:
            if self._closed:
                raise PoolClosedError(f"the {self.kind} pool is closed")
            while self._idle:
                worker = self._idle.pop()
                if worker.process.is_alive():
                    return worker
                log.warning("a %s process ended while idle (%s)", self.kind, _how(self._reap(worker)))
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_worker_main, args=(child, self._initializer, self._initargs),
                                        daemon=True, name=f"gaitlib-{self.kind}")
        process.start()  # from the caller's thread: see service.lifetime for why the thread matters
        child.close()
        log.info("started a %s process (pid %d)", self.kind, process.pid)
        return _Worker(process, parent)

    def _exchange(self, worker: _Worker) -> tuple[str, Any]:
        """:meth:`_receive`, then the process is idle again (or stopped, if the pool closed meanwhile)."""
        try:
            answer = self._receive(worker)
        finally:
            with self._lock:
                self._busy.pop(id(worker), None)
        with self._lock:
            if self._closed:
                self._stop(worker)
            elif worker.ready:  # a process whose initializer failed has ended
                self._idle.append(worker)
        return answer

    def _receive(self, worker: _Worker) -> tuple[str, Any]:
        """The worker's answer (after its ready message, for a new process), or WorkerDiedError."""
        while True:
            ready = wait([worker.conn, worker.process.sentinel])
            if worker.conn in ready:
                try:
                    kind, value = worker.conn.recv()
                except (EOFError, OSError):
                    raise self._died(worker) from None
                if kind == _READY:
                    worker.ready = True
                    continue
                if kind == _STARTED:
                    worker.started = True
                    continue
                if kind == "raised" and not worker.ready:  # its initializer failed: the process has ended
                    self._reap(worker)
                return kind, value
            raise self._died(worker)

    def _died(self, worker: _Worker) -> Exception:
        how = _how(self._reap(worker))
        return WorkerDiedError(how) if worker.started else _NeverStarted(how)

    @staticmethod
    def _reap(worker: _Worker) -> multiprocessing.process.BaseProcess:
        worker.process.join(1.0)
        worker.conn.close()
        return worker.process

    def _stop(self, worker: _Worker) -> None:
        try:
            worker.conn.send(None)
        except OSError:
            pass

    # ------------------------------------------------------------------------------------------- close
    async def close(self) -> None:
        """Refuse new tasks; idle processes exit at once, running ones get ``grace`` seconds to finish, then are
        terminated."""
        with self._lock:
            self._closed = True
            idle, self._idle = self._idle, []
        for worker in idle:
            self._stop(worker)
        deadline = time.monotonic() + self.grace
        for worker in idle:
            await asyncio.to_thread(worker.process.join, max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.terminate()
            worker.conn.close()
        while self._busy and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        with self._lock:
            running = list(self._busy.values())
        for worker in running:  # still running its task after the grace period: abandoned
            worker.process.terminate()
            await asyncio.to_thread(worker.process.join, 1.0)
