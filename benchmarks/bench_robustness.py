"""Benchmark of the robustness figure (:mod:`gaitlib.mujoco.robustness`) on the Table I rows of the shipped library.

For each row and method (default: optimal, same_surface, connecting at N = 3, as the library answers them) the plan
is replayed in MuJoCo (its N + 2 steps and 4 of its final orbit) with every link's mass and inertia off by 1, 2, 5
and 10% and the hip speed off by 5 and 10% at the first impact, and judged by the verdict's physical part. Prints
the largest error of each kind the plan survives both ways, the first failure, and the time; writes
benchmarks/results/robustness.json.

Run: ``.venv/bin/python benchmarks/bench_robustness.py [--methods optimal] [--rows 0.15:0.20,0.30:0.15]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from gaitlib import open_default_library
from gaitlib.experiments.table1 import TABLE1_ROWS
from gaitlib.mujoco.robustness import MASS_ERRORS, SPEED_ERRORS, RobustnessCase, robustness
from gaitlib.planner import Planner

EXTRA_STEPS = 4
OUT = Path(__file__).parent / "results" / "robustness.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", default="optimal,same_surface,connecting")
    ap.add_argument("--rows", default=",".join(f"{a:.2f}:{b:.2f}" for a, b in TABLE1_ROWS))
    args = ap.parse_args()
    rows = [tuple(float(v) for v in r.split(":")) for r in args.rows.split(",")]
    lib = open_default_library()
    planner = Planner(lib)
    out = []
    print(f"robustness in MuJoCo (physical part): mass errors {MASS_ERRORS}, hip speed errors {SPEED_ERRORS}")
    print(f"{'row':<14}{'method':<14}{'J2':>8}{'mass':>7}{'speed':>7}{'time s':>8}  first failure")
    for v1, v2 in rows:
        for method in args.methods.split(","):
            plan = planner.plan(v1, v2, steps=lib.spec.steps, method=method)
            t0 = time.perf_counter()
            r = robustness(plan, len(plan.steps) + EXTRA_STEPS)
            wall = time.perf_counter() - t0
            first = next((c for c in r.cases if not c.passed), None)
            why = f"{c_kind(first)}: {first.failure}" if first is not None else ""
            print(f"{v1:.2f} -> {v2:.2f}  {method:<14}{plan.J2:>8.4f}{r.mass_error:>7.0%}{r.speed_error:>7.0%}"
                  f"{wall:>8.1f}  {why}", flush=True)
            out.append({"v1": v1, "v2": v2, "method": method, "J2": plan.J2, "time_s": wall, **r.to_dict()})
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"mass_errors": MASS_ERRORS, "speed_errors": SPEED_ERRORS, "extra_steps": EXTRA_STEPS,
                               "rows": out}, indent=2) + "\n")
    print(f"wrote {OUT}")


def c_kind(case: RobustnessCase) -> str:
    return f"{case.kind} {case.error:+.0%}" + (f", step {case.step}" if case.step is not None else "")


if __name__ == "__main__":
    main()
