"""What a bound on the touch-down speed costs the optimal transition, and what it does in MuJoCo (issue 25, item 4).

The optimal 0.15 -> v2 transitions of the shipped library land their first two transition steps heel first at
0.41-0.46 m/s (the gaits: at most 0.19 m/s, benchmarks/bench_impact.py). Each given row is solved again with
``OptimalTransitionProblem(touchdown_speed=b)`` (the landing toe's and heel's downward speed at most b at the
impacts between transition steps), from the stored optimum, default IPOPT settings, the library's envelope; the
solve is repeated from each tighter bound's solution (a point of the looser problem: its optimum is no
dearer, so a dearer solve from the stored optimum is a local optimum); the plan is re-judged on the fine grid and
replayed in MuJoCo (N + 2 + 4 steps) with the replay's defaults and with ``ReplayOptions(touchdown_reset=True)``.
Printed: J2 against the stored optimum, whether it is walkable, the landing speeds, the largest step effort error in
both replays, and per row and bound the least J2 found (:func:`summarize`).

Writes benchmarks/results/touchdown.json.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_touchdown.py [--rows 0.15:0.20,...] [--bounds 0.30,0.20]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from gaitlib import open_default_library, symbolic_model
from gaitlib.dynamics.model import POINT_NAMES
from gaitlib.hzd.surface import pz_functions
from gaitlib.mujoco import ReplayOptions, replay
from gaitlib.planner import Planner
from gaitlib.transitions.optimal import Envelope, OptimalTransitionProblem

OUT = Path(__file__).parent / "results" / "touchdown.json"
ROWS = "0.15:0.20,0.15:0.22,0.15:0.24,0.15:0.26,0.15:0.28"


def landing_speeds(model: Any, plan: Any) -> list[tuple[float, float]]:
    """The model's (toe, heel) downward speed [m/s] at the end of every transition step of ``plan``."""
    fns = pz_functions(model)
    toe, heel = POINT_NAMES.index("swing_toe"), POINT_NAMES.index("swing_heel")
    out = []
    for s in plan.steps:
        if s.role != "transition":
            continue
        S = s.surface
        q, psi, _ = fns.reconstruct(S.z1_minus, S.alpha, S.z1_plus, S.z1_minus)
        V = np.array(model.point_velocities(np.array(q).ravel(), np.array(psi).ravel() * s.z2_minus))
        out.append((float(-V[1, toe]), float(-V[1, heel])))
    return out


def fidelity(plan: Any) -> dict[str, Any]:
    """The largest step effort error of the plan's replay (N + 2 + 4 steps), measured and with the touch-down reset."""
    out = {}
    for name, opts in (("measured", ReplayOptions()), ("touchdown_reset", ReplayOptions(touchdown_reset=True))):
        v = replay(plan, len(plan.steps) + 4, options=opts).verdict
        out[name] = {"passed": v.passed, "fidelity_within": v.fidelity_within, "max_effort_error": v.max_effort_error,
                     "effort_errors": [s.effort_error for s in v.steps]}
    return out


