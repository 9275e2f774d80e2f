"""What more workers would do for the precompute job: its task graph's critical path and the wall time a
list-scheduling simulation of its schedule predicts on 1, 2, 8, 32 and 128 workers, from the solve times a library
stores (:mod:`gaitlib.library.schedule`).

    python benchmarks/bench_schedule.py [--library PATH] [--sweep-time S] [--workers 1,2,8,32,128] [--json [PATH]]

The library is the shipped one unless ``--library`` names another (it is only read). The gaits' sweep is one task;
its time is ``--sweep-time`` if given (the job measures it), else the sum of the stored gaits' solve times, a lower
bound (each gait stores the time of the start it kept, not of the others the sweep tried). Every other task's time
is its entry's stored solve time. No start-up, transfer or solver-build cost is modelled: the predictions are lower
bounds of a real cluster's wall time, exact for the schedule's shape.

With ``--optimal`` pairs, the critical path is the diagonal of neighbouring pairs: v -> v + dv continues from
v - dv -> v + dv, which continues from v - dv -> v, and so on from the grid's end, one chain of about 2n pairs. The
benchmark also simulates that continuation reshaped: every pair of neighbouring speeds solved from both end orbits
(waiting for nothing but the sweep, each taking ``--neighbour-time`` seconds, default the mean stored time of the
grid's two end pairs, which are solved that way), the lines of pairs further apart continued from them as now.

``--json`` writes the numbers (default ``benchmarks/results/schedule.json``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gaitlib.library.reader import OrbitLibrary, default_library_path
from gaitlib.library.schedule import SWEEP, TaskGraph, library_graph, predict
from gaitlib.report import RESULTS_DIR, write_results

WORKERS = (1, 2, 8, 32, 128)


def _workers(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(p) for p in text.split(","))
    except ValueError:
        out = ()
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"must be a comma list of integers >= 1, got {text!r}")
    return out


def neighbours_from_orbits(graph: TaskGraph, speeds: tuple[float, ...], seconds: float) -> TaskGraph:
    """``graph`` with every optimal pair of neighbouring grid speeds waiting for the sweep only and taking
    ``seconds``: each solved from both end orbits, so that the lines start at once."""
    index = {v: i for i, v in enumerate(speeds)}
    duration, after = dict(graph.duration), {n: list(d) for n, d in graph.after.items()}
    for n in graph.duration:
        if n[0] == "optimal" and abs(index[n[1]] - index[n[2]]) == 1:  # type: ignore[index]
            duration[n], after[n] = seconds, [SWEEP]
    return TaskGraph(duration=duration, after=after, priority=graph.priority)


def _end_pairs_time(graph: TaskGraph, speeds: tuple[float, ...]) -> float:
    ends = [("optimal", speeds[0], speeds[1]), ("optimal", speeds[-1], speeds[-2])]
    return sum(graph.duration[n] for n in ends) / len(ends)


def _table(out: dict[str, Any]) -> None:
    print(f"{'workers':>8}{'wall [s]':>11}{'speed-up':>10}{'utilisation':>13}{'bound [s]':>11}")
    for row in out["predicted"]:
        print(f"{row['workers']:>8}{row['wall_time']:>11.1f}{row['speedup']:>10.2f}{row['utilisation']:>13.2f}"
              f"{row['bound']:>11.1f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--library", type=Path, default=None, help="library directory or version (default: the shipped one)")
    p.add_argument("--sweep-time", type=float, default=None, metavar="S", help="the gaits' sweep time [s]")
    p.add_argument("--workers", type=_workers, default=WORKERS, metavar="P,P,...")
    p.add_argument("--neighbour-time", type=float, default=None, metavar="S",
                   help="[s] a neighbouring pair solved from both end orbits (default: the grid's end pairs' mean)")
    p.add_argument("--json", nargs="?", const=str(RESULTS_DIR / "schedule.json"), default=None, metavar="PATH")
    args = p.parse_args(argv)
    lib = OrbitLibrary.open(args.library or default_library_path())
    graph = library_graph(lib, sweep_time=args.sweep_time)
    out = predict(graph, args.workers)
    cp = out["critical_path"]
    counts = {kind: sum(1 for n in graph.duration if n[0] == kind)  # type: ignore[index]
              for kind in ("connections", "same_surface", "optimal")}
    print(f"library {lib.path.name}: {len(lib.speeds)} speeds, {counts}")
    print(f"work {out['work']:.1f} s (sweep {graph.duration[SWEEP]:.1f} s, "
          f"{'given' if args.sweep_time is not None else 'sum of the gaits solve times: a lower bound'})")
    print(f"critical path {cp['length']:.1f} s over {len(cp['tasks'])} tasks:")
    for node in cp["tasks"]:
        name = "sweep" if node == list(SWEEP) else f"{node[0]} {node[1]:g} -> {node[2]:g}"
        print(f"    {name:<28}{graph.duration[tuple(node)]:>9.1f} s")
    _table(out)
    reshaped = None
    if lib.spec.optimal:
        seconds = args.neighbour_time if args.neighbour_time is not None else _end_pairs_time(graph, lib.speeds)
        reshaped = predict(neighbours_from_orbits(graph, lib.speeds, seconds), args.workers)
        reshaped["neighbour_time"] = seconds
        rcp = reshaped["critical_path"]
        print(f"reshaped: every neighbouring pair from both end orbits ({seconds:.1f} s each): work "
              f"{reshaped['work']:.1f} s, critical path {rcp['length']:.1f} s over {len(rcp['tasks'])} tasks")
        _table(reshaped)
    if args.json:
        results = {"library": str(lib.path), "speeds": list(lib.speeds), "counts": counts,
                   "sweep_time": graph.duration[SWEEP], "sweep_time_given": args.sweep_time is not None, **out,
                   "reshaped_neighbours_from_orbits": reshaped}
        print(f"wrote {write_results(args.json, 'schedule', results, sys.argv)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
