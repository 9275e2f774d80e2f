"""The precompute job: solve every entry of an orbit library, stage each result, publish atomically.

The job holds no math. Each entry is one call of :mod:`gaitlib.library.build` on plain data:

1. (26) at every grid speed: ``solve_gait_entry(spec, v)``;
2. (30) for every pair of :meth:`LibrarySpec.connection_pairs` whose two gaits were found:
   ``solve_connection_entry(spec, gait(v), gait(v'))``;
3. (29) for every pair of :meth:`LibrarySpec.same_surface_pairs` if the gait at v_f was found:
   ``solve_same_surface_entry(spec, gait(v_f), v1, v2)``;
4. if the spec asks for them, the optimal transition for every pair of :meth:`LibrarySpec.optimal_pairs`
   whose two gaits were found: ``solve_optimal_entry(spec, gait(v1), gait(v2), near, before)``, where ``near``
   and ``before`` are the walkable records of the pairs it continues from (:meth:`LibrarySpec.optimal_starts`,
   nearest first; the secant predictor through the two), submitted once those pairs are settled (none for the
   two pairs at the grid's ends that have no start pair; fewer if a start pair was skipped, failed or is not
   walkable). Among the optimal tasks, those with the longer chains of pairs waiting on them run first.

The phases are dependencies, not barriers: a connection is submitted as soon as its two gaits are known
and the same-surface entries as soon as the v_f gait is, so no worker idles while a phase drains. Every
result is put into :class:`gaitlib.library.Staging` the moment it arrives (a killed job loses only the
entries that were running); a restarted job reuses what is staged. A staged connection or same-surface
entry carries the SHA-256 of the gait records it was solved from (``_inputs``) and is reused only if those
records are still the same, so a re-solved gait can never be mixed with entries derived from another one.
When every entry is in, :func:`gaitlib.library.publish` writes a new version and switches ``current`` to
it; then the staging directory is removed.

A library that grows: when ``current`` is a version of another spec, its entries with the same content keys
(:mod:`gaitlib.library.reuse`: robot, settings, options, code and the entry's own inputs) are staged for this spec
first (:mod:`precompute.grow`) and reused like any staged entry; the new gaits are solved next to the reused ones
(:func:`gaitlib.library.build.grown_optima`). At the end the job reports its task graph's times
(:meth:`_Run.task_times`), from which the summary prints the critical path and the predicted wall times on more
workers (:mod:`gaitlib.library.schedule`).

With ``validation`` (``--validate``), the complete version is first written unpublished
(``staging/<key>/candidate``), every plan it answers is replayed in MuJoCo (:mod:`precompute.validation`, one
task per plan, staged under ``staging/<key>/verdicts/<method>/`` like the solves), and the version is then
published with its verdicts (:func:`gaitlib.library.validation.publish_validated`). A current version of the
same spec without verdicts (or with verdicts replayed otherwise) is validated the same way, without solving.

A job whose library is already current (its ``current`` version was made from the same spec with the same
code: the version's name ends with :meth:`LibrarySpec.key`, which hashes the spec, the schema and gaitlib's
version and sources, and it opens and verifies, and, if asked, holds verdicts replayed the same way) solves
nothing and publishes no identical version, unless ``rebuild`` is set. ``keep`` removes the oldest versions beyond
the newest ``keep`` (never ``current``).

Interrupted (SIGINT, SIGTERM; see :mod:`precompute.interrupt`), the job publishes nothing and stages nothing
that comes back after the signal (it may have been cut short); it raises
:class:`~precompute.interrupt.JobInterrupted`. A signal during the publish step lets it complete, and one during
or after it (removing the staging and old versions) does not stop the job: it returns its result, published.

Executors (:mod:`precompute.executors`): in-process without Dask for one worker, else a
``distributed.LocalCluster`` of single-threaded worker processes, or an existing scheduler. The solvers
are built once per worker process by gaitlib itself (its problem classes cache their builds), so tasks
carry only plain data: the spec as a dict, gait records, speeds.
"""

