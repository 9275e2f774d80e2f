"""Benchmark of the optimal N-step transition (method "optimal", :mod:`gaitlib.transitions.optimal`).

Measures, in one process, with the shipped default library's gaits and u3 chains:

1. the one-off build of the N = 3 solver (CasADi graph, exact Hessian, IPOPT instance);
2. per Table I row and per start (the u3 chain, O(v1), O(v2)): IPOPT's status, iterations and wall time of
   ``solve_from``, and J2 of the plan it gives (re-run and re-judged on the fine grid);
3. per row: the kept plan's J2 against u2 and u3, and the wall time of the whole ``solve`` (all starts);
4. medians over the rows: wall time per start that converged, per row, iterations.

Target (issue 9): median <= 3 s per pair with the solver built once.

With ``--validate`` each row's kept plan is also walked in MuJoCo (its N + 2 steps and 4 of the final orbit) and
the verdict printed.

With ``--library PATH`` nothing is solved: the optimal entries of a library built with ``python -m precompute
--optimal`` are summarised from their records (how each pair was solved: continued from its neighbour's optimum,
or from the end orbits for neighbouring speeds and for fallbacks; IPOPT iterations and wall time of the solve),
with the medians per kind of start, the job's build time if its log is given (``--log``), and the Table I rows
read from that library beside u2 and u3.

With ``--continuation`` (and ``--library PATH``, default the shipped library) each Table I row is solved again as the
build solves it: from the stored optima of the pairs before it (the secant predictor first; ``--quadratic``: the
quadratic predictor first, which the build does not use), both solvers built once, each row timed by itself against
its stored J2.

Run: ``.venv/bin/python benchmarks/bench_optimal.py [--rows all|3] [--envelope 0.15 0.30] [--validate]``, or
``.venv/bin/python benchmarks/bench_optimal.py --library PATH [--continuation [--quadratic]]``. With ``--continuation``,
``--json [PATH]`` also writes the rows as JSON (default ``benchmarks/results/optimal_continuation.json``), which
``python -m gaitlib report`` renders into docs/results.md.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time

from gaitlib.experiments.table1 import TABLE1_ROWS
from gaitlib.library import open_default_library
from gaitlib.planner import Planner
from gaitlib.report import RESULTS_DIR, write_results
from gaitlib.transitions.optimal import Envelope, OptimalTransitionProblem

N = 3
TARGET = 3.0  # [s] per pair, median
THREE_ROWS = ((0.15, 0.30), (0.30, 0.15), (0.30, 0.21))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", choices=["all", "3"], default="3", help="all 12 Table I rows, or the 3 of the tests")
    ap.add_argument("--envelope", type=float, nargs=2, default=(0.15, 0.30), metavar=("LO", "HI"))
    ap.add_argument("--validate", action="store_true", help="walk each row's kept plan in MuJoCo")
    ap.add_argument("--library", help="summarise the optimal entries of this library instead of solving")
    ap.add_argument("--continuation", action="store_true",
                    help="with --library (default: the shipped one): solve each Table I row again as the build does, "
                         "from the stored optima of the pairs before it (the predictor stages), solver built once")
    ap.add_argument("--quadratic", action="store_true",
                    help="with --continuation: start from the quadratic predictor (three stored optima), which the "
                         "build does not use")
    ap.add_argument("--json", nargs="?", const=RESULTS_DIR / "optimal_continuation.json", default=None,
                    metavar="PATH", help="with --continuation: also write the rows as JSON for `python -m gaitlib "
                                         "report` (default PATH: benchmarks/results/optimal_continuation.json)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.continuation:
        results = continuation(args.library, quadratic=args.quadratic)
        if args.json is not None:
            print(f"wrote {write_results(args.json, 'optimal_continuation', results)}")
        return
    if args.library:
        summarise_library(args.library)
        return
    rows = TABLE1_ROWS if args.rows == "all" else THREE_ROWS
    env = Envelope(*args.envelope)
    planner = Planner(open_default_library())
    prob = OptimalTransitionProblem(planner.params, planner.settings, steps=N)
    t0 = time.perf_counter()
    built = prob.built
    build = time.perf_counter() - t0
    print(f"build of the N = {N} solver: {build:.1f} s ({prob.layout.size} variables, {len(built.lbg)} constraints)")
    print()
    print(f"{'row':>12} {'start':>18} {'status':>28} {'iter':>5} {'wall [s]':>9} {'J2':>8} {'ok':>4}")
    per_start, per_row, iters = [], [], []
    summary = []
    kept = []
    for v1, v2 in rows:
        a, b = planner.gait(v1), planner.gait(v2)
        u2 = planner.plan(v1, v2, steps=N, method="same_surface")
        u3 = planner.plan(v1, v2, steps=N, method="connecting")
        starts = [("u3 chain", prob.start_from_plan(u3)), ("orbit v1", prob.start_from_orbit(a)),
                  ("orbit v2", prob.start_from_orbit(b))]
        t_row = time.perf_counter()
        best = None
        for label, x0 in starts:
            x, stats, wall = prob.solve_from(a, b, x0, env)
            status = str(stats.get("return_status"))
            plan = prob.plan(a, b, x, env, status)
            it = int(stats.get("iter_count", -1))
            print(f"{v1:5.2f}->{v2:5.2f} {label:>18} {status:>28} {it:5d} {wall:9.2f} {plan.J2:8.4f} "
                  f"{'yes' if plan.ok else 'no':>4}")
            if plan.ok:
                per_start.append(wall)
                iters.append(it)
                if best is None or plan.J2 < best.J2:
                    best = plan
        row_wall = time.perf_counter() - t_row
        per_row.append(row_wall)
        summary.append((v1, v2, u2.J2, u3.J2, best.J2 if best else float("nan"), row_wall))
        kept.append(best)
    print()
    print(f"{'row':>12} {'J2(u2)':>8} {'J2(u3)':>8} {'J2(opt)':>8} {'vs u2':>7} {'vs u3':>7} {'row wall [s]':>13}")
    for v1, v2, j2, j3, jo, w in summary:
        print(f"{v1:5.2f}->{v2:5.2f} {j2:8.4f} {j3:8.4f} {jo:8.4f} {100 * (jo - j2) / j2:6.1f}% "
              f"{100 * (jo - j3) / j3:6.1f}% {w:13.1f}")
    print()
    med = statistics.median(per_start) if per_start else float("nan")
    print(f"median wall time of a converged start: {med:.2f} s at {statistics.median(iters) if iters else 0} "
          f"iterations (target {TARGET:.0f} s per pair: {'met' if med <= TARGET else 'missed'})")
    print(f"median wall time per row (all three starts): {statistics.median(per_row):.1f} s")
    if args.validate:
        from gaitlib.mujoco import validate

        print()
        for (v1, v2, *_), plan in zip(summary, kept, strict=True):
            if plan is None:
                continue
            verdict = validate(plan, steps=len(plan.steps) + 4)
            print(f"{v1:5.2f}->{v2:5.2f} MuJoCo: {verdict.summary()}; landing centre-of-pressure ratio <= "
                  f"{verdict.max_landing_zmp_ratio:.3f}, after the landing <= {verdict.max_zmp_ratio:.3f}")


def summarise_library(path: str) -> None:
    """Per optimal entry: how it was solved, iterations and wall time; medians by start; Table I rows."""
    from gaitlib.library.reader import OrbitLibrary

    lib = OrbitLibrary.open(path)
    if not lib.spec.optimal:
        raise SystemExit(f"{path}: the library stores no optimal transitions (built without --optimal)")
    planner = Planner(lib)
    by_start: dict[str, list[tuple[float, int]]] = {}
    walls, failed = [], []
    for v1, v2 in lib.spec.optimal_pairs():
        _, info = lib.optimal_steps(v1, v2)
        if not lib.spec.optimal_starts((v1, v2)):
            kind = "end orbits (grid's end pairs)"
        elif info["start"].startswith("near"):
            kind = ("continued, default settings" if info["start"].endswith("(default settings)")
                    else "continued, secant predictor" if info["start"].endswith("(secant)")
                    else "continued, quadratic predictor" if info["start"].endswith("(quadratic)") else "continued")
        else:
            kind = "continued, then end orbits"
        if abs(lib.speeds.index(v1) - lib.speeds.index(v2)) == 1 and not kind.startswith("end orbits ("):
            kind = "neighbours " + kind
        by_start.setdefault(kind, []).append((info["solve_time"], info["iterations"]))
        walls.append(info["solve_time"])
        if not info["ok"]:
            failed.append((v1, v2, info["status"]))
    n = len(walls)
    print(f"{path}: {len(lib.speeds)} speeds, N = {lib.spec.steps}, envelope {lib.spec.envelope}, {n} optimal "
          f"entries, {n - len(failed)} walkable")
    print()
    print(f"{'how the pair was solved':>40} {'pairs':>6} {'median wall [s]':>16} {'median iterations':>18} "
          f"{'total wall [s]':>15}")
    for kind, rows in by_start.items():
        if rows:
            print(f"{kind:>40} {len(rows):6d} {statistics.median(w for w, _ in rows):16.2f} "
                  f"{statistics.median(i for _, i in rows):18.0f} {sum(w for w, _ in rows):15.0f}")
    med = statistics.median(walls)
    print(f"{'all':>40} {n:6d} {med:16.2f} {'':>18} {sum(walls):15.0f}")
    print(f"median per pair: {med:.2f} s (target {TARGET:.0f} s: {'met' if med <= TARGET else 'missed'})")
    for v1, v2, status in failed:
        print(f"not walkable: {v1:.2f} -> {v2:.2f} ({status})")
    print()
    print(f"{'row':>12} {'J2(u2)':>8} {'J2(u3)':>8} {'J2(opt)':>8} {'vs u2':>7} {'vs u3':>7} {'kept start':>18} "
          f"{'iter':>5} {'wall [s]':>9}")
    for v1, v2 in TABLE1_ROWS:
        if not (lib.on_grid(v1) and lib.on_grid(v2)):
            continue
        _, info = lib.optimal_steps(v1, v2)
        j2 = planner.plan(v1, v2, steps=lib.spec.steps, method="same_surface").J2
        j3 = planner.plan(v1, v2, steps=lib.spec.steps, method="connecting").J2
        jo = info["J2"]
        print(f"{v1:5.2f}->{v2:5.2f} {j2:8.4f} {j3:8.4f} {jo:8.4f} {100 * (jo - j2) / j2:6.1f}% "
              f"{100 * (jo - j3) / j3:6.1f}% {info['start']:>18} {info['iterations']:5d} {info['solve_time']:9.2f}")


def continuation(path: str | None, quadratic: bool = False) -> dict:
    """Each Table I row solved as the library build solves it (``solve_near`` from the stored optimum of the pair
    before it, and of the one before that for the secant predictor), timed by itself with the solvers built once:
    the per-pair solve time of the build on a quiet machine, against the stored J2. With ``quadratic`` the first
    start is the quadratic predictor through three stored optima (``before2``), which the build does not use."""
    from gaitlib.library.build import optimal_transition_steps
    from gaitlib.library.format import optimal_record
    from gaitlib.library.reader import OrbitLibrary
    from gaitlib.transitions.optimal import StartReport

    lib = OrbitLibrary.open(path) if path else open_default_library()
    spec = lib.spec
    prob = OptimalTransitionProblem(lib.params, lib.settings, steps=spec.steps)
    t0 = time.perf_counter()
    prob.built  # noqa: B018
    prob.built_warm  # noqa: B018
    build = time.perf_counter() - t0
    print(f"build of both N = {spec.steps} solvers (default and warm-start settings): {build:.1f} s")
    env = Envelope(*spec.envelope)
    print(f"{'row':>12} {'kept start':>28} {'starts':>6} {'iter':>5} {'wall [s]':>9} {'J2':>8} {'stored J2':>10} "
          f"{'ok':>4}")
    walls, iters, rows = [], [], []
    for v1, v2 in TABLE1_ROWS:
        line = spec.optimal_starts((v1, v2))
        if not line:
            continue
        near, before = line[0], line[1] if len(line) > 1 else None
        # the quadratic predictor's third point: the next pair back on the same line (v1 fixed), if there is one
        further = spec.optimal_starts(before) if before and quadratic else ()
        before2 = further[0] if further and further[0][0] == v1 and before[0] == v1 else None
        steps = [optimal_transition_steps(optimal_record(lib.stored_plan("optimal", *k))) if k else None
                 for k in (near, before, before2)]
        report: list[StartReport] = []
        t1 = time.perf_counter()
        plan = prob.solve_near(lib.gait(v1), lib.gait(v2), steps[0], before=steps[1], before2=steps[2],
                               label=f"near {near[1]:g}", envelope=env, report=report)
        wall = time.perf_counter() - t1
        it = sum(r.iterations for r in report)
        walls.append(wall)
        iters.append(it)
        _, info = lib.optimal_steps(v1, v2)
        print(f"{v1:5.2f}->{v2:5.2f} {plan.chain:>28} {len(report):6d} {it:5d} {wall:9.2f} {plan.J2:8.4f} "
              f"{info['J2']:10.4f} {'yes' if plan.ok else 'no':>4}")
        rows.append({"v1": v1, "v2": v2, "start": plan.chain, "starts": len(report), "iterations": it, "wall": wall,
                     "J2": plan.J2, "stored_J2": info["J2"], "ok": plan.ok})
    med = statistics.median(walls)
    print(f"median per row: {med:.2f} s, {statistics.median(iters):.0f} iterations (target {TARGET:.0f} s: "
          f"{'met' if med <= TARGET else 'missed'})")
    return {"library": lib.path.name, "steps": spec.steps, "quadratic": quadratic, "build": build, "rows": rows,
            "median_wall": med, "median_iterations": statistics.median(iters), "target": TARGET}


if __name__ == "__main__":
    main()
