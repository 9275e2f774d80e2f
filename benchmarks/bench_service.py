"""Benchmark of the planning service end to end on loopback: a real ``python -m service`` (one uvicorn worker),
concurrent HTTP clients, latency percentiles and throughput.

    python benchmarks/bench_service.py [--library PATH] [--clients 8] [--seconds 5] [--on-demand 40]

Scenarios, in one server run:
- health: GET /v1/health;
- library plan, composed: POST /v1/plans once for every grid pair and method, one client (each composed for its
  request: a cache miss);
- library plan: the same plans cycled by concurrent clients (answered from the cache);
- on-demand same-surface: POST /v1/plans with a new off-grid v1 each time (a (29) solve per request), from
  as many clients as the service has solve slots.

Targets: plan p50 <= 5 ms, plan throughput >= 50% of health's, on-demand same-surface p50 <= 150 ms.
Without --library it serves the shipped default library if present, else builds a three-speed one (~20 s).
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

TARGET_PLAN_P50_MS = 5.0
TARGET_PLAN_VS_HEALTH = 0.5
TARGET_ON_DEMAND_P50_MS = 150.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _library(path: str | None) -> Path:
    if path:
        return Path(path)
    from gaitlib.library.format import LibrarySpec
    from gaitlib.library.reader import default_library_path
    from gaitlib.library.writer import publish

    default = default_library_path()
    if (default / "current").exists() or (default / "zarr.json").exists():
        return default
    from gaitlib.library.build import solve_connection_entry, solve_gait_entry, solve_same_surface_entry

    print("no default library: building a three-speed one (0.28, 0.29, 0.30 m/s) ...", flush=True)
    spec = LibrarySpec(speeds=(0.28, 0.29, 0.30), max_jump=0.01)
    gaits = [solve_gait_entry(spec, v) for v in spec.speeds]
    by = {g["speed"]: g for g in gaits}
    conns = [solve_connection_entry(spec, by[a], by[b]) for a, b in spec.connection_pairs()]
    same = [solve_same_surface_entry(spec, by[spec.v_f], a, b) for a, b in spec.same_surface_pairs()]
    root = Path(tempfile.mkdtemp(prefix="bench_service_lib_"))
    publish(root, spec, gaits, conns, same)
    return root


def _start(library: Path, port: int, timeout: float = 600.0) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITLIB_")}
    proc = subprocess.Popen([sys.executable, "-m", "service", "--library", str(library), "--port", str(port),
                             "--log-level", "warning"], env=env)
    deadline = time.monotonic() + timeout
    t0 = time.monotonic()
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"the service exited with {proc.returncode}")
        try:
            r = httpx.get(f"http://127.0.0.1:{port}/v1/ready", timeout=2)
            if r.status_code == 200:
                print(f"service ready in {time.monotonic() - t0:.1f} s", flush=True)
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    proc.terminate()
    raise SystemExit("the service did not become ready")


class _RawConnection:
    """A minimal HTTP/1.1 keep-alive client (asyncio streams): it costs the load generator far less CPU than
    httpx, so that on a small machine the numbers are the server's rather than the client's."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port

    async def __aenter__(self) -> _RawConnection:
        self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.writer.close()

    async def request(self, method: str, path: str, json: Any = None) -> tuple[int, bytes]:
        import json as _json

        body = b"" if json is None else _json.dumps(json).encode()
        head = f"{method} {path} HTTP/1.1\r\nHost: {self.host}:{self.port}\r\n"
        if json is not None:
            head += f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n"
        self.writer.write(head.encode() + b"\r\n" + body)
        await self.writer.drain()
        header = await self.reader.readuntil(b"\r\n\r\n")
        lines = header.decode("latin-1").split("\r\n")
        status = int(lines[0].split(" ", 2)[1])
        length = next(int(h.split(":", 1)[1]) for h in lines[1:] if h.lower().startswith("content-length:"))
        return status, await self.reader.readexactly(length)


async def _load(base: str, clients: int, seconds: float, make: Any, raw: bool) -> tuple[list[float], int, float]:
    """``clients`` concurrent keep-alive connections sending ``make(i)`` requests for ``seconds``."""
    latencies: list[float] = []
    errors = 0
    stop = time.perf_counter() + seconds
    counter = itertools.count()
    host, port = base.rsplit("/", 1)[1].split(":")

    async def worker() -> None:
        nonlocal errors
        if raw:
            async with _RawConnection(host, int(port)) as c:
                while time.perf_counter() < stop:
                    method, path, body = make(next(counter))
                    t0 = time.perf_counter()
                    status, _ = await c.request(method, path, json=body)
                    latencies.append(time.perf_counter() - t0)
                    errors += status != 200
        else:
            async with httpx.AsyncClient(base_url=base, timeout=60) as h:
                while time.perf_counter() < stop:
                    method, path, body = make(next(counter))
                    t0 = time.perf_counter()
                    r = await h.request(method, path, json=body)
                    latencies.append(time.perf_counter() - t0)
                    errors += r.status_code != 200

    t0 = time.perf_counter()
    await asyncio.gather(*(worker() for _ in range(clients)))
    return latencies, errors, time.perf_counter() - t0


