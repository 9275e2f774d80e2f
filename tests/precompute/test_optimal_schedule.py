"""The job's schedule of optimal entries (continuation): which records each optimal task is given, and when.

No solve runs here: the tasks go to an executor that only records them, and the test hands the job the records a
solve would return (fields the scheduler reads: the key, ``ok``/``found``). What is checked is the dependency
logic of :class:`precompute.job._Run`: a pair is submitted once the pair it continues from is settled, with that
pair's record as ``near`` if walkable, and with near's own near as ``before`` (the secant predictor's second
point) if that one is walkable too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from gaitlib.library.format import LibrarySpec
from gaitlib.library.staging import Staging
from precompute.executors import Task
from precompute.interrupt import Interruption
from precompute.job import JobConfig, _digest, _Run
from precompute.progress import NullReporter

SPEEDS = (0.15, 0.16, 0.17, 0.18)


class RecordingExecutor:
    """Keeps every submitted task; runs none."""

    description = "recording"

    def __init__(self) -> None:
        self.tasks: list[Task] = []

    def submit(self, task: Task, spec: dict[str, Any]) -> None:
        self.tasks.append(task)

    def optimal(self) -> dict[tuple[float, float], tuple[Any, ...]]:
        return {t.key: t.args for t in self.tasks if t.kind == "optimal"}  # type: ignore[misc]


def _gait(v: float) -> dict[str, Any]:
    return {"speed": v, "found": True}


def _optimal(v1: float, v2: float, ok: bool = True) -> dict[str, Any]:
    return {"v1": v1, "v2": v2, "ok": ok, "solve_time": 1.0}


def _job(tmp_path: Path, speeds: tuple[float, ...]) -> tuple[_Run, RecordingExecutor]:
    spec = LibrarySpec(speeds=speeds, v_f=speeds[-1], optimal=True)
    executor = RecordingExecutor()
    state = _Run(JobConfig(spec=spec, out=tmp_path / "lib"), Staging(tmp_path / "lib", spec), executor,  # type: ignore[arg-type]
                 NullReporter(), Interruption())
    for v in speeds:
        state.accept("gaits", (v,), _gait(v), reused=False)
    return state, executor


@pytest.fixture()
def run(tmp_path: Path) -> tuple[_Run, RecordingExecutor]:
    return _job(tmp_path, SPEEDS)


def test_neighbouring_pairs_start_at_once_and_the_others_wait_for_the_pair_they_continue_from(
        run: tuple[_Run, RecordingExecutor]) -> None:
    state, executor = run
    submitted = executor.optimal()
    assert set(submitted) == {(0.15, 0.16), (0.16, 0.15), (0.16, 0.17), (0.17, 0.16), (0.17, 0.18), (0.18, 0.17)}
    assert all(len(args) == 2 for args in submitted.values())  # gait(v1), gait(v2): from the end orbits


def test_a_pair_two_apart_continues_from_its_neighbour_and_three_apart_from_the_secant_predictor(
        run: tuple[_Run, RecordingExecutor]) -> None:
    state, executor = run
    state.accept("optimal", (0.15, 0.16), _optimal(0.15, 0.16), reused=False)
    args = executor.optimal()[(0.15, 0.17)]
    assert [a["speed"] for a in args[:2]] == [0.15, 0.17]
    assert args[2:] == (_optimal(0.15, 0.16),)  # near only: (0.15, 0.16) continues from no pair
    assert (0.15, 0.18) not in executor.optimal()  # waits for (0.15, 0.17)
    state.accept("optimal", (0.15, 0.17), _optimal(0.15, 0.17), reused=False)
    args = executor.optimal()[(0.15, 0.18)]
    assert args[2:] == (_optimal(0.15, 0.17), _optimal(0.15, 0.16))  # near, then before


def test_a_pair_whose_before_is_not_walkable_continues_from_near_alone(run: tuple[_Run, RecordingExecutor]) -> None:
    state, executor = run
    state.accept("optimal", (0.18, 0.17), _optimal(0.18, 0.17, ok=False), reused=False)
    assert len(executor.optimal()[(0.18, 0.16)]) == 2  # near not walkable: from the end orbits
    state.accept("optimal", (0.18, 0.16), _optimal(0.18, 0.16), reused=False)
    args = executor.optimal()[(0.18, 0.15)]
    assert args[2:] == (_optimal(0.18, 0.16),)


def test_the_task_inputs_include_every_record_it_starts_from(run: tuple[_Run, RecordingExecutor]) -> None:
    """A staged entry solved from other start records is not reused: the input digest covers near and before."""
    state, executor = run
    state.accept("optimal", (0.15, 0.16), _optimal(0.15, 0.16), reused=False)
    state.accept("optimal", (0.15, 0.17), _optimal(0.15, 0.17), reused=False)
    task = next(t for t in executor.tasks if t.kind == "optimal" and t.key == (0.15, 0.18))
    a, b, near, before = task.args
    assert task.inputs == _digest(a, b, near, before)
    assert task.inputs not in (_digest(a, b, near), _digest(a, b))


def test_a_pair_four_apart_continues_from_the_secant_predictor_not_the_quadratic(tmp_path: Path) -> None:
    """The job gives no pair a third record (before2): in a build of the default grid the quadratic predictor took
    more iterations per pair than the secant (precompute/job.py)."""
    state, executor = _job(tmp_path, (0.15, 0.16, 0.17, 0.18, 0.19))
    for v2 in (0.16, 0.17, 0.18):
        state.accept("optimal", (0.15, v2), _optimal(0.15, v2), reused=False)
    task = next(t for t in executor.tasks if t.kind == "optimal" and t.key == (0.15, 0.19))
    a, b, *chain = task.args
    assert chain == [_optimal(0.15, 0.18), _optimal(0.15, 0.17)]  # near, before
    assert task.inputs == _digest(a, b, *chain)
