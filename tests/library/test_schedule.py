"""The task graph's critical path and the list-scheduling simulation (gaitlib.library.schedule), on small graphs
whose answers are worked out by hand in each test, and the job's graph of a small spec."""

from __future__ import annotations

import pytest

from gaitlib.library.format import LibrarySpec
from gaitlib.library.schedule import SWEEP, TaskGraph, critical_path, predict, simulate, spec_graph


def graph(duration: dict[str, float], after: dict[str, list[str]] | None = None,
          priority: dict[str, float] | None = None) -> TaskGraph:
    return TaskGraph(duration=duration, after=after or {}, priority=priority or {})


def test_a_chain_beside_an_independent_task() -> None:
    # a(2) -> b(3), c(4): the chain is 5 s; one worker runs all 9 s, two run the chain beside c: 5 s
    g = graph({"a": 2, "b": 3, "c": 4}, {"b": ["a"]})
    assert critical_path(g) == (5.0, ["a", "b"])
    assert simulate(g, 1).makespan == 9.0
    two = simulate(g, 2)
    assert two.makespan == 5.0
    assert two.start == {"a": 0.0, "c": 0.0, "b": 2.0}
    assert two.worker["a"] == two.worker["b"] != two.worker["c"]


def test_a_diamond() -> None:
    # s(1) -> x(2), y(5) -> t(1): the path through y is 7 s; on two workers x and y run side by side: 7 s; on one 9
    g = graph({"s": 1, "x": 2, "y": 5, "t": 1}, {"x": ["s"], "y": ["s"], "t": ["x", "y"]})
    assert critical_path(g) == (7.0, ["s", "y", "t"])
    assert simulate(g, 1).makespan == 9.0
    assert simulate(g, 2).makespan == 7.0
    assert simulate(g, 3).makespan == 7.0  # no more parallelism than two tasks at once


def test_independent_tasks_by_priority_then_by_order() -> None:
    # 3, 3, 2 on two workers, in that order: the 2 s task waits until t = 3, ends at 5
    g = graph({"a": 3, "b": 3, "c": 2})
    s = simulate(g, 2)
    assert s.makespan == 5.0 and s.start["c"] == 3.0
    # 2, 2, 2 first (higher priority), then 3, 3: on 2 workers a, b at 0; c, d at 2; e at 4 (c's worker), ends 7
    g = graph({"a": 2, "b": 2, "c": 2, "d": 3, "e": 3}, priority={"a": 1, "b": 1, "c": 1})
    assert simulate(g, 2).makespan == 7.0
    assert simulate(g, 3).makespan == 5.0  # a, b, c at 0; d, e at 2
    # the 3 s tasks first, on 3 workers: d, e, a at 0; b at 2 (a's worker), c at 3: ends 5 (no schedule does 4)
    s = simulate(graph({"a": 2, "b": 2, "c": 2, "d": 3, "e": 3}, priority={"d": 1, "e": 1}), 3)
    assert s.makespan == 5.0 and s.start["b"] == 2.0 and s.start["c"] == 3.0


def test_a_worker_is_not_held_for_a_task_that_is_not_ready() -> None:
    # high-priority h(1) waits for a(4); low-priority l1(2), l2(2) are ready at once: on 2 workers a and l1 start
    # at 0, l2 at 2 (l1's worker), h at 4 (a's worker): 5 s
    g = graph({"a": 4, "h": 1, "l1": 2, "l2": 2}, {"h": ["a"]}, {"h": 10, "a": 5})
    s = simulate(g, 2)
    assert s.start == {"a": 0.0, "l1": 0.0, "l2": 2.0, "h": 4.0}
    assert s.makespan == 5.0


def test_bad_graphs_and_worker_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="cycle"):
        critical_path(graph({"a": 1, "b": 1}, {"a": ["b"], "b": ["a"]}))
    with pytest.raises(ValueError, match="not in the graph"):
        graph({"a": 1}, {"a": ["z"]})
    with pytest.raises(ValueError, match="finite number >= 0 s, got -1"):
        graph({"a": -1})
    with pytest.raises(ValueError, match="integer >= 1, got 0"):
        simulate(graph({"a": 1}), 0)


def test_the_jobs_graph_waits_for_the_sweep_and_along_the_continuation_lines() -> None:
    # 3 speeds with optimal transitions: every entry waits for the sweep; each optimal pair for its start pairs
    spec = LibrarySpec(speeds=(0.25, 0.26, 0.27), max_jump=0.01, v_f=0.27, steps=2, optimal=True)
    times = {SWEEP: 10.0}
    for kind, pairs in (("connections", spec.connection_pairs()), ("same_surface", spec.same_surface_pairs()),
                        ("optimal", spec.optimal_pairs())):
        times.update({(kind, *p): 1.0 for p in pairs})
    g = spec_graph(spec, times)
    assert len(g.duration) == 1 + 4 + 6 + 6
    assert all(SWEEP in g.after[n] for n in g.duration if n != SWEEP)
    # (0.25, 0.27) continues from (0.25, 0.26); (0.26, 0.27) from (0.25, 0.27); (0.26, 0.25) from (0.27, 0.25),
    # which continues from (0.27, 0.26), an end pair: chains of 3 optimal pairs after the sweep, 13 s
    assert set(g.after[("optimal", 0.26, 0.27)]) == {SWEEP, ("optimal", 0.25, 0.27)}
    length, path = critical_path(g)
    assert length == 13.0 and path[0] == SWEEP and len(path) == 4
    # the work is 10 + 16 = 26 s; on 2 workers the 16 one-second tasks after the sweep take at least 8 s: 18 s
    assert g.work == 26.0
    assert simulate(g, 2).makespan == 18.0
    out = predict(g, [1, 2, 32])
    assert [r["wall_time"] for r in out["predicted"]] == [26.0, 18.0, 13.0]
    assert out["critical_path"]["length"] == 13.0
    # the optimal pairs that lines wait on come first: on 2 workers both end pairs start right after the sweep
    s = simulate(g, 2)
    assert s.start[("optimal", 0.25, 0.26)] == s.start[("optimal", 0.27, 0.26)] == 10.0
