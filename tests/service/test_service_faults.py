"""The service under faults (issue 11): a SIGKILLed service leaves no process behind (one worker or several,
also the children of a restarted worker); a killed solver process costs one request a 503 naming the cause,
and the next request is answered; a half-sent request is dropped after a time limit; a shutdown leaks no
semaphore; uvicorn's factory mode on a missing library stops instead of restarting its workers forever."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from _service_support import (
    HTTP_TIMEOUT,
    NO_LIMIT,
    START_TIMEOUT,
    alive,
    descendants,
    free_port,
    run_server,
    service_env,
    wait_for,
)

KILL_GUARD = 60.0  # [s] hang guard: the children of a killed service are gone long before


def spawned(pid: int) -> dict[int, str]:
    """The multiprocessing children below ``pid``: uvicorn workers and solver processes."""
    return {p: cmd for p, cmd in descendants(pid).items() if "spawn_main" in cmd}


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigkilled_service_leaves_no_process_behind(library_path, tmp_path, workers):
    # the uvicorn workers (several) and the solver process of the one that solves the first on-demand plan (solver
    # processes start with the first on-demand solve)
    expected = 1 if workers == 1 else workers + 1
    with run_server(library_path, tmp_path, workers=workers, max_concurrent_solves=1, solve_timeout=NO_LIMIT) as server:
        master = server.process.pid
        assert _same_surface(server, 0.281).status_code == 200
        wait_for(lambda: len(spawned(master)) >= expected, f"{expected} worker processes")
        if workers > 1:  # a worker killed and restarted by uvicorn: its new children must go with the service too
            worker = min(p for p in spawned(master) if _parent(p) == master)
            before = set(spawned(master))
            os.kill(worker, signal.SIGKILL)
            wait_for(lambda: len(set(spawned(master)) - before) >= 1, "the restarted worker")
            (new,) = set(spawned(master)) - before
            for i in range(40):  # on-demand plans until one reaches the new worker and starts its solver process
                if any(_parent(p) == new for p in spawned(master)):
                    break
                assert _same_surface(server, round(0.2815 + 0.0001 * i, 6)).status_code == 200
            assert any(_parent(p) == new for p in spawned(master)), "no on-demand plan reached the new worker"
        family = descendants(master)
        assert family, "the service has child processes"
        server.process.kill()
        server.process.wait(timeout=KILL_GUARD)
        wait_for(lambda: not any(alive(p) for p in family), "every process of the killed service gone",
                 KILL_GUARD)


def _parent(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[1])


# ----------------------------------------------------------------------------------- solver processes
def _ready(server) -> dict:
    return httpx.get(f"{server.base_url}/v1/ready", timeout=HTTP_TIMEOUT).json()


def _optimal_on_demand(server) -> httpx.Response:
    return httpx.post(f"{server.base_url}/v1/plans", timeout=HTTP_TIMEOUT,
                      json={"v1": 0.28, "v2": 0.30, "steps": 2, "method": "optimal"})


def _same_surface(server, v1: float, steps: int = 3) -> httpx.Response:
    return httpx.post(f"{server.base_url}/v1/plans", timeout=HTTP_TIMEOUT,
                      json={"v1": v1, "v2": 0.30, "steps": steps, "method": "same_surface"})


@pytest.mark.slow
def test_solver_cache_keeps_the_least_recently_used_solvers_up_to_its_size(library_path, tmp_path):
    with run_server(library_path, tmp_path, max_concurrent_solves=1, solver_cache=2,
                    solve_timeout=NO_LIMIT) as server:
        seen = []
        for i, steps in enumerate((1, 2, 3, 1, 3)):  # a new v1 each time: not answered from the plan cache
            assert _same_surface(server, 0.281 + 0.001 * i, steps).status_code == 200
            (solver,) = _ready(server)["solvers"]
            seen.append((solver["built"], solver["builds"], solver["steps"]))
        assert all(s[0] <= 2 for s in seen)
        assert seen == [(1, 1, [1]), (2, 2, [1, 2]), (2, 3, [2, 3]),  # N = 3 evicts N = 1
                        (2, 4, [3, 1]),  # N = 1 built again, evicting N = 2
                        (2, 4, [1, 3])]  # N = 3 still held: no build


def _cpu_seconds(pid: int) -> float:
    """User plus system CPU time of a process so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _submitted_to_stopped_solver(server, v1: float) -> tuple[int, httpx.Response]:
    """Stop the idle solver process, send a plan request, kill the process once the request is in the pool:
    the pool breaks before any process has taken the request (the race of a request sent just after an idle
    process died). Returns the killed pid and the answer."""
    (solver,) = _ready(server)["solvers"]
    misses = _ready(server)["cache"]["misses"]
    os.kill(solver["pid"], signal.SIGSTOP)
    with ThreadPoolExecutor(1) as pool:
        pending = pool.submit(_same_surface, server, v1)
        wait_for(lambda: _ready(server)["cache"]["misses"] > misses, "the request reached the service")
        _ready(server)  # one more turn of the event loop: the plan has been submitted to the stopped process
        os.kill(solver["pid"], signal.SIGKILL)
        return solver["pid"], pending.result(timeout=HTTP_TIMEOUT)


