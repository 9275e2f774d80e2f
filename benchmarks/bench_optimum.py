"""Benchmark of the true optimum of (26): what each form of the knee bound costs, which constraints shape
the optimum, and what the multi-start sweep costs.

Prints four tables:

1. **Knee bound forms** at 0.15, 0.20, 0.25, 0.30 m/s, each solved by :meth:`GaitProblem.solve_global`
   from the same deterministic starts: the raw Bezier coefficients (``hull``, the old form), de Casteljau
   subdivision into k sub-curves (``subdivision``, k = 4, 8, 16) and the relaxation that imposes the knee
   only at 201 phases (``points``, tight but not certified). For each: J1, its excess over the
   relaxation (target: <= 0.5% for the default form), the smallest stance knee q2 and the largest swing
   knee q4 at 2001 phases, and whether the gait is found.
2. **Active constraints** of the default problem at those speeds: the largest |multiplier| of every named
   constraint block and variable box that is active (> 1e-6), and its smallest fine-grid margin.
3. **Fine-grid margins against the tolerances** of ``GaitSettings.tolerances``: the negative margins a
   found gait shows, and the tolerance that admits each.
4. **Multi-start sweep** of (26) over the 16 grid speeds (:func:`gaitlib.optimization.sweep.solve_sweep`): wall time
   (target <= 60 s), starts, how many converged, how many distinct minima and the J1 spread, and the
   IPOPT iterations of every start.

Run: ``.venv/bin/python benchmarks/bench_optimum.py [--speeds 0.15,0.20,0.25,0.30] [--no-sweep]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from gaitlib import GaitProblem, GaitSettings, GaitSolution, bezier
from gaitlib.__main__ import parse_speeds
from gaitlib.constraints import IMPACT_KIND, IMPACT_MARGIN_NAMES, PATH_KIND, PATH_MARGIN_NAMES
from gaitlib.experiments.fig2 import FIG2_SPEEDS
from gaitlib.optimization.gait import merge_starts
from gaitlib.optimization.sweep import solve_sweep

SPEEDS = (0.15, 0.20, 0.25, 0.30)  # [m/s]
FORMS = (("hull", 7), ("subdivision", 4), ("subdivision", 8), ("subdivision", 16), ("points", 201))
REFERENCE = ("points", 201)  # the dense-point relaxation every form is compared with
N_CHECK = 2001  # phases at which the knees are checked
TARGET_EXCESS = 0.005  # the default form's J1 within 0.5% of the relaxation
TARGET_SWEEP = 60.0  # [s]
ACTIVE = 1e-6  # |multiplier| above which a constraint counts as active


def _plain(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(x) for x in col) for col in zip(head, *rows, strict=True)]

    def fmt(r: list[str]) -> str:
        return "  ".join(x.rjust(w) if i else x.ljust(w) for i, (x, w) in enumerate(zip(r, widths, strict=True)))

    return "\n".join([fmt(head), "  ".join("-" * w for w in widths), *map(fmt, rows)])


def knee_extremes(sol: GaitSolution) -> tuple[float, float]:
    """(min q2, max q4) over N_CHECK phases of the returned surface [rad]."""
    y = bezier(sol.alpha, np.linspace(0.0, 1.0, N_CHECK))
    return float(y[1].min()), float(y[3].max())


def bench_forms(speeds: list[float], forms: tuple[tuple[str, int], ...] = FORMS
                ) -> tuple[dict[tuple[str, int], dict[float, GaitSolution]], dict[str, float]]:
    """Each form from the same deterministic starts; the reference relaxation is then also started from
    every other form's optimum (each is feasible for it), so that it is compared in its best basin."""
    results: dict[tuple[str, int], dict[float, GaitSolution]] = {}
    builds: dict[str, float] = {}
    for form, k in forms:
        problem = GaitProblem(settings=GaitSettings(knee_bound=form, knee_resolution=k))
        builds[f"{form} {k}"] = problem.build_time
        results[(form, k)] = {v: problem.solve_global(v) for v in speeds}
    if REFERENCE in results:
        ref = GaitProblem(settings=GaitSettings(knee_bound=REFERENCE[0], knee_resolution=REFERENCE[1]))
        for v in speeds:
            others = [sols[v] for key, sols in results.items() if key != REFERENCE and sols[v].found]
            again = ref.solve_global(v, neighbours=others, cold_step_lengths=(), n_perturbed=0)
            results[REFERENCE][v] = merge_starts([("cold and perturbed", results[REFERENCE][v]),
                                                  ("from the other forms", again)])
    return results, builds


def _best_J1(sol: GaitSolution) -> float:
    """The least J1 a form reached over its starts, found or not (the relaxation's gaits are never found:
    its knees dip between the points, which is why it is only a reference)."""
    return min([sol.J1, *(r.J1 for r in sol.starts if r.status == "Solve_Succeeded")])


