"""Running a precompute job for a test on the small grid, watching it, and signalling it at a chosen moment."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from gaitlib.errors import LibraryError
from gaitlib.library.reader import OrbitLibrary

# --- the small grid: 3 gaits, 4 connections (max jump 0.01 m/s), 6 same-surface pairs on v_f = 0.27; N = 2, so
# that the equally spaced chain 0.25 -> 0.26 -> 0.27 exists (test_validate.py replays it) ---
SPEEDS = (0.25, 0.26, 0.27)  # [m/s]
GRID_ARGS = ["--speeds", "0.25,0.26,0.27", "--max-jump", "0.01", "--v-f", "0.27", "--steps", "2"]
COUNTS = {"gaits": 3, "connections": 4, "same_surface": 6, "optimal": 0}  # built without --optimal
N_ENTRIES = sum(COUNTS.values())

# --- tolerances and timing (the time limits guard against hangs; nothing asserts how fast a job is) ---
ROUNDOFF_ATOL = 1e-12  # for entries that are zero up to round-off (e.g. alpha_0 of a relabelled output)
JOB_TIMEOUT = 1800.0  # [s] hang guard of one job on the small grid (about 45 s on an idle 2-core machine)
POLL = 0.02  # [s] staging / reader polling period
NOT_COMPARED = {"solve_time"}  # wall-clock, not a result


def job_command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "precompute", *GRID_ARGS, "--out", str(out), "--log-level", "INFO", *extra]


def run_job(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(job_command(out, *extra), capture_output=True, text=True, timeout=JOB_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def staged_entries(out: Path) -> list[Path]:
    """Staged entry files (a file being written is a hidden temporary, not counted)."""
    return [p for p in out.glob("staging/*/*/*.json") if not p.name.startswith(".")]


def library_arrays(out: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every stored array of the published version (after the reader has verified it), read with zarr."""
    version = OrbitLibrary.open(out).path
    root = zarr.open_group(str(version), mode="r")
    return {group: {name: np.asarray(arr[...]) for name, arr in root[group].arrays() if name not in NOT_COMPARED}
            for group in COUNTS}


def assert_same_library(got: dict[str, Any], want: dict[str, Any], rel: float, atol: float = ROUNDOFF_ATOL) -> None:
    assert got.keys() == want.keys()
    for group in want:
        assert got[group].keys() == want[group].keys(), group
        for name, w in want[group].items():
            g = got[group][name]
            if w.dtype.kind == "f":
                np.testing.assert_allclose(g, w, rtol=rel, atol=atol, equal_nan=True, err_msg=f"{group}/{name}")
            else:
                np.testing.assert_array_equal(g, w, err_msg=f"{group}/{name}")


def open_outcome(out: Path) -> tuple[str, Any]:
    """("missing", None) before the first publish, ("ok", (version, counts)) for a complete library."""
    try:
        lib = OrbitLibrary.open(out)
    except LibraryError as exc:
        assert type(exc) is LibraryError, f"a reader saw a damaged library: {exc!r}"
        return "missing", None
    for v in SPEEDS:
        lib.gait(v)  # every entry readable, not just counted
    for v, v_next in zip(SPEEDS, SPEEDS[1:], strict=False):
        lib.connection(v, v_next)
        lib.connection(v_next, v)
    return "ok", (lib.path, lib.attrs["counts"])


def poll_reader_during_job(out: Path, log_path: Path, *extra: str) -> list[tuple[str, Any]]:
    """Run a serial job on ``out`` and open the library at ``out`` again and again while it runs."""
    outcomes = []
    with log_path.open("w") as log:
        proc = subprocess.Popen(job_command(out, "--workers", "1", *extra), stdout=log, stderr=subprocess.STDOUT,
                                text=True)
        deadline = time.monotonic() + JOB_TIMEOUT
        while proc.poll() is None and time.monotonic() < deadline:
            outcomes.append(open_outcome(out))
            time.sleep(POLL)
        assert proc.wait(timeout=JOB_TIMEOUT) == 0, log_path.read_text()
    outcomes.append(open_outcome(out))
    return outcomes


@dataclass
class ReferenceRun:
    """The uninterrupted serial run of the small grid (one job, shared by the tests of this package)."""

    out: Path
    arrays: dict[str, dict[str, np.ndarray]]  # what it published
    outcomes: list[tuple[str, Any]]  # what a reader opening the library again and again saw while it ran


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
