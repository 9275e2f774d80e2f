"""The service's worker pool (service.pool) on real spawned processes: bounded, exceptions cross as themselves,
a process killed mid-task fails that task alone and says how it ended, and closing stops every process."""

from __future__ import annotations

import asyncio
import os
import pickle
import signal
import time

import pytest

from gaitlib.errors import (
    EntryNotFoundError,
    GaitServiceUnavailableError,
    InvalidInputError,
    SolverFailedError,
    TransitionError,
)
from gaitlib.robots.links import RobotDescriptionError
from service.pool import PoolBusyError, PoolClosedError, RemoteError, WorkerDiedError, WorkerPool


def _echo(x: object) -> object:
    return x


def _pid() -> int:
    return os.getpid()


def _raise(exc: BaseException) -> None:
    raise exc


class _Unpicklable(Exception):
    def __init__(self, message: str, *, code: int) -> None:  # keyword-only: does not unpickle
        super().__init__(message)
        self.code = code


def _raise_unpicklable() -> None:
    raise _Unpicklable("no way back", code=3)


def _note_pid_and_sleep(path: str, seconds: float) -> int:
    with open(path + ".tmp", "w") as f:
        f.write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(seconds)
    return os.getpid()


def _sleep(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_gaitlib_errors_pickle_with_their_fields() -> None:
    for exc in (InvalidInputError("v1 must be in [0.15, 0.3] m/s, got 0.5"), EntryNotFoundError("no gait 0.155"),
                SolverFailedError("(29) failed", status="Infeasible_Problem_Detected", result={"J2": 1.0}),
                TransitionError("(30) failed", status="Maximum_Iterations_Exceeded"),
                GaitServiceUnavailableError("busy", status_code=503, errors=[{"field": "v1"}]),
                RobotDescriptionError("joint 'hip' axis is off the sagittal plane")):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc) and vars(back) == vars(exc)


async def _run(pool: WorkerPool, fn: object, *args: object) -> object:
    pool.reserve()
    try:
        return await pool.run(fn, *args)  # type: ignore[arg-type]
    finally:
        pool.release()


def test_tasks_answer_and_raise_as_themselves_and_the_pool_is_bounded() -> None:
    async def main() -> None:
        pool = WorkerPool("test", 2)
        try:
            assert await _run(pool, _echo, {"a": [1, 2]}) == {"a": [1, 2]}
            with pytest.raises(SolverFailedError, match="solver status: Infeasible") as err:
                await _run(pool, _raise, SolverFailedError("no plan", status="Infeasible"))
            assert err.value.status == "Infeasible"
            with pytest.raises(RemoteError, match="_Unpicklable: no way back"):
                await _run(pool, _raise_unpicklable)
            pool.reserve()
            pool.reserve()
            with pytest.raises(PoolBusyError, match="all 2 test processes are busy"):
                pool.reserve()
            first = asyncio.gather(pool.run(_sleep, 0.5), pool.run(_sleep, 0.5))
            pids = await first
            pool.release()
            pool.release()
            assert len(set(pids)) == 2 and sorted(pids) == pool.pids()  # two processes, both kept
        finally:
            await pool.close()
        assert pool.pids() == []
        with pytest.raises(PoolClosedError):
            pool.reserve()
    asyncio.run(main())


@pytest.mark.slow
def test_a_process_killed_mid_task_fails_that_task_alone_and_says_how(tmp_path) -> None:
    async def main() -> None:
        pool = WorkerPool("test", 2)
        try:
            pool.reserve()
            pool.reserve()
            note = tmp_path / "victim.pid"
            victim = asyncio.ensure_future(pool.run(_note_pid_and_sleep, str(note), 60.0))
            other = asyncio.ensure_future(pool.run(_note_pid_and_sleep, str(tmp_path / "other.pid"), 2.0))
            while not note.exists():
                await asyncio.sleep(0.05)
            killed = int(note.read_text())
            os.kill(killed, signal.SIGKILL)
            with pytest.raises(WorkerDiedError, match=f"process {killed} killed by SIGKILL"):
                await asyncio.wait_for(victim, 30)
            assert await asyncio.wait_for(other, 30) != killed  # the other process carried on
            pool.release()
            pool.release()
            assert await _run(pool, _echo, 7) == 7  # a new process takes the next task
            assert killed not in pool.pids()
        finally:
            await pool.close()
    asyncio.run(main())


@pytest.mark.slow
def test_an_idle_process_that_died_never_loses_the_next_task() -> None:
    async def main() -> None:
        pool = WorkerPool("test", 1)
        try:
            pid = await _run(pool, _pid)
            os.kill(pid, signal.SIGKILL)
            await asyncio.sleep(0.3)
            assert await _run(pool, _pid) != pid  # ran in a fresh process, once
        finally:
            await pool.close()
    asyncio.run(main())


def test_closing_terminates_a_task_that_overruns_the_grace_period(tmp_path) -> None:
    async def main() -> None:
        pool = WorkerPool("test", 1, grace=0.5)
        pool.reserve()
        note = tmp_path / "pid"
        task = asyncio.ensure_future(pool.run(_note_pid_and_sleep, str(note), 60.0))
        while not note.exists():  # the process has taken the task
            await asyncio.sleep(0.05)
        pid = int(note.read_text())
        t0 = time.monotonic()
        await pool.close()
        assert time.monotonic() - t0 < 30.0
        with pytest.raises(WorkerDiedError, match=f"process {pid} killed by SIGTERM"):
            await task
        pool.release()
    asyncio.run(main())