from __future__ import annotations

import contextlib
import logging
import shutil
import time
import traceback
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gaitlib.library.format import LibrarySpec, speed_key
from gaitlib.library.reuse import known_gaits
from gaitlib.library.root import LibraryRoot
from gaitlib.library.schedule import SWEEP
from gaitlib.library.staging import Staging
from gaitlib.library.validation import ValidationSpec, publish_validated
from gaitlib.library.writer import publish, write_version

from .errors import JobError
from .executors import Executor, make_executor
from .grow import Grown, stage_published_entries, start_chain
from .interrupt import Interruption
from .progress import NullReporter, Reporter
from .results import JobConfig, JobResult, KindCounts, TaskFailure
from .tasks import INPUTS_FIELD, KINDS, TASK_TIME_FIELD, VERDICTS, Key, Task
from .tasks import inputs_digest as _digest
from .tasks import plain as _plain
from .versions import current_version_of, library_lock

if TYPE_CHECKING:
    from gaitlib.library.reader import OrbitLibrary

__all__ = ["JobConfig", "JobResult", "KindCounts", "TaskFailure", "library_lock", "run_job"]

log = logging.getLogger(__name__)



def _critical_ranks(after: Mapping[Key, Sequence[Key]], starts: Mapping[Key, Sequence[Key]]) -> dict[Key, float]:
    """Each optimal pair's order among the optimal tasks, in [0, 1): the longer the chain of pairs continued from
    it (itself included), the sooner it runs, so that the neighbouring pairs, on which every line waits, are not
    queued behind pairs that nothing waits for."""
    length: dict[Key, int] = {}
    for pair in reversed(_topological(starts)):  # every pair after the pairs continued from it
        length[pair] = 1 + max((length[d] for d in after.get(pair, ())), default=0)
    top = max(length.values(), default=1)
    return {pair: (n - 1) / top for pair, n in length.items()}


def _topological(starts: Mapping[Key, Sequence[Key]]) -> list[Key]:
    """The pairs ordered so that each comes after its start pairs (JobError on a cycle)."""
    order: list[Key] = []
    state: dict[Key, int] = {}  # 1: on the path, 2: placed
    for root in starts:
        if state.get(root):
            continue
        state[root] = 1
        stack = [(root, iter(starts.get(root, ())))]
        while stack:
            node, deps = stack[-1]
            for dep in deps:
                if state.get(dep) == 1:
                    raise JobError(f"the optimal pairs' starts form a cycle through {_fmt(dep)}")
                if not state.get(dep):
                    state[dep] = 1
                    stack.append((dep, iter(starts.get(dep, ()))))
                    break
            else:
                stack.pop()
                state[node] = 2
                order.append(node)
    return order


def _ok(kind: str, record: Mapping[str, Any]) -> bool:
    if kind.startswith(VERDICTS):
        return bool(record["passed"])
    return bool(record["ok"] if kind in ("same_surface", "optimal") else record["found"])


def _why_not_ok(kind: str, record: Mapping[str, Any]) -> str:
    if kind.startswith(VERDICTS):
        return f"did not pass in MuJoCo: {'; '.join(record.get('failures', []))}"
    return f"not found: {record.get('status')} {record.get('reason', '')}"


def _record_key(kind: str, record: Mapping[str, Any]) -> Key:
    if kind == "gaits":
        return (speed_key(record["speed"]),)
    if kind == "connections":
        return speed_key(record["v"]), speed_key(record["v_next"])
    return speed_key(record["v1"]), speed_key(record["v2"])


def _public(record: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in record.items() if k not in (INPUTS_FIELD, TASK_TIME_FIELD)}


