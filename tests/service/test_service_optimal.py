"""A real uvicorn serving a library with optimal transitions (the session fixture ``optimal_library_path``, a real
precompute job): "optimal" and "best" are answered from the library, with the plans the library stores."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from _plans import assert_same_plan
from _service_support import HTTP_TIMEOUT, run_server

from gaitlib.library.reader import OrbitLibrary
from gaitlib.planner import Planner
from gaitlib.transitions.plans import TransitionPlan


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
                assert (body["source"], body["requested_method"]) == ("library", method)
                assert_same_plan(TransitionPlan.from_dict(body), want, (method, v1, v2))
        ready = client.get("/v1/ready").json()
        assert ready["solvers"] == []  # no solver process answered anything: nothing was solved on demand
