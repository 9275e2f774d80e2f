"""Benchmark of the runtime controller of a plan: one evaluation in Python and in the exported C.

- ``PlanController.torques`` (Python; (17) through CasADi's buffer interface, v_d, the phase and the switch logic):
  the median over ``--rounds`` rounds of ``--calls`` calls along the states of a MuJoCo replay of a plan
  (target <= 50 us);
- the exported C controller (``gaitlib export controller``, gcc -O2): ``phzd_evaluate`` timed in C by the example's
  timing loop (``phzd_example plan.txt --bench N``, target <= 5 us), and ``phzd_torques`` through ctypes from Python
  (the same C plus the ctypes call overhead, reported beside it, not a target);
- for the default robot and, with the ``robots`` extra installed, the dm_control walker (nq = 6).

Run: ``.venv/bin/python benchmarks/bench_control.py [--json [PATH]]``.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

TARGETS = {"python_us": 50.0, "c_us": 5.0}


def _states(plan: Any, n: int) -> list[tuple[Any, Any]]:
    """``n`` measured states (q, dq) of step 0 of a MuJoCo replay of ``plan`` (regenerated MJCF), as the replay
    hands them to the controller (the first step only: the states of one stance leg)."""
    from gaitlib.mujoco import replay

    r = replay(plan, len(plan.steps))
    first = r.step_index == 0
    q = r.qpos[first, 3:].copy()
    dq = r.qvel[first, 3:].copy()
    q[:, 0] += r.qpos[first, 2]
    dq[:, 0] += r.qvel[first, 2]
    idx = [int(i * (len(q) - 1) / max(n - 1, 1)) for i in range(n)]
    return [(q[i], dq[i]) for i in idx]


def _time_calls(fn: Any, states: list[tuple[Any, Any]], rounds: int) -> list[float]:
    """Per-call times [us] of ``rounds`` rounds over the states (medians of each round's mean)."""
    out = []
    for _ in range(rounds):
        t = time.perf_counter()
        for q, dq in states:
            fn(q, dq)
        out.append((time.perf_counter() - t) / len(states) * 1e6)
    return out


def bench_robot(name: str, plan: Any, calls: int, rounds: int, c_calls: int) -> dict[str, Any]:
    from gaitlib.control import PlanController
    from gaitlib.control.compiled import CompiledController, build
    from gaitlib.control.export import export_controller, write_plan_file

    params = plan.params
    if params.has_torso:  # the regenerated MJCF replays torso-free robots only: states from the model's walk instead
        from gaitlib.runs import predictions_of

        _, _, q0, dq0 = predictions_of(plan, len(plan.steps))
        rng = np.random.default_rng(0)
        states = [(q0 + 0.01 * rng.normal(size=q0.size), dq0 + 0.1 * rng.normal(size=q0.size)) for _ in range(calls)]
    else:
        states = _states(plan, calls)
    py = PlanController(plan, dt=1e-3)
    # the torques of step 0 at these states: contact=True after no lift-off never switches, as the guard may not
    python_us = _time_calls(lambda q, dq: py.torques(q, dq, contact=True), states, rounds)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "phzd"
        t = time.perf_counter()
        export_controller(params, out)
        export_s = time.perf_counter() - t
        t = time.perf_counter()
        lib = build(out)
        build_s = time.perf_counter() - t
        plan_file = write_plan_file(plan, Path(tmp) / "plan.txt")
        run = subprocess.run([str(out / "phzd_example"), str(plan_file), "--bench", str(c_calls)], capture_output=True,
                             text=True, check=True).stdout
        m = re.search(r"median ([0-9.]+) us \(min ([0-9.]+) us\)", run)
        assert m is not None, run
        c = CompiledController(lib, plan, dt=1e-3)
        ctypes_us = _time_calls(lambda q, dq: c.torques(q, dq, contact=True), states, rounds)
    return {"robot": name, "nq": params.nq, "states": len(states), "rounds": rounds,
            "python_median_us": statistics.median(python_us), "python_min_us": min(python_us),
            "c_median_us": float(m.group(1)), "c_min_us": float(m.group(2)), "c_calls_per_round": c_calls,
            "ctypes_median_us": statistics.median(ctypes_us), "export_s": export_s, "build_s": build_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=2000, help="states per round of the Python timings")
    ap.add_argument("--rounds", type=int, default=15, help="rounds of the Python timings")
    ap.add_argument("--c-calls", type=int, default=20000, help="evaluations per round of the C timing loop")
    ap.add_argument("--json", nargs="?", const="benchmarks/results/control.json", default=None, metavar="PATH")
    args = ap.parse_args()

    from gaitlib import Planner, open_default_library, ramp_plan

    lib = open_default_library()
    rows = [bench_robot("default", Planner(lib).plan(0.20, 0.25, method="same_surface"), args.calls, args.rounds,
                        args.c_calls)]
    try:
        from gaitlib.optimization.gait import GaitProblem, initial_guess
        from gaitlib.robots import from_mjcf, walker_xml

        walker = from_mjcf(walker_xml())
        sol = GaitProblem(walker).solve_from(0.4, initial_guess(walker, 0.4, step_length=0.3))
        rows.append(bench_robot("walker", ramp_plan(sol, 0.4, 0.42, steps=2), args.calls, args.rounds, args.c_calls))
    except ImportError as exc:
        print(f"(walker skipped: {exc})")
    print(f"{'robot':<8} {'nq':>2} {'Python torques [us]':>20} {'C evaluate [us]':>16} {'C via ctypes [us]':>18} "
          f"{'build [s]':>9}")
    for r in rows:
        print(f"{r['robot']:<8} {r['nq']:>2} {r['python_median_us']:20.2f} {r['c_median_us']:16.3f} "
              f"{r['ctypes_median_us']:18.2f} {r['build_s']:9.2f}")
    print(f"targets: Python <= {TARGETS['python_us']:g} us, C <= {TARGETS['c_us']:g} us (medians); "
          f"load {os.getloadavg()}")
    summary = {"machine": {"cpus": os.cpu_count(), "load": os.getloadavg()}, "targets": TARGETS, "robots": rows,
               "passed": all(r["python_median_us"] <= TARGETS["python_us"] and r["c_median_us"] <= TARGETS["c_us"]
                             for r in rows)}
    if args.json:
        from gaitlib.report import write_results

        write_results(args.json, "control", summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