# ------------------------------------------------------------------------------------------- the job
class _Run:
    """State of one run: what is known, what is submitted, the counts."""

    def __init__(self, config: JobConfig, staging: Staging, executor: Executor, reporter: Reporter,
                 interruption: Interruption, grown: Grown | None = None) -> None:
        self.interruption = interruption
        # a growing library: the gaits reused from the published version, and what the new ones are solved next to
        self.reused_gaits = {r["speed"] for r in grown.gaits} if grown is not None else set()
        self.known_gaits = known_gaits(grown.gaits) if grown is not None and grown.gaits else ()
        self.spec = config.spec
        self.spec_dict = self.spec.to_dict()
        self.staging = staging
        self.executor = executor
        self.reporter = reporter
        self.records: dict[str, dict[Key, dict[str, Any]]] = {k: {} for k in KINDS}
        self.handled: dict[str, set[Key]] = {k: set() for k in KINDS}  # reused, submitted or skipped
        self.counts = {k: KindCounts() for k in KINDS}
        self.failures: list[TaskFailure] = []
        self.t_run = self.t_last_gait = float("nan")  # [s] when the run began, when its last gait was solved
        conn = self.spec.connection_pairs()
        self.conn_by_speed: dict[float, list[Key]] = {v: [] for v in self.spec.speeds}
        for a, b in conn:
            self.conn_by_speed[a].append((a, b))
            self.conn_by_speed[b].append((a, b))
        self.counts["gaits"].total = len(self.spec.speeds)
        self.counts["connections"].total = len(conn)
        self.counts["same_surface"].total = len(self.spec.same_surface_pairs())
        self.optimal_by_speed: dict[float, list[Key]] = {v: [] for v in self.spec.speeds}
        # continuation: each optimal pair but two is solved from the optima of the pairs before it on its line
        # (LibrarySpec.optimal_starts), once those are settled
        self.optimal_starts: dict[Key, tuple[Key, ...]] = {}
        self.optimal_after: dict[Key, list[Key]] = {}
        self.optimal_running: set[Key] = set()  # submitted, no record yet
        for a, b in self.spec.optimal_pairs():
            self.optimal_by_speed[a].append((a, b))
            self.optimal_by_speed[b].append((a, b))
            starts = self.spec.optimal_starts((a, b))
            self.optimal_starts[(a, b)] = starts
            for start in starts:
                self.optimal_after.setdefault(start, []).append((a, b))
        self.optimal_rank = _critical_ranks(self.optimal_after, self.optimal_starts)
        self.counts["optimal"].total = len(self.spec.optimal_pairs())

    # a record arrived (from staging or from a task): keep it, count it, unlock what depends on it
    def accept(self, kind: str, key: Key, record: dict[str, Any], *, reused: bool) -> None:
        self.records[kind][key] = record
        c = self.counts[kind]
        ok = _ok(kind, record)
        c.reused += reused
        c.solved += not reused
        c.found += ok
        c.failed += not ok
        seconds = float(record.get("solve_time", record.get("wall_time", float("nan"))))
        c.solve_times.append(seconds)
        self.reporter.advance(kind, reused=reused, ok=ok)
        what = "reused" if reused else ("replayed" if kind.startswith(VERDICTS) else "solved")
        if not ok:
            log.warning("%s %s %s but %s", kind, _fmt(key), what, _why_not_ok(kind, record))
        else:
            log.debug("%s %s %s (%.3f s)", kind, _fmt(key), what, seconds)
        if kind == "gaits":
            if not reused:
                self.t_last_gait = time.perf_counter()
            self._gait_known(key[0])
        elif kind == "optimal":
            self._optimal_done(key)

    def _gait_known(self, v: float) -> None:
        gaits = self.records["gaits"]
        for kind, by_speed in (("optimal", self.optimal_by_speed), ("connections", self.conn_by_speed)):
            for pair in by_speed[v]:
                if pair in self.handled[kind]:
                    continue
                a, b = (gaits.get((s,)) for s in pair)
                failed = [s for s, r in zip(pair, (a, b), strict=True) if r is not None and not r["found"]]
                if failed:
                    self._skip(kind, [pair], f"no gait found at {_fmt(tuple(failed))}")
                elif a is not None and b is not None:
                    if kind == "optimal":
                        self._schedule_optimal(pair)
                    else:
                        self._schedule(Task(kind, pair, (a, b), _digest(a, b)))
        if v == self.spec.v_f:
            pairs = self.spec.same_surface_pairs()
            f = gaits[(v,)]
            if not f["found"]:
                self._skip("same_surface", pairs, f"the gait at v_f = {v} m/s was not found")
                return
            inputs = _digest(f)
            for v1, v2 in pairs:
                self._schedule(Task("same_surface", (v1, v2), (f, v1, v2), inputs))

    def _schedule_optimal(self, pair: Key) -> None:
        """Submit (or reuse) the optimal transition of ``pair`` once its gaits are known and the pair it continues
        from is settled: solved, skipped or failed. Its start is that pair's record if walkable, else none (the
        end orbits)."""
        if pair in self.handled["optimal"]:
            return
        gaits = self.records["gaits"]
        a, b = (gaits.get((s,)) for s in pair)
        if a is None or b is None:
            return
        starts = self.optimal_starts.get(pair, ())
        if any(k not in self.handled["optimal"] or k in self.optimal_running for k in starts):
            return  # not all settled yet: this pair is scheduled when the last one is
        # the walkable records of the start pairs, nearest first (near, then before for the secant predictor), as
        # long as each is walkable. Not before2 (the quadratic predictor): in a build of the default grid its pairs
        # four or more apart took a median of 45 iterations against 33 with the secant (8,988 against 8,980 in all)
        chain = start_chain(starts, self._walkable_optimal)
        self._schedule(Task("optimal", pair, (a, b, *chain), _digest(a, b, *chain), self.optimal_rank[pair]))

    def _walkable_optimal(self, key: Key) -> dict[str, Any] | None:
        """The optimal record of ``key`` if it is in and walkable, else None."""
        record = self.records["optimal"].get(key)
        return record if record is not None and record["ok"] else None

    def _optimal_done(self, key: Key) -> None:
        """The optimal pair ``key`` is settled (solved, reused, skipped or failed): its successors may start."""
        self.optimal_running.discard(key)
        for pair in self.optimal_after.get(key, ()):
            self._schedule_optimal(pair)

    def _skip(self, kind: str, keys: Sequence[Key], why: str) -> None:
        keys = [k for k in keys if k not in self.handled[kind]]
        if not keys:
            return
        self.handled[kind].update(keys)
        self.counts[kind].skipped += len(keys)
        self.reporter.skip(kind, len(keys))
        log.warning("skipping %d %s entr%s (%s): %s", len(keys), kind, "y" if len(keys) == 1 else "ies", why,
                    ", ".join(_fmt(k) for k in keys[:6]) + (", ..." if len(keys) > 6 else ""))
        if kind == "optimal":
            for key in keys:
                self._optimal_done(key)

    def _schedule(self, task: Task) -> None:
        """Reuse the staged record if it is valid for these inputs, else submit the task."""
        self.handled[task.kind].add(task.key)
        staged = self.staging.get(task.kind, task.key)
        if staged is not None:
            if _record_key(task.kind, staged) != task.key:
                log.warning("ignoring staged %s %s: it holds the entry %s", task.kind, _fmt(task.key),
                            _fmt(_record_key(task.kind, staged)))
            elif task.inputs is not None and staged.get(INPUTS_FIELD) != task.inputs:
                log.warning("ignoring staged %s %s: solved from other gait records", task.kind, _fmt(task.key))
            else:
                self.accept(task.kind, task.key, staged, reused=True)
                return
        if task.kind == "optimal":
            self.optimal_running.add(task.key)
        self.executor.submit(task, self.spec_dict)

    def collect(self, task: Task, record: dict[str, Any] | None, error: BaseException | None) -> None:
        # after a signal nothing is staged: the solve may have been cut short by it, whatever it reports
        if self.interruption.discards(f"the {task.kind} entry {_fmt(task.key)}", record if error is None else None):
            self.interruption.check()
        with self.interruption.deferred():  # a signal now takes effect once the entry is staged and counted
            self._collect(task, record, error)

    def _collect(self, task: Task, record: dict[str, Any] | None, error: BaseException | None) -> None:
        if error is not None or record is None:
            self.counts[task.kind].errors += 1
            message = "".join(traceback.format_exception_only(type(error), error)).strip() if error else "no record"
            self.failures.append(TaskFailure(task.kind, task.key, message))
            log.error("%s %s raised instead of returning a record: %s", task.kind, _fmt(task.key), message,
                      exc_info=error if log.isEnabledFor(logging.DEBUG) else None)
            if task.kind == "optimal":
                self._optimal_done(task.key)
            return
        record = _plain(record)
        if _record_key(task.kind, record) != task.key:
            raise JobError(f"task {task.name} returned the record of {_fmt(_record_key(task.kind, record))}")
        if task.inputs is not None:
            record[INPUTS_FIELD] = task.inputs
        self.staging.put(task.kind, task.key, record)  # first: a kill after this line loses nothing
        self.accept(task.kind, task.key, record, reused=False)

    def run(self) -> None:
        self.t_run = time.perf_counter()
        self.reporter.start({k: c.total for k, c in self.counts.items()})
        for v in self.spec.speeds:
            if self.known_gaits and v not in self.reused_gaits:  # solved next to the reused gaits
                self._schedule(Task("gaits", (v,), (v, self.known_gaits), _digest(self.known_gaits)))
            else:
                self._schedule(Task("gaits", (v,), (v,), None))
        reused = {k: c.reused for k, c in self.counts.items()}
        if sum(reused.values()):
            log.info("reusing %d staged entries from %s (%s)", sum(reused.values()), self.staging.dir,
                     ", ".join(f"{k} {n}" for k, n in reused.items()))
        else:
            log.info("nothing staged for this spec at %s; solving every entry", self.staging.dir)
        self._drain()

    def _drain(self) -> None:
        while self.executor.pending():
            self.collect(*self.executor.next_completed())

    def reuse_current(self) -> None:
        """The current version already holds every entry of the spec: count them as reused, solve nothing."""
        self.counts = {**self.counts, **_current_counts(self.spec)}

    def validate(self, library: OrbitLibrary, vspec: ValidationSpec) -> None:
        """Replay every plan ``library`` answers in MuJoCo (:mod:`precompute.validation`), reusing staged verdicts."""
        from gaitlib.planner import library_plans

        from .validation import VERDICT_KINDS, verdict_kind, verdict_tasks

        totals = Counter(verdict_kind(method) for method, _, _ in library_plans(library))
        for kind in VERDICT_KINDS:
            self.records[kind] = {}
            self.handled[kind] = set()
            self.counts[kind] = KindCounts(total=totals[kind])
        self.reporter.start({k: totals[k] for k in VERDICT_KINDS})
        log.info("validating %d plans in MuJoCo (%s; %d steps of the final orbit after each plan)", totals.total(),
                 ", ".join(f"{k.removeprefix(VERDICTS)} {totals[k]}" for k in VERDICT_KINDS), vspec.extra_steps)
        for task in verdict_tasks(library, vspec):  # composed here one by one, replayed by the executor meanwhile
            self._schedule(task)
        reused = sum(self.counts[k].reused for k in VERDICT_KINDS)
        if reused:
            log.info("reusing %d staged verdicts from %s", reused, self.staging.dir)
        self._drain()

    def task_times(self) -> tuple[dict[Any, float], bool]:
        """The task graph's times (:func:`gaitlib.library.schedule.spec_graph`): every entry's task wall time on its
        worker (:data:`~precompute.tasks.TASK_TIME_FIELD`; an entry reused from a published version has only its
        solve time; 0 for an entry not stored), and for the sweep the wall time from the start of the run to its last
        gait if this run solved gaits (measured: True), else the sum of the gaits' solve times (a lower bound:
        False)."""
        times: dict[Any, float] = {}
        for kind in ("connections", "same_surface", "optimal"):
            for key, record in self.records[kind].items():
                t = float(record.get(TASK_TIME_FIELD, record.get("solve_time", float("nan"))))
                times[(kind, *key)] = t if t == t else 0.0  # NaN: no time recorded
        measured = self.t_last_gait == self.t_last_gait
        sweep = self.t_last_gait - self.t_run if measured else sum(
            float(r["solve_time"]) for r in self.records["gaits"].values() if r["solve_time"] == r["solve_time"])
        times[SWEEP] = sweep
        return times, measured

    def verdicts(self) -> list[dict[str, Any]]:
        """The verdict records, as they are published."""
        return [_public(r) for kind, recs in self.records.items() if kind.startswith(VERDICTS)
                for r in recs.values()]


