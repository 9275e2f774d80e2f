"""The one routing decision (gaitlib.routing): every request of the shipped library is routed where the planner
then answers it from (stored plans read back whole, compositions from the tables, on-demand solves, refusals with
their reason), and what GET /v1/library says of each method is the routes' own answer."""

from __future__ import annotations

import pytest

from gaitlib.errors import InvalidInputError
from gaitlib.library.reader import OrbitLibrary, open_default_library
from gaitlib.limits import Chain, Method, PlanRequest
from gaitlib.planner import Planner
from gaitlib.routing import Source, method_support, route
from tests._plans import assert_same_plan


@pytest.fixture(scope="module")
def library() -> OrbitLibrary:
    return open_default_library()


@pytest.fixture(scope="module")
def planner(library: OrbitLibrary) -> Planner:
    return Planner(library)


def test_a_request_is_parsed_once_into_one_value(planner: Planner) -> None:
    r = planner.request(0.15, 0.3, steps=3, method="connecting", chain="best")
    assert r == PlanRequest(v1=0.15, v2=0.30, steps=3, method=Method.CONNECTING, chain=Chain.BEST, v_f=0.30,
                            envelope=None)
    # the chain matters to connecting and best only: two ramp requests differing in it are one plan
    assert planner.request(0.15, 0.3, method="ramp", chain="best") == planner.request(0.15, 0.3, method="ramp")
    # optimal's default envelope is resolved: the library's range, written either way
    assert planner.request(0.15, 0.3, method="optimal").envelope == library_range(planner)
    assert planner.request(0.15, 0.3, method="optimal", envelope=library_range(planner)) == planner.request(
        0.15, 0.3, method="optimal")
    for kwargs, field in ((dict(method="walk"), "method"), (dict(chain="any"), "chain"), (dict(steps=0), "steps")):
        with pytest.raises(InvalidInputError, match=f"^{field} must be"):
            planner.request(0.15, 0.3, **kwargs)
    with pytest.raises(InvalidInputError, match=r"^v1 must be in \[0.15, 0.3\] m/s \(the library's speed range\)"):
        planner.request(0.5, 0.3)


def library_range(planner: Planner) -> tuple[float, float]:
    return planner.library.speed_range


@pytest.mark.parametrize(("v1", "v2", "steps", "method", "source"), [
    (0.15, 0.30, 3, "ramp", Source.STORED), (0.15, 0.30, 4, "ramp", Source.TABLES),
    (0.155, 0.30, 3, "ramp", Source.ON_DEMAND),
    (0.15, 0.30, 3, "same_surface", Source.STORED), (0.15, 0.30, 4, "same_surface", Source.ON_DEMAND),
    (0.20, 0.20, 3, "same_surface", Source.ON_DEMAND),
    (0.15, 0.30, 5, "connecting", Source.TABLES), (0.155, 0.30, 3, "connecting", Source.REFUSED),
    (0.15, 0.30, 3, "best", Source.TABLES), (0.15, 0.30, 4, "best", Source.ON_DEMAND),
    (0.155, 0.30, 3, "best", Source.REFUSED),
    (0.15, 0.30, 3, "optimal", Source.STORED), (0.15, 0.30, 4, "optimal", Source.ON_DEMAND),
    (0.155, 0.30, 3, "optimal", Source.REFUSED),
])
def test_requests_are_routed_by_what_the_library_stores(planner: Planner, v1: float, v2: float, steps: int,
                                                        method: str, source: Source) -> None:
    assert planner.route(planner.request(v1, v2, steps=steps, method=method)).source == source


def test_the_planner_answers_by_the_route(planner: Planner, library: OrbitLibrary) -> None:
    stored = planner.request(0.15, 0.30, method="same_surface")
    assert_same_plan(planner.answer(stored), library.stored_plan("same_surface", 0.15, 0.30))
    # the same request in the reference mode is recomposed from the profiles: the same plan to round-off
    reference = Planner(library, recompute=True)
    assert reference.route(stored).source == Source.TABLES
    assert_same_plan(reference.answer(stored), library.stored_plan("same_surface", 0.15, 0.30))
    refused = planner.request(0.155, 0.30, method="best")
    why = planner.route(refused).reason
    assert "nearest grid speeds: 0.15 and 0.16 m/s" in why
    with pytest.raises(InvalidInputError) as err:
        planner.answer(refused)
    assert str(err.value) == why


def test_without_a_library_everything_is_solved_on_demand_and_chain_best_refused() -> None:
    request = PlanRequest(v1=0.2, v2=0.25, steps=2, method=Method.CONNECTING, chain=Chain.BEST, v_f=0.3,
                          envelope=None)
    assert route(None, request).refused and "pass library=" in route(None, request).reason
    for m in Method:
        r = PlanRequest(v1=0.2, v2=0.25, steps=2, method=m, chain=Chain.EQUAL, v_f=0.3, envelope=None)
        assert route(None, r).on_demand


def test_method_support_is_the_routes_answer(library: OrbitLibrary) -> None:
    support = {s.method: s for s in method_support(library, 10)}
    assert list(support) == ["ramp", "same_surface", "connecting", "best", "optimal"]
    assert support["ramp"].library_steps == tuple(range(1, 11)) and support["ramp"].on_demand
    assert support["same_surface"].library_steps == (library.spec.steps,) and support["same_surface"].on_demand
    assert support["connecting"].library_steps == tuple(range(1, 11)) and not support["connecting"].on_demand
    assert support["optimal"].library_steps == (library.spec.steps,) and support["optimal"].on_demand
    # a service capped below the library's N answers none of its same-surface plans from it
    assert method_support(library, library.spec.steps - 1)[1].library_steps == ()
