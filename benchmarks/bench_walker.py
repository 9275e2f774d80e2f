"""Benchmark of the dm_control walker's transitions: Table I (u1, u2, u3, optimal) from its orbit library.

For each row v1 -> v2 (N steps) the four methods are planned with :class:`gaitlib.Planner` on the library: u1
and u2 on PZ_alpha(v_f), u3 from the stored connections, optimal solved on demand in the library's range (a
cold solve, the first including the build). Prints the table (J2, and x where a plan is not walkable, with the
constraints it violates) and writes it as JSON for ``python -m gaitlib report``.

Run: ``.venv/bin/python benchmarks/bench_walker.py --library walker-lib [--steps 3] [--json [PATH]]`` after
``python -m precompute --robot walker.xml --speeds 0.20:0.50:0.02 --v-f 0.40 --out walker-lib``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

ROWS = ((0.20, 0.30), (0.30, 0.20), (0.30, 0.40), (0.40, 0.30), (0.40, 0.50), (0.50, 0.40), (0.20, 0.50),
        (0.50, 0.20))
METHODS = ("ramp", "same_surface", "connecting", "optimal")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", type=Path, required=True, help="the walker's orbit library")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--json", nargs="?", const="benchmarks/results/walker_table1.json", default=None, metavar="PATH")
    args = ap.parse_args()

    import gaitlib
    from gaitlib.errors import GaitlibError
    from gaitlib.library import OrbitLibrary
    from gaitlib.report import write_results
    from gaitlib.robots import from_mjcf, walker_xml

    lib = OrbitLibrary.open(args.library, params=from_mjcf(walker_xml()))
    planner = gaitlib.Planner(lib)
    rows = []
    print(f"{'v1 -> v2':<12}" + "".join(f"{m:>16}" for m in METHODS) + "   optimal solve [s]")
    for v1, v2 in ROWS:
        row: dict = {"v1": v1, "v2": v2}
        for m in METHODS:
            t = time.perf_counter()
            try:
                p = planner.plan(v1, v2, steps=args.steps, method=m)
                row[m] = {"J2": p.J2, "ok": p.ok, "time": time.perf_counter() - t,
                          "violated": sorted({k.split(".")[-1] for k in p.violations})}
            except GaitlibError as exc:
                row[m] = {"J2": None, "ok": False, "time": time.perf_counter() - t, "refused": str(exc)[:200]}
        rows.append(row)
        cells = [("-" if row[m]["J2"] is None else f"{row[m]['J2']:.3f}{'' if row[m]['ok'] else ' x'}")
                 for m in METHODS]
        print(f"{v1:.2f} -> {v2:.2f}" + "".join(f"{c:>16}" for c in cells) + f"   {row['optimal']['time']:.1f}")
    if args.json:
        write_results(args.json, "walker_table1", {"library": str(args.library), "steps": args.steps,
                                                   "speed_range": list(lib.speed_range), "v_f": lib.spec.v_f,
                                                   "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
