"""Benchmark of the MuJoCo replay (gaitlib.mujoco) and of the plan plot (gaitlib.plotting).

Measures, from one run on this machine:

- per optimal gait of the shipped library (0.15, 0.20, 0.25, 0.30 m/s): a 20-step :func:`gaitlib.mujoco.validate`
  (no trajectory kept), for each control period (every MuJoCo step of 0.25 ms, every 2nd = the default, every
  4th): wall time, seconds of motion, the real-time factor (target >= 10x), and the verdict's largest per-step
  effort error and stance-foot pitch (what the faster control period costs in accuracy);
- per transition plan (a Table I row for each method), a 20-step replay: the same figures;
- :func:`gaitlib.plotting.plot_plan` of a plan to PNG, median of ``--repeats`` runs (target < 1 s).

Run: ``.venv/bin/python benchmarks/bench_mujoco.py [--repeats 5]``. Prints a plain-text table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gaitlib import Planner, open_default_library  # noqa: E402
from gaitlib.mujoco import ReplayOptions, validate  # noqa: E402
from gaitlib.plotting import plot_plan  # noqa: E402

TARGET_REAL_TIME = 10.0  # [-] seconds of motion per second of computation
TARGET_PLOT = 1.0  # [s]
GAIT_SPEEDS = (0.15, 0.20, 0.25, 0.30)
PLANS = ((0.30, 0.25, "ramp"), (0.30, 0.25, "same_surface"), (0.15, 0.20, "connecting"))
CONTROL_PERIODS = (1, 2, 4)
STEPS = 20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="plot timings (median)")
    args = parser.parse_args()
    lib = open_default_library()
    planner = Planner(lib)
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores)")
    print(f"\n{'replay (20 steps)':32} {'ctrl [ms]':>9} {'motion [s]':>10} {'wall [s]':>8} {'x real time':>11} "
          f"{'max effort err':>14} {'max pitch [rad]':>15} {'passed':>6}")
    cases = [(f"gait {v:.2f} m/s", lib.gait(v)) for v in GAIT_SPEEDS]
    cases += [(f"plan {a:.2f}->{b:.2f} {m}", planner.plan(a, b, method=m)) for a, b, m in PLANS]
    factors = []
    validate(lib.gait(0.30), 1)  # warm: the controller's CasADi Function is built once per robot
    for label, obj in cases:
        getattr(obj, "orbit", None)  # evaluate a stored gait's orbit outside the timing
        for period in CONTROL_PERIODS:
            v = validate(obj, STEPS, options=ReplayOptions(control_period=period))
            if period == ReplayOptions().control_period:
                factors.append(v.real_time_factor)
            ctrl_ms = 0.25 * period
            print(f"{label:32} {ctrl_ms:9.2f} {v.simulated_time:10.2f} {v.wall_time:8.2f} "
                  f"{v.real_time_factor:10.1f}x {v.max_effort_error:14.2%} {v.max_stance_pitch:15.2e} "
                  f"{str(v.passed):>6}")
    med = statistics.median(factors)
    print(f"\nreal-time factor at the default control period (0.5 ms), median over the {len(factors)} cases: "
          f"{med:.1f}x (target >= {TARGET_REAL_TIME:g}x: {'met' if med >= TARGET_REAL_TIME else 'NOT met'})")

    plan = planner.plan(0.30, 0.25, method="connecting")
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats + 1):
            t0 = time.perf_counter()
            fig = plot_plan(plan, os.path.join(tmp, "plan.png"))
            dt = time.perf_counter() - t0
            plt.close(fig)
            if i:  # the first run imports and builds (matplotlib fonts, the CasADi Functions)
                times.append(dt)
    med_plot = statistics.median(times)
    print(f"plot_plan of a 5-step plan to PNG: median {med_plot:.3f} s of {args.repeats} "
          f"(min {min(times):.3f}, max {max(times):.3f}; target < {TARGET_PLOT:g} s: "
          f"{'met' if med_plot < TARGET_PLOT else 'NOT met'})")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
