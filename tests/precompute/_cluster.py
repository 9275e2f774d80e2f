"""A real Dask cluster on loopback for the tests: ``dask scheduler`` and ``dask worker`` processes of their own,
started with the project's environment (PYTHONPATH: the code tree the workers import) and killed at the end.

Workers run without a nanny (``--no-nanny``): the process is the worker, so a SIGKILL kills the worker itself (no
nanny restarts it) and no child outlives the test."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from precompute._env import SINGLE_THREAD_ENV

DASK = str(Path(sys.executable).with_name("dask"))  # the venv's `dask` command
ROOT = Path(__file__).resolve().parents[2]  # the worktree (tests/precompute/..): the code the job and workers import
START_TIMEOUT = 120.0  # [s] hang guard: a scheduler writing its address file, a worker connecting
STOP_TIMEOUT = 10.0  # [s] after SIGTERM, before SIGKILL
DEATH_TIMEOUT = "60"  # [s] a worker whose scheduler is gone exits by itself (a guard against orphans)
IDLE_TIMEOUT = "900"  # [s] and so does a scheduler without clients or tasks (the test process was killed)
POLL = 0.1  # [s]


def environment(pythonpath: str | Path = ROOT) -> dict[str, str]:
    """The environment of a cluster process: this one's, one BLAS thread, and on PYTHONPATH ``pythonpath`` first
    (where gaitlib is imported from), then the worktree (precompute)."""
    env = {**os.environ, **SINGLE_THREAD_ENV}
    env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), str(ROOT),
                                         *(p for p in [os.environ.get("PYTHONPATH")] if p)])
    env.pop("MALLOC_TRIM_THRESHOLD_", None)  # as the job's LocalCluster workers (precompute.executors)
    return env


class Cluster:
    """One scheduler and its workers, each a process of its own; :meth:`stop` kills every one of them."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        self.dir.mkdir(parents=True, exist_ok=True)
        self.procs: list[subprocess.Popen[bytes]] = []
        self.workers: dict[str, subprocess.Popen[bytes]] = {}  # by name
        self.address = ""

    def _spawn(self, args: list[str], log_name: str, env: dict[str, str]) -> subprocess.Popen[bytes]:
        with (self.dir / log_name).open("wb") as log:
            # its own session: a signal meant for the test's process group does not reach it, and stop() ends it
            proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=self.dir,
                                    start_new_session=True)
        self.procs.append(proc)
        return proc

    def start_scheduler(self) -> str:
        info = self.dir / "scheduler.json"
        proc = self._spawn([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                            "--idle-timeout", IDLE_TIMEOUT, "--scheduler-file", str(info)], "scheduler.log",
                           environment())
        deadline = time.monotonic() + START_TIMEOUT
        while not info.exists():
            assert proc.poll() is None, f"dask scheduler ended: {self.log('scheduler')}"
            assert time.monotonic() < deadline, "dask scheduler: no address file in time"
            time.sleep(POLL)
        time.sleep(POLL)  # written in one go, but give it a moment
        self.address = json.loads(info.read_text())["address"]
        return self.address

    def start_worker(self, name: str, pythonpath: str | Path = ROOT, wait: bool = True) -> None:
        """A ``dask worker`` process (one worker, one thread) importing gaitlib from ``pythonpath``."""
        proc = self._spawn([DASK, "worker", self.address, "--nworkers", "1", "--nthreads", "1", "--no-nanny",
                            "--no-dashboard", "--name", name, "--memory-limit", "0", "--death-timeout", DEATH_TIMEOUT,
                            "--local-directory", str(self.dir / f"{name}-space")], f"{name}.log",
                           environment(pythonpath))
        self.workers[name] = proc
        if wait:
            deadline = time.monotonic() + START_TIMEOUT
            while name not in self.worker_names():
                assert proc.poll() is None, f"dask worker {name} ended: {self.log(name)}"
                assert time.monotonic() < deadline, f"dask worker {name}: not connected in time"
                time.sleep(POLL)

    def client(self) -> Any:
        from distributed import Client

        return Client(self.address, timeout=START_TIMEOUT)

    def worker_names(self) -> set[str]:
        with self.client() as c:
            return {w["name"] for w in c.scheduler_info(n_workers=-1)["workers"].values()}

    def processing(self, name: str) -> int:
        """How many tasks the scheduler has given the worker ``name`` (running or queued on it)."""
        with self.client() as c:
            by_name = {w["name"]: addr for addr, w in c.scheduler_info(n_workers=-1)["workers"].items()}
            if name not in by_name:
                return 0
            return len(c.processing(workers=[by_name[name]]).get(by_name[name], ()))

    def kill_worker(self, name: str) -> None:
        proc = self.workers[name]
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=STOP_TIMEOUT)

    def log(self, name: str) -> str:
        path = self.dir / f"{name}.log"
        return path.read_text(errors="replace")[-4000:] if path.exists() else ""

    def stop(self) -> None:
        """SIGTERM every process (workers first), SIGKILL what is still there, and wait for all."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=STOP_TIMEOUT)


def other_code_tree(directory: Path) -> Path:
    """A copy of the gaitlib package (its Python sources) under ``directory`` with a comment line added at the end of
    one module: another code hash (:func:`gaitlib.library.format.code_hash` hashes every source), the same behaviour.
    Returns the directory to put first on a worker's PYTHONPATH."""
    package = ROOT / "gaitlib"
    target = directory / "gaitlib"
    shutil.copytree(package, target, ignore=shutil.ignore_patterns("__pycache__", "data"))
    module = target / "limits.py"
    module.write_text(module.read_text() + "\n# another code version of the same behaviour (tests/precompute)\n")
    return directory
