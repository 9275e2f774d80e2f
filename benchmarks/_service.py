"""What the service benchmarks share: a free loopback port, and waiting for a started service to be ready."""

from __future__ import annotations

import socket
import subprocess
import time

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
