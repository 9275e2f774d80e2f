"""Benchmark of the transition planners: (29), (30), J2 of a plan, and the whole of Table I.

Measures, in one process, in this order:

1. Table I (:func:`gaitlib.experiments.table1.table1`, the seed's 12 rows, u1/u2/u3 each) from cold: every optimal gait
   (26), every connection (30) and the one-off builds of the three solvers are inside this wall time;
2. (29) with one :class:`~gaitlib.transitions.same_surface.SameSurfaceProblem` built once and reused: per Table I
   row, the wall time of ``solve(v1, v2)`` (IPOPT plus the two orbits and the fine-grid re-check of the plan) and
   the part of it IPOPT spends evaluating the NLP's functions (its ``t_wall_nlp_*``); medians over the 12 rows;
3. (30) with one :class:`~gaitlib.transitions.connecting.ConnectingProblem` reused: per pair of the Table I chains (the
   gaits come from the cache filled by 1), the wall time of ``solve`` and IPOPT's time (up to three starts);
4. J2 of an existing plan: :func:`gaitlib.transitions.plans.run_plan` on the (role, surface, profile) steps of the
   0.30 -> 0.25 u2 plan, without (J2 only) and with the fine-grid constraint re-check; median over runs.

Run: ``.venv/bin/python benchmarks/bench_transitions.py [--runs 50] [--pairs all|N]``.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time

from gaitlib import BipedParams, GaitSettings
from gaitlib.experiments.table1 import TABLE1_ROWS, table1
from gaitlib.transitions.connecting import ConnectingProblem, optimal_gait
from gaitlib.transitions.plans import J2_of
from gaitlib.transitions.running import run_plan
from gaitlib.transitions.same_surface import SameSurfaceProblem

TARGETS = {"29": 0.100, "30": 1.0, "J2": 0.005}  # [s] per plan, per pair, per evaluation
V_F = 0.30  # [m/s]
N = 3  # transition steps
J2_ROW = (0.30, 0.25)  # the plan whose J2 is re-evaluated


def _ms(x: float) -> str:
    return f"{1e3 * x:9.2f} ms"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=50, help="evaluations of J2 timed (default 50)")
    ap.add_argument("--pairs", default="all", help="(30) pairs timed: 'all' (36) or the first N")
    ap.add_argument("-v", "--verbose", action="store_true", help="log the solves")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s %(message)s")
    params, settings = BipedParams(), GaitSettings()

    # 1. Table I, cold
    t0 = time.perf_counter()
    table = table1(v_f=V_F, steps=N)
    t_table = time.perf_counter() - t0

    # 2. (29), built once (the build is cached from Table I; timed here in case it was not)
    problem29 = SameSurfaceProblem(optimal_gait(V_F, params, settings), steps=N)
    build29 = problem29.built.build_time
    wall29, ipopt29 = [], []
    for v1, v2 in TABLE1_ROWS:
        t1 = time.perf_counter()
        problem29.solve(v1, v2)
        wall29.append(time.perf_counter() - t1)
        stats = problem29.built.solver.stats()
        ipopt29.append(sum(float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_")))

    # 3. (30), built once, over the pairs of the Table I chains
    pairs = []
    for row in table.rows:
        plan = row.plans.get("u3")
        if plan is None:
            continue
        speeds = [plan.v1, *plan.intermediate_speeds, plan.v2]
        pairs += [(a, b) for a, b in zip(speeds[:-1], speeds[1:], strict=True) if (a, b) not in pairs]
    if args.pairs != "all":
        pairs = pairs[: int(args.pairs)]
    problem30 = ConnectingProblem(params, settings)
    build30 = problem30.built.build_time
    wall30, ipopt30, found30 = [], [], 0
    for a, b in pairs:
        t1 = time.perf_counter()
        c = problem30.solve(optimal_gait(a, params, settings), optimal_gait(b, params, settings))
        wall30.append(time.perf_counter() - t1)
        ipopt30.append(c.solve_time)
        found30 += c.found

    # 4. J2 of an existing plan
    plan = next(r for r in table.rows if (r.v1, r.v2) == J2_ROW).plans["u2"]
    entries = [(s.role, s.surface, s.profile) for s in plan.steps]
    z2_entry = plan.steps[0].z2_plus
    times: dict[bool, list[float]] = {False: [], True: []}
    J2 = float("nan")
    for check in (False, True):
        run_plan(entries, z2_entry, epsilon=settings.epsilon, params=params, settings=settings, check=check)  # warm
        for _ in range(args.runs):
            t1 = time.perf_counter()
            steps, _ = run_plan(entries, z2_entry, epsilon=settings.epsilon, params=params, settings=settings,
                                check=check)
            J2 = J2_of(steps, params)
            times[check].append(time.perf_counter() - t1)
    J2_err = abs(J2 - plan.J2)

    def verdict(value: float, key: str) -> str:
        return "ok" if value <= TARGETS[key] else "MISSED"

    med29, med30, medJ2 = statistics.median(wall29), statistics.median(wall30), statistics.median(times[False])
    lines = [
        "| measurement | median | target | verdict | notes |",
        "|---|---|---|---|---|",
        f"| (29) per plan, solver reused, 12 Table I rows | {_ms(med29)} | <= 100 ms | {verdict(med29, '29')} | "
        f"NLP function evaluations {_ms(statistics.median(ipopt29)).strip()}; range {_ms(min(wall29)).strip()} - "
        f"{_ms(max(wall29)).strip()}; build (once) {build29:.2f} s |",
        f"| (30) per pair, solver reused, {len(pairs)} chain pairs | {_ms(med30)} | <= 1 s | {verdict(med30, '30')} | "
        f"IPOPT alone {_ms(statistics.median(ipopt30)).strip()}; range {_ms(min(wall30)).strip()} - "
        f"{_ms(max(wall30)).strip()}; found {found30}/{len(pairs)}; build (once) {build30:.2f} s |",
        f"| J2 of a plan (run_plan, no re-check), {args.runs} runs | {_ms(medJ2)} | <= 5 ms | {verdict(medJ2, 'J2')} | "
        f"{J2_ROW[0]:.2f}->{J2_ROW[1]:.2f} u2, 5 steps; |J2 - plan.J2| = {J2_err:.1e} |",
        f"| J2 of a plan with fine-grid re-check, {args.runs} runs | {_ms(statistics.median(times[True]))} | - | - | "
        "401 points per step, path and impact margins |",
        f"| Table I, cold (12 rows x u1/u2/u3) | {t_table:9.1f} s | - | - | includes every (26) and (30) solve and "
        "the solver builds |",
    ]
    print("\n".join(lines))
    return 0 if med29 <= TARGETS["29"] and med30 <= TARGETS["30"] and medJ2 <= TARGETS["J2"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