def forms_table(results: dict[tuple[str, int], dict[float, GaitSolution]], speeds: list[float]) -> str:
    ref = {v: _best_J1(s) for v, s in results[REFERENCE].items()}
    default = GaitSettings()
    head = ["knee bound", *[f"J1 {v:.2f}" for v in speeds], "excess (max)", "min q2 [rad]", "max q4 [rad]", "found"]
    rows = []
    for (form, k), sols in results.items():
        shown = [ref[v] if (form, k) == REFERENCE else sols[v].J1 for v in speeds]
        excess = [J / ref[v] - 1.0 for J, v in zip(shown, speeds, strict=True)]
        q2 = min(knee_extremes(sols[v])[0] for v in speeds)
        q4 = max(knee_extremes(sols[v])[1] for v in speeds)
        tag = " (default)" if (form, k) == (default.knee_bound, default.knee_resolution) else ""
        tag = " (reference)" if (form, k) == REFERENCE else tag
        verdict = ""
        if tag == " (default)":
            verdict = " ok" if max(excess) <= TARGET_EXCESS else " MISSED"
        rows.append([f"{form} k={k}{tag}", *[f"{J:.5f}" for J in shown],
                     f"{100 * max(excess):+.3f}%{verdict}", f"{q2:.2e}", f"{q4:.2e}",
                     f"{sum(sols[v].found for v in speeds)}/{len(speeds)}"])
    return _plain(head, rows)


def active_table(problem: GaitProblem, sols: dict[float, GaitSolution], speeds: list[float]) -> str:
    mult = {v: problem.multipliers(sols[v]) for v in speeds}
    names = [n for n in mult[speeds[0]] if any(mult[v][n] > ACTIVE for v in speeds)]
    head = ["constraint", *[f"|lambda| {v:.2f}" for v in speeds], "fine-grid margin (min)"]
    rows = []
    for n in names:
        margin = [sols[v].margins.get(n.replace("_dense", ""), math.nan) for v in speeds]
        m = min((x for x in margin if math.isfinite(x)), default=math.nan)
        rows.append([n, *[f"{mult[v][n]:.3g}" for v in speeds], "-" if math.isnan(m) else f"{m:.3g}"])
    return _plain(head, rows)


def tolerance_table(sols: dict[float, GaitSolution], speeds: list[float]) -> str:
    tol = GaitSettings().tolerances
    kinds = dict(zip(PATH_MARGIN_NAMES, PATH_KIND, strict=True)) | dict(zip(IMPACT_MARGIN_NAMES, IMPACT_KIND,
                                                                           strict=True))
    head = ["margin", *[f"{v:.2f}" for v in speeds], "tolerance", "within"]
    rows = []
    for name, kind in kinds.items():
        values = [sols[v].margins[name] for v in speeds]
        if min(values) >= 0.0:
            continue
        limit = tol.for_kind(kind)
        rows.append([name, *[f"{x:.2e}" for x in values], f"{limit:g} ({kind})",
                     "yes" if min(values) >= -limit else "NO"])
    return _plain(head, rows) if rows else "(no negative margin)"


def sweep_table(sols: list[GaitSolution], wall: float) -> str:
    head = ["v [m/s]", "J1", "found", "starts", "converged", "minima", "J1 spread", "iterations per start"]
    rows = [[f"{s.speed:.2f}", f"{s.J1:.5f}", "yes" if s.found else "NO", str(len(s.starts)), str(s.n_converged),
             str(s.n_minima), f"{s.J1_spread:.2e}", " ".join(str(r.iterations) for r in s.starts)] for s in sols]
    n = sum(len(s.starts) for s in sols)
    times = [r.solve_time for s in sols for r in s.starts]
    verdict = "ok" if wall <= TARGET_SWEEP else "MISSED"
    tail = (f"\nsweep wall time {wall:.1f} s ({verdict}, target <= {TARGET_SWEEP:g} s), {n} solves, median solve "
            f"{statistics.median(times):.2f} s, median iterations "
            f"{statistics.median(r.iterations for s in sols for r in s.starts):.0f}")
    return _plain(head, rows) + tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=parse_speeds, default=list(SPEEDS), help="START:STOP:STEP or a list")
    parser.add_argument("--no-sweep", action="store_true", help="skip the 16-speed multi-start sweep")
    parser.add_argument("--forms", default=",".join(f"{f}:{k}" for f, k in FORMS),
                        help="knee bound forms FORM:K, comma separated (the default form and the reference are "
                             "always included)")
    args = parser.parse_args(argv)
    speeds = [float(v) for v in np.sort(np.asarray(args.speeds, dtype=float))]
    t0 = time.perf_counter()
    default = GaitSettings()
    forms = [tuple(f.split(":")) for f in args.forms.split(",") if f]
    chosen = {(f, int(k)) for f, k in forms} | {REFERENCE, (default.knee_bound, default.knee_resolution)}
    results, builds = bench_forms(speeds, tuple(fk for fk in FORMS if fk in chosen) + tuple(
        sorted(chosen - set(FORMS))))
    print("1. knee bound forms: J1 of (26), best of the same deterministic starts; excess over the 201-point "
          "relaxation")
    print(forms_table(results, speeds))
    print("solver builds [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in builds.items()))
    print()
    problem = GaitProblem(settings=default)
    sols = results[(default.knee_bound, default.knee_resolution)]
    print("2. active constraints of the default problem (largest |multiplier| per block, scaled rows)")
    print(active_table(problem, sols, speeds))
    print()
    print("3. negative fine-grid margins of the default gaits and the tolerance that admits them "
          "(GaitSettings.tolerances)")
    print(tolerance_table(sols, speeds))
    if not args.no_sweep:
        print()
        print(f"4. multi-start sweep of (26) over {len(FIG2_SPEEDS)} speeds")
        t1 = time.perf_counter()
        sweep = solve_sweep(FIG2_SPEEDS)
        print(sweep_table(sweep, time.perf_counter() - t1))
    print(f"\n{time.perf_counter() - t0:.0f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
