"""Memory of a solver process and the cost of a first request per number of steps N, on a real service.

    python benchmarks/bench_service_memory.py [--library PATH] [--solver-cache K ...] [--max-steps 10]

For each solver-cache size K (``GAITLIB_SOLVER_CACHE``; default: 2 and 10, i.e. the service's default and a
cache that keeps every N), one ``python -m service`` with one solver process is started, and
one off-grid same-surface plan is asked for each N = 1..max_steps in turn (each builds the (29) solver of its
N unless it is cached). After each answer the resident set size (VmRSS) of every worker process of the service
is read from /proc; the solver process is the largest. Then N = 1 is asked
again (rebuilt if it was evicted). Printed: per N the first request's latency (build + solve) and the solver
process's RSS after it, per K. One run; medians need repeated runs of this script.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
from _service import free_port, wait_ready

START_GUARD = 600.0  # [s] hang guard of the start-up
REQUEST_GUARD = 600.0  # [s] hang guard of one request (a build of N = 10 takes about 10 s)
V1_OFF_GRID = 0.285  # [m/s] off the grid of every library here: a (29) solve on demand


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _workers(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid and b"spawn_main" in (stat.parent / "cmdline").read_bytes():
                out.append(int(stat.parent.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def run(library: str | None, cache: int, max_steps: int) -> list[tuple[int, float, float]]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITLIB_")}
    env.update(GAITLIB_SOLVER_CACHE=str(cache), GAITLIB_MAX_CONCURRENT_SOLVES="1",
               GAITLIB_SOLVE_TIMEOUT=str(REQUEST_GUARD), GAITLIB_MAX_STEPS=str(max_steps))
    if library:
        env["GAITLIB_LIBRARY_PATH"] = library
    proc = subprocess.Popen([sys.executable, "-m", "service", "--port", str(port), "--log-level", "warning"],
                            env=env)
    base = f"http://127.0.0.1:{port}"
    rows = []
    try:
        wait_ready(base, proc, START_GUARD)
        v2 = httpx.get(f"{base}/v1/library", timeout=5).json()["v_f"]
        for n in [*range(1, max_steps + 1), 1]:
            t0 = time.perf_counter()
            r = httpx.post(f"{base}/v1/plans", json={"v1": V1_OFF_GRID, "v2": v2, "steps": n,
                                                     "method": "same_surface"}, timeout=REQUEST_GUARD)
            dt = time.perf_counter() - t0
            if r.status_code != 200:
                raise SystemExit(f"N = {n}: {r.status_code} {r.text[:300]}")
            rows.append((n, dt, max(_rss_mb(p) for p in _workers(proc.pid))))
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", help="orbit library (default: the shipped one)")
    ap.add_argument("--solver-cache", type=int, nargs="+", default=[2, 10], metavar="K")
    ap.add_argument("--max-steps", type=int, default=10)
    args = ap.parse_args()
    results = {k: run(args.library, k, args.max_steps) for k in args.solver_cache}
    head = "  ".join(f"K={k}: first [s]  RSS [MB]" for k in args.solver_cache)
    print(f"\nsolver process after one off-grid same-surface request per N (load {os.getloadavg()[0]:.2f})")
    print(f"{'N':>3}  {head}")
    for i in range(len(next(iter(results.values())))):
        n = next(iter(results.values()))[i][0]
        label = f"{n}" if i < args.max_steps else f"{n}*"
        cells = "  ".join(f"{results[k][i][1]:>16.2f}  {results[k][i][2]:>8.0f}" for k in args.solver_cache)
        print(f"{label:>3}  {cells}")
    print("* N = 1 asked again at the end (rebuilt if the cache evicted it)")


if __name__ == "__main__":
    main()
