"""Benchmark of the precompute job on the whole default library: 16 speeds 0.15..0.30 m/s, connections
within 0.05 m/s (130), same-surface pairs on v_f = 0.30 m/s with N = 3 (240).

Runs ``python -m precompute`` twice from scratch, serially (``--workers 1``, no Dask) and on a 2-worker
LocalCluster, and reports:

- the wall time of each run (targets: <= 3 minutes with 2 workers) and the speed-up (target >= 1.6x);
- the machine's own parallel capacity, measured first: how much faster two CPU-bound processes finish
  than one after the other (on a machine shared with other jobs this bounds any speed-up);
- the median solve time per kind of entry, from the records' ``solve_time``;
- that both runs built the same library (found flags equal, largest relative J1/J2 difference).

Run: ``.venv/bin/python benchmarks/bench_precompute.py [--library PATH] [--speeds 0.15:0.30:0.01]``.
``--library PATH`` keeps the 2-worker library at PATH (which must not exist yet); otherwise both
libraries are built in a temporary directory and removed.

``--optimal`` times the build with the optimal transition of every ordered pair instead (``python -m precompute
--optimal``, target <= 10 min with 2 workers), the parallel run only (the serial one takes about twice as long),
and compares its optimal entries with the shipped library's where the grids agree.

``--json [PATH]`` also writes the runs as JSON (default ``benchmarks/results/precompute.json``) for ``python -m
gaitlib report``.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr

from gaitlib.library.reader import OrbitLibrary
from gaitlib.report import RESULTS_DIR, write_results

TARGETS = {"speedup": 1.6, "wall_parallel": 180.0, "wall_optimal": 600.0}  # [-], [s], [s]
DEFAULT = {"speeds": "0.15:0.30:0.01", "max_jump": "0.05", "v_f": "0.30", "steps": "3"}
KINDS = ("gaits", "connections", "same_surface")
OPTIMAL_KINDS = (*KINDS, "optimal")  # the kinds of a build with --optimal
FOUND = {"gaits": "found", "connections": "found", "same_surface": "ok", "optimal": "ok"}
COST = {"gaits": "J1", "connections": "J1", "same_surface": "J2", "optimal": "J2"}
CAPACITY_LOOP = 15_000_000  # iterations of the CPU-bound calibration loop (about 1.5 s)

_LOOP = f"s = 0\nfor i in range({CAPACITY_LOOP}):\n    s += i\n"


def parallel_capacity(n: int = 2) -> float:
    """n * t(one process) / t(n processes at once): n on an idle n-core machine, less when shared."""
    def timed(k: int) -> float:
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", _LOOP]) for _ in range(k)]
        for p in procs:
            p.wait()
        return time.perf_counter() - t0

    return n * timed(1) / timed(n)


@dataclass
class Run:
    workers: int
    out: Path
    wall: float  # [s] the whole command, interpreter start to exit
    load: float  # 1-minute load average when it started
    data: dict[str, dict[str, np.ndarray]]

    def found(self, kind: str) -> np.ndarray:
        return self.data[kind][FOUND[kind]]

    def median_solve(self, kind: str) -> float:
        t = self.data[kind]["solve_time"]
        t = t[np.isfinite(t)]
        return float(statistics.median(t)) if t.size else math.nan


def run_job(workers: int, out: Path, grid: dict[str, str], kinds: tuple[str, ...] = KINDS, *extra: str) -> Run:
    cmd = [sys.executable, "-m", "precompute", "--speeds", grid["speeds"], "--max-jump", grid["max_jump"],
           "--v-f", grid["v_f"], "--steps", grid["steps"], "--out", str(out), "--workers", str(workers),
           "--no-progress", "--log-level", "WARNING", *extra]
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    print(proc.stdout.strip(), file=sys.stderr)
    version = OrbitLibrary.open(out).path  # verified in full
    root = zarr.open_group(str(version), mode="r")
    data = {k: {name: np.asarray(arr[...]) for name, arr in root[k].arrays()} for k in kinds}
    return Run(workers, out, wall, load, data)


def max_rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if not ok.any():
        return 0.0
    return float(np.max(np.abs(a[ok] - b[ok]) / np.maximum(np.abs(b[ok]), 1e-300)))


def table(serial: Run, parallel: Run, capacity: float) -> str:
    speedup = serial.wall / parallel.wall
    n = {k: len(serial.found(k)) for k in KINDS}
    lines = [
        f"precompute benchmark: {n['gaits']} gaits (26), {n['connections']} connections (30), "
        f"{n['same_surface']} same-surface profiles (29)",
        f"machine: {os.cpu_count()} CPUs; 2 CPU-bound processes run {capacity:.2f}x as fast as one after the "
        f"other (ideal 2.00)",
        "",
        f"{'run':<28}{'wall [s]':>10}{'target':>10}{'load avg':>10}  " + "".join(f"{k + ' found':>20}" for k in KINDS),
    ]
    for run, target in ((serial, "-"), (parallel, f"<= {TARGETS['wall_parallel']:.0f}")):
        name = "--workers 1 (serial)" if run.workers == 1 else f"--workers {run.workers} (LocalCluster)"
        found = "".join(f"{int(run.found(k).sum()):>14}/{len(run.found(k)):<5}" for k in KINDS)
        lines.append(f"{name:<28}{run.wall:>10.1f}{target:>10}{run.load:>10.2f}  {found}")
    verdict = "met" if speedup >= TARGETS["speedup"] else "NOT met"
    lines += [f"speed-up {speedup:.2f}x (target >= {TARGETS['speedup']}x: {verdict}; this machine's parallel "
              f"capacity {capacity:.2f}x)",
              f"2-worker wall {parallel.wall:.1f} s (target <= {TARGETS['wall_parallel']:.0f} s: "
              f"{'met' if parallel.wall <= TARGETS['wall_parallel'] else 'NOT met'})", "",
              f"{'median solve time [s]':<28}{'serial':>10}{'2 workers':>12}{'entries':>10}"]
    for k in KINDS:
        lines.append(f"{k:<28}{serial.median_solve(k):>10.3f}{parallel.median_solve(k):>12.3f}{n[k]:>10}")
    lines += ["", "serial vs 2 workers: " + "; ".join(
        f"{k} found flags {'equal' if np.array_equal(serial.found(k), parallel.found(k)) else 'DIFFER'}, "
        f"max rel {COST[k]} diff {max_rel_diff(parallel.data[k][COST[k]], serial.data[k][COST[k]]):.1e}"
        for k in KINDS)]
    return "\n".join(lines)


def optimal_table(run: Run, steps: int) -> str:
    """The --optimal build: wall time against its target, medians per kind, and the optimal entries against the
    shipped library's (same pair, same N): how many have the same J2, a lower or a higher one."""
    target = f"<= {TARGETS['wall_optimal']:.0f}"
    lines = [f"{'run':<34}{'wall [s]':>10}{'target':>10}{'load avg':>10}",
             f"{f'--optimal --workers {run.workers}':<34}{run.wall:>10.1f}{target:>10}{run.load:>10.2f}",
             f"build of the library with its optimal transitions: {run.wall / 60:.1f} min (target <= "
             f"{TARGETS['wall_optimal'] / 60:.0f} min: {'met' if run.wall <= TARGETS['wall_optimal'] else 'NOT met'})",
             "", f"{'kind':<16}{'entries':>8}{'found/ok':>10}{'median solve [s]':>18}{'total solve [s]':>17}"]
    for k in OPTIMAL_KINDS:
        t = run.data[k]["solve_time"]
        lines.append(f"{k:<16}{len(t):>8}{int(run.found(k).sum()):>10}{run.median_solve(k):>18.3f}"
                     f"{float(np.nansum(t)):>17.0f}")
    from gaitlib.library import open_default_library

    shipped = open_default_library()
    mine = run.data["optimal"]
    new = {(round(float(a), 6), round(float(b), 6)): float(j) for a, b, j in zip(mine["v1"], mine["v2"], mine["J2"],
                                                                                strict=True)}
    ref = {}
    for v1, v2 in new:
        if steps == shipped.spec.steps and shipped.on_grid(v1) and shipped.on_grid(v2) and \
                shipped.has_stored_plan("optimal", v1, v2):
            ref[(v1, v2)] = shipped.optimal_steps(v1, v2)[1]["J2"]
    if ref:
        rel = np.array([(new[k] - ref[k]) / ref[k] for k in ref])
        lines += ["", f"optimal J2 against the shipped library's, {len(ref)} pairs: {int((abs(rel) <= 1e-6).sum())} "
                      f"equal to 1e-6, {int((rel < -1e-6).sum())} lower (by up to {-100 * min(rel.min(), 0):.2f}%), "
                      f"{int((rel > 1e-6).sum())} higher (by up to {100 * max(rel.max(), 0):.2f}%); sum of J2 "
                      f"{sum(new[k] for k in ref):.4f} against {sum(ref.values()):.4f}"]
    return "\n".join(lines)


