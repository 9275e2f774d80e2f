"""A real uvicorn serving a library with optimal transitions (the session fixture ``optimal_library_path``, a real
precompute job): "optimal" and "best" are answered from the library, with the plans the library stores, in the
library's own speed envelope; an optimal plan in any other envelope is solved on demand, bounded like every
on-demand solve (503/504)."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import httpx
import pytest
from _plans import assert_same_plan
from _service_support import HTTP_TIMEOUT, NO_LIMIT, assert_valid_plan, paused, run_server

from gaitlib.client import GaitClient
from gaitlib.library.reader import OrbitLibrary
from gaitlib.planner import Planner
from gaitlib.transitions.plans import TransitionPlan

WIDE = (0.25, 0.35)  # [m/s] an envelope wider than the library's [0.26, 0.27]: not stored, solved on demand
ON_DEMAND_TOL = 1e-9  # the same IPOPT solve in another process
TIME_LIMIT = 1.0  # [s] solve_timeout of the 504 check (the solve cannot finish while its process is stopped)


@pytest.mark.slow
def test_service_answers_optimal_and_best_from_the_stored_plans(optimal_library_path: Path, tmp_path: Path) -> None:
    lib = OrbitLibrary.open(optimal_library_path)
    planner, n = Planner(lib), lib.spec.steps
    with run_server(optimal_library_path, tmp_path) as server, httpx.Client(base_url=server.base_url,
                                                                           timeout=HTTP_TIMEOUT) as client:
        methods = {m["method"]: m for m in client.get("/v1/library").json()["methods"]}
        assert methods["optimal"]["library_steps"] == [n]
        for v1, v2 in lib.spec.optimal_pairs():
            for method, want in (("optimal", lib.stored_plan("optimal", v1, v2)),
                                 ("best", planner.plan(v1, v2, steps=n, method="best"))):
                r = client.post("/v1/plans", json={"v1": v1, "v2": v2, "steps": n, "method": method})
                assert r.status_code == 200, r.text
                body = r.json()
                assert_valid_plan(body)
                assert (body["source"], body["requested_method"]) == ("library", method)
                assert body["envelope"] == (list(lib.spec.envelope) if body["method"] == "optimal" else None)
                assert_same_plan(TransitionPlan.from_dict(body), want, (method, v1, v2))
        for v1, v2 in lib.spec.optimal_pairs():  # compare lists the stored optimal plan beside the others
            rows = {r["method"]: r for r in client.post("/v1/compare", json={"v1": v1, "v2": v2, "steps": n}).json()[
                "methods"]}
            stored = lib.stored_plan("optimal", v1, v2)
            assert rows["optimal"]["available"] and rows["optimal"]["source"] == "library"
            assert (rows["optimal"]["J2"], rows["optimal"]["ok"]) == (stored.J2, stored.ok)
        ready = client.get("/v1/ready").json()
        assert ready["solvers"] == []  # no solver process answered anything: nothing was solved on demand


@pytest.mark.slow
def test_optimal_in_the_library_envelope_is_read_and_in_another_is_solved_on_demand(optimal_library_path: Path,
                                                                                     tmp_path: Path) -> None:
    """The library's own envelope, named or not, is one plan (one cache entry): the stored one. A wider envelope
    is solved on demand, the same plan as the in-process planner's, and the plan says which envelope it kept to."""
    lib = OrbitLibrary.open(optimal_library_path)
    v1, v2, n = 0.26, 0.27, lib.spec.steps
    own = lib.spec.envelope
    with run_server(optimal_library_path, tmp_path, solve_timeout=NO_LIMIT) as server, GaitClient(
            server.base_url, timeout=HTTP_TIMEOUT) as client:
        named = client.plan_json(v1, v2, steps=n, method="optimal", envelope=own)
        cache = client.ready()["cache"]
        default = client.plan_json(v1, v2, steps=n, method="optimal")
        after = client.ready()["cache"]
        assert default == named and named["source"] == "library" and named["envelope"] == list(own)
        assert (after["hits"] - cache["hits"], after["entries"]) == (1, cache["entries"])
        assert_same_plan(TransitionPlan.from_dict(named), lib.stored_plan("optimal", v1, v2))

        got = client.plan(v1, v2, steps=n, method="optimal", envelope=WIDE)  # TransitionPlan.from_dict keeps it
        want = Planner(lib).plan(v1, v2, steps=n, method="optimal", envelope=WIDE)
        assert got.envelope == want.envelope == WIDE
        assert client.ready()["cache"]["entries"] == after["entries"] + 1
        assert (got.ok, got.status, got.warnings) == (want.ok, want.status, want.warnings)
        assert math.isclose(got.J2, want.J2, rel_tol=ON_DEMAND_TOL), (got.J2, want.J2)
        assert got.intermediate_speeds == pytest.approx(want.intermediate_speeds, abs=ON_DEMAND_TOL)
        assert [s["optimal_steps"] for s in client.ready()["solvers"]] == [[n]]  # solved in a solver process
        on_demand = client.plan_json(v1, v2, steps=n, method="optimal", envelope=WIDE)
        assert on_demand["source"] == "on_demand"
        assert_valid_plan(on_demand)


@pytest.mark.slow
def test_optimal_in_another_envelope_is_bounded_like_every_on_demand_solve(optimal_library_path: Path,
                                                                           tmp_path: Path) -> None:
    """With one slot and its solver process stopped: an optimal request in another envelope takes the slot and is a
    504 naming its envelope; a second is a 503; the library's envelope is still answered from the library."""
    with run_server(optimal_library_path, tmp_path, max_concurrent_solves=1, solve_timeout=TIME_LIMIT,
                    build_timeout=0) as server:
        url = f"{server.base_url}/v1/plans"
        # the solver process starts with the first on-demand solve: an off-grid same-surface plan (seconds)
        with GaitClient(server.base_url, timeout=HTTP_TIMEOUT, retries=1000) as client:
            assert client.plan_json(0.265, 0.27)["source"] == "on_demand"
        body = {"v1": 0.26, "v2": 0.27, "steps": 3, "method": "optimal"}

        async def while_stopped() -> list[httpx.Response]:
            async with httpx.AsyncClient(timeout=HTTP_TIMEOUT) as c:
                with paused(server, expected=1):
                    slow = await c.post(url, json={**body, "envelope": list(WIDE)})
                    busy = await c.post(url, json={**body, "envelope": [0.2, 0.4]})
                    stored = await c.post(url, json=body)
            return [slow, busy, stored]

        slow, busy, stored = asyncio.run(while_stopped())
        assert slow.status_code == 504, slow.text
        assert "in the envelope [0.25, 0.35] m/s" in slow.json()["detail"] and int(slow.headers["Retry-After"]) >= 1
        assert busy.status_code == 503 and "busy" in busy.json()["detail"], busy.text
        assert stored.status_code == 200 and stored.json()["source"] == "library", stored.text
