"""Benchmark of the exchange loop (certified between the nodes, :mod:`gaitlib.optimization.certify`) and of the wide
speed envelope it makes walkable.

For each row v1 -> v2 (default: 0.15 -> 0.30, 0.30 -> 0.15, 0.30 -> 0.21) at N = 3 on the shipped library, in the
envelope [0.12, 0.60] m/s:

1. **node-only**: the planner's path without the loop (the pair's stored optimum continued, the constraints at the
   41 nodes only; :class:`OptimalTransitionProblem` with ``certify=False``): J2, walkable, the judge's violations,
   solve time;
2. **certified**: ``Planner(open_default_library()).plan(v1, v2, steps=3, method="optimal", envelope=(0.12, 0.60))``
   as a user calls it: J2, walkable, refinement rounds and points added, its J2 against node-only (target: within
   1%), solve time (the first row includes building both solvers and the refined one);
3. **what the envelope gains**: the middle steps' mean speeds, J2 against u2 (same_surface, the library's) and
   against the optimal plan in the library's own envelope (stored).

Prints a table and writes benchmarks/results/certify.json.

Run: ``.venv/bin/python benchmarks/bench_certify.py [--rows 0.15:0.30,0.30:0.15] [--envelope 0.12,0.60]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from gaitlib import open_default_library
from gaitlib.planner import Planner
from gaitlib.transitions.optimal import Envelope, OptimalTransitionProblem

ROWS = ((0.15, 0.30), (0.30, 0.15), (0.30, 0.21))
ENVELOPE = (0.12, 0.60)
STEPS = 3
OUT = Path(__file__).parent / "results" / "certify.json"


def _plain(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(x) for x in col) for col in zip(head, *rows, strict=True)]

    def fmt(r: list[str]) -> str:
        return "  ".join(x.rjust(w) if i else x.ljust(w) for i, (x, w) in enumerate(zip(r, widths, strict=True)))

    return "\n".join([fmt(head), "  ".join("-" * w for w in widths), *map(fmt, rows)])


def node_only(planner: Planner, v1: float, v2: float, envelope: tuple[float, float]) -> dict[str, object]:
    """The planner's first stage without the loop: the stored optimum continued in the envelope."""
    lib = planner.library
    problem = OptimalTransitionProblem(planner.params, planner.settings, steps=STEPS, certify=False)
    stored, _ = lib.optimal_steps(v1, v2)
    t0 = time.perf_counter()
    plan = problem.solve_near(planner.gait(v1), planner.gait(v2), [(S, p, p.duration) for S, p in stored],
                              label="stored optimum", envelope=Envelope(*envelope), orbits=False)
    return {"J2": plan.J2, "ok": plan.ok, "violations": plan.violations, "time_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", default=",".join(f"{a:.2f}:{b:.2f}" for a, b in ROWS))
    ap.add_argument("--envelope", default=",".join(map(str, ENVELOPE)))
    args = ap.parse_args()
    rows = [tuple(float(v) for v in r.split(":")) for r in args.rows.split(",")]
    envelope = tuple(float(v) for v in args.envelope.split(","))
    assert len(envelope) == 2
    planner = Planner(open_default_library())
    results = []
    for v1, v2 in rows:
        t0 = time.perf_counter()
        plan = planner.plan(v1, v2, steps=STEPS, method="optimal", envelope=envelope)  # type: ignore[arg-type]
        wall = time.perf_counter() - t0
        base = node_only(planner, v1, v2, envelope)  # type: ignore[arg-type]
        u2 = planner.plan(v1, v2, steps=STEPS, method="same_surface")
        stored = planner.plan(v1, v2, steps=STEPS, method="optimal")
        info = plan.refinement
        results.append({
            "v1": v1, "v2": v2, "envelope": list(envelope), "steps": STEPS,
            "node_only": base,
            "certified": {"J2": plan.J2, "ok": plan.ok, "violations": plan.violations, "time_s": wall,
                          "rounds": info.rounds if info else 0, "points_added": info.n_points if info else 0,
                          "points": {k: list(v) for k, v in info.points.items()} if info else {},
                          "warnings": list(plan.warnings)},
            "J2_change_vs_node_only_pct": 100.0 * (plan.J2 - float(base["J2"])) / float(base["J2"]),  # type: ignore
            "middle_step_speeds": list(plan.intermediate_speeds),
            "u2_J2": u2.J2, "below_u2_pct": 100.0 * (u2.J2 - plan.J2) / u2.J2,
            "default_envelope_J2": stored.J2, "default_envelope": list(planner.speed_range),
            "below_default_envelope_pct": 100.0 * (stored.J2 - plan.J2) / stored.J2,
        })
    head = ["row", "node-only J2", "ok", "certified J2", "ok", "rounds", "points", "dJ2 %", "time s",
            "middle speeds", "u2 J2", "below u2 %", "default env J2"]
    table = [[f"{r['v1']:.2f} -> {r['v2']:.2f}", f"{r['node_only']['J2']:.5f}", str(r["node_only"]["ok"]),
              f"{r['certified']['J2']:.5f}", str(r["certified"]["ok"]), str(r["certified"]["rounds"]),
              str(r["certified"]["points_added"]), f"{r['J2_change_vs_node_only_pct']:+.3f}",
              f"{r['certified']['time_s']:.1f}", "/".join(f"{v:.3f}" for v in r["middle_step_speeds"]),
              f"{r['u2_J2']:.5f}", f"{r['below_u2_pct']:.1f}", f"{r['default_envelope_J2']:.5f}"]
             for r in results]
    print(f"optimal transitions, N = {STEPS}, envelope {list(envelope)} m/s, certified between the nodes")
    print(_plain(head, table))
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"rows": results}, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
