"""Memory and solve time of one solver process of the service, per method, over N = 1..10.

    python benchmarks/bench_solver_memory.py [--methods same_surface,optimal,ramp] [--max-steps 10]
        [--optimal-max-steps 5] [--baseline REV] [--json [PATH]]

For each method a fresh Python process does what the service's solver process does (``service.engine``): it is
initialised by ``_init_worker`` (the service's default ``solver_cache``, the shipped library opened read-only) and
answers requests through ``_plan_in_worker`` (``Planner.answer``, then ``malloc_trim`` after an eviction), one N
after the other. Every request is routed on demand (nothing is read from the library):

- same_surface: 0.155 -> 0.30 m/s, then 0.285 -> 0.20 m/s (off-grid speeds: (29) is solved for each), at each N;
- optimal: 0.15 -> 0.20 m/s at each N != the library's (3), at N = 3 in another envelope (0.14, 0.30) m/s; one
  request per N (a request solves from up to three starts, minutes at large N), N up to ``--optimal-max-steps``;
- ramp: 0.155 -> 0.30 m/s (run on the library's tables; no solver), for reference.

After each request the process's resident set (VmRSS) and its peak since the previous request (VmHWM, reset
through /proc/self/clear_refs) are read. Printed per method and N: the request's wall time (the first of an N
builds its solver), the median solve time of the requests after the first, RSS after and peak. ``--baseline REV``
runs the same measurement on another revision of this repository (a temporary ``git worktree``) in the same
invocation, method by method alternated with this checkout.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

REQUESTS: dict[str, list[dict[str, Any]]] = {
    "same_surface": [{"v1": 0.155, "v2": 0.30}, {"v1": 0.285, "v2": 0.20}],
    "optimal": [{"v1": 0.15, "v2": 0.20}],
    "ramp": [{"v1": 0.155, "v2": 0.30}],
}
OTHER_ENVELOPE = (0.14, 0.30)  # [m/s] the optimal request at the library's own N: not the stored envelope

# The solver process, run with ``python -c`` in the checkout measured (its gaitlib and service).
_CHILD = r"""
import json, os, statistics, sys, time
from pathlib import Path

def status():
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(("VmRSS:", "VmHWM:")):
            out[line.split(":")[0]] = int(line.split()[1]) / 1024
    return out

def reset_peak():
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False

import gaitlib
from gaitlib.library import open_default_library
from service.config import ServiceSettings
from service import engine

method, max_steps, requests, other_envelope = json.loads(sys.argv[1])
lib = open_default_library()
cache = ServiceSettings().solver_cache
init = engine.WorkerInit(str(lib.path), lib.params.to_dict(), lib.settings.to_dict(), solver_cache=cache,
                         parent_main_thread=True)
del lib
engine._init_worker(init)
planner = engine._planner
rows = []
base = status()
for n in range(1, max_steps + 1):
    times, j2, route = [], [], None
    peak = 0.0
    for k, r in enumerate(requests):
        env = None
        if method == "optimal":
            env = tuple(planner.library.spec.envelope)
            if n == planner.library.spec.steps:
                env = tuple(other_envelope)
        req = planner.request(r["v1"], r["v2"], steps=n, method=method, envelope=env)
        route = planner.route(req).source.value
        reset_peak()
        t0 = time.perf_counter()
        st, payload, solvers = engine._plan_in_worker(k + 1000 * n, req)
        times.append(time.perf_counter() - t0)
        if st != "ok":
            raise SystemExit(f"{method} N = {n} {r}: {st} {str(payload)[:300]}")
        j2.append(payload["J2"])
        s = status()
        peak = max(peak, s.get("VmHWM", float("nan")))
    rows.append({"n": n, "route": route, "first_s": times[0], "solve_s": statistics.median(times[1:]) if len(times) > 1
                 else None, "J2": j2, "rss_mb": s["VmRSS"], "peak_mb": peak, "built": solvers["built"]})
    print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
print(json.dumps({"file": gaitlib.__file__, "solver_cache": cache, "start_rss_mb": base["VmRSS"], "rows": rows}))
"""


def measure(checkout: Path, method: str, max_steps: int) -> dict[str, Any]:
    """One fresh solver process in ``checkout`` answering ``method`` for N = 1..max_steps."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITLIB_") or k == "GAITLIB_CACHE"}
    env["PYTHONPATH"] = str(checkout)
    arg = json.dumps([method, max_steps, REQUESTS[method], OTHER_ENVELOPE])
    out = subprocess.run([sys.executable, "-c", _CHILD, arg], env=env, cwd=checkout, stdout=subprocess.PIPE,
                         text=True, check=True)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(doc["file"]).resolve().is_relative_to(checkout.resolve()):
        raise SystemExit(f"the child imported {doc['file']}, not the checkout {checkout}")
    return doc


