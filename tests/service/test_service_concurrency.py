"""On-demand solves are bounded: with one slot, 20 simultaneous off-grid requests get a plan or a 503 with
Retry-After, never a hang or a 500; a plan slower than the time limit is a 504 and comes on the retry.

Nothing here depends on the machine's speed: the solver process is stopped (SIGSTOP) while the requests that
must find the slot taken, or the limit passed, are made, and the time limits are far above any solve.
"""

from __future__ import annotations

import asyncio
import time

import httpx
import pytest
from _service_support import HTTP_TIMEOUT, NO_LIMIT, paused, run_server

N_REQUESTS = 20
TIME_LIMIT = 1.0  # [s] solve_timeout of the 504 test (the solve cannot finish while its process is stopped)
RETRY_PERIOD = 0.5  # [s]


@pytest.mark.slow
def test_simultaneous_on_demand_requests_get_answers_or_503(library_path, tmp_path):
    with run_server(library_path, tmp_path, max_concurrent_solves=1, solve_timeout=NO_LIMIT) as server:
        speeds = [round(0.2805 + 0.0009 * k, 6) for k in range(N_REQUESTS)]  # all off the grid, all distinct
        assert all(round(v, 2) != v for v in speeds)
        # the solver process starts with the first on-demand solve
        assert httpx.post(f"{server.base_url}/v1/plans", json={"v1": 0.2804, "v2": 0.30},
                          timeout=HTTP_TIMEOUT).status_code == 200

        async def fire() -> tuple[list[httpx.Response], list[httpx.Response]]:
            async with httpx.AsyncClient(base_url=server.base_url, timeout=HTTP_TIMEOUT) as c:
                with paused(server, expected=1):  # the solver (one slot)
                    tasks = [asyncio.create_task(c.post("/v1/plans", json={"v1": v, "v2": 0.30})) for v in speeds]
                    early = []  # the slot is taken by one request, which cannot finish: the others are 503 now
                    for next_done in asyncio.as_completed(tasks):
                        early.append(await next_done)
                        if len(early) == N_REQUESTS - 1:
                            break
                return early, list(await asyncio.gather(*tasks))  # resumed: the one holding the slot is answered

        early, responses = asyncio.run(fire())
        assert [r.status_code for r in early] == [503] * (N_REQUESTS - 1), [r.text for r in early]
        for r in early:
            assert int(r.headers["Retry-After"]) >= 1
            assert "busy" in r.json()["detail"]
        codes = [r.status_code for r in responses]
        assert sorted(codes) == [200] + [503] * (N_REQUESTS - 1), codes
        solved = next(r for r in responses if r.status_code == 200)
        assert solved.json()["source"] == "on_demand"

        # the client retries 503s after Retry-After, so a later call gets its plan
        from gaitlib.client import GaitClient

        with GaitClient(server.base_url, timeout=HTTP_TIMEOUT, retries=10) as client:
            assert client.plan(speeds[-1], 0.30).n_transition_steps == 3


@pytest.mark.slow
def test_solve_slower_than_the_time_limit_is_504_then_cached(library_path, tmp_path):
    # build_timeout 0: the limit is TIME_LIMIT itself, although no solver process has built the N = 2 solver yet
    with run_server(library_path, tmp_path, solve_timeout=TIME_LIMIT, build_timeout=0) as server:
        body = {"v1": 0.2833, "v2": 0.2999, "steps": 2}
        url = f"{server.base_url}/v1/plans"
        _start_both_solver_processes(server.base_url)
        entries = httpx.get(f"{server.base_url}/v1/ready", timeout=HTTP_TIMEOUT).json()["cache"]["entries"]
        with paused(server, expected=2):  # both solvers: the solve cannot finish in time
            r = httpx.post(url, json=body, timeout=HTTP_TIMEOUT)
        assert r.status_code == 504, r.text
        assert f"{TIME_LIMIT:g} s" in r.json()["detail"] and int(r.headers["Retry-After"]) >= 1
        # resumed, the solve goes on; a repeat joins it (504 again while it runs) and then gets it from the cache
        deadline = time.monotonic() + HTTP_TIMEOUT
        while (r := httpx.post(url, json=body, timeout=HTTP_TIMEOUT)).status_code == 504:
            assert time.monotonic() < deadline, "the solve never finished"
            time.sleep(RETRY_PERIOD)
        assert r.status_code == 200, r.text
        assert r.json()["n_transition_steps"] == 2 and r.json()["source"] == "on_demand"
        ready = httpx.get(f"{server.base_url}/v1/ready", timeout=HTTP_TIMEOUT).json()
        assert ready["cache"]["entries"] == entries + 1  # the one plan, solved once


def _start_both_solver_processes(base_url: str) -> None:
    """Two on-demand solves at once, retried until both are answered: the two solver processes have started (they
    start with the on-demand solves that need them)."""
    async def both() -> None:
        async with httpx.AsyncClient(base_url=base_url, timeout=HTTP_TIMEOUT) as c:
            async def solved(v1: float) -> None:
                deadline = time.monotonic() + HTTP_TIMEOUT
                while (await c.post("/v1/plans", json={"v1": v1, "v2": 0.30})).status_code != 200:
                    assert time.monotonic() < deadline, "an on-demand solve never finished"
                    await asyncio.sleep(RETRY_PERIOD)
            await asyncio.gather(solved(0.2811), solved(0.2822))
    asyncio.run(both())


def test_library_plans_are_answered_while_every_solver_process_is_stopped(library_path, tmp_path, planner):
    """Library plans are composed in the service process, with no time limit and no slot: with the shortest time
    limit and the solver process stopped, every grid pair and method the library answers is a 200 from the
    library, while an on-demand plan is a 504."""
    with run_server(library_path, tmp_path, max_concurrent_solves=1, solve_timeout=0.001, build_timeout=0) as server:
        lib = planner.library
        url = f"{server.base_url}/v1/plans"
        deadline = time.monotonic() + HTTP_TIMEOUT  # an on-demand solve (its 504 at once, then the cached plan)
        while httpx.post(url, json={"v1": 0.2806, "v2": 0.30}, timeout=HTTP_TIMEOUT).status_code != 200:
            assert time.monotonic() < deadline, "the on-demand solve never finished"
            time.sleep(RETRY_PERIOD)
        with paused(server, expected=1), httpx.Client(base_url=server.base_url, timeout=HTTP_TIMEOUT) as c:
            for method in ("ramp", "same_surface", "connecting", "best"):
                for v1 in lib.speeds:
                    for v2 in lib.speeds:
                        if v1 == v2 and method in ("same_surface", "best"):
                            continue  # solved on demand
                        r = c.post("/v1/plans", json={"v1": v1, "v2": v2, "steps": 3, "method": method})
                        assert r.status_code == 200 and r.json()["source"] == "library", (method, v1, v2, r.text)
            r = c.post("/v1/plans", json={"v1": 0.2833, "v2": 0.30, "steps": 3, "method": "same_surface"})
            assert r.status_code == 504, r.text
