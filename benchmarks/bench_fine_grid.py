"""The 4x finer grid: 0.15..0.30 m/s at 0.005 m/s (31 speeds, 930 optimal pairs) built with ``--optimal`` on 2
workers, and what the build's own task times say about more workers.

    python benchmarks/bench_fine_grid.py --build OUT [--workers 2] [--json [PATH]]
    python benchmarks/bench_fine_grid.py --library OUT --log OUT.log [--json [PATH]]

``--build OUT`` runs ``python -m precompute --out OUT --speeds 0.15:0.30:0.005 --optimal --workers 2`` (OUT must
not hold a library yet), its log written to ``OUT.log``, and times it; ``--library`` with ``--log`` measures a build
made that way before (the wall time and the sweep's time are read from the job's own summary in the log).

Printed: the entries of each kind (found / total), the wall time against the 40-minute target, entries per minute per
worker, the median solve of each kind; the task graph's critical path and the wall time a list-scheduling
simulation of it predicts on 1, 2, 8, 32 and 128 workers (:mod:`gaitlib.library.schedule`, from the stored solve
times and the measured sweep), with the 2-worker prediction against the measured wall time; and the optimal
transitions of the pairs the shipped 0.01 m/s library also holds, J2 against its. ``--json`` writes it all
(default ``benchmarks/results/fine_grid.json``).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from gaitlib.library.format import speed_key
from gaitlib.library.reader import OrbitLibrary, open_default_library
from gaitlib.library.root import LibraryRoot
from gaitlib.library.schedule import library_graph, predict
from gaitlib.report import RESULTS_DIR, write_results

SPEEDS = "0.15:0.30:0.005"
TARGET_WALL = 40 * 60.0  # [s] on 2 workers
WORKERS = (1, 2, 8, 32, 128)
KINDS = {"gaits": "found", "connections": "found", "same_surface": "ok", "optimal": "ok"}
WALL_RE = re.compile(r"wall time ([0-9.]+) s on (.+)$", re.M)
SWEEP_RE = re.compile(r"\(sweep ([0-9.]+) s, measured\)")


def build(out: Path, workers: int) -> Path:
    """Run the fine grid's build at ``out``; its log (whose summary gives the job's own wall time)."""
    if LibraryRoot(out).has_current():
        raise SystemExit(f"{out} already holds a library: measure it with --library {out} --log {out}.log")
    log = out.with_name(out.name + ".log")
    cmd = [sys.executable, "-m", "precompute", "--out", str(out), "--speeds", SPEEDS, "--optimal",
           "--workers", str(workers)]
    with open(log, "w") as f:
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        raise SystemExit(f"{' '.join(cmd)} exited with {rc}; see {log}")
    return log


def from_log(log: Path) -> tuple[float, float | None, str]:
    """The job's wall time, its measured sweep time (None if not logged) and its executor, from its summary."""
    text = log.read_text()
    walls = WALL_RE.findall(text)
    if not walls:
        raise SystemExit(f"{log} holds no job summary ('wall time ... s on ...'): did the job end?")
    sweep = SWEEP_RE.findall(text)
    return float(walls[-1][0]), float(sweep[-1]) if sweep else None, walls[-1][1].strip()