def _table(label: str, doc: dict[str, Any]) -> None:
    print(f"\n{label}: solver_cache {doc['solver_cache']}, {doc['start_rss_mb']:.0f} MB after start")
    print(f"{'N':>3} {'route':>10} {'first [s]':>10} {'solve [s]':>10} {'RSS [MB]':>9} {'peak [MB]':>10} "
          f"{'built':>6}  J2")
    for r in doc["rows"]:
        solve = f"{r['solve_s']:.2f}" if r["solve_s"] is not None else "-"
        print(f"{r['n']:>3} {r['route']:>10} {r['first_s']:>10.2f} {solve:>10} {r['rss_mb']:>9.0f} "
              f"{r['peak_mb']:>10.0f} {r['built']:>6}  {', '.join(f'{j:.6f}' for j in r['J2'])}")
    print(f"    largest: RSS {max(r['rss_mb'] for r in doc['rows']):.0f} MB, peak "
          f"{max(r['peak_mb'] for r in doc['rows']):.0f} MB")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", default="same_surface,optimal,ramp")
    ap.add_argument("--max-steps", type=int, default=10, help="N = 1..max_steps (same_surface, ramp)")
    ap.add_argument("--optimal-max-steps", type=int, default=5, help="N = 1..this for optimal (slow at large N)")
    ap.add_argument("--baseline-optimal-max-steps", type=int, default=None, metavar="N",
                    help="optimal N = 1..this in the baseline (default: --optimal-max-steps)")
    ap.add_argument("--baseline", default=None, metavar="REV", help="also measure this git revision (a worktree)")
    ap.add_argument("--baseline-from", default=None, metavar="JSON",
                    help="take the baseline from an earlier --json of this script (its own checkout's runs), labelled "
                         "with --baseline REV, instead of measuring it again")
    ap.add_argument("--json", nargs="?", const="benchmarks/results/solver_memory.json", default=None, metavar="PATH")
    args = ap.parse_args()
    methods = [m for m in args.methods.split(",") if m]
    for m in methods:
        if m not in REQUESTS:
            raise SystemExit(f"--methods: each of {sorted(REQUESTS)}, got {m!r}")

    checkouts = {"this": ROOT}
    tmp = None
    earlier = None
    if args.baseline_from:
        earlier = json.loads(Path(args.baseline_from).read_text())["results"]["runs"]["this"]
    if args.baseline and not earlier:
        tmp = tempfile.mkdtemp(prefix="gaitlib-baseline-")
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", tmp, args.baseline], check=True,
                       capture_output=True)
        checkouts["baseline"] = Path(tmp)
    results: dict[str, dict[str, Any]] = {name: {} for name in checkouts}
    if earlier:
        results["baseline"] = {m: earlier[m] for m in methods if m in earlier}
    try:
        for m in methods:
            for name, checkout in checkouts.items():
                steps = args.optimal_max_steps if m == "optimal" else args.max_steps
                if m == "optimal" and name == "baseline" and args.baseline_optimal_max_steps:
                    steps = args.baseline_optimal_max_steps
                print(f"... {m} in {name} ({checkout}), N = 1..{steps}", file=sys.stderr, flush=True)
                results[name][m] = measure(checkout, m, steps)
    finally:
        if tmp:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", tmp], check=False)
    print(f"\nload {os.getloadavg()[0]:.2f}")
    for m in methods:
        for name in results:
            if m not in results[name]:
                continue
            _table(f"{m} ({name}{' ' + args.baseline if name == 'baseline' else ''})", results[name][m])
    if args.json:
        from gaitlib.report import write_results

        summary = {name: {m: {"largest_rss_mb": max(r["rss_mb"] for r in doc["rows"]),
                              "largest_peak_mb": max(r["peak_mb"] for r in doc["rows"])}
                          for m, doc in res.items()} for name, res in results.items()}
        doc = {"baseline": args.baseline, "summary": summary, "runs": results}
        print(f"wrote {write_results(args.json, 'bench_solver_memory', doc, sys.argv)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
