"""Log lines of the solves on Dask workers, forwarded to the job's log: the sweep's (26) progress line per gait.

A worker runs the whole sweep in its first gait task (:func:`gaitlib.library.build.grid_optima`), a minute or
more on the default grid; its per-gait INFO lines would stay in the worker's process. :class:`ForwardLogs`, a
worker plugin, sends each record of the :data:`FORWARDED` loggers as a Dask event, tagged with the key of the task
that logged it; the job subscribes (:func:`subscriber`) and logs the records of its own tasks (key suffix: its run
id) under the same logger names, so the job's levels and handlers decide what shows. Imported only on Dask (it
imports distributed).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from distributed import WorkerPlugin
from distributed.worker import thread_state

__all__ = ["FORWARDED", "TOPIC", "ForwardLogs", "subscriber"]

FORWARDED = ("gaitlib.optimization.sweep",)  # the loggers forwarded
TOPIC = "precompute-log"  # the Dask event topic


class _ToJob(logging.Handler):
    """Sends each record to the scheduler as an event of :data:`TOPIC`."""

    def __init__(self, worker: Any) -> None:
        super().__init__(logging.INFO)
        self.worker = worker

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.worker.log_event(TOPIC, {"key": str(getattr(thread_state, "key", "")), "name": record.name,
                                          "level": record.levelno, "worker": str(self.worker.name),
                                          "message": record.getMessage()})
        except Exception:  # a log line must never fail a solve
            self.handleError(record)


class ForwardLogs(WorkerPlugin):
    """On each worker (those that join later too): the :data:`FORWARDED` loggers at INFO, sent to the job instead
    of the worker's stderr."""

    name = "precompute-forward-logs"

    def setup(self, worker: Any) -> None:
        self.handler = _ToJob(worker)
        for name in FORWARDED:
            logger = logging.getLogger(name)
            logger.addHandler(self.handler)
            logger.setLevel(logging.INFO)
            logger.propagate = False

    def teardown(self, worker: Any) -> None:
        for name in FORWARDED:
            logger = logging.getLogger(name)
            logger.removeHandler(self.handler)
            logger.setLevel(logging.NOTSET)
            logger.propagate = True


def subscriber(run_id: str) -> Callable[[tuple[float, Any]], None]:
    """The job's handler of :data:`TOPIC` events: logs the records of its own tasks (keys ending ``-run_id``)."""
    suffix = f"-{run_id}"

    def on_event(event: tuple[float, Any]) -> None:
        msg = event[1]
        if isinstance(msg, dict) and str(msg.get("key", "")).endswith(suffix):
            # each worker that gets a gait task runs the (deterministic) sweep: its lines say which worker
            logging.getLogger(str(msg.get("name"))).log(int(msg.get("level", logging.INFO)), "worker %s: %s",
                                                        msg.get("worker"), msg.get("message"))

    return on_event
