"""What the service benchmarks share: a free loopback port, waiting for a started service to be ready, and timing
plan requests as a client sees them."""

from __future__ import annotations

import socket
import subprocess
import time
from collections.abc import Sequence
from typing import Any

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_ready(base: str, proc: subprocess.Popen[bytes], guard: float) -> float:
    """Wait until ``base``/v1/ready answers 200; the seconds it took. Exits if the service ends or ``guard`` passes."""
    t0 = time.monotonic()
    while True:
        try:
            if httpx.get(f"{base}/v1/ready", timeout=5).status_code == 200:
                return time.monotonic() - t0
        except httpx.HTTPError:
            pass
        if proc.poll() is not None or time.monotonic() - t0 > guard:
            raise SystemExit(f"the service did not start (exit status {proc.poll()})")
        time.sleep(0.1)


def time_plans(client: httpx.Client, bodies: Sequence[dict[str, Any]]) -> list[float]:
    """``POST /v1/plans`` of each body in turn; the seconds each took on the client's side. Exits on any answer but
    200, naming the body."""
    ts = []
    for body in bodies:
        t = time.perf_counter()
        r = client.post("/v1/plans", json=body)
        ts.append(time.perf_counter() - t)
        if r.status_code != 200:
            raise SystemExit(f"{body}: {r.status_code} {r.text[:300]}")
    return ts
