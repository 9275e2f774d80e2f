"""Benchmark of re-planning from the measured state (:meth:`gaitlib.Planner.replan`) and of what it does after a
push in MuJoCo.

- Latency (in process, the shipped library): the median wall time of a re-plan of a plan 0.15 -> 0.30 m/s in 3
  steps from a measured z2+ (0.9 and 1.1 times the planned one, at every transition step, and from a full
  post-impact (q, dq)): ramp, recomposed on the library's tables ("from the library", target <= 20 ms), and
  same_surface, (29) solved again ("on demand", target <= 3 s) once its solver of that many steps is built; the
  first solve of each step count (the solver's build) is reported beside it.
- The push table: the same_surface plan walked in MuJoCo, pushed at the impact that begins a transition step (every
  velocity x 1.1 or x 0.9), without re-planning, re-planned at the next impact from the post-impact (q, dq) measured
  there, and re-planned at the pushed impact itself (also with (29) optimising v_d entering, ``free_start``, not
  the default): the final hip-speed error against O(v2), the J2 (31) measured
  over the plan's steps, the physical verdict and the full verdict's failures.

Run: ``.venv/bin/python benchmarks/bench_replan.py [--json [PATH]]`` (writes benchmarks/results/replan.json).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from typing import Any

TARGETS = {"library_ms": 20.0, "on_demand_s": 3.0}
V1, V2, N = 0.15, 0.30, 3


def _timed(fn: Any) -> tuple[Any, float]:
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def latency(planner: Any, rounds: int) -> dict[str, Any]:
    """Re-plan wall times per method: the median over the states and rounds, and each step count's first solve."""
    from gaitlib.dynamics.model import symbolic_model
    from gaitlib.hzd.surface import reset_map

    out: dict[str, Any] = {}
    for method in ("ramp", "same_surface"):
        plan = planner.plan(V1, V2, steps=N, method=method)
        states = [(k, {"z2_plus": f * plan.steps[k].z2_plus}) for k in range(1, N + 1) for f in (0.9, 1.1)]
        r = reset_map(symbolic_model(plan.params), plan.steps[1].surface)
        states.append((2, {"q": r.q_plus.tolist(), "dq": (r.dq_plus_per_z2 * plan.steps[2].z2_plus * 1.05
                                                             / r.delta).tolist()}))
        first: dict[int, float] = {}
        times, ok = [], 0
        for k, state in states:
            if k not in first:
                first[k] = _timed(lambda k=k, state=state, plan=plan: planner.replan(plan, k, state))[1]
            for _ in range(rounds):
                new, dt = _timed(lambda k=k, state=state, plan=plan: planner.replan(plan, k, state))
                times.append(dt)
            ok += int(new.ok)
        out[method] = {"median_s": statistics.median(times), "max_s": max(times), "first_by_step_s": first,
                       "replans": len(times), "states": len(states), "ok_states": ok}
    return out


def push_table(planner: Any) -> list[dict[str, Any]]:
    """The same_surface plan pushed at steps 1 and 2 by +-10%: without, with (next impact) and at the push."""
    from gaitlib.mujoco.push import push_replay
    from gaitlib.transitions.replan import replan

    plan = planner.plan(V1, V2, steps=N, method="same_surface")
    surface = planner.gait(plan.v_f)

    def replanner(p: Any, k: int, q: Any, dq: Any) -> Any:
        return planner.replan(p, k, {"q": q.tolist(), "dq": dq.tolist()})

    def free(p: Any, k: int, q: Any, dq: Any) -> Any:  # (29) optimising v_d entering too (not the default)
        return replan(p, {"step": k, "q": q.tolist(), "dq": dq.tolist()}, surface, free_start=True)

    o = push_replay(plan, push_step=2, scale=1.0)  # unpushed: the replay's own errors
    rows = [{"mode": "none (unpushed)", **o.to_dict(), "replanned_ok": None, "replanned_z2_plus": None}]
    for push_step in (1, 2):
        for scale in (1.1, 0.9):
            for mode, kw in (("none", {}), ("next impact", {"replan": replanner}),
                             ("at the push", {"replan": replanner, "replan_step": push_step}),
                             ("at push, free", {"replan": free, "replan_step": push_step})):
                o = push_replay(plan, push_step=push_step, scale=scale, **kw)
                rows.append({"mode": mode, **o.to_dict(),
                             "replanned_ok": o.replanned.ok if o.replanned is not None else None,
                             "replanned_z2_plus": o.replanned.steps[0].z2_plus if o.replanned is not None else None})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5, help="re-plans timed per state")
    ap.add_argument("--json", nargs="?", const="benchmarks/results/replan.json", default=None, metavar="PATH")
    args = ap.parse_args()

    from gaitlib import Planner, open_default_library

    planner = Planner(open_default_library())
    lat = latency(planner, args.rounds)
    print(f"{'method':<13} {'median [ms]':>11} {'max [ms]':>9} {'first solve per step k [s]':>30} {'ok':>6}")
    for m, r in lat.items():
        first = ", ".join(f"{k}: {v:.2f}" for k, v in r["first_by_step_s"].items())
        print(f"{m:<13} {r['median_s'] * 1e3:11.1f} {r['max_s'] * 1e3:9.1f} {first:>30} "
              f"{r['ok_states']:>3}/{r['states']}")
    rows = push_table(planner)
    print(f"\n{'push':>10} {'re-plan':<16} {'z2+ pushed/planned':>18} {'final speed err':>15} {'J2':>7} "
          f"{'physical':>8} verdict failures")
    for r in rows:
        z2 = r["z2_plus_pushed"]
        print(f"step {r['push_step']} x{r['scale']:<4} {r['mode']:<16} {z2[0] / z2[1]:18.4f} "
              f"{r['final_speed_error']:15.2e} {r['J2']:7.4f} {'pass' if r['physical_passed'] else 'FAIL':>8} "
              f"{'; '.join(r['verdict_failures']) or '-'}")
    lib_ms, od_s = lat["ramp"]["median_s"] * 1e3, lat["same_surface"]["median_s"]
    print(f"\ntargets: from the library (ramp on the tables) {lib_ms:.1f} ms <= {TARGETS['library_ms']:g} ms; "
          f"on demand ((29) again, built) {od_s:.3f} s <= {TARGETS['on_demand_s']:g} s; load {os.getloadavg()}")
    summary = {"machine": {"cpus": os.cpu_count(), "load": os.getloadavg()}, "targets": TARGETS,
               "plan": {"v1": V1, "v2": V2, "steps": N}, "latency": lat, "push": rows,
               "passed": lib_ms <= TARGETS["library_ms"] and od_s <= TARGETS["on_demand_s"] and all(
                   r["physical_passed"] and r["final_speed_error"] < 0.01
                   for r in rows if r["mode"] == "next impact" and r["push_step"] == 2)}
    if args.json:
        from gaitlib.report import write_results

        write_results(args.json, "replan", {k: _finite(v) for k, v in summary.items()})
    return 0


def _finite(x: Any) -> Any:
    """NaN as None, for JSON."""
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


if __name__ == "__main__":
    raise SystemExit(main())
