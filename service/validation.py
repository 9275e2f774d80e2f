"""MuJoCo replays of plans for POST /v1/plans/validate, in a bounded pool of worker processes
(:class:`service.pool.WorkerPool`, as the on-demand plans).

The same rules as the on-demand solves of :mod:`service.engine`: at most ``max_concurrent_solves`` replays run
at once (in as many worker processes, started when first needed); a request that finds them all busy is
answered 503 with Retry-After at once; one that waits longer than ``solve_timeout`` is answered 504 while the
replay finishes in the background, and its verdict is kept for the retry (a replay is deterministic, so the
verdicts of the last ``VERDICT_CACHE`` plans are kept). The event loop never runs a replay.
"""

from __future__ import annotations

import asyncio
import functools
import hashlib
import json
import logging
import threading
from collections import OrderedDict
from typing import Any

from gaitlib.errors import InvalidInputError
from gaitlib.transitions.plans import TransitionPlan

from .config import ServiceSettings
from .engine import SHUTDOWN_GRACE, PlanFailedError, ServiceBusyError, SolveTimeoutError, WorkerUnavailableError
from .lifetime import die_with_parent
from .pool import PoolBusyError, PoolClosedError, RemoteError, WorkerDiedError, WorkerPool

__all__ = ["ReplayPool", "VERDICT_CACHE"]

log = logging.getLogger("service.validation")

VERDICT_CACHE = 256  # verdicts kept (a retry after a 504 finds its verdict here)


def _init_replay_worker(parent_main_thread: bool) -> None:
    die_with_parent(parent_main_thread=parent_main_thread)  # a killed service leaves no replay process behind
    import gaitlib.mujoco  # noqa: F401  (MuJoCo and the controller's CasADi code load once per process)


def _replay_in_worker(plan: TransitionPlan, steps: int) -> dict[str, Any]:
    """``gaitlib.mujoco.validate`` as the verdict dict with its summary; InvalidInputError crosses the pipe as
    itself (422), any other failure as PlanFailedError, logged here with its context (500)."""
    from gaitlib.mujoco import validate

    try:
        verdict = validate(plan, steps)
    except InvalidInputError:
        raise
    except Exception as exc:
        log.exception("the MuJoCo replay of the %s plan %s -> %s m/s (%d steps) failed", plan.method, plan.v1,
                      plan.v2, steps)
        raise PlanFailedError(f"the MuJoCo replay failed inside gaitlib: {type(exc).__name__}: {exc}") from None
    return {**verdict.to_dict(), "summary": verdict.summary()}


class ReplayPool:
    """Validates plans in worker processes (one instance per service process; used from its event loop only)."""

    def __init__(self, settings: ServiceSettings) -> None:
        self.settings = settings
        self._pool: WorkerPool | None = None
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
            pool = self._executor()
            try:
                pool.reserve()
            except PoolBusyError:
                n, wait = self.settings.max_concurrent_solves, self.settings.retry_after
                raise ServiceBusyError(f"all {n} replay slot{'s' if n != 1 else ''} are busy; retry after {wait} s",
                                       wait) from None
            except PoolClosedError:
                raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after) from None
            task = asyncio.get_running_loop().create_task(self._replay(key, pool, plan, steps))
            task.add_done_callback(functools.partial(self._finished, key, pool))
            self._inflight[key] = task
        timeout = self.settings.solve_timeout
        try:
            return await asyncio.wait_for(asyncio.shield(task), timeout)
        except TimeoutError:
            raise SolveTimeoutError(f"the MuJoCo replay of this plan did not finish within {timeout:g} s; it goes "
                                    "on in the background and its verdict will be kept: repeat the same request "
                                    "in a few seconds", self.settings.retry_after) from None

    def _finished(self, key: str, pool: WorkerPool, task: asyncio.Task[dict[str, Any]]) -> None:
        pool.release()
        if self._inflight.get(key) is task:
            del self._inflight[key]
        if not task.cancelled():
            task.exception()  # seen, even if every requester timed out

    async def _replay(self, key: str, pool: WorkerPool, plan: TransitionPlan, steps: int) -> dict[str, Any]:
        try:
            payload: dict[str, Any] = await pool.run(_replay_in_worker, plan, steps)
        except PoolClosedError:
            raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after) from None
        except (WorkerDiedError, RemoteError) as exc:
            log.error("the replay worker process failed: %s", exc)
            raise WorkerUnavailableError(f"the replay worker process stopped while validating this plan ({exc}); "
                                         "retry", self.settings.retry_after) from None
        self._verdicts[key] = payload
        while len(self._verdicts) > VERDICT_CACHE:
            self._verdicts.popitem(last=False)
        return payload

    def _executor(self) -> WorkerPool:
        if self._closed:
            raise WorkerUnavailableError("the service is shutting down", self.settings.retry_after)
        if self._pool is None:
            # spawned by the pool from the event loop's thread (see service.lifetime for why it matters)
            main_thread = threading.current_thread() is threading.main_thread()
            self._pool = WorkerPool("replay", self.settings.max_concurrent_solves, _init_replay_worker,
                                    (main_thread,), grace=SHUTDOWN_GRACE)
        return self._pool

    async def close(self) -> None:
        """Stop the worker processes (a running replay is abandoned after ``SHUTDOWN_GRACE`` seconds)."""
        self._closed = True
        pool, self._pool = self._pool, None
        if pool is not None:
            await pool.close()
