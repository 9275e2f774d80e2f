"""The precompute job on a real multi-process Dask cluster (``--scheduler``): a ``dask scheduler`` and ``dask worker``
processes of their own on loopback (tests/precompute/_cluster.py), one job per case, on the small grid of _jobs.py.

- two workers, one SIGKILLed while it runs a task: the job completes, and its library is the serial run's (the
  package's reference run, conftest.py), timing arrays aside;
- no worker (none at first, then the only one killed): a warning repeated on stderr, and ``--worker-timeout``
  ends the job with exit status 1, nothing published and the staged entries kept (a serial run then resumes
  from them);
- a scheduler address that does not answer: a clear error, exit status 1;
- a worker whose gaitlib has another code hash (a copy of the package with one byte of a comment changed): the
  job is refused, naming both codes.
"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from _cluster import ROOT, Cluster, environment, other_code_tree
from _jobs import (
    JOB_TIMEOUT,
    N_ENTRIES,
    SPEEDS,
    ReferenceRun,
    assert_same_library,
    job_command,
    library_arrays,
    staged_entries,
)

from gaitlib.library.format import LibrarySpec, code_hash
from precompute.executors import CONNECT_TIMEOUT, NO_WORKER_WARN_EVERY
from precompute.tasks import CodeMismatch, code_identity, solve_checked

pytestmark = pytest.mark.slow

CLUSTER_REL_TOL = 1e-8  # Dask workers vs the serial run (as test_validate.py: both single-threaded BLAS)
WORKER_TIMEOUT = 3 * NO_WORKER_WARN_EVERY  # [s] --worker-timeout of the no-worker job: warned twice before it ends
POLL = 0.1  # [s]
WAIT = 600.0  # [s] hang guard of a wait inside a job (the job's own time limit is JOB_TIMEOUT)


@pytest.fixture()
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    """A scheduler of its own (no workers yet); every process of it is killed after the test."""
    c = Cluster(tmp_path / "cluster")
    try:
        c.start_scheduler()
        yield c
    finally:
        c.stop()
    assert all(p.poll() is not None for p in c.procs), "a cluster process outlived the test"


def _start_job(out: Path, log_path: Path, *extra: str) -> subprocess.Popen[str]:
    with log_path.open("w") as log:
        return subprocess.Popen(job_command(out, "--no-progress", *extra), stdout=log, stderr=subprocess.STDOUT,
                                text=True, cwd=ROOT, env=environment())


def _until(what: str, ready: object, proc: subprocess.Popen[str], log_path: Path) -> None:
    deadline = time.monotonic() + WAIT
    while not ready():  # type: ignore[operator]
        assert proc.poll() is None, f"the job ended before {what}:\n{log_path.read_text()[-4000:]}"
        assert time.monotonic() < deadline, f"{what}: not in time"
        time.sleep(POLL)


def _finish(proc: subprocess.Popen[str]) -> int:
    try:
        return proc.wait(timeout=JOB_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_two_workers_one_killed_mid_task_give_the_serial_library(cluster: Cluster, reference: ReferenceRun,
                                                                  tmp_path: Path) -> None:
    cluster.start_worker("w0")
    cluster.start_worker("w1")
    out, log_path = tmp_path / "lib", tmp_path / "job.log"
    proc = _start_job(out, log_path, "--scheduler", cluster.address)
    try:
        # the gaits are in (one sweep per worker) and w1 holds a task of the rest: kill it while it runs
        _until("the gaits are staged and w1 runs a task",
               lambda: len(staged_entries(out)) >= 3 and cluster.processing("w1") > 0, proc, log_path)
        staged_before = len(staged_entries(out))
        cluster.kill_worker("w1")
        rc = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = log_path.read_text()
    assert rc == 0, log[-4000:]
    assert staged_before < N_ENTRIES, "the worker was killed before the last entry"
    assert f"Dask cluster at {cluster.address} (2 workers)" in log, log[-4000:]
    assert_same_library(library_arrays(out), reference.arrays, CLUSTER_REL_TOL)


def test_no_worker_is_warned_again_and_again_and_worker_timeout_ends_the_job_keeping_the_staged_entries(
        cluster: Cluster, reference: ReferenceRun, tmp_path: Path) -> None:
    out, log_path = tmp_path / "lib", tmp_path / "job.log"
    proc = _start_job(out, log_path, "--scheduler", cluster.address, "--worker-timeout", f"{WORKER_TIMEOUT:g}")
    warning = f"no Dask worker connected to {cluster.address} for "
    try:
        _until("the first warning", lambda: warning in log_path.read_text(), proc, log_path)
        cluster.start_worker("w0")  # the job goes on with it ...
        _until("4 entries staged", lambda: len(staged_entries(out)) >= 4, proc, log_path)
        cluster.kill_worker("w0")  # ... until it is gone too
        staged = sorted(staged_entries(out))
        rc = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = log_path.read_text()
    assert rc == 1, log[-4000:]
    assert len(staged) < N_ENTRIES
    # warned at start, then again and again once the worker was gone, each time with how long it has waited
    waits = [int(s) for s in re.findall(re.escape(warning) + r"(\d+) s; waiting", log)]
    assert len(waits) >= 3, log[-4000:]
    assert waits[-1] > waits[-2] >= NO_WORKER_WARN_EVERY - 1, waits
    assert f"--worker-timeout {WORKER_TIMEOUT:g}): giving up; nothing is published" in log, log[-4000:]
    assert not (out / "current").exists() and not list(out.glob("versions/*")), "nothing is published"
    kept = sorted(staged_entries(out))
    assert set(staged) <= set(kept)
    spec_dir = kept[0].parents[1]
    assert (spec_dir / "spec.json").exists()
    # the kept entries verify, and a serial run resumes from them and builds the reference library
    resumed = subprocess.run(job_command(out, "--workers", "1", "--no-progress"), capture_output=True, text=True,
                             timeout=JOB_TIMEOUT, cwd=ROOT)
    assert resumed.returncode == 0, resumed.stderr[-4000:]
    assert f"reusing {len(kept)} staged entries" in resumed.stderr, resumed.stderr[-4000:]
    assert_same_library(library_arrays(out), reference.arrays, CLUSTER_REL_TOL)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_scheduler_that_does_not_answer_is_a_clear_error(tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    out = tmp_path / "lib"
    t0 = time.monotonic()
    proc = subprocess.run(job_command(out, "--no-progress", "--scheduler", address), capture_output=True, text=True,
                          timeout=JOB_TIMEOUT, cwd=ROOT)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 1, proc.stderr[-4000:]
    assert f"cannot reach the Dask scheduler at {address} (no answer within {CONNECT_TIMEOUT:g} s)" in proc.stderr, \
        proc.stderr[-4000:]
    assert not staged_entries(out) and not (out / "current").exists()
    print(f"scheduler at {address}: refused after {elapsed:.1f} s")


def test_workers_of_another_code_version_are_refused_naming_both(cluster: Cluster, tmp_path: Path) -> None:
    other = other_code_tree(tmp_path / "other")
    theirs = subprocess.run([sys.executable, "-c", "from gaitlib.library.format import code_hash; print(code_hash())"],
                            capture_output=True, text=True, env=environment(other), cwd=tmp_path, check=True)
    their_hash, our_hash = theirs.stdout.strip(), code_hash()
    assert their_hash != our_hash
    cluster.start_worker("stale", other)
    out, log_path = tmp_path / "lib", tmp_path / "job.log"
    proc = _start_job(out, log_path, "--scheduler", cluster.address)
    rc = _finish(proc)
    log = log_path.read_text()
    assert rc == 1, log[-4000:]
    assert "refusing the Dask workers that run other code" in log, log[-4000:]
    assert f"code hash {their_hash}" in log and "this job runs gaitlib" in log and f"code hash {our_hash}" in log, \
        log[-4000:]
    assert not staged_entries(out) and not (out / "current").exists()


def test_a_task_on_a_worker_of_other_code_is_refused_naming_both() -> None:
    """A worker that joins after the job's check runs no task: its first one raises, naming both codes."""
    spec = LibrarySpec(speeds=SPEEDS, max_jump=0.01, v_f=0.27, steps=2).to_dict()
    job = {**code_identity(spec), "code_hash": "0123456789abcdef"}
    with pytest.raises(CodeMismatch, match=f"code hash {code_hash()}.*the job gaitlib .*code hash 0123456789abcdef"):
        solve_checked("gaits", spec, (0.25,), job)