def _run_record(run: Run, flags: str, target: float | None, kinds: tuple[str, ...]) -> dict:
    """One run as data (``--json``): the command's wall time and, per kind of entry, counts and solve times."""
    name = f"--workers {run.workers}" + (f" {flags}" if flags else "") + (" (serial)" if run.workers == 1 else "")
    return {"run": name, "workers": run.workers, "wall": run.wall, "target": target, "load": run.load,
            "kinds": {k: {"entries": len(run.data[k]["solve_time"]), "found": int(run.found(k).sum()),
                          "median_solve": run.median_solve(k),
                          "total_solve": float(np.nansum(run.data[k]["solve_time"]))} for k in kinds}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--library", type=Path, default=None, help="keep the 2-worker library here (must not exist)")
    p.add_argument("--speeds", default=DEFAULT["speeds"])
    p.add_argument("--max-jump", default=DEFAULT["max_jump"])
    p.add_argument("--v-f", default=DEFAULT["v_f"])
    p.add_argument("--steps", default=DEFAULT["steps"])
    p.add_argument("--workers", type=int, default=2, help="workers of the parallel run (default 2)")
    p.add_argument("--optimal", action="store_true",
                   help="time the build with --optimal (the parallel run only; target <= 10 min)")
    p.add_argument("--json", nargs="?", const=RESULTS_DIR / "precompute.json", default=None, type=Path, metavar="PATH",
                   help="also write the runs as JSON (default PATH: benchmarks/results/precompute.json)")
    args = p.parse_args(argv)
    cmd = None if argv is None else ["benchmarks/bench_precompute.py", *argv]
    if args.library is not None and args.library.exists():
        p.error(f"argument --library: {args.library} exists; give a new path (the benchmark builds from scratch)")
    grid = {"speeds": args.speeds, "max_jump": args.max_jump, "v_f": args.v_f, "steps": args.steps}
    if args.optimal:
        with tempfile.TemporaryDirectory(prefix="bench_precompute_") as tmp:
            run = run_job(args.workers, args.library or Path(tmp) / "optimal", grid,
                          OPTIMAL_KINDS, "--optimal")
            print(optimal_table(run, int(args.steps)))
            if args.json is not None:
                results = {"grid": grid, "runs": [_run_record(run, "--optimal", TARGETS["wall_optimal"],
                                                              OPTIMAL_KINDS)]}
                print(f"wrote {write_results(args.json, 'precompute', results, cmd)}")
        return 0
    capacity = parallel_capacity(2)
    with tempfile.TemporaryDirectory(prefix="bench_precompute_") as tmp:
        serial = run_job(1, Path(tmp) / "serial", grid)
        parallel = run_job(args.workers, args.library or Path(tmp) / "parallel", grid)
        print(table(serial, parallel, capacity))
        if args.json is not None:
            results = {"grid": grid, "capacity": capacity, "speedup": serial.wall / parallel.wall,
                       "runs": [_run_record(serial, "", None, KINDS),
                                _run_record(parallel, "", TARGETS["wall_parallel"], KINDS)]}
            print(f"wrote {write_results(args.json, 'precompute', results, cmd)}")
        shutil.rmtree(Path(tmp) / "serial", ignore_errors=True)
    if args.library is not None:
        print(f"\nthe {args.workers}-worker library is at {args.library} (current -> "
              f"{OrbitLibrary.open(args.library).path.relative_to(args.library.resolve())})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
