"""The service under faults (issue 11): a SIGKILLed service leaves no process behind (one worker or several,
also the children of a restarted worker); a killed solver process costs one request a 503 naming the cause,
and the next request is answered; a half-sent request is dropped after a time limit; a shutdown leaks no
semaphore; uvicorn's factory mode on a missing library stops instead of restarting its workers forever."""

from __future__ import annotations

import os
import signal
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from _service_support import HTTP_TIMEOUT, NO_LIMIT, alive, descendants, run_server, wait_for

KILL_GUARD = 60.0  # [s] hang guard: the children of a killed service are gone long before


def spawned(pid: int) -> dict[int, str]:
    """The multiprocessing children below ``pid``: uvicorn workers, solver and composer processes."""
    return {p: cmd for p, cmd in descendants(pid).items() if "spawn_main" in cmd}


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigkilled_service_leaves_no_process_behind(library_path, tmp_path, workers):
    expected = 2 if workers == 1 else workers * 3  # per uvicorn worker: a composer and one solver process
    with run_server(library_path, tmp_path, workers=workers, max_concurrent_solves=1, warm_cache="false") as server:
        master = server.process.pid
        wait_for(lambda: len(spawned(master)) >= expected, f"{expected} worker processes")
        if workers > 1:  # a worker killed and restarted by uvicorn: its new children must go with the service too
            worker = min(p for p in spawned(master) if _parent(p) == master)
            before = set(spawned(master))
            os.kill(worker, signal.SIGKILL)
            wait_for(lambda: len(set(spawned(master)) - before) >= 3, "the restarted worker and its children")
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


def _same_surface(server, v1: float, steps: int = 3) -> httpx.Response:
    return httpx.post(f"{server.base_url}/v1/plans", timeout=HTTP_TIMEOUT,
                      json={"v1": v1, "v2": 0.30, "steps": steps, "method": "same_surface"})


@pytest.mark.slow
def test_solver_cache_keeps_the_least_recently_used_solvers_up_to_its_size(library_path, tmp_path):
    with run_server(library_path, tmp_path, max_concurrent_solves=1, solver_cache=2, warm_cache="false",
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


@pytest.mark.slow
def test_killed_solver_process_costs_one_request_and_the_next_is_answered(library_path, tmp_path):
    with run_server(library_path, tmp_path, max_concurrent_solves=1, warm_cache="false",
                    solve_timeout=NO_LIMIT) as server:
        assert _same_surface(server, 0.281).status_code == 200
        # killed while idle: the next request is answered by a new solver process
        (solver,) = _ready(server)["solvers"]
        os.kill(solver["pid"], signal.SIGKILL)
        r = _same_surface(server, 0.282)
        assert r.status_code == 200, r.text
        # killed in the middle of a solve: that request is a 503 that says so, the next one is answered
        (solver,) = _ready(server)["solvers"]
        misses = _ready(server)["cache"]["misses"]
        os.kill(solver["pid"], signal.SIGSTOP)
        with ThreadPoolExecutor(1) as pool:
            pending = pool.submit(_same_surface, server, 0.283)
            wait_for(lambda: _ready(server)["cache"]["misses"] > misses, "the request reached the service")
            _ready(server)  # one more turn of the event loop: the plan has been submitted to the stopped process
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