def _current_counts(spec: LibrarySpec) -> dict[str, KindCounts]:
    """The counts of a job whose current version holds every entry of ``spec``: all reused."""
    counts = {k: KindCounts() for k in KINDS}
    for kind, n in (("gaits", len(spec.speeds)), ("connections", len(spec.connection_pairs())),
                    ("same_surface", len(spec.same_surface_pairs())), ("optimal", len(spec.optimal_pairs()))):
        counts[kind].total = counts[kind].reused = n
    return counts


def validated_with(version: Path, vspec: ValidationSpec) -> bool:
    """Whether the version at ``version`` holds verdicts replayed as ``vspec`` says."""
    from gaitlib.library.reader import OrbitLibrary

    validation = OrbitLibrary.open(version).validation
    return validation is not None and validation.spec == vspec


def _fmt(key: Key) -> str:
    return " -> ".join(f"{v:g}" for v in key) + " m/s"


def _open(version: Path, spec: LibrarySpec) -> OrbitLibrary:
    from gaitlib.library.reader import OrbitLibrary

    return OrbitLibrary.open(version, params=spec.params, settings=spec.settings)


def _solved_records(state: _Run) -> list[list[dict[str, Any]]]:
    """The solved entries of each kind (in :data:`KINDS` order, as ``publish`` takes them), sorted by key."""
    return [[_public(state.records[k][key]) for key in sorted(state.records[k])] for k in KINDS]


