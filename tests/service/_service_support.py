"""Helpers of the service tests (imported by conftest.py and the tests): building a small library's records,
running ``python -m service`` on a free loopback port, and pausing its worker processes.

No test may depend on the machine's speed: every time limit below is a guard against a hang, far above what
any machine needs, never an assertion about performance. Where a test needs a solve that is slower than a limit
(504) or a slot that stays taken (503), it stops the worker process with SIGSTOP (:func:`paused`) instead of
racing a real solve against the clock.
"""

from __future__ import annotations

import functools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import jsonschema

from gaitlib.library.format import LibrarySpec

GRID = (0.28, 0.29, 0.30)  # [m/s]
MAX_JUMP = 0.01  # [m/s]
START_TIMEOUT = 600.0  # [s] hang guard: import, library load and worker spawn (about 2 s on an idle machine)
HTTP_TIMEOUT = 600.0  # [s] hang guard of every HTTP call of the tests
NO_LIMIT = 3600.0  # [s] a solve_timeout no solve reaches: tests about answers, not about 504s
PLAN_SCHEMA = Path(__file__).resolve().parents[2] / "docs" / "plan.schema.json"  # the published schema of a plan
PORT_ATTEMPTS = 5  # starts of a service whose free port another process took before it listened


def build_records(spec: LibrarySpec) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]]]:
    """(26) at every grid speed, (30) for every pair within the max jump, (29) for every pair on alpha(v_f).

    The gaits are solved one after the other outward from v_f, each warm-started from its neighbour: on this
    small grid that finds the optima the precompute job's multi-start sweep finds (same J1 to 1e-6), in about a
    sixth of the time, which keeps the service tests' fast path fast. The rest is what the job does."""
    from gaitlib.library.build import gait_entry, solve_connection_entry, solve_same_surface_entry
    from gaitlib.optimization.gait import GaitProblem

    problem, previous, by_speed = GaitProblem(spec.params, spec.settings, spec.options), None, {}
    for v in sorted(spec.speeds, key=lambda v: abs(v - spec.v_f)):
        previous = problem.solve(v, warm_start=previous)
        assert previous.found, f"the test library's gait at {v} m/s was not found: {previous.reason}"
        by_speed[v] = gait_entry(spec, previous)
    gaits = [by_speed[v] for v in spec.speeds]
    conns = [solve_connection_entry(spec, by_speed[a], by_speed[b]) for a, b in spec.connection_pairs()]
    same = [solve_same_surface_entry(spec, by_speed[spec.v_f], a, b) for a, b in spec.same_surface_pairs()]
    return gaits, conns, same


@functools.cache
def plan_validator() -> jsonschema.Draft202012Validator:
    """A validator of the published plan schema (docs/plan.schema.json), itself checked as JSON Schema 2020-12."""
    schema = json.loads(PLAN_SCHEMA.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema, format_checker=jsonschema.FormatChecker())


def assert_valid_plan(body: dict[str, Any]) -> None:
    """A served plan validates against the published schema (raises jsonschema.ValidationError if not)."""
    plan_validator().validate(body)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def service_env(library: Path | str, **settings: Any) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITLIB_")}
    env["GAITLIB_LIBRARY_PATH"] = str(library)
    env.update({f"GAITLIB_{k.upper()}": str(v) for k, v in settings.items()})
    return env


@dataclass
class Server:
    base_url: str
    process: subprocess.Popen[bytes]
    log: Path

    def output(self) -> str:
        return self.log.read_text(errors="replace")


@contextmanager
def run_server(library: Path, log_dir: Path, **settings: Any) -> Iterator[Server]:
    """``python -m service`` on a free port; yields once /v1/ready answers; stops it afterwards.

    The port is free when chosen, but another process (e.g. a service another xdist worker starts, or a client's
    connection) may take it before the service listens: the service then exits saying the address is in use,
    and is started again on another port."""
    for _ in range(PORT_ATTEMPTS):
        server = _start(library, log_dir, settings)
        try:
            listening = _wait_ready(server)
        except BaseException:
            _stop(server.process)
            raise
        if listening:
            break
    else:
        raise RuntimeError(f"the service found its port taken {PORT_ATTEMPTS} times:\n{server.output()}")
    try:
        yield server
    finally:
        _stop(server.process)


def _start(library: Path, log_dir: Path, settings: dict[str, Any]) -> Server:
    port = free_port()
    log = log_dir / f"service-{port}.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "service", "--port", str(port), "--log-level", "warning"],
                                env=service_env(library, **settings), stdout=out, stderr=subprocess.STDOUT)
    return Server(f"http://127.0.0.1:{port}", proc, log)


def _wait_ready(server: Server) -> bool:
    """Poll /v1/ready until it answers: True; False if the service
    exited because its port was taken meanwhile; any other exit, or no answer within START_TIMEOUT, raises."""
    proc = server.process
    deadline = time.monotonic() + START_TIMEOUT
    while True:
        if proc.poll() is not None:
            output = server.output()
            if proc.returncode != 0 and "in use" in output.lower():  # 3: its check, or uvicorn failing to bind
                return False
            raise RuntimeError(f"the service exited with {proc.returncode}:\n{output}")
        try:
            r = httpx.get(f"{server.base_url}/v1/ready", timeout=HTTP_TIMEOUT)
            if r.status_code == 200:
                return True
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError(f"the service did not become ready in {START_TIMEOUT} s:\n{server.output()}")
        time.sleep(0.2)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)


def worker_processes(server: Server) -> list[int]:
    """The pids of the service's worker processes (multiprocessing children: solvers and replays; not the
    resource tracker), read from /proc."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (stat.parent / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):  # the process ended meanwhile
            continue
        if ppid == server.process.pid and b"spawn_main" in cmdline:
            pids.append(int(stat.parent.name))
    return sorted(pids)


@contextmanager
def paused(server: Server, expected: int) -> Iterator[list[int]]:
    """Stop the service's ``expected`` worker processes (SIGSTOP) for the block, then let them go on
    (SIGCONT): a solve submitted meanwhile cannot finish, whatever the machine's speed."""
    deadline = time.monotonic() + START_TIMEOUT
    while len(pids := worker_processes(server)) < expected:  # spawned at start-up; wait if they are not yet
        if time.monotonic() > deadline:
            raise RuntimeError(f"the service has {len(pids)} worker processes, expected {expected}")
        time.sleep(0.1)
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    try:
        yield pids
    finally:
        for pid in pids:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass


def _stat(pid: int) -> tuple[int, str] | None:
    """(parent pid, state) of a process, None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[1]), fields[0]


def descendants(pid: int) -> dict[int, str]:
    """Every live process below ``pid`` (children, their children, ...): pid -> command line."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").glob("[0-9]*"):
        stat = _stat(int(entry.name))
        if stat is not None and stat[1] != "Z":
            children.setdefault(stat[0], []).append(int(entry.name))
    found, todo = {}, [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            try:
                found[child] = (Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").decode())
            except OSError:
                continue
            todo.append(child)
    return found


def alive(pid: int) -> bool:
    """The process runs (a zombie waiting to be reaped does not)."""
    stat = _stat(pid)
    return stat is not None and stat[1] != "Z"


def wait_for(condition: Any, what: str, timeout: float = START_TIMEOUT) -> None:
    """Poll ``condition()`` until it is true; fail naming ``what`` after the hang guard ``timeout``."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s")
        time.sleep(0.1)
