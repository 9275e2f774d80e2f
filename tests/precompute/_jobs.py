"""Running a precompute job for a test and signalling it at a chosen moment."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

POLL = 0.02  # [s] how often the condition is looked at


def signal_job_when(command: list[str], log_path: Path, sig: signal.Signals, ready: Callable[[], bool], what: str,
                    timeout: float, delay: float = 0.0) -> int:
    """Start ``command`` with its output in ``log_path``, send ``sig`` once ``ready()`` holds (then ``delay`` s
    later) and return its exit status. Fails the test if the job ends first or ``ready`` does not come within
    ``timeout`` seconds (``what`` says what was awaited)."""
    with log_path.open("w") as log:
        proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + timeout
        while not ready():
            assert proc.poll() is None, f"the job ended before the signal:\n{log_path.read_text()}"
            assert time.monotonic() < deadline, f"{what}: not in time"
            time.sleep(POLL)
        time.sleep(delay)
        proc.send_signal(sig)
        return proc.wait(timeout=timeout)
