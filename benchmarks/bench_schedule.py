"""What more workers would do for the precompute job: its task graph's critical path and the wall time a
list-scheduling simulation of its schedule predicts on 1, 2, 8, 32 and 128 workers, from the solve times a library
stores (:mod:`gaitlib.library.schedule`).

    python benchmarks/bench_schedule.py [--library PATH] [--sweep-time S] [--workers 1,2,8,32,128] [--json [PATH]]

The library is the shipped one unless ``--library`` names another (it is only read). The gaits' sweep is one task;
its time is ``--sweep-time`` if given (the job measures it), else the sum of the stored gaits' solve times, a lower
bound (each gait stores the time of the start it kept, not of the others the sweep tried). Every other task's time
is its entry's stored solve time. No start-up, transfer or solver-build cost is modelled: the predictions are lower
bounds of a real cluster's wall time, exact for the schedule's shape.

``--json`` writes the numbers (default ``benchmarks/results/schedule.json``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gaitlib.library.reader import OrbitLibrary, default_library_path
from gaitlib.library.schedule import SWEEP, library_graph, predict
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--library", type=Path, default=None, help="library directory or version (default: the shipped one)")
    p.add_argument("--sweep-time", type=float, default=None, metavar="S", help="the gaits' sweep time [s]")
    p.add_argument("--workers", type=_workers, default=WORKERS, metavar="P,P,...")
    p.add_argument("--json", nargs="?", const=str(RESULTS_DIR / "schedule.json"), default=None, metavar="PATH")
    args = p.parse_args(argv)
    path = args.library or default_library_path()
    lib = OrbitLibrary.open(path)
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
    print(f"{'workers':>8}{'wall [s]':>11}{'speed-up':>10}{'utilisation':>13}{'bound [s]':>11}")
    for row in out["predicted"]:
        print(f"{row['workers']:>8}{row['wall_time']:>11.1f}{row['speedup']:>10.2f}{row['utilisation']:>13.2f}"
              f"{row['bound']:>11.1f}")
    if args.json:
        results = {"library": str(lib.path), "speeds": list(lib.speeds), "counts": counts,
                   "sweep_time": graph.duration[SWEEP], "sweep_time_given": args.sweep_time is not None, **out}
        print(f"wrote {write_results(args.json, 'schedule', results, sys.argv)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