def compare_with_shipped(lib: OrbitLibrary) -> dict[str, Any]:
    """The optimal J2 of the pairs both libraries hold (the shipped grid is a subset of the fine one)."""
    shipped = open_default_library()
    ours, theirs = lib.arrays("optimal"), shipped.arrays("optimal")
    assert ours is not None and theirs is not None
    index = {(speed_key(a), speed_key(b)): i for i, (a, b) in enumerate(zip(ours["v1"], ours["v2"], strict=True))}
    rel, both_ok, one_ok = [], 0, 0
    for a, b, ok, J2 in zip(theirs["v1"], theirs["v2"], theirs["ok"], theirs["J2"], strict=True):
        i = index.get((speed_key(a), speed_key(b)))
        if i is None:
            continue
        if bool(ok) and bool(ours["ok"][i]):
            both_ok += 1
            rel.append(float(ours["J2"][i] / J2 - 1.0))
        elif bool(ok) != bool(ours["ok"][i]):
            one_ok += 1
    return {"pairs": both_ok + one_ok, "both_walkable": both_ok, "walkable_in_one_only": one_ok,
            "J2_rel_median": statistics.median(rel) if rel else math.nan,
            "J2_rel_min": min(rel) if rel else math.nan, "J2_rel_max": max(rel) if rel else math.nan}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--build", type=Path, default=None, metavar="OUT", help="build the fine grid's library at OUT")
    p.add_argument("--library", type=Path, default=None, help="a fine-grid library built before (with --log)")
    p.add_argument("--log", type=Path, default=None, help="that build's log (its summary gives the wall time)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", nargs="?", const=str(RESULTS_DIR / "fine_grid.json"), default=None, metavar="PATH")
    args = p.parse_args(argv)
    load: float | None = os.getloadavg()[0]  # the build's own, when it runs here
    if args.build is not None:
        log = build(args.build, args.workers)
        path = args.build
    elif args.library is not None and args.log is not None:
        path, log, load = args.library, args.log, None
    else:
        p.error("give --build OUT, or --library PATH with --log FILE")
    wall, sweep, executor = from_log(log)
    lib = OrbitLibrary.open(path)
    workers = args.workers if args.build is not None else int(m.group(1)) if (
        m := re.search(r"(\d+) workers?", executor)) else args.workers
    counts = {}
    for kind, flag in KINDS.items():
        arrays = lib.arrays(kind)
        assert arrays is not None
        t = np.asarray(arrays["solve_time"], dtype=float)
        counts[kind] = {"total": int(len(arrays[flag])), "found": int(np.sum(arrays[flag])),
                        "median_solve_s": float(np.median(t[np.isfinite(t)])) if np.isfinite(t).any() else math.nan}
    entries = sum(c["total"] for c in counts.values())
    graph = library_graph(lib, sweep_time=sweep)
    predicted = predict(graph, WORKERS)
    two = next(r for r in predicted["predicted"] if r["workers"] == workers)
    out = {"library": str(lib.path), "speeds": len(lib.speeds), "spacing": lib.speeds[1] - lib.speeds[0],
           "executor": executor, "workers": workers, "load_at_start": load, "wall_time": wall,
           "target_wall_time": TARGET_WALL, "entries": entries, "counts": counts,
           "entries_per_minute_per_worker": entries / (wall / 60.0) / workers,
           "optimal_per_minute_per_worker": counts["optimal"]["total"] / (wall / 60.0) / workers,
           "sweep_time": sweep, "work": predicted["work"], "critical_path_s": predicted["critical_path"]["length"],
           "critical_path_tasks": len(predicted["critical_path"]["tasks"]), "predicted": predicted["predicted"],
           "predicted_vs_measured": two["wall_time"] / wall, "shipped_pairs": compare_with_shipped(lib)}
    print(f"fine grid: {out['speeds']} speeds at {out['spacing']:.3f} m/s, {entries} entries, on {executor} "
          f"(load at the start: {'not recorded' if load is None else f'{load:.2f}'})")
    print(f"{'kind':<14}{'found':>8}{'total':>8}{'median solve [s]':>18}")
    for kind, c in counts.items():
        print(f"{kind:<14}{c['found']:>8}{c['total']:>8}{c['median_solve_s']:>18.3f}")
    print(f"wall time {wall:.0f} s ({wall / 60:.1f} min; target {TARGET_WALL / 60:.0f} min on 2 workers): "
          f"{out['entries_per_minute_per_worker']:.1f} entries per minute per worker "
          f"({out['optimal_per_minute_per_worker']:.1f} optimal)")
    print(f"task graph: {out['work']:.0f} s of solves, critical path {out['critical_path_s']:.0f} s over "
          f"{out['critical_path_tasks']} tasks (sweep {sweep if sweep is not None else float('nan'):.0f} s)")
    print(f"{'workers':>8}{'predicted [s]':>15}{'speed-up':>10}{'utilisation':>13}")
    for row in predicted["predicted"]:
        print(f"{row['workers']:>8}{row['wall_time']:>15.0f}{row['speedup']:>10.2f}{row['utilisation']:>13.2f}")
    print(f"the simulation's {workers}-worker wall time is {out['predicted_vs_measured']:.2f} of the measured one "
          "(it models no start-up, transfer or solver-build cost)")
    s = out["shipped_pairs"]
    print(f"optimal pairs shared with the shipped library: {s['pairs']} ({s['both_walkable']} walkable in both, "
          f"{s['walkable_in_one_only']} in one only); J2 relative difference median {s['J2_rel_median']:+.2e}, "
          f"range [{s['J2_rel_min']:+.2e}, {s['J2_rel_max']:+.2e}]")
    if args.json:
        print(f"wrote {write_results(args.json, 'fine_grid', out, sys.argv)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
