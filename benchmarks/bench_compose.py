"""Composition of library plans: in process, cold, and through the service end to end.

    python benchmarks/bench_compose.py [--library PATH] [--steps 3,1,5,10] [--repeat R] [--reference] [--no-service]
                                       [--json [PATH]]

In process: for every method the library answers (ramp, same_surface, connecting, best, and optimal in a library
built with optimal transitions) and every ordered pair of grid speeds, one plan composed by a fresh ``Planner`` on
the opened library (no plan cache: nothing composed before is reused), timed by itself, ``--repeat`` times (default
once; more for a small library); printed per method and N: p50, p95 and max. ramp and connecting are timed for
every N of ``--steps``, same_surface, best and optimal for the library's N (other N are solved on demand).
``--reference`` also times the reference path (``Planner(recompute=True)``: the exact CasADi model, as before the
tables; for optimal, the stored steps re-run, as before its plans were stored) on the library's N, and prints the
ratio. The first plan of a fresh process (one-off costs included) is timed in a subprocess.

Service: a real ``python -m service`` (one uvicorn worker); every grid pair and method of the library's N is asked
once (each a cache miss: composed for that request) and then once more (a cache hit); p50 and p95 of each, as the
client sees them on loopback.

Targets: in-process p50 <= 5 ms per method, service p50 <= 5 ms.

``--json`` also writes the timings as JSON (default ``benchmarks/results/compose.json``) for ``python -m gaitlib
report``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import httpx
from _service import free_port, time_plans, wait_ready

from gaitlib.library.reader import OrbitLibrary, default_library_path
from gaitlib.planner import Planner
from gaitlib.report import RESULTS_DIR, write_results

TARGET_MS = 5.0
METHODS = ("ramp", "same_surface", "connecting", "best")
GUARD = 300.0  # [s] hang guard of the service's start


def _methods(lib: OrbitLibrary) -> tuple[str, ...]:
    """The methods the library answers at its N: the four, and optimal if it stores optimal transitions."""
    return METHODS + (("optimal",) if lib.spec.optimal else ())


def _pairs(lib: OrbitLibrary, method: str) -> list[tuple[float, float]]:
    distinct = method in ("same_surface", "best", "optimal")  # v1 == v2 is solved on demand for these
    return [(a, b) for a in lib.speeds for b in lib.speeds if not (distinct and a == b)]


def _time_plans(lib: OrbitLibrary, method: str, steps: int, *, recompute: bool = False,
                repeat: int = 1) -> list[float]:
    out = []
    for a, b in _pairs(lib, method) * repeat:
        planner = Planner(lib, recompute=recompute)
        t0 = time.perf_counter()
        try:
            planner.plan(a, b, steps=steps, method=method)
        except ValueError:  # refused (e.g. no chain of stored connections in so few steps): not a composition
            continue
        out.append(time.perf_counter() - t0)
    return out


def _stats(ts: list[float]) -> tuple[float, float, float]:
    ts = sorted(ts)
    return statistics.median(ts), ts[min(len(ts) - 1, int(0.95 * len(ts)))], ts[-1]


def _first_pair(lib: OrbitLibrary) -> tuple[float, float]:
    """The pair of the fresh process's first plan: the fastest speed to the one five grid steps below (0.30 -> 0.25
    m/s on the shipped grid), or to the slowest of a smaller grid."""
    return lib.speeds[-1], lib.speeds[max(0, len(lib.speeds) - 6)]


def _first_plan_in_a_fresh_process(path: Path, pair: tuple[float, float]) -> float:
    code = ("import time; from gaitlib.library.reader import OrbitLibrary; from gaitlib.planner import Planner; "
            f"lib = OrbitLibrary.open({str(path)!r}); p = Planner(lib); t = time.perf_counter(); "
            f"p.plan({pair[0]!r}, {pair[1]!r}, method='best'); print(time.perf_counter() - t)")
    return float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)


def _service(path: Path, lib: OrbitLibrary) -> tuple[list[float], list[float]]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITLIB_")} | {"GAITLIB_LIBRARY_PATH": str(path)}
    proc = subprocess.Popen([sys.executable, "-m", "service", "--port", str(port), "--log-level", "warning"], env=env)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_ready(base, proc, GUARD)
        bodies = [{"v1": a, "v2": b, "steps": lib.spec.steps, "method": m} for m in _methods(lib)
                  for a, b in _pairs(lib, m)]
        with httpx.Client(base_url=base, timeout=GUARD) as client:
            client.get("/v1/health")  # open the connection
            timings = []
            for _ in range(2):  # first: composed for the request (cache miss); second: a cache hit
                timings.append(time_plans(client, bodies))
        return timings[0], timings[1]
    finally:
        proc.terminate()
        proc.wait(timeout=60)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", type=Path, default=default_library_path())
    ap.add_argument("--steps", default=None, help="N to time ramp and connecting at (default: the library's, 1, 5, 10)")
    ap.add_argument("--repeat", type=int, default=1, help="time every pair this many times (default 1)")
    ap.add_argument("--reference", action="store_true", help="also time the reference path (recompute=True)")
    ap.add_argument("--no-service", action="store_true")
    ap.add_argument("--json", nargs="?", const=RESULTS_DIR / "compose.json", default=None, metavar="PATH",
                    help="also write the timings as JSON (default PATH: benchmarks/results/compose.json)")
    args = ap.parse_args()
    results: dict = {"in_process": [], "service": {}}
    lib = OrbitLibrary.open(args.library)
    n_lib = lib.spec.steps
    steps = [int(s) for s in args.steps.split(",")] if args.steps else sorted({n_lib, 1, 5, 10})
    print(f"library {lib.path} ({len(lib.speeds)} speeds, N = {n_lib}); load {os.getloadavg()[0]:.2f} at the start")
    pair = _first_pair(lib)
    first = _first_plan_in_a_fresh_process(lib.path, pair)
    results["first_plan_ms"] = 1e3 * first
    print(f"first plan (best {pair[0]} -> {pair[1]}) of a fresh process: {1e3 * first:.2f} ms")
    print(f"\n{'method':>13} {'N':>3} {'plans':>6} {'p50 [ms]':>9} {'p95 [ms]':>9} {'max [ms]':>9}  target p50 <= 5 ms")
    rows = []
    for method in _methods(lib):
        for n in (steps if method in ("ramp", "connecting") else [n_lib]):
            ts = _time_plans(lib, method, n, repeat=args.repeat)
            p50, p95, worst = _stats(ts)
            rows.append((method, n, p50))
            results["in_process"].append({"method": method, "N": n, "plans": len(ts), "p50_ms": 1e3 * p50,
                                          "p95_ms": 1e3 * p95, "max_ms": 1e3 * worst})
            print(f"{method:>13} {n:>3} {len(ts):>6} {1e3 * p50:>9.2f} {1e3 * p95:>9.2f} {1e3 * worst:>9.2f}  "
                  f"{'ok' if 1e3 * p50 <= TARGET_MS else 'MISSED'}")
    if args.reference:
        print(f"\nreference path (recompute=True: the exact model), N = {n_lib}")
        for method, n, fast in rows:
            if n != n_lib:
                continue
            p50, p95, _ = _stats(_time_plans(lib, method, n, recompute=True, repeat=args.repeat))
            print(f"{method:>13} {n:>3} p50 {1e3 * p50:9.2f} ms  p95 {1e3 * p95:9.2f} ms  "
                  f"({p50 / fast:.0f}x the fast path)")
    if not args.no_service:
        miss, hit = _service(lib.path, lib)
        for what, ts in (("composed (cache miss)", miss), ("cached (hit)", hit)):
            p50, p95, worst = _stats(ts)
            results["service"][what] = {"plans": len(ts), "p50_ms": 1e3 * p50, "p95_ms": 1e3 * p95,
                                        "max_ms": 1e3 * worst}
            print(f"\nservice, {what}: {len(ts)} plans, p50 {1e3 * p50:.2f} ms, p95 {1e3 * p95:.2f} ms, max "
                  f"{1e3 * worst:.2f} ms  {'ok' if 1e3 * p50 <= TARGET_MS else 'MISSED'}")
    print(f"\nload {os.getloadavg()[0]:.2f} at the end")
    if args.json is not None:
        print(f"wrote {write_results(args.json, 'compose', results)}")


if __name__ == "__main__":
    main()