@contextlib.contextmanager
def _layout_of_this_code(staging: Staging) -> Iterator[None]:
    """Writing staged records: one that lacks a field is of an older layout under the same code version."""
    try:
        yield
    except KeyError as exc:
        raise JobError(f"a record lacks the field {exc} that this gaitlib writes: {staging.dir} holds entries made "
                       f"by other code of the same version; delete it and run again") from exc


def run_job(config: JobConfig, *, reporter: Reporter | None = None,
            interruption: Interruption | None = None) -> JobResult:
    """Build (or finish building) the library ``config.spec`` at ``config.out`` and publish it.

    Entries staged by an earlier, interrupted run of the same spec are reused. Nothing is published if a
    task raised (``result.failures``); the staged entries stay, so running again retries only those.

    Args:
        interruption: where the signal handlers record SIGINT/SIGTERM (see :mod:`precompute.interrupt`;
            installed by the command line). Without one, signals are not looked at.

    Raises:
        JobLockedError: another job holds the library directory. JobError: the cluster cannot be used.
        JobInterrupted: a signal came before the publish; nothing was published and nothing that came back after
            it was staged (a signal during the publish lets it complete, and the job then returns as usual).
    """
    reporter = reporter or NullReporter()
    interruption = interruption or Interruption()
    t0 = time.perf_counter()
    spec = config.spec
    vspec = config.validation
    with library_lock(config.out):
        LibraryRoot(config.out).remove_stale_partials()
        current = None if config.rebuild else current_version_of(config.out, spec)
        if current is not None and (vspec is None or validated_with(current, vspec)):
            log.info("the library at %s is up to date: its current version %s was made from this spec with this "
                     "code%s; nothing to solve, no new version (--rebuild solves it again)", config.out,
                     current.name, "" if vspec is None else " and holds verdicts replayed the same way")
            result = JobResult(spec=spec, out=config.out, executor="nothing (up to date)",
                               counts=_current_counts(spec), failures=[], wall_time=float("nan"), version=current,
                               up_to_date=True)
            interruption.published(current)  # nothing left to do but prune: a signal changes nothing (exit 0)
            if config.keep is not None:
                result.removed = LibraryRoot(config.out).prune(config.keep)
            result.wall_time = time.perf_counter() - t0
            return result
        staging = Staging(config.out, spec)
        grown = stage_published_entries(config.out, spec, staging) if current is None and not config.rebuild \
            else None
        executor = make_executor(workers=config.n_workers, scheduler=config.scheduler, spec=spec,
                                 interruption=interruption, worker_timeout=config.worker_timeout)
        if current is None:
            log.info("building orbit library %s at %s: %d speeds %g..%g m/s, %d connections (max jump %g m/s), "
                     "%d same-surface pairs on v_f = %g m/s, %d optimal transitions, N = %d; %s", spec.key(),
                     config.out, len(spec.speeds), spec.speeds[0], spec.speeds[-1], len(spec.connection_pairs()),
                     spec.max_jump, len(spec.same_surface_pairs()), spec.v_f, len(spec.optimal_pairs()), spec.steps,
                     executor.description)
        else:
            log.info("the current version %s at %s holds every entry of this spec but no verdicts replayed this "
                     "way: validating it (nothing to solve); %s", current.name, config.out, executor.description)
        source = current
        try:
            with executor:
                state = _Run(config, staging, executor, reporter, interruption, grown)
                if current is None:
                    state.run()
                else:
                    state.reuse_current()
                if vspec is not None and not state.failures:
                    interruption.check()
                    if source is None:  # the complete version, unpublished: what the published one will answer
                        source = staging.dir / "candidate"
                        shutil.rmtree(source, ignore_errors=True)  # left by a killed run
                        with _layout_of_this_code(staging):
                            write_version(source, spec, *_solved_records(state))
                    state.validate(_open(source, spec), vspec)
        finally:
            reporter.close()
        result = JobResult(spec=spec, out=config.out, executor=executor.description, counts=state.counts,
                           failures=state.failures, wall_time=float("nan"), validation=vspec, grown=grown)
        if current is None:
            result.task_times, result.sweep_measured = state.task_times()
        if state.failures:
            log.error("%d entries raised; not publishing. The %d staged entries at %s are kept: run the job again "
                      "to retry only the rest", len(state.failures), sum(len(r) for r in state.records.values()),
                      staging.dir)
        else:
            interruption.check()  # a signal after the last entry: nothing is published
            with interruption.deferred():  # begun, the publish is completed (it is atomic and short)
                if vspec is None:
                    with _layout_of_this_code(staging):
                        result.version = publish(config.out, spec, *_solved_records(state))
                else:
                    assert source is not None  # written above
                    result.verdicts = state.verdicts()
                    result.version = publish_validated(config.out, spec, source, vspec, result.verdicts)
                interruption.published(result.version)  # done: a signal from now on changes nothing (exit 0)
                staging.remove()
                with contextlib.suppress(OSError):  # staging/ itself, if no other spec has entries there
                    staging.dir.parent.rmdir()
            if config.keep is not None:
                result.removed = LibraryRoot(config.out).prune(config.keep)
    result.wall_time = time.perf_counter() - t0
    return result
