"""Benchmark of robots in: the import check against MuJoCo, the walker's cold (26) solves, and the default robot's
cold (26) solves A/B against another checkout of gaitlib (e.g. the revision before general robots).

- ``gaitlib robot check`` on walker.xml (100 random states): median wall time of ``--repeat`` runs;
- (26) for the walker at each of ``--speeds`` from the four cold postures: the median solve time (the build once,
  before the clock; the first build on a machine compiles the node derivatives, cached after);
- (26) for the default robot at 0.30 m/s from the four cold postures, in this checkout and, with
  ``--baseline DIR``, in the checkout at DIR, each in a fresh subprocess, alternated ``--rounds`` times: medians
  and their ratio (target <= 1.2).

Run: ``.venv/bin/python benchmarks/bench_robots.py [--speeds 0.3,0.4,0.5] [--baseline DIR] [--json [PATH]]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

TARGETS = {"check": 5.0, "walker_cold": 2.0, "default_ratio": 1.2}  # [s], [s], [-]

_DEFAULT_SOLVES = """
import json, time
import gaitlib
from gaitlib.optimization.gait import COLD_STEP_LENGTHS, initial_guess
p = gaitlib.GaitProblem()
p.built
times, J1 = [], []
for d in COLD_STEP_LENGTHS:
    t = time.perf_counter(); s = p.solve_from(0.30, initial_guess(p.params, 0.30, step_length=d))
    times.append(time.perf_counter() - t); J1.append(s.J1 if s.found else None)
print(json.dumps({"times": times, "J1": J1, "file": gaitlib.__file__}))
"""


def default_solves(checkout: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    out = subprocess.run([sys.executable, "-c", _DEFAULT_SOLVES], env=env, cwd=checkout, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speeds", default="0.3,0.4,0.5", help="walker speeds [m/s], comma list")
    ap.add_argument("--repeat", type=int, default=5, help="runs of the check")
    ap.add_argument("--baseline", type=Path, default=None, help="another gaitlib checkout for the default A/B")
    ap.add_argument("--rounds", type=int, default=3, help="alternated subprocess rounds of the A/B")
    ap.add_argument("--json", nargs="?", const="benchmarks/results/robots.json", default=None, metavar="PATH")
    args = ap.parse_args()

    import gaitlib
    from gaitlib.optimization.gait import COLD_STEP_LENGTHS, initial_guess
    from gaitlib.robots import check_robot, from_mjcf, walker_xml

    check_times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        report = check_robot(walker_xml())
        check_times.append(time.perf_counter() - t)
    walker = from_mjcf(walker_xml())
    problem = gaitlib.GaitProblem(walker)
    t = time.perf_counter()
    problem.built  # noqa: B018  (the build, timed: a property)
    build = time.perf_counter() - t
    rows = []
    for v in (float(s) for s in args.speeds.split(",")):
        for d in COLD_STEP_LENGTHS:
            t = time.perf_counter()
            sol = problem.solve_from(v, initial_guess(walker, v, step_length=d))
            rows.append({"speed": v, "step_length": d, "time": time.perf_counter() - t, "found": sol.found,
                         "iterations": sol.iterations, "J1": sol.J1})
    here = Path(__file__).resolve().parent.parent
    ab: dict = {"this": [], "baseline": []}
    for _ in range(args.rounds if args.baseline else 1):
        ab["this"] += default_solves(here)["times"]
        if args.baseline:
            ab["baseline"] += default_solves(args.baseline.resolve())["times"]
    summary = {
        "machine": {"cpus": os.cpu_count(), "load": os.getloadavg()},
        "check": {"median_s": statistics.median(check_times), "max_error": max(report.errors.values()),
                  "target_s": TARGETS["check"]},
        "walker": {"build_s": build, "cold_median_s": statistics.median(r["time"] for r in rows),
                   "found": sum(r["found"] for r in rows), "solves": len(rows), "rows": rows,
                   "target_s": TARGETS["walker_cold"]},
        "default": {"this_median_s": statistics.median(ab["this"]),
                    "baseline_median_s": statistics.median(ab["baseline"]) if ab["baseline"] else None},
    }
    if ab["baseline"]:
        summary["default"]["ratio"] = summary["default"]["this_median_s"] / summary["default"]["baseline_median_s"]
    print(f"{'quantity':<40} {'value':>10}  target")
    check = summary["check"]["median_s"]
    print(f"{'robot check (walker.xml, 100 states) [s]':<40} {check:10.3f}  <= {TARGETS['check']}")
    print(f"{'walker (26) cold solve median [s]':<40} {summary['walker']['cold_median_s']:10.3f}  <= "
          f"{TARGETS['walker_cold']}  ({summary['walker']['found']}/{len(rows)} found)")
    print(f"{'default (26) cold solve median [s]':<40} {summary['default']['this_median_s']:10.3f}")
    if ab["baseline"]:
        print(f"{'  baseline checkout [s]':<40} {summary['default']['baseline_median_s']:10.3f}")
        print(f"{'  ratio':<40} {summary['default']['ratio']:10.3f}  <= {TARGETS['default_ratio']}")
    print(f"load {summary['machine']['load']}")
    if args.json:
        from gaitlib.report import write_results

        write_results(args.json, "robots", summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