@pytest.mark.slow
def test_killed_solver_process_costs_one_request_and_the_next_is_answered(library_path, tmp_path):
    with run_server(library_path, tmp_path, max_concurrent_solves=1,
                    solve_timeout=NO_LIMIT) as server:
        assert _same_surface(server, 0.281).status_code == 200
        # killed while idle: the next request is answered by a new solver process
        (solver,) = _ready(server)["solvers"]
        os.kill(solver["pid"], signal.SIGKILL)
        r = _same_surface(server, 0.282)
        assert r.status_code == 200, r.text
        # the pool broke before a process took the request (CI saw this race as a 503): it never ran, so it is
        # planned in the new pool and answered
        killed, r = _submitted_to_stopped_solver(server, 0.2825)
        assert r.status_code == 200, r.text
        assert r.json()["source"] == "on_demand"
        (new,) = _ready(server)["solvers"]
        assert new["pid"] != killed
        # killed in the middle of a solve (an optimal transition the library does not store: the process builds its
        # solver and solves, seconds of CPU; a (29) of a new N is no longer slow enough, its step derivatives being
        # shared by every N): that request is a 503 that says so, the next one is answered
        (solver,) = _ready(server)["solvers"]
        cpu = _cpu_seconds(solver["pid"])
        with ThreadPoolExecutor(1) as pool:
            pending = pool.submit(_optimal_on_demand, server)
            wait_for(lambda: _cpu_seconds(solver["pid"]) > cpu + 0.5, "the solver process at work on the plan")
            os.kill(solver["pid"], signal.SIGKILL)
            r = pending.result(timeout=HTTP_TIMEOUT)
        assert r.status_code == 503 and "Retry-After" in r.headers, r.text
        assert "stopped" in r.json()["detail"] and "SIGKILL" in r.json()["detail"], r.text
        r = _same_surface(server, 0.283)
        assert r.status_code == 200, r.text
        assert r.json()["source"] == "on_demand"
        (new,) = _ready(server)["solvers"]
        assert new["pid"] != solver["pid"]
    assert "Traceback" not in server.output().split("replacing the pool")[0]


# ----------------------------------------------------------------------------------- start and stop
def test_port_in_use_is_one_clear_line_and_exit_3_before_the_start_up(library_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "service", "--port", str(port)], env=service_env(library_path),
                           capture_output=True, text=True, timeout=START_TIMEOUT)
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot listen on 127.0.0.1:{port}" in lines[0] and "in use" in lines[0], r.stderr
    assert "Traceback" not in r.stderr and "verifying" not in r.stderr  # refused before opening the library


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_shutdown_leaks_no_semaphore(library_path, tmp_path, workers):
    with run_server(library_path, tmp_path, workers=workers, solve_timeout=NO_LIMIT) as server:
        assert _same_surface(server, 0.285).status_code == 200  # the solver processes have worked
        server.process.send_signal(signal.SIGTERM)
        assert server.process.wait(timeout=START_TIMEOUT) == 0
        time.sleep(1.0)  # the resource tracker reports leaks as it exits, after the service
    assert "leaked semaphore" not in server.output() and "resource_tracker" not in server.output(), server.output()


@pytest.mark.slow
def test_uvicorn_factory_on_a_missing_library_stops_instead_of_restarting_workers(tmp_path):
    r = subprocess.run([sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app", "--workers", "4",
                        "--port", str(free_port())], env=service_env(tmp_path / "nowhere"), capture_output=True,
                       text=True, timeout=START_TIMEOUT)
    assert "cannot start" in r.stderr and "nowhere" in r.stderr and "precompute" in r.stderr, r.stderr[-3000:]
    assert "failed to start, stopping the parent process" in r.stderr, r.stderr[-3000:]
    assert r.stderr.count("cannot start") <= 4, "a worker was restarted"


# ----------------------------------------------------------------------------------- slow clients
def _exchange(base_url: str, data: bytes) -> bytes:
    """Send ``data`` on a new connection and read until the server closes it (hang guard HTTP_TIMEOUT)."""
    host, port = base_url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=HTTP_TIMEOUT) as sock:
        sock.sendall(data)
        got = b""
        while chunk := sock.recv(65536):
            got += chunk
    return got


@pytest.mark.slow
def test_half_sent_request_is_answered_408_and_closed(library_path, tmp_path):
    with run_server(library_path, tmp_path, request_timeout=1) as server:
        head = _exchange(server.base_url, b"POST /v1/plans HTTP/1.1\r\nHost: localhost\r\nContent-Ty")
        assert head.startswith(b"HTTP/1.1 408"), head
        body = _exchange(server.base_url, b"POST /v1/plans HTTP/1.1\r\nHost: localhost\r\nContent-Type: "
                                          b"application/json\r\nContent-Length: 60\r\n\r\n{\"v1\": 0.28")
        assert body.startswith(b"HTTP/1.1 408"), body
        assert b"request body did not arrive within 1 s" in body and b"11 bytes of the 60 announced" in body
        assert _exchange(server.base_url, b"") == b""  # a connection that sends nothing is closed too
        r = httpx.post(f"{server.base_url}/v1/plans", json={"v1": 0.28, "v2": 0.30}, timeout=HTTP_TIMEOUT)
        assert r.status_code == 200  # and the service goes on answering
