"""Benchmark of ``python -m precompute --validate``: what one stored plan costs to compose and to replay.

On the shipped library (16 speeds, N = 3), for each kind of validated plan (:func:`gaitlib.planner.library_plans`:
gaits, ramp, same_surface, connecting) a sample of ``--sample`` plans spread over the list is composed the way the
job composes them (:class:`gaitlib.planner.Planner` in the job's process) and replayed the way its workers do
(:func:`gaitlib.library.validation.validate_entry`, N + 2 steps and ``--extra-steps`` of the final orbit). Prints
the medians from one run, the serial time they add up to over the whole library, and the pass counts of the sample.

Run: ``.venv/bin/python benchmarks/bench_validate.py [--sample 8] [--extra-steps 4]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from gaitlib import open_default_library
from gaitlib.library.validation import SUBJECTS, ValidationSpec, gait_subject, validate_entry
from gaitlib.planner import Planner, library_plans


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=8, help="plans replayed per kind")
    parser.add_argument("--extra-steps", type=int, default=4, help="final-orbit steps after each plan")
    args = parser.parse_args()
    lib = open_default_library()
    planner = Planner(lib)
    vspec = ValidationSpec.default(args.extra_steps)
    plans = library_plans(lib)
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores); shipped library, N = {lib.spec.steps}, "
          f"{args.extra_steps} extra steps")
    validate_entry(lib.spec, "gait", 0.30, 0.30, gait_subject(lib.gait(0.30)), 1)  # warm: CasADi, MuJoCo
    print(f"\n{'kind':14} {'in library':>10} {'sampled':>7} {'compose [s]':>11} {'replay [s]':>10} "
          f"{'x real time':>11} {'serial total [s]':>16} {'passed':>7}")
    total = 0.0
    for method in SUBJECTS:
        requests = [(v1, v2) for m, v1, v2 in plans if m == method]
        picks = sorted({round(i * (len(requests) - 1) / max(1, args.sample - 1)) for i in range(args.sample)})
        sample = [requests[i] for i in picks]  # spread over the list (a stride could keep hitting one v2)
        compose, replay, factors, passed = [], [], [], 0
        for v1, v2 in sample:
            t0 = time.perf_counter()
            if method == "gait":
                subject = gait_subject(lib.gait(v1))
                steps = vspec.steps(lib.spec.steps + 2)
            else:
                subject = json.loads(json.dumps(planner.plan(v1, v2, steps=lib.spec.steps, method=method).to_dict()))
                steps = vspec.steps(len(subject["steps"]))
            t1 = time.perf_counter()
            record = validate_entry(lib.spec, method, v1, v2, subject, steps)
            replay.append(time.perf_counter() - t1)
            compose.append(t1 - t0)
            factors.append(record["simulated_time"] / record["wall_time"])
            passed += bool(record["passed"])
        per_plan = statistics.median(compose) + statistics.median(replay)
        total += per_plan * len(requests)
        print(f"{method:14} {len(requests):10d} {len(sample):7d} {statistics.median(compose):11.3f} "
              f"{statistics.median(replay):10.3f} {statistics.median(factors):10.1f}x "
              f"{per_plan * len(requests):16.1f} {passed:>3}/{len(sample):<3}")
    print(f"\nall {len(plans)} plans: about {total:.0f} s serially (compose + replay medians x count); the job "
          f"composes in its own process and replays on its workers")


if __name__ == "__main__":
    main()
