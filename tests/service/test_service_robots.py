"""Several robots in one service: the shipped library of the default robot and a small library of the dm_control
walker, served by one real uvicorn server; a request names its robot."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest

pytest.importorskip("dm_control")

from _service_support import HTTP_TIMEOUT, NO_LIMIT, run_server  # noqa: E402

from gaitlib.library.build import gait_entry, solve_connection_entry, solve_same_surface_entry  # noqa: E402
from gaitlib.library.format import LibrarySpec  # noqa: E402
from gaitlib.library.reader import default_library_path  # noqa: E402
from gaitlib.library.writer import publish  # noqa: E402
from gaitlib.optimization.gait import GaitProblem  # noqa: E402
from gaitlib.robots import from_mjcf, walker_xml  # noqa: E402

WALKER = "planar walker"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def walker_library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two grid speeds of the walker, N = 1: its gaits (26), the connections (30) between them and (29)."""
    params = from_mjcf(walker_xml())
    spec = LibrarySpec(speeds=(0.40, 0.42), max_jump=0.02, v_f=0.42, steps=1, params=params)
    problem, previous, by_speed = GaitProblem(params), None, {}
    for v in (0.42, 0.40):
        previous = problem.solve(v, warm_start=previous)
        assert previous.found, previous.reason
        by_speed[v] = gait_entry(spec, previous)
    gaits = [by_speed[v] for v in spec.speeds]
    conns = [solve_connection_entry(spec, by_speed[a], by_speed[b]) for a, b in spec.connection_pairs()]
    same = [solve_same_surface_entry(spec, by_speed[spec.v_f], a, b) for a, b in spec.same_surface_pairs()]
    root = tmp_path_factory.mktemp("walker") / "lib"
    publish(root, spec, gaits, conns, same)
    return root


def test_two_robots_are_served_and_a_request_names_its_robot(walker_library: Path, tmp_path: Path) -> None:
    with run_server(default_library_path(), tmp_path, extra_libraries=json.dumps([str(walker_library)]),
                    solve_timeout=NO_LIMIT) as server:
        url = server.base_url
        robots = httpx.get(f"{url}/v1/robots", timeout=HTTP_TIMEOUT).json()["robots"]
        assert [(r["name"], r["nq"], r["outputs"]) for r in robots] == [("default", 5, 4), (WALKER, 6, 5)]
        assert robots[1]["torque_limits"] == {"hip": 100.0, "knee": 50.0, "ankle": 20.0}
        # without a robot, a request to a service of two is a 422 naming them
        r = httpx.post(f"{url}/v1/plans", json={"v1": 0.30, "v2": 0.25, "steps": 3}, timeout=HTTP_TIMEOUT)
        assert r.status_code == 422 and WALKER in r.json()["detail"] and r.json()["errors"][0]["field"] == "robot"
        r = httpx.post(f"{url}/v1/plans", json={"v1": 0.30, "v2": 0.25, "steps": 3, "robot": "default"},
                       timeout=HTTP_TIMEOUT)
        assert r.status_code == 200 and len(r.json()["steps"][0]["surface"]["alpha"]) == 4
        r = httpx.post(f"{url}/v1/plans", json={"v1": 0.40, "v2": 0.42, "steps": 1, "robot": WALKER,
                                                "method": "connecting"}, timeout=HTTP_TIMEOUT)
        assert r.status_code == 200, r.text
        plan = r.json()
        assert len(plan["steps"]) == 3 and all(len(s["surface"]["alpha"]) == 5 for s in plan["steps"])
        # the walker's speeds are its library's: 0.30 m/s is outside them
        r = httpx.post(f"{url}/v1/plans", json={"v1": 0.30, "v2": 0.42, "steps": 1, "robot": WALKER},
                       timeout=HTTP_TIMEOUT)
        assert r.status_code == 422 and "0.4" in r.text
        lib = httpx.get(f"{url}/v1/library", params={"robot": WALKER}, timeout=HTTP_TIMEOUT).json()
        assert lib["speeds"] == [0.4, 0.42] and lib["params"]["torso_mass"] > 10.0
        r = httpx.get(f"{url}/v1/library", params={"robot": "nobody"}, timeout=HTTP_TIMEOUT)
        assert r.status_code == 422 and "robot must be one of" in r.json()["detail"]
        gait = httpx.get(f"{url}/v1/gaits/0.4", params={"robot": WALKER}, timeout=HTTP_TIMEOUT).json()
        assert len(gait["alpha"]) == 5
