"""MuJoCo replays of plans for POST /v1/plans/validate, in a bounded pool of worker processes.

The same rules as the on-demand solves of :mod:`service.engine`: at most ``max_concurrent_solves`` replays run
at once (in as many worker processes, started when first needed); a request that finds them all busy is
answered 503 with Retry-After at once; one that waits longer than ``solve_timeout`` is answered 504 while the
replay finishes in the background, and its verdict is kept for the retry (a replay is deterministic, so the
verdicts of the last ``VERDICT_CACHE`` plans are kept). The event loop never runs a replay.
"""

from __future__ import annotations

import asyncio
import functools
import gc
import hashlib
import json
import logging
import multiprocessing
import threading
import time
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from gaitlib.errors import InvalidInputError
from gaitlib.transitions.plans import TransitionPlan

from .config import ServiceSettings
from .engine import SHUTDOWN_GRACE, PlanFailedError, ServiceBusyError, SolveTimeoutError, WorkerUnavailableError
from .lifetime import die_with_parent

__all__ = ["ReplayPool", "VERDICT_CACHE"]

log = logging.getLogger("service.validation")

VERDICT_CACHE = 256  # verdicts kept (a retry after a 504 finds its verdict here)


def _init_replay_worker(parent_main_thread: bool) -> None:
    die_with_parent(parent_main_thread=parent_main_thread)  # a killed service leaves no replay process behind
    import gaitlib.mujoco  # noqa: F401  (MuJoCo and the controller's CasADi code load once per process)


def _replay_in_worker(plan: TransitionPlan, steps: int) -> tuple[str, Any]:
    """``gaitlib.mujoco.validate`` as plain data: ("ok", verdict dict with its summary) or (kind, message);
    exceptions never cross the pipe."""
    from gaitlib.mujoco import validate

    try:
        verdict = validate(plan, steps)
    except InvalidInputError as exc:
        return "invalid", str(exc)
    except Exception as exc:
        log.exception("the MuJoCo replay of the %s plan %s -> %s m/s (%d steps) failed", plan.method, plan.v1,
                      plan.v2, steps)
        return "error", f"{type(exc).__name__}: {exc}"
    return "ok", {**verdict.to_dict(), "summary": verdict.summary()}


class ReplayPool:
    """Validates plans in worker processes (one instance per service process; used from its event loop only)."""

    def __init__(self, settings: ServiceSettings) -> None:
        self.settings = settings
        self._pool: ProcessPoolExecutor | None = None
        self._free_slots = settings.max_concurrent_solves
        self._inflight: dict[str, asyncio.Task[dict[str, Any]]] = {}
        self._verdicts: OrderedDict[str, dict[str, Any]] = OrderedDict()
        self._closed = False

    async def validate(self, plan: TransitionPlan, steps: int) -> dict[str, Any]:
        """The verdict (``Verdict.to_dict()`` and its summary) of ``steps`` steps of ``plan`` in MuJoCo.

        Raises:
            ServiceBusyError: every replay slot is taken (503). SolveTimeoutError: too slow (504).
            WorkerUnavailableError: a worker process died or the service is stopping (503).
            InvalidInputError: gaitlib refused the plan (422). PlanFailedError: a fault in gaitlib (500).
        """
        key = hashlib.sha256(json.dumps([plan.to_dict(), steps], sort_keys=True).encode()).hexdigest()
        if key in self._verdicts:
            self._verdicts.move_to_end(key)
            return self._verdicts[key]
        task = self._inflight.get(key)
        if task is None:  # a retry after a 504 joins the replay still running
            if self._free_slots <= 0:
                n, wait = self.settings.max_concurrent_solves, self.settings.retry_after
                raise ServiceBusyError(f"all {n} replay slot{'s' if n != 1 else ''} are busy; retry after {wait} s",
                                       wait)
            self._free_slots -= 1
            task = asyncio.get_running_loop().create_task(self._replay(key, plan, steps))
            task.add_done_callback(functools.partial(self._finished, key))
            self._inflight[key] = task
        timeout = self.settings.solve_timeout
        try:
            return await asyncio.wait_for(asyncio.shield(task), timeout)
        except TimeoutError:
            raise SolveTimeoutError(f"the MuJoCo replay of this plan did not finish within {timeout:g} s; it goes "
                                    "on in the background and its verdict will be kept: repeat the same request "
                                    "in a few seconds", self.settings.retry_after) from None

    def _finished(self, key: str, task: asyncio.Task[dict[str, Any]]) -> None:
        self._free_slots += 1
        if self._inflight.get(key) is task:
            del self._inflight[key]
        if not task.cancelled():
            task.exception()  # seen, even if every requester timed out

    async def _replay(self, key: str, plan: TransitionPlan, steps: int) -> dict[str, Any]:
        pool = self._executor()
        try:
            status, payload = await asyncio.wrap_future(pool.submit(_replay_in_worker, plan, steps))
        except (BrokenProcessPool, RuntimeError) as exc:  # RuntimeError: submit after shutdown
            if self._pool is pool:
                self._pool = None
            pool.shutdown(wait=False, cancel_futures=True)
            log.error("the replay worker process failed: %r", exc)
            raise WorkerUnavailableError("the replay worker process stopped while validating this plan (logged); "
                                         "retry", self.settings.retry_after) from None
        if status == "invalid":
            raise InvalidInputError(payload)
        if status != "ok":
            raise PlanFailedError(f"the MuJoCo replay failed inside gaitlib: {payload}")
        self._verdicts[key] = payload
        while len(self._verdicts) > VERDICT_CACHE:
            self._verdicts.popitem(last=False)
        return payload

    def _executor(self) -> ProcessPoolExecutor:
        if self._closed:
            raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after)
        if self._pool is None:
            # spawned by submit() from the event loop's thread (see service.lifetime for why it matters)
            main_thread = threading.current_thread() is threading.main_thread()
            self._pool = ProcessPoolExecutor(max_workers=self.settings.max_concurrent_solves,
                                             mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_replay_worker, initargs=(main_thread,))
        return self._pool

    async def close(self) -> None:
        """Stop the worker processes (a running replay is abandoned after ``SHUTDOWN_GRACE`` seconds)."""
        self._closed = True
        pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = list((getattr(pool, "_processes", None) or {}).values())  # no public handle on them
        pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + SHUTDOWN_GRACE
        for p in processes:
            await asyncio.to_thread(p.join, max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.terminate()
        await asyncio.to_thread(pool.shutdown, wait=True)  # then collect its semaphores (see PlanEngine.close)
        del pool, processes
        gc.collect()
