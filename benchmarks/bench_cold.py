"""Benchmark of a cold optimal solve: the optimal transition of a pair with no stored optimum to continue from.

For each Table I row of the shipped library (N = 3, its envelope [0.15, 0.30] m/s; the library's gaits and u3 chains,
its stored optima only as the reference) both solvers are built once, then the row is solved

1. **quick**: :meth:`OptimalTransitionProblem.solve_quick`, what the planner runs on demand: the faster end orbit
   with IPOPT's warm-start settings, answered if walkable and no dearer than u3, else the full solve too;
2. **full**: :meth:`OptimalTransitionProblem.solve`, the three starts (u3 chain, both end orbits).

Prints per row the wall time, IPOPT iterations and J2 of each (against the stored optimum), the medians, and the time
per iteration (the load-independent part is the iterations); writes benchmarks/results/cold.json.

Target (issue 25): a median of at most 5 s per row for the quick solve, the solvers built once.

Run: ``.venv/bin/python benchmarks/bench_cold.py [--rows 0.15:0.20,0.30:0.15] [--no-full]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

from gaitlib import open_default_library
from gaitlib.experiments.table1 import TABLE1_ROWS
from gaitlib.planner import Planner
from gaitlib.transitions.optimal import Envelope, OptimalTransitionProblem, StartReport

OUT = Path(__file__).parent / "results" / "cold.json"
TARGET = 5.0  # [s]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", default=",".join(f"{a:.2f}:{b:.2f}" for a, b in TABLE1_ROWS))
    ap.add_argument("--no-full", action="store_true", help="the quick solve only")
    args = ap.parse_args()
    rows = [tuple(float(v) for v in r.split(":")) for r in args.rows.split(",")]
    lib = open_default_library()
    planner = Planner(lib)
    problem = OptimalTransitionProblem(lib.params, lib.settings, steps=lib.spec.steps)
    t0 = time.perf_counter()
    _ = problem.built, problem.built_warm
    build = time.perf_counter() - t0
    env = Envelope(*lib.speed_range)
    print(f"solvers built in {build:.1f} s (load {os.getloadavg()[0]:.1f})")
    print(f"{'row':<14}{'stored J2':>10}{'quick s':>9}{'it':>5}{'J2':>9}{'dJ2 %':>8}{'full s':>8}{'it':>5}{'J2':>9}"
          f"{'dJ2 %':>8}  kept")
    out = []
    for v1, v2 in rows:
        a, b = lib.gait(v1), lib.gait(v2)
        u3 = planner.plan(v1, v2, steps=lib.spec.steps, method="connecting")
        stored = lib.stored_plan("optimal", v1, v2).J2
        row: dict[str, object] = {"v1": v1, "v2": v2, "stored_J2": stored}
        for name in ("quick", "full"):
            if name == "full" and args.no_full:
                continue
            report: list[StartReport] = []
            t0 = time.perf_counter()
            solve = problem.solve_quick if name == "quick" else problem.solve
            plan = solve(a, b, starts=[u3], envelope=env, report=report)
            wall = time.perf_counter() - t0
            row[name] = {"time_s": wall, "iterations": sum(r.iterations for r in report), "J2": plan.J2,
                         "ok": plan.ok, "starts": [r.label for r in report], "kept": plan.chain,
                         "dJ2_pct": 100.0 * (plan.J2 / stored - 1.0)}
        q, f = row["quick"], row.get("full")
        assert isinstance(q, dict)
        full_text = (f"{f['time_s']:>8.1f}{f['iterations']:>5}{f['J2']:>9.5f}{f['dJ2_pct']:>+8.3f}"
                     if isinstance(f, dict) else "")
        print(f"{v1:.2f} -> {v2:.2f}  {stored:>10.5f}{q['time_s']:>9.1f}{q['iterations']:>5}{q['J2']:>9.5f}"
              f"{q['dJ2_pct']:>+8.3f}{full_text}  {q['kept']}", flush=True)
        out.append(row)
    quick = [r["quick"] for r in out]
    med = statistics.median(q["time_s"] for q in quick)  # type: ignore[index]
    its = statistics.median(q["iterations"] for q in quick)  # type: ignore[index]
    per = sum(q["time_s"] for q in quick) / max(1, sum(q["iterations"] for q in quick))  # type: ignore[index]
    print(f"quick: median {med:.2f} s and {its:.0f} iterations per row (target <= {TARGET:g} s), "
          f"{1000 * per:.0f} ms per iteration at load {os.getloadavg()[0]:.1f}")
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"build_s": build, "rows": out, "median_quick_s": med, "median_quick_iterations": its,
                               "ms_per_iteration": 1000 * per, "load": os.getloadavg()[0]}, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
