"""The job's schedule of optimal entries (continuation): which records each optimal task is given, and when.

No solve runs here: the tasks go to an executor that only records them, and the test hands the job the records a
solve would return (fields the scheduler reads: the key, ``ok``/``found``). What is checked is the dependency
logic of :class:`precompute.job._Run`: a pair is submitted once the pairs it continues from
(:meth:`LibrarySpec.optimal_starts`) are settled, with the first one's record as ``near`` if walkable, and the
second's as ``before`` (the secant predictor's second point) if that one is walkable too; and the order in which
the optimal tasks run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from gaitlib.library.format import LibrarySpec
from gaitlib.library.staging import Staging
from precompute.executors import Task
from precompute.interrupt import Interruption
from precompute.job import JobConfig, JobError, _digest, _Run, _topological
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


def test_only_the_two_end_pairs_start_at_once_from_the_end_orbits(run: tuple[_Run, RecordingExecutor]) -> None:
    state, executor = run
    submitted = executor.optimal()
    assert set(submitted) == {(0.15, 0.16), (0.18, 0.17)}
    assert all(len(args) == 2 for args in submitted.values())  # gait(v1), gait(v2): from the end orbits


def test_a_pair_two_apart_continues_from_its_neighbour_and_three_apart_from_the_secant_predictor(
        run: tuple[_Run, RecordingExecutor]) -> None:
    state, executor = run
    state.accept("optimal", (0.15, 0.16), _optimal(0.15, 0.16), reused=False)
    args = executor.optimal()[(0.15, 0.17)]
    assert [a["speed"] for a in args[:2]] == [0.15, 0.17]
    assert args[2:] == (_optimal(0.15, 0.16),)  # near only: no pair before (0.15, 0.16) on the line
    assert (0.15, 0.18) not in executor.optimal()  # waits for (0.15, 0.17)
    state.accept("optimal", (0.15, 0.17), _optimal(0.15, 0.17), reused=False)
    args = executor.optimal()[(0.15, 0.18)]
    assert args[2:] == (_optimal(0.15, 0.17), _optimal(0.15, 0.16))  # near, then before


def test_neighbouring_pairs_continue_along_v1_once_both_pairs_before_them_are_settled(
        run: tuple[_Run, RecordingExecutor]) -> None:
    state, executor = run
    for pair in ((0.15, 0.16), (0.15, 0.17)):
        state.accept("optimal", pair, _optimal(*pair), reused=False)
    assert executor.optimal()[(0.16, 0.17)][2:] == (_optimal(0.15, 0.17),)  # no 0.14: near alone
    state.accept("optimal", (0.16, 0.17), _optimal(0.16, 0.17), reused=False)
    state.accept("optimal", (0.16, 0.18), _optimal(0.16, 0.18), reused=False)
    assert (0.17, 0.18) not in executor.optimal()  # (0.15, 0.18) is not settled yet
    state.accept("optimal", (0.15, 0.18), _optimal(0.15, 0.18), reused=False)
    args = executor.optimal()[(0.17, 0.18)]
    assert [a["speed"] for a in args[:2]] == [0.17, 0.18]
    assert args[2:] == (_optimal(0.16, 0.18), _optimal(0.15, 0.18))  # the secant along v1


def test_a_pair_whose_near_is_not_walkable_starts_from_the_end_orbits_and_one_whose_before_is_not_from_near(
        run: tuple[_Run, RecordingExecutor]) -> None:
    state, executor = run
    state.accept("optimal", (0.18, 0.17), _optimal(0.18, 0.17, ok=False), reused=False)
    assert len(executor.optimal()[(0.18, 0.16)]) == 2  # near not walkable: from the end orbits
    state.accept("optimal", (0.18, 0.16), _optimal(0.18, 0.16), reused=False)
    args = executor.optimal()[(0.18, 0.15)]
    assert args[2:] == (_optimal(0.18, 0.16),)  # before (0.18, 0.17) not walkable: near alone
    assert executor.optimal()[(0.17, 0.16)][2:] == (_optimal(0.18, 0.16),)  # near walkable, no 0.19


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


def test_every_optimal_pair_is_submitted_and_runs_before_the_pairs_continued_from_it(tmp_path: Path) -> None:
    """Settling the submitted pairs in turn submits every pair once; a pair's order (its place among the optimal
    tasks) is above that of each pair continued from it, so the pairs the lines wait on run first."""
    speeds = (0.15, 0.16, 0.17, 0.18, 0.19, 0.20)
    state, executor = _job(tmp_path, speeds)
    spec = LibrarySpec(speeds=speeds, v_f=speeds[-1], optimal=True)
    settled = 0
    while settled < len([t for t in executor.tasks if t.kind == "optimal"]):
        task = [t for t in executor.tasks if t.kind == "optimal"][settled]
        state.accept("optimal", task.key, _optimal(*task.key), reused=False)
        settled += 1
    tasks = {t.key: t for t in executor.tasks if t.kind == "optimal"}
    assert len(tasks) == settled == len(spec.optimal_pairs())
    for pair, task in tasks.items():
        assert 0 <= task.order < 1
        for start in spec.optimal_starts(pair):  # type: ignore[arg-type]
            assert tasks[start].order > task.order
    assert max(tasks.values(), key=lambda t: t.order).key in ((0.15, 0.16), (0.20, 0.19))


def test_starts_that_form_a_cycle_are_refused() -> None:
    with pytest.raises(JobError, match="cycle"):
        _topological({(0.15, 0.16): ((0.15, 0.17),), (0.15, 0.17): ((0.16, 0.17),), (0.16, 0.17): ((0.15, 0.16),)})
    assert _topological({(0.15, 0.17): ((0.15, 0.16),), (0.15, 0.16): ()}) == [(0.15, 0.16), (0.15, 0.17)]
