"""Start-up of the planning service: time from ``python -m service`` to its answers, on a real process.

    python benchmarks/bench_service_start.py [--library PATH] [--runs 3] [--workers 1]

Per run: the time until /v1/ready answers 200; then, at once, the very first library plan (best 0.30 -> 0.25 at
the library's N, composed for that request: nothing is warmed up) and 15 more distinct library plans, timed as the
client sees them (target: the first < 50 ms, also with ``--workers 4``); the time until a first on-demand
same-surface plan is answered (it starts a solver process, which builds the solver of the library's N); then a
solver process is killed (SIGKILL) and the next on-demand plan is timed (recovery: the pool replaced, its
processes started, the plan solved). Printed: each run and the medians, with the load average at the end.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import time

import httpx

GUARD = 900.0  # [s] hang guard of each stage


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _until(what: str, t0: float, probe: object) -> float:
    while time.monotonic() - t0 < GUARD:
        try:
            if probe():  # type: ignore[operator]
                return time.monotonic() - t0
        except httpx.HTTPError:
            pass
        time.sleep(0.05)
    raise SystemExit(f"{what}: not within {GUARD} s")


FIRST_PLAN_TARGET_MS = 50.0


def _library_plans(base: str) -> tuple[float, float]:
    """The very first library plan's latency and the largest of 15 more (distinct grid pairs) [s]."""
    lib = httpx.get(f"{base}/v1/library", timeout=GUARD).json()
    speeds, n = lib["speeds"], lib["steps"]
    pairs = [(0.30, 0.25)] + [(a, b) for a in speeds[::3] for b in speeds[1::4] if a != b][:15]
    times = []
    with httpx.Client(base_url=base, timeout=GUARD) as c:
        for method, (a, b) in zip(["best"] + ["ramp", "same_surface", "connecting", "best"] * 4, pairs, strict=False):
            t = time.perf_counter()
            r = c.post("/v1/plans", json={"v1": a, "v2": b, "steps": n, "method": method})
            times.append(time.perf_counter() - t)
            if r.status_code != 200 or r.json()["source"] != "library":
                raise SystemExit(f"{method} {a} -> {b}: {r.status_code} {r.text[:200]}")
    return times[0], max(times[1:])


def run(library: str | None, workers: int) -> tuple[float, float, float, float, float]:
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITLIB_")}
    if library:
        env["GAITLIB_LIBRARY_PATH"] = library
    base = f"http://127.0.0.1:{port}"
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "service", "--port", str(port), "--workers", str(workers),
                             "--log-level", "warning", "--solve-timeout", str(GUARD)], env=env)
    try:
        ready = _until("ready", t0, lambda: httpx.get(f"{base}/v1/ready", timeout=GUARD).status_code == 200)
        first_plan, more_plans = _library_plans(base)
        v_f = httpx.get(f"{base}/v1/library", timeout=GUARD).json()["v_f"]
        first = _until("first on-demand plan", t0, lambda: httpx.post(
            f"{base}/v1/plans", json={"v1": 0.2855, "v2": v_f}, timeout=GUARD).status_code == 200)
        # with several uvicorn workers, /v1/ready is answered by any of them: ask until one whose solver processes
        # have answered (the one that solved the plan above) says which they are
        solvers: list[dict[str, int]] = []
        while not solvers:
            solvers = httpx.get(f"{base}/v1/ready", timeout=GUARD).json()["solvers"]
        os.kill(solvers[0]["pid"], signal.SIGKILL)
        t1 = time.monotonic()
        recovery = _until("an on-demand plan after a solver process was killed", t1, lambda: httpx.post(
            f"{base}/v1/plans", json={"v1": 0.2865, "v2": v_f}, timeout=GUARD).status_code == 200)
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    return ready, first_plan, more_plans, first, recovery


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", help="orbit library (default: the shipped one)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()
    rows = [run(args.library, args.workers) for _ in range(args.runs)]
    print(f"\n--workers {args.workers}")
    print(f"{'run':>4}  {'ready [s]':>9}  {'first library plan [ms]':>23}  {'next 15, max [ms]':>17}  "
          f"{'first on-demand plan [s]':>24}  {'recovery after SIGKILL [s]':>26}")
    for i, (r, p, m, f, k) in enumerate(rows, 1):
        print(f"{i:>4}  {r:>9.2f}  {1e3 * p:>23.1f}  {1e3 * m:>17.1f}  {f:>24.2f}  {k:>26.2f}")
    med = [statistics.median(c) for c in zip(*rows, strict=True)]
    verdict = "ok" if 1e3 * max(r[1] for r in rows) < FIRST_PLAN_TARGET_MS else "MISSED"
    print(f"{'med':>4}  {med[0]:>9.2f}  {1e3 * med[1]:>23.1f}  {1e3 * med[2]:>17.1f}  {med[3]:>24.2f}  "
          f"{med[4]:>26.2f}   (load {os.getloadavg()[0]:.2f})")
    print(f"first library plan < {FIRST_PLAN_TARGET_MS:g} ms in every run: {verdict}")


if __name__ == "__main__":
    main()
