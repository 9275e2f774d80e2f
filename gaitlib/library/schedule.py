"""The precompute job's task graph and what it allows: its critical path and a list-scheduling simulation of its
schedule on P workers, from task times (measured: the solve times a library stores).

The graph is the job's (:mod:`precompute.job`): the gaits (26) are one sequential computation (the sweep polishes
each speed from its neighbours; one node, ``("sweep",)``); every connection (30), same-surface entry (29) and optimal
transition waits for it; an optimal transition also waits for the pairs it is continued from
(:meth:`~gaitlib.library.format.LibrarySpec.optimal_starts`). Workers take the ready task of highest priority as
the job's executors do (gaits, then optimal transitions by the length of the chain waiting on them, then
connections, then same-surface entries).

Everything here is a pure function of the graph and the times; :func:`library_graph` builds both from a library.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .format import LibrarySpec, speed_key

if TYPE_CHECKING:
    from .reader import OrbitLibrary

__all__ = ["TaskGraph", "Schedule", "critical_path", "simulate", "spec_graph", "spec_graph_nodes", "library_graph",
           "predict"]

Node = Hashable
SWEEP: tuple[str] = ("sweep",)  # the node of the gaits' sweep
#: The job's priorities by kind (precompute.tasks.PRIORITY): higher runs first
KIND_PRIORITY = {"sweep": 3.0, "optimal": 2.0, "connections": 1.0, "same_surface": 0.0}


@dataclass(frozen=True)
class TaskGraph:
    """Tasks with their durations [s], the tasks each waits for, and the priority of each (higher first)."""

    duration: Mapping[Node, float]
    after: Mapping[Node, Sequence[Node]]  # node -> the nodes it waits for
    priority: Mapping[Node, float]

    def __post_init__(self) -> None:
        for node, t in self.duration.items():
            if not (math.isfinite(t) and t >= 0):
                raise ValueError(f"the duration of task {node!r} must be a finite number >= 0 s, got {t!r}")
        for node, deps in self.after.items():
            missing = [d for d in deps if d not in self.duration]
            if node not in self.duration or missing:
                raise ValueError(f"task {node!r} waits for tasks not in the graph: {missing or [node]}")

    @property
    def work(self) -> float:
        """The sum of the task times [s]: the wall time on one worker."""
        return math.fsum(self.duration.values())


@dataclass(frozen=True)
class Schedule:
    """A simulated schedule: when each task starts [s], on which worker, and the wall time (makespan) [s]."""

    workers: int
    makespan: float
    start: Mapping[Node, float]
    worker: Mapping[Node, int]

    def utilisation(self, work: float) -> float:
        """The fraction of the workers' time spent on tasks."""
        return work / (self.workers * self.makespan) if self.makespan > 0 else 1.0


def _order(graph: TaskGraph) -> list[Node]:
    """The nodes, each after the nodes it waits for (ValueError on a cycle)."""
    indegree = {n: 0 for n in graph.duration}
    waiting: dict[Node, list[Node]] = {n: [] for n in graph.duration}
    for n, deps in graph.after.items():
        for d in set(deps):
            indegree[n] += 1
            waiting[d].append(n)
    ready = [n for n, k in indegree.items() if k == 0]
    order: list[Node] = []
    while ready:
        n = ready.pop()
        order.append(n)
        for m in waiting[n]:
            indegree[m] -= 1
            if indegree[m] == 0:
                ready.append(m)
    if len(order) != len(indegree):
        raise ValueError(f"the task graph has a cycle through {[n for n, k in indegree.items() if k][:3]}")
    return order


def critical_path(graph: TaskGraph) -> tuple[float, list[Node]]:
    """The longest chain of tasks waiting on each other: its length [s] (the wall time on any number of workers is at
    least this) and its tasks, first to last."""
    finish: dict[Node, float] = {}
    via: dict[Node, Node | None] = {}
    for n in _order(graph):
        deps = list(graph.after.get(n, ()))
        best = max(deps, key=lambda d: finish[d], default=None)
        via[n] = best
        finish[n] = (finish[best] if best is not None else 0.0) + graph.duration[n]
    if not finish:
        return 0.0, []
    end: Node | None = max(finish, key=lambda n: finish[n])
    length = finish[end]
    path: list[Node] = []
    while end is not None:
        path.append(end)
        end = via[end]
    return length, path[::-1]


