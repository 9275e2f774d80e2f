"""``python -m service --workers N``: N uvicorn worker processes serving one listening socket, and the supervisor
that starts them, restarts one that dies, and shuts them down gracefully.

Why not uvicorn's own supervisor (``uvicorn.run(..., workers=N)``): on SIGTERM it keeps its copy of the listening
socket open until every worker has exited. While the workers finish the requests in flight, the kernel goes on
queueing new connections on that socket, which nobody accepts any more: they hang until the supervisor exits and
are then reset (15.5 s in a retest). Its workers also end by re-raising SIGTERM, which skips Python's exit-time
clean-up (multiprocessing's semaphores, then reported leaked).

Here:

- SIGTERM or SIGINT: the supervisor closes its socket at once and sends SIGTERM to the workers, which close theirs
  at once (uvicorn's graceful shutdown), so new connections are refused from then on. Each worker answers the
  requests in flight within ``shutdown_timeout`` seconds (then cancels what is left), stops its solver processes
  and exits with status 0 through Python's normal exit. A worker still running ``shutdown_timeout +
  WORKER_EXIT_MARGIN`` seconds after the signal is killed. The exit status is 0.
- SIGHUP is passed on to every worker: each re-opens the library (:mod:`service.served`).
- A worker that dies is replaced. One that cannot start (exit status 3, the start-up failure of
  :func:`service.app.create_app`: settings or a library that cannot be served) stops the service with exit
  status 1, instead of being restarted forever.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
from multiprocessing.process import BaseProcess
from types import FrameType
from typing import Any

__all__ = ["serve_workers", "WORKER_EXIT_MARGIN", "STARTUP_FAILURE"]

log = logging.getLogger("service")

STARTUP_FAILURE = 3  # exit status of a worker that cannot start (service.app.STARTUP_FAILURE, uvicorn's)
EXIT_OK, EXIT_FAILED = 0, 1
WORKER_EXIT_MARGIN = 10.0  # [s] after the grace period, for a worker to stop its solver processes and exit
WATCH_PERIOD = 0.5  # [s] how often the supervisor looks at its workers
LOG_FORMAT = "%(levelname)s:     %(name)s: %(message)s"


def _exit_cleanly(signum: int, frame: FrameType | None) -> None:
    """In a worker: uvicorn re-raises the signal it handled once it has shut down; exit with status 0 through
    Python's normal exit (multiprocessing's clean-up runs) instead of being killed by it."""
    raise SystemExit(EXIT_OK)


def _worker(config: Any, sock: socket.socket, log_level: str) -> None:
    """A worker process: serve ``sock`` with uvicorn (the app built by ``config``'s factory in this process)."""
    import uvicorn

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, _exit_cleanly)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)  # until the app handles it (service.app: a reload)
    logging.basicConfig(level=log_level.upper(), format=LOG_FORMAT)
    config.configure_logging()
    uvicorn.Server(config).run(sockets=[sock])


class _Supervisor:
    def __init__(self, config: Any, workers: int, shutdown_timeout: float, log_level: str) -> None:
        self.config = config
        self.n = workers
        self.shutdown_timeout = shutdown_timeout
        self.log_level = log_level
        self.context = multiprocessing.get_context("spawn")
        self.sock: socket.socket | None = None
        self.workers: list[BaseProcess] = []
        self.stopping: int | None = None  # the signal that stops the service
        self.status = EXIT_OK
        self.wake = threading.Event()

    # ------------------------------------------------------------------------------------ signals
    def _on_stop(self, signum: int, frame: FrameType | None) -> None:
        if self.stopping is None:
            self.stopping = signum
            self._close_socket()  # first: from now on no connection is queued where nobody accepts it
            self._signal_workers(signal.SIGTERM)
        self.wake.set()

    def _on_hup(self, signum: int, frame: FrameType | None) -> None:
        if self.stopping is None:
            log.info("SIGHUP received: passed on to the %d workers (each re-opens the library)", len(self.workers))
            self._signal_workers(signal.SIGHUP)

    def _close_socket(self) -> None:
        if self.sock is not None:
            self.sock.close()

    def _signal_workers(self, sig: int) -> None:
        for w in self.workers:
            if w.pid is not None and w.exitcode is None:
                try:
                    os.kill(w.pid, sig)
                except ProcessLookupError:
                    pass

    # ------------------------------------------------------------------------------------ workers
    def _start_worker(self) -> BaseProcess | None:
        """A new worker process; None if the service is stopping (its socket may be closed already)."""
        if self.stopping is not None:
            return None
        w = self.context.Process(target=_worker, args=(self.config, self.sock, self.log_level),
                                 name="gaitlib-service-worker")
        try:
            w.start()
        except (OSError, ValueError):  # the socket was closed by a signal meanwhile
            if self.stopping is None:
                raise
            return None
        return w

    def _watch(self) -> None:
        """Replace workers that died; stop the service if one could not start."""
        for i, w in enumerate(self.workers):
            if w.exitcode is None or self.stopping is not None:
                continue
            if w.exitcode == STARTUP_FAILURE:
                log.error("worker process %s could not start (exit status %d, logged above): stopping the service",
                          w.pid, w.exitcode)
                self.status = EXIT_FAILED
                self._on_stop(signal.SIGTERM, None)
                return
            how = (f"killed by {signal.Signals(-w.exitcode).name}" if w.exitcode < 0
                   else f"exited with status {w.exitcode}")
            log.warning("worker process %s %s: starting another", w.pid, how)
            replacement = self._start_worker()
            if replacement is not None:
                self.workers[i] = replacement

    def run(self) -> int:
        previous = {sig: signal.signal(sig, self._on_stop) for sig in (signal.SIGTERM, signal.SIGINT)}
        previous[signal.SIGHUP] = signal.signal(signal.SIGHUP, self._on_hup)
        try:
            self.sock = self.config.bind_socket()
            for _ in range(self.n):
                w = self._start_worker()
                if w is not None:
                    self.workers.append(w)
            log.info("supervisor %d: %d worker processes on http://%s:%d", os.getpid(), self.n, self.config.host,
                     self.config.port)
            while self.stopping is None:
                self.wake.wait(WATCH_PERIOD)
                self._watch()
            self._shutdown()
        finally:
            self._close_socket()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        return self.status

    def _shutdown(self) -> None:
        assert self.stopping is not None
        log.info("%s received: new connections are refused; the %d workers finish the requests in flight (at most "
                 "%g s) and stop", signal.Signals(self.stopping).name, len(self.workers), self.shutdown_timeout)
        self._signal_workers(signal.SIGTERM)  # also those started since (a replacement racing the signal)
        deadline = time.monotonic() + self.shutdown_timeout + WORKER_EXIT_MARGIN
        for w in self.workers:
            w.join(max(0.0, deadline - time.monotonic()))
            if w.exitcode is None:
                log.error("worker process %s did not stop within %g s: killing it", w.pid,
                          self.shutdown_timeout + WORKER_EXIT_MARGIN)
                w.kill()
                w.join()
        log.info("every worker process stopped")


def serve_workers(config: Any, workers: int, *, shutdown_timeout: float, log_level: str) -> int:
    """Serve ``config`` (a ``uvicorn.Config`` whose app is an import string) with ``workers`` processes until
    SIGTERM or SIGINT; returns the exit status (0, or 1 if a worker could not start)."""
    return _Supervisor(config, workers, shutdown_timeout, log_level).run()
