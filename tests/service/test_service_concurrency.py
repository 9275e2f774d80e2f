"""On-demand solves are bounded: with one slot, 20 simultaneous off-grid requests get plans or 503s with
Retry-After, quickly, never a hang or a 500; a time-out is a 504 and the plan comes on the retry."""

from __future__ import annotations

import asyncio
import time

import httpx
import pytest
from _service_support import run_server

N_REQUESTS = 20
BOUND = 60.0  # [s] total, on a loaded machine; typically ~2 s


@pytest.mark.slow
def test_simultaneous_on_demand_requests_get_answers_or_503(library_path, tmp_path):
    with run_server(library_path, tmp_path, max_concurrent_solves=1, warm_cache="false") as server:
        speeds = [round(0.2805 + 0.0009 * k, 6) for k in range(N_REQUESTS)]  # all off the grid, all distinct
        assert all(round(v, 2) != v for v in speeds)

        async def fire() -> list[httpx.Response]:
            async with httpx.AsyncClient(base_url=server.base_url, timeout=BOUND) as c:
                return await asyncio.gather(*(c.post("/v1/plans", json={"v1": v, "v2": 0.30}) for v in speeds))

        t0 = time.monotonic()
        responses = asyncio.run(fire())
        elapsed = time.monotonic() - t0
        codes = [r.status_code for r in responses]
        assert set(codes) <= {200, 503}, codes
        assert codes.count(200) >= 1 and codes.count(503) >= 1, codes
        for r in responses:
            if r.status_code == 503:
                assert int(r.headers["Retry-After"]) >= 1
                assert "busy" in r.json()["detail"]
            else:
                assert r.json()["source"] == "on_demand"
        assert elapsed < BOUND

        # the client retries 503s after Retry-After, so a later call gets its plan
        from gaitlib.client import GaitClient

        with GaitClient(server.base_url, timeout=BOUND, retries=10) as client:
            assert client.plan(speeds[-1], 0.30).n_transition_steps == 3


@pytest.mark.slow
def test_solve_slower_than_the_time_limit_is_504_then_cached(library_path, tmp_path):
    with run_server(library_path, tmp_path, solve_timeout=0.05, warm_cache="false") as server:
        body = {"v1": 0.2833, "v2": 0.2999, "steps": 2}  # a new N: its solver is built first (~1 s)
        r = httpx.post(f"{server.base_url}/v1/plans", json=body, timeout=BOUND)
        assert r.status_code == 504
        assert "0.05 s" in r.json()["detail"] and r.headers["Retry-After"]
        deadline = time.monotonic() + BOUND
        while time.monotonic() < deadline:  # the solve went on; its plan is served from the cache
            time.sleep(0.5)
            r = httpx.post(f"{server.base_url}/v1/plans", json=body, timeout=BOUND)
            if r.status_code == 200:
                break
            assert r.status_code in (503, 504)
        assert r.status_code == 200 and r.json()["n_transition_steps"] == 2