def simulate(graph: TaskGraph, workers: int) -> Schedule:
    """List scheduling on ``workers`` identical workers: whenever a worker is free it takes the ready task of highest
    priority (ties: the task listed first in ``graph.duration``); a task is ready once every task it waits for has
    ended. Task times are as given (no transfer or start-up cost)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    rank = {n: i for i, n in enumerate(graph.duration)}
    waits = {n: len(set(graph.after.get(n, ()))) for n in graph.duration}
    waiting: dict[Node, list[Node]] = {n: [] for n in graph.duration}
    for n, deps in graph.after.items():
        for d in set(deps):
            waiting[d].append(n)
    ready: list[tuple[float, int, Node]] = []

    def make_ready(n: Node) -> None:
        heapq.heappush(ready, (-graph.priority.get(n, 0.0), rank[n], n))

    for n, k in waits.items():
        if k == 0:
            make_ready(n)
    free = list(range(workers))  # idle workers, lowest index first
    heapq.heapify(free)
    running: list[tuple[float, int, int, Node]] = []  # (end, seq, worker, node)
    seq = itertools.count()
    start: dict[Node, float] = {}
    where: dict[Node, int] = {}
    now = 0.0
    while ready or running:
        while ready and free:
            _, _, n = heapq.heappop(ready)
            w = heapq.heappop(free)
            start[n], where[n] = now, w
            heapq.heappush(running, (now + graph.duration[n], next(seq), w, n))
        if not running:
            break
        now, _, w, n = heapq.heappop(running)
        ended = [(w, n)]
        while running and running[0][0] == now:  # every task ending at this instant, before choosing anew
            _, _, w2, n2 = heapq.heappop(running)
            ended.append((w2, n2))
        for w, n in ended:
            heapq.heappush(free, w)
            for m in waiting[n]:
                waits[m] -= 1
                if waits[m] == 0:
                    make_ready(m)
    if len(start) != len(graph.duration):
        raise ValueError("the task graph has a cycle: some tasks never became ready")
    makespan = max((start[n] + graph.duration[n] for n in start), default=0.0)
    return Schedule(workers=workers, makespan=makespan, start=start, worker=where)


def _chain_ranks(spec: LibrarySpec) -> dict[Node, float]:
    """The job's order of the optimal tasks (precompute.job._critical_ranks): in [0, 1), the longer the chain of pairs
    continued from a pair (itself included), the higher."""
    after: dict[tuple[float, float], list[tuple[float, float]]] = {}
    for pair in spec.optimal_pairs():
        for s in spec.optimal_starts(pair):
            after.setdefault(s, []).append(pair)
    length: dict[tuple[float, float], int] = {}

    def chain(pair: tuple[float, float]) -> int:
        if pair not in length:
            length[pair] = 1 + max((chain(d) for d in after.get(pair, ())), default=0)
        return length[pair]

    top = max((chain(p) for p in spec.optimal_pairs()), default=1)
    return {("optimal", *p): (chain(p) - 1) / top for p in spec.optimal_pairs()}


def spec_graph_nodes(spec: LibrarySpec) -> list[Node]:
    """The tasks of the job's graph of ``spec`` (:func:`spec_graph`), in the order the simulation breaks ties."""
    return [SWEEP, *(("optimal", *p) for p in spec.optimal_pairs()),
            *(("connections", *p) for p in spec.connection_pairs()),
            *(("same_surface", *p) for p in spec.same_surface_pairs())]


def spec_graph(spec: LibrarySpec, times: Mapping[Node, float]) -> TaskGraph:
    """The job's task graph of ``spec`` with the task times ``times`` [s]: ``("sweep",)`` for the gaits' sweep, and
    ``(kind, v1, v2)`` for the others (kind "connections", "same_surface", "optimal"). An entry without a time is
    ValueError (the job's own times, or :func:`library_graph`'s)."""
    nodes = spec_graph_nodes(spec)
    after: dict[Node, list[Node]] = {}
    for n in nodes[1:]:
        after[n] = [SWEEP]
    for pair in spec.optimal_pairs():
        after[("optimal", *pair)] += [("optimal", *s) for s in spec.optimal_starts(pair)]
    missing = [n for n in nodes if n not in times]
    if missing:
        raise ValueError(f"no task time for {len(missing)} tasks, e.g. {missing[:3]}")
    ranks = _chain_ranks(spec)
    priority = {n: KIND_PRIORITY[str(n[0])] + ranks.get(n, 0.0) for n in nodes}  # type: ignore[index]
    return TaskGraph(duration={n: float(times[n]) for n in nodes}, after=after, priority=priority)


def library_graph(lib: OrbitLibrary, sweep_time: float | None = None) -> TaskGraph:
    """The task graph of the job that built ``lib``, with the solve times it stores (``solve_time`` of every entry).

    The sweep's time is ``sweep_time`` if given (measured: the job logs it), else the sum of the stored gaits' solve
    times, which count the start each gait kept and not the others the sweep tried: a lower bound. An entry's
    stored time is its IPOPT solve (for an optimal transition, its every start); the table of a connection and the
    ramp of a same-surface entry add tens of milliseconds each."""
    times: dict[Node, float] = {}
    for kind in ("connections", "same_surface", "optimal"):
        arrays = lib.arrays(kind)
        assert arrays is not None  # every version holds the four groups
        first, second = ("v", "v_next") if kind == "connections" else ("v1", "v2")
        for a, b, t in zip(arrays[first], arrays[second], arrays["solve_time"], strict=True):
            times[(kind, speed_key(a), speed_key(b))] = float(t) if math.isfinite(t) else 0.0
    gaits = lib.arrays("gaits")
    assert gaits is not None
    times[SWEEP] = float(sweep_time) if sweep_time is not None else math.fsum(
        float(t) for t in gaits["solve_time"] if math.isfinite(t))
    return spec_graph(lib.spec, times)


def predict(graph: TaskGraph, workers: Sequence[int]) -> dict[str, Any]:
    """The critical path and the simulated wall time on each number of ``workers``, as plain data."""
    length, path = critical_path(graph)
    work = graph.work
    rows = []
    for p in workers:
        s = simulate(graph, p)
        rows.append({"workers": p, "wall_time": s.makespan, "speedup": work / s.makespan if s.makespan else 1.0,
                     "utilisation": s.utilisation(work), "bound": max(length, work / p)})
    return {"work": work, "critical_path": {"length": length, "tasks": [list(n) for n in path]},  # type: ignore[call-overload]
            "predicted": rows}
