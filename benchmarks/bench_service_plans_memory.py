"""Memory of the planning service at start and after 1,000 distinct plans, on a real process (issue 28, item 4).

    python benchmarks/bench_service_plans_memory.py [--library PATH] [--plans 1000] [--json [PATH]]

One ``python -m service`` (one uvicorn worker) on the library (default: the shipped one). Measured: the time until
``/v1/ready`` answers 200 and the resident set size (VmRSS, from /proc) of every process of the service then; then
``--plans`` distinct plans the library answers without solving (ramp over every ordered pair of grid speeds and
connecting over those N stored connections join, for N = 1..10, in that order: each composed on the surface tables
for its request and put into the plan cache), each timed as the client sees it on loopback, and the RSS again; then
the same plans once more (cache hits). Printed: RSS per process and in all at each point, and the latency p50 and
p95 of each pass. Also the time and the RSS growth of opening the library in a fresh process, eagerly and lazily
(``OrbitLibrary.open`` reads and verifies every file either way; lazily it decodes an array when first used).
One run; the load average is printed with it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
from _service import free_port, time_plans, wait_ready

from gaitlib.library.reader import OrbitLibrary, default_library_path
from gaitlib.report import RESULTS_DIR, write_results

GUARD = 600.0  # [s] hang guard of the start and of each request
METHODS = ("ramp", "connecting")  # answered at any N from the tables, without a solver
STEPS = range(1, 11)


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def _tree(pid: int) -> list[int]:
    """``pid`` and all its descendants."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(stat.parent.name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def _memory(pid: int) -> dict[str, Any]:
    per = {p: _rss_mb(p) for p in _tree(pid)}
    return {"total_mb": sum(v for v in per.values() if v == v), "per_process_mb": sorted(per.values(), reverse=True)}


def _open_cost(path: Path, lazy: bool) -> dict[str, float]:
    """Opening the library in a fresh process, its modules (zarr's too) already imported: the time, and the RSS
    growth right after the open and after one optimal plan (whose arrays a lazy open decodes then)."""
    code = ("import time, zarr, gaitlib.library.reader as r, gaitlib.planner as p\n"
            "def rss():\n"
            "    return [int(l.split()[1]) / 1024 for l in open('/proc/self/status') if l.startswith('VmRSS:')][0]\n"
            f"before = rss(); t = time.perf_counter(); lib = r.OrbitLibrary.open({str(path)!r}, lazy={lazy})\n"
            "dt = time.perf_counter() - t; opened = rss() - before\n"
            "v = lib.speeds; p.Planner(lib).plan(v[0], v[-1], steps=lib.spec.steps, method='ramp')\n"
            "print(dt, opened, rss() - before)")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    return {"open_s": float(out[0]), "rss_growth_mb": float(out[1]), "rss_growth_after_plan_mb": float(out[2])}


def _bodies(lib: OrbitLibrary, n: int) -> list[dict[str, Any]]:
    jump = lib.spec.max_jump + 1e-9  # connecting: only the pairs N stored connections can join
    bodies = [{"v1": a, "v2": b, "steps": k, "method": m} for k in STEPS for m in METHODS for a in lib.speeds
              for b in lib.speeds if a != b and (m != "connecting" or abs(a - b) <= k * jump)]
    if len(bodies) < n:
        raise SystemExit(f"the library answers {len(bodies)} distinct ramp and connecting plans, fewer than {n}")
    return bodies[:n]


def _pct(ts: list[float], q: float) -> float:
    return statistics.quantiles(ts, n=100)[int(q) - 1] if len(ts) > 1 else ts[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", type=Path, default=default_library_path())
    ap.add_argument("--plans", type=int, default=1000)
    ap.add_argument("--json", nargs="?", const=str(RESULTS_DIR / "service_plans_memory.json"), default=None)
    args = ap.parse_args(argv)
    lib = OrbitLibrary.open(args.library)
    bodies = _bodies(lib, args.plans)
    opened = {mode: _open_cost(args.library, lazy=mode == "lazy") for mode in ("eager", "lazy")}
    print(f"library {lib.path} ({len(lib.speeds)} speeds, {sum(lib.attrs['counts'].values())} entries), opened and "
          "verified in a fresh process (the service opens it lazily):")
    for mode, o in opened.items():
        print(f"  {mode:<6} {o['open_s'] * 1e3:6.0f} ms, +{o['rss_growth_mb']:.1f} MB; "
              f"+{o['rss_growth_after_plan_mb']:.1f} MB after one plan")
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITLIB_")} | {
        "GAITLIB_LIBRARY_PATH": str(args.library)}
    proc = subprocess.Popen([sys.executable, "-m", "service", "--port", str(port), "--log-level", "warning"], env=env)
    base = f"http://127.0.0.1:{port}"
    results: dict[str, Any] = {"library": str(lib.path), "plans": len(bodies), "open": opened}
    try:
        results["ready_s"] = wait_ready(base, proc, GUARD)
        time.sleep(1.0)  # the solver pool's processes have started too
        results["at_ready"] = _memory(proc.pid)
        passes = []
        with httpx.Client(base_url=base, timeout=GUARD) as client:
            client.get("/v1/health")
            for _ in range(2):  # distinct plans (composed, cached), then the same again (cache hits)
                passes.append(time_plans(client, bodies))
                results["after_composed" if len(passes) == 1 else "after_hits"] = _memory(proc.pid)
        results["composed_ms"] = {"p50": 1e3 * statistics.median(passes[0]), "p95": 1e3 * _pct(passes[0], 95)}
        results["hit_ms"] = {"p50": 1e3 * statistics.median(passes[1]), "p95": 1e3 * _pct(passes[1], 95)}
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    print(f"ready after {results['ready_s']:.1f} s; load {os.getloadavg()[0]:.2f}")
    for label in ("at_ready", "after_composed", "after_hits"):
        m = results[label]
        print(f"{label:<16} {m['total_mb']:8.1f} MB in all; per process {[round(x, 1) for x in m['per_process_mb']]}")
    for label in ("composed_ms", "hit_ms"):
        print(f"{label:<16} p50 {results[label]['p50']:.2f} ms, p95 {results[label]['p95']:.2f} ms "
              f"({len(bodies)} plans)")
    if args.json:
        print(f"wrote {write_results(args.json, 'service_plans_memory', results, sys.argv)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