async def _on_demand(base: str, clients: int, n: int, speeds: tuple[float, ...], v_f: float) -> tuple[list[float], int]:
    lo, step = speeds[0], speeds[1] - speeds[0]
    vs = iter([round(lo + step * (0.05 + 0.9 * (k + 0.5) / n), 6) for k in range(n)])  # distinct, off the grid
    latencies: list[float] = []
    errors = 0

    async def worker() -> None:
        nonlocal errors
        async with httpx.AsyncClient(base_url=base, timeout=60) as c:
            for v in vs:
                t0 = time.perf_counter()
                r = await c.post("/v1/plans", json={"v1": v, "v2": v_f, "method": "same_surface"})
                latencies.append(time.perf_counter() - t0)
                if r.status_code != 200 or r.json()["source"] != "on_demand":
                    errors += 1

    await asyncio.gather(*(worker() for _ in range(clients)))
    return latencies, errors


def _row(name: str, clients: int, lat: list[float], errors: int, wall: float) -> dict[str, Any]:
    ms = np.asarray(lat) * 1e3
    return {"scenario": name, "clients": clients, "requests": len(lat), "errors": errors, "rps": len(lat) / wall,
            "p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--library", help="orbit library to serve")
    p.add_argument("--clients", default="1,8", help="concurrency levels, comma separated (default 1,8)")
    p.add_argument("--seconds", type=float, default=5.0, help="seconds per throughput scenario (default 5)")
    p.add_argument("--on-demand", type=int, default=30, help="on-demand solves to time per level (default 30)")
    p.add_argument("--client", choices=["raw", "httpx"], default="raw",
                   help="load generator: a minimal asyncio HTTP/1.1 client (default) or httpx")
    args = p.parse_args(argv)
    levels = [int(x) for x in args.clients.split(",")]

    library = _library(args.library)
    from gaitlib.library.reader import OrbitLibrary

    lib = OrbitLibrary.open(library)
    pairs = [(a, b) for a in lib.speeds for b in lib.speeds if a != b]
    plans = [(a, b, m) for a, b in pairs for m in ("same_surface", "ramp", "connecting", "best")]
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    proc = _start(library, port)
    rows: dict[tuple[str, int], dict[str, Any]] = {}
    try:
        def health(i: int) -> tuple[str, str, None]:
            return "GET", "/v1/health", None

        def plan(i: int) -> tuple[str, str, dict[str, Any]]:
            a, b, m = plans[i % len(plans)]
            return "POST", "/v1/plans", {"v1": a, "v2": b, "method": m}

        asyncio.run(_load(base, max(levels), 1.0, health, args.client == "raw"))  # warm the connections
        # every library plan once, one client: each composed for its request (a cache miss); then cached
        lat, err = [], 0
        t0 = time.perf_counter()
        with httpx.Client(base_url=base, timeout=60) as c:
            for i in range(len(plans)):
                _, path, body = plan(i)
                t = time.perf_counter()
                ok = c.post(path, json=body).status_code == 200
                lat.append(time.perf_counter() - t)
                err += not ok
        rows[("library plan, composed", 1)] = _row("library plan, composed", 1, lat, err, time.perf_counter() - t0)
        for n in levels:
            for name, make in (("health", health), ("library plan", plan)):
                lat, err, wall = asyncio.run(_load(base, n, args.seconds, make, args.client == "raw"))
                rows[(name, n)] = _row(name, n, lat, err, wall)
        for n in (1, 2):  # 2 = the service's default number of solve slots
            t0 = time.perf_counter()
            grid = tuple(v + 0.00013 * n for v in lib.speeds)  # other off-grid speeds at each level: no cache hits
            lat, err = asyncio.run(_on_demand(base, n, args.on_demand, grid, lib.spec.v_f))
            rows[("on-demand same-surface", n)] = _row("on-demand same-surface", n, lat, err, time.perf_counter() - t0)
    finally:
        proc.terminate()
        proc.wait(timeout=30)

    print(f"\nlibrary: {len(lib.speeds)} speeds {lib.speed_range[0]:g}..{lib.speed_range[1]:g} m/s; "
          f"{len(plans)} library plans cycled; one uvicorn worker, 2 solve slots; loopback, {args.client} clients; "
          f"{os.cpu_count()} CPUs\n")
    print(f"| {'scenario':<24} | clients | requests | errors | req/s   | p50 [ms] | p99 [ms] |")
    print(f"| {'-' * 24} | ------- | -------- | ------ | ------- | -------- | -------- |")
    for r in rows.values():
        print(f"| {r['scenario']:<24} | {r['clients']:>7} | {r['requests']:>8} | {r['errors']:>6} | {r['rps']:>7.0f} | "
              f"{r['p50']:>8.2f} | {r['p99']:>8.2f} |")
    checks = []
    for n in levels:
        pl, he = rows[("library plan", n)], rows[("health", n)]
        checks.append((f"{n} client(s): library plan p50 {pl['p50']:.2f} ms <= {TARGET_PLAN_P50_MS:g} ms",
                       pl["p50"] <= TARGET_PLAN_P50_MS))
        ratio = pl["rps"] / he["rps"]
        checks.append((f"{n} client(s): plan throughput {100 * ratio:.0f}% of health's >= "
                       f"{100 * TARGET_PLAN_VS_HEALTH:.0f}%", ratio >= TARGET_PLAN_VS_HEALTH))
    od = rows[("on-demand same-surface", 1)]
    checks.append((f"1 client: on-demand same-surface p50 {od['p50']:.1f} ms <= {TARGET_ON_DEMAND_P50_MS:g} ms",
                   od["p50"] <= TARGET_ON_DEMAND_P50_MS))
    checks.append(("no errors", all(r["errors"] == 0 for r in rows.values())))
    print()
    for text, ok in checks:
        print(f"  [{'ok' if ok else 'MISSED'}] {text}")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