def summarize(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Per row and bound the least J2 found among the walkable solves with that bound or a tighter one (a tighter
    bound's plan satisfies the looser one), with its MuJoCo effort errors; printed and returned."""
    out = []
    print(f"\n{'row':<12} {'stored J2':>9} {'effort':>7} {'reset':>6}  least J2 found per bound: J2 (vs stored) "
          "effort error / with touchdown_reset")
    for key, row in results["rows"].items():
        st = row["stored"]
        line = f"{key:<12} {st['J2']:9.5f} {100 * st['measured']['max_effort_error']:6.2f}% " \
               f"{100 * st['touchdown_reset']['max_effort_error']:5.2f}% "
        for bound in sorted((float(b) for b in row["bounded"]), reverse=True):
            tried = [r for b, rs in row["bounded"].items() if float(b) <= bound for r in rs
                     if r["ok"] and r["status"] == "Solve_Succeeded"]
            if not tried:
                continue
            r = min(tried, key=lambda r: r["J2"])
            out.append({"row": key, "bound": bound, "J2": r["J2"], "J2_vs_stored": r["J2_vs_stored"],
                        "max_effort_error": r["measured"]["max_effort_error"],
                        "max_effort_error_reset": r["touchdown_reset"]["max_effort_error"]})
            line += (f" | {bound:.2f}: {r['J2']:.5f} ({100 * r['J2_vs_stored']:+.2f}%) "
                     f"{100 * r['measured']['max_effort_error']:.2f}% / "
                     f"{100 * r['touchdown_reset']['max_effort_error']:.2f}%")
        print(line)
    return out


def _line(key: str, bound: str, start: str, status: str, it: str, wall: str, J2: float, rel: str, ok: bool,
          sp: list[tuple[float, float]], fid: dict[str, Any]) -> None:
    landing = " ".join(f"{t:.3f}/{h:.3f}" for t, h in sp)
    print(f"{key:<12} {bound:>6} {start:>14} {status:>22} {it:>5} {wall:>6} {J2:8.5f} {rel:>9}"
          f" {'yes' if ok else 'no':>3} {landing:>30} {100 * fid['measured']['max_effort_error']:12.2f}%"
          f" {100 * fid['touchdown_reset']['max_effort_error']:6.2f}%", flush=True)


def solve_row(lib: Any, model: Any, stored: Any, env: Envelope, bounds: list[float]) -> dict[str, Any]:
    """The stored plan and every bound's solves of one row (see the module docstring), printed and returned."""
    a, b = lib.gait(stored.v1), lib.gait(stored.v2)
    key = f"{stored.v1:.2f}:{stored.v2:.2f}"
    fid, sp = fidelity(stored), landing_speeds(model, stored)
    out: dict[str, Any] = {"stored": {"J2": stored.J2, "landing": sp, **fid}, "bounded": {}}
    _line(key, "-", "", "stored", "", "", stored.J2, "", stored.ok, sp, fid)
    probs = {bd: OptimalTransitionProblem(lib.params, lib.settings, steps=lib.spec.steps, touchdown_speed=bd)
             for bd in bounds}
    ends: dict[float, np.ndarray] = {}
    best: dict[float, float] = {}

    def solve(bound: float, x0: np.ndarray, start: str) -> None:
        prob = probs[bound]
        t0 = time.perf_counter()
        x, stats, _ = prob.solve_from(a, b, x0, env)
        wall = time.perf_counter() - t0
        status, it = str(stats.get("return_status")), int(stats.get("iter_count", -1))
        plan = prob.plan(a, b, x, env, status)
        sp, fid = landing_speeds(model, plan), fidelity(plan)
        rel = plan.J2 / stored.J2 - 1.0
        if plan.ok and status == "Solve_Succeeded" and (bound not in ends or plan.J2 < best[bound]):
            ends[bound], best[bound] = x, plan.J2
        out["bounded"].setdefault(f"{bound:g}", []).append({
            "start": start, "status": status, "iterations": it, "wall": wall, "J2": plan.J2, "J2_vs_stored": rel,
            "ok": plan.ok, "violations": {k: float(v) for k, v in dict(plan.violations).items()}, "landing": sp,
            **fid})
        _line(key, f"{bound:.2f}", start, status, f"{it:d}", f"{wall:.1f}", plan.J2, f"{100 * rel:+.2f}%", plan.ok,
              sp, fid)

    for bound in bounds:  # from the stored optimum
        solve(bound, probs[bound].start_from_plan(stored), "stored")
    for bound in bounds:  # and from each tighter bound's solution (feasible here): the optimum is no dearer
        for tighter in sorted((t for t in bounds if t < bound and t in ends), reverse=True):
            solve(bound, ends[tighter], f"bound {tighter:g}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", default=ROWS)
    ap.add_argument("--bounds", default="0.30,0.20,0.15")
    ap.add_argument("--summary", action="store_true", help="only print the summary of the stored results")
    args = ap.parse_args()
    if args.summary:
        summarize(json.loads(OUT.read_text()))
        return
    lib = open_default_library()
    model = symbolic_model(lib.params)
    planner = Planner(lib)
    env = Envelope(*lib.spec.envelope)
    rows = [tuple(float(v) for v in r.split(":")) for r in args.rows.split(",") if r]
    bounds = [float(b) for b in args.bounds.split(",") if b]
    results: dict[str, Any] = {"envelope": list(lib.spec.envelope), "rows": {}}
    print(f"{'row':<12} {'bound':>6} {'start':>14} {'status':>22} {'iter':>5} {'wall':>6} {'J2':>8} {'vs stored':>9} "
          f"{'ok':>3} {'landing toe/heel [m/s]':>30} {'effort error':>13} {'reset':>7}")
    for v1, v2 in rows:
        results["rows"][f"{v1:.2f}:{v2:.2f}"] = solve_row(lib, model, planner.plan(
            v1, v2, steps=lib.spec.steps, method="optimal"), env, bounds)
    results["summary"] = summarize(results)
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
