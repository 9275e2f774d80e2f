"""Benchmark of the gait optimisation (26) and of the orbit evaluation, exact Hessian vs Gauss-Newton.

Measures, for each variant of the solver (``SolverOptions.hessian``, and ``+jit``: the MX graph evaluated as
compiled C, :mod:`gaitlib.optimization.compiled`):

- the one-off build time of the CasADi/IPOPT solver, in a fresh subprocess (for ``+jit`` the compiled library is
  in the cache by then: the one-off compile is timed separately, in this process);
- per speed, a cold solve (from the built-in initial guess) and a solve warm-started from the cold
  solution of the neighbour towards v_f = 0.30 m/s: wall time and IPOPT iterations, and their medians;
- the wall time of a whole sweep (:func:`gaitlib.optimization.sweep.solve_sweep`, the chain the library uses);

and, once, the median time of :func:`gaitlib.evaluate_orbit` (the reduced J1 of one orbit) over 200 calls.

Run: ``.venv/bin/python benchmarks/bench_gait.py [--speeds 0.15:0.30:0.01]
[--variants exact,gauss-newton,exact+jit] [--plain] [--json [PATH]]``. The table is plain text unless rich is
installed and stdout is a terminal. ``--json`` also writes the summary as JSON (default
``benchmarks/results/gait.json``) for ``python -m gaitlib report``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from gaitlib import GaitProblem, GaitSolution, SolverOptions, evaluate_orbit
from gaitlib.__main__ import parse_speeds
from gaitlib.experiments.fig2 import FIG2_SPEEDS, V_F
from gaitlib.optimization.sweep import solve_sweep
from gaitlib.report import RESULTS_DIR, write_results

TARGETS = {"build": 5.0, "cold": 1.0, "warm": 0.5, "evaluate_orbit": 1.0}  # [s], [s], [s], [ms]
N_EVALUATE = 200  # calls of evaluate_orbit timed
EVALUATE_SPEED = 0.20  # [m/s] the orbit O(0.20, alpha(0.30)) is timed

_BUILD_SCRIPT = """
import json, sys, time
t0 = time.perf_counter()
import gaitlib
t1 = time.perf_counter()
problem = gaitlib.GaitProblem(options=gaitlib.SolverOptions(**json.loads(sys.argv[1])))
build = problem.build_time
print(json.dumps({"import": t1 - t0, "build": build, "total": time.perf_counter() - t0}))
"""


def options_of(variant: str) -> SolverOptions:
    """``"exact"``, ``"gauss-newton"``, ``"exact+jit"``, ...: the Hessian, and ``+jit`` for compiled C."""
    hessian, _, jit = variant.partition("+")
    if jit not in ("", "jit"):
        raise SystemExit(f"bench_gait: variant {variant!r} must be HESSIAN or HESSIAN+jit")
    return SolverOptions(hessian=hessian, graph="mx", jit=True) if jit else SolverOptions(hessian=hessian)


def build_in_subprocess(options: SolverOptions) -> dict[str, float]:
    """Import and build times [s] in a fresh interpreter."""
    out = subprocess.run([sys.executable, "-c", _BUILD_SCRIPT, json.dumps(options.to_dict())], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@dataclass
class OptionResult:
    variant: str  # "exact", "gauss-newton", "exact+jit", ...
    build: dict[str, float]
    compile_time: float = float("nan")  # [s] building in this process, compiling if the cache had not the library
    cold: dict[float, GaitSolution] = field(default_factory=dict)
    warm: dict[float, GaitSolution] = field(default_factory=dict)
    sweep_time: float = float("nan")
    sweep_found: int = 0

    def median(self, which: str, attr: str) -> float:
        sols = getattr(self, which).values()
        return statistics.median(getattr(s, attr) for s in sols) if sols else float("nan")


def bench_option(variant: str, speeds: np.ndarray) -> OptionResult:
    options = options_of(variant)
    t0 = time.perf_counter()
    problem = GaitProblem(options=options)
    _ = problem.built  # build here first (and compile, for +jit), outside the timings
    res = OptionResult(variant=variant, build=build_in_subprocess(options), compile_time=time.perf_counter() - t0)
    for v in speeds:
        res.cold[float(v)] = problem.solve(float(v))
    i0 = int(np.argmin(np.abs(speeds - V_F)))
    for i, v in enumerate(speeds):
        if i == i0:
            continue
        neighbour = res.cold[float(speeds[i - 1 if i > i0 else i + 1])]
        res.warm[float(v)] = problem.solve(float(v), warm_start=neighbour)
    t0 = time.perf_counter()
    sweep = solve_sweep(speeds, options=options)
    res.sweep_time = time.perf_counter() - t0
    res.sweep_found = sum(s.found for s in sweep)
    return res


def bench_evaluate_orbit(surface: GaitSolution) -> float:
    """Median wall time [ms] of evaluate_orbit(surface, EVALUATE_SPEED)."""
    for _ in range(5):
        evaluate_orbit(surface, EVALUATE_SPEED)
    times = []
    for _ in range(N_EVALUATE):
        t0 = time.perf_counter()
        evaluate_orbit(surface, EVALUATE_SPEED)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def _cell(sol: GaitSolution | None) -> str:
    if sol is None:
        return "-"
    flag = "" if sol.found else "!"
    return f"{sol.solve_time:5.2f} s {sol.iterations:3d}it{flag}"


def _verdict(value: float, target: float) -> str:
    return "ok" if value <= target else "MISSED"


def tables(results: list[OptionResult], speeds: np.ndarray, eval_ms: float) -> tuple[list[str], list[list[str]],
                                                                                      list[str], list[list[str]]]:
    head = ["v [m/s]"]
    for r in results:
        head += [f"{r.variant} cold", f"{r.variant} warm", f"{r.variant} J1 (cold)", "warm-cold"]
    rows = []
    for v in speeds:
        v = float(v)
        row = [f"{v:.2f}"]
        for r in results:
            c, w = r.cold[v], r.warm.get(v)
            diff = f"{(w.J1 - c.J1) / c.J1:+.1e}" if w is not None else "-"
            row += [_cell(c), _cell(w), f"{c.J1:.6f}", diff]
        rows.append(row)
    shead = ["metric"] + [r.variant for r in results] + ["target"]
    srows = [
        ["build, fresh process [s]"] + [f"{r.build['build']:.2f} ({_verdict(r.build['build'], TARGETS['build'])})"
                                        for r in results] + [f"<= {TARGETS['build']:g}"],
        ["import gaitlib [s]"] + [f"{r.build['import']:.2f}" for r in results] + [""],
        ["first build in this process [s] (+jit: compile)"] + [f"{r.compile_time:.1f}" for r in results] + [""],
        ["cold solve, median [s]"] + [f"{r.median('cold', 'solve_time'):.2f} "
                                      f"({_verdict(r.median('cold', 'solve_time'), TARGETS['cold'])})"
                                      for r in results] + [f"<= {TARGETS['cold']:g}"],
        ["warm solve, median [s]"] + [f"{r.median('warm', 'solve_time'):.2f} "
                                      f"({_verdict(r.median('warm', 'solve_time'), TARGETS['warm'])})"
                                      for r in results] + [f"<= {TARGETS['warm']:g}"],
        ["cold iterations, median"] + [f"{r.median('cold', 'iterations'):.0f}" for r in results] + [""],
        ["warm iterations, median"] + [f"{r.median('warm', 'iterations'):.0f}" for r in results] + [""],
        [f"sweep of {len(speeds)} speeds, wall [s]"] + [f"{r.sweep_time:.1f} ({r.sweep_found}/{len(speeds)} found)"
                                                        for r in results] + [""],
        ["cold found"] + [f"{sum(s.found for s in r.cold.values())}/{len(r.cold)}" for r in results] + [""],
        ["warm found"] + [f"{sum(s.found for s in r.warm.values())}/{len(r.warm)}" for r in results] + [""],
        [f"evaluate_orbit, median of {N_EVALUATE} [ms]",
         f"{eval_ms:.3f} ({_verdict(eval_ms, TARGETS['evaluate_orbit'])})"]
        + [""] * (len(results) - 1) + [f"<= {TARGETS['evaluate_orbit']:g}"],
    ]
    a = results[0]
    for b in results[1:]:
        both = [v for v in a.cold if a.cold[v].found and b.cold[v].found]
        rel = max((abs(b.cold[v].J1 - a.cold[v].J1) / a.cold[v].J1 for v in both), default=float("nan"))
        srows.append([f"max |J1 {b.variant} - J1 {a.variant}| / J1 (cold, both found)", f"{rel:.1e}"]
                     + [""] * len(results))
    return head, rows, shead, srows


def _plain(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(x) for x in col) for col in zip(head, *rows, strict=True)]
    fmt = lambda r: "  ".join(x.rjust(w) if i else x.ljust(w) for i, (x, w) in enumerate(zip(r, widths, strict=True)))  # noqa: E731
    return "\n".join([fmt(head), "  ".join("-" * w for w in widths), *map(fmt, rows)])


def print_tables(head, rows, shead, srows, plain: bool) -> None:
    if not plain and sys.stdout.isatty():
        try:
            from rich.console import Console
            from rich.table import Table
        except ImportError:
            pass
        else:
            console = Console()
            for h, rs, title in ((head, rows, "per speed"), (shead, srows, "summary")):
                t = Table(title=title)
                for c in h:
                    t.add_column(c)
                for r in rs:
                    t.add_row(*r)
                console.print(t)
            return
    print("per speed: time and IPOPT iterations ('!' = not found); warm-cold = relative J1 difference")
    print(_plain(head, rows))
    print()
    print(_plain(shead, srows))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=parse_speeds, default=FIG2_SPEEDS, help="START:STOP:STEP or a list")
    parser.add_argument("--variants", "--hessians", default="exact,gauss-newton",
                        help="comma list of SolverOptions.hessian, each optionally +jit (e.g. exact,exact+jit)")
    parser.add_argument("--plain", action="store_true", help="plain-text table even if rich is installed")
    parser.add_argument("--json", nargs="?", const=RESULTS_DIR / "gait.json", default=None, metavar="PATH",
                        help="also write the summary as JSON (default PATH: benchmarks/results/gait.json)")
    args = parser.parse_args(argv)
    speeds = np.sort(np.asarray(args.speeds, dtype=float))
    t0 = time.perf_counter()
    results = [bench_option(h, speeds) for h in args.variants.split(",")]
    ref = results[0].cold[float(speeds[int(np.argmin(np.abs(speeds - V_F)))])]
    eval_ms = bench_evaluate_orbit(ref)
    print(f"gait optimisation (26) benchmark: {len(speeds)} speeds {speeds[0]:g}..{speeds[-1]:g} m/s, "
          f"{time.perf_counter() - t0:.0f} s in all")
    print_tables(*tables(results, speeds, eval_ms), plain=args.plain)
    if args.json is not None:
        cmd = None if argv is None else ["benchmarks/bench_gait.py", *argv]
        print(f"wrote {write_results(args.json, 'gait', summary(results, speeds, eval_ms), cmd)}")
    return 0


def summary(results: list[OptionResult], speeds: np.ndarray, eval_ms: float) -> dict:
    """The summary table as data (``--json``)."""
    return {"speeds": [float(v) for v in speeds], "targets": TARGETS, "evaluate_orbit_ms": eval_ms,
            "evaluate_orbit_calls": N_EVALUATE,
            "variants": [{"variant": r.variant, "build": r.build["build"], "import": r.build["import"],
                          "compile_time": r.compile_time, "cold_median": r.median("cold", "solve_time"),
                          "warm_median": r.median("warm", "solve_time"),
                          "cold_iterations": r.median("cold", "iterations"),
                          "warm_iterations": r.median("warm", "iterations"), "sweep_time": r.sweep_time,
                          "sweep_found": r.sweep_found,
                          "cold": {str(v): {"time": s.solve_time, "iterations": s.iterations, "J1": s.J1,
                                            "found": s.found} for v, s in r.cold.items()}}
                         for r in results]}


if __name__ == "__main__":
    raise SystemExit(main())
