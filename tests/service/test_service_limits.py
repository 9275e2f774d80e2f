"""The served OpenAPI schema states every bound of a request body as JSON Schema (``minimum``, ``maximum``,
``exclusiveMinimum``, ``exclusiveMaximum``), and the service keeps to it (issue 29): each bounded field's limits,
read from /openapi.json, are fed back as requests, the limit itself (or the next float inside an exclusive one)
accepted, the next value outside refused with a 422 naming the field, its allowed range and the value given.

The service runs with max_steps = 3 (the library's N), so that every accepted ramp and comparison
request at the library's N is answered from the library; those solved on demand (a comparison of N = 1, an
optimal plan in another envelope, a replay) may be a 503/504 under the short time limit, which also means that
they passed validation."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from _service_support import HTTP_TIMEOUT, Server, run_server

BOUNDS = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")
ACCEPTED = (200, 503, 504)  # 503/504: passed validation, then busy or slower than the (short) time limit


@pytest.fixture(scope="module")
def limited_server(library_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with run_server(library_path, tmp_path_factory.mktemp("limits"), max_steps=3, solve_timeout=1,
                    build_timeout=0) as s:
        yield s


def _resolve(schema: dict[str, Any], node: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        node = schema["components"]["schemas"][node["$ref"].rsplit("/", 1)[1]]
    return node


def _bounded(node: dict[str, Any], path: tuple[str | int, ...] = ()) -> Iterator[tuple[tuple[str | int, ...],
                                                                                      dict[str, Any]]]:
    """(path into the body, the schema carrying the bounds) of every bounded value under ``node``."""
    if any(b in node for b in BOUNDS):
        yield path, node
    for alt in node.get("anyOf", []):
        yield from _bounded(alt, path)
    if "items" in node:  # one schema for every item: probed at the first (the envelope's lo, which may be that small)
        yield from _bounded(node["items"], (*path, 0))
    for name, prop in node.get("properties", {}).items():
        yield from _bounded(prop, (*path, name))


def _probes(bounds: dict[str, Any]) -> Iterator[tuple[str, Any, Any]]:
    """(which limit, a value just inside, a value just outside) for each bound of an integer or number field."""
    integer = bounds.get("type") == "integer"
    for name, sign in (("minimum", -1), ("maximum", +1), ("exclusiveMinimum", +1), ("exclusiveMaximum", -1)):
        if name not in bounds:
            continue
        limit = bounds[name]
        assert not integer or isinstance(limit, int), f"the {name} of an integer field is {limit!r}, not an integer"
        if name.startswith("exclusive"):
            inside = limit + sign if integer else math.nextafter(limit, sign * math.inf)
            outside = limit
        else:
            inside = limit
            outside = limit + sign if integer else math.nextafter(limit, sign * math.inf)
        yield name, inside, outside


def _with(body: dict[str, Any], path: tuple[str | int, ...], value: Any) -> dict[str, Any]:
    import copy

    out = copy.deepcopy(body)
    node: Any = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


@pytest.mark.slow
def test_every_bounded_field_of_the_served_schema_is_enforced_at_its_limits(limited_server: Server) -> None:
    base = limited_server.base_url
    schema = httpx.get(f"{base}/openapi.json", timeout=HTTP_TIMEOUT).json()
    lo, hi = schema["components"]["schemas"]["PlanRequest"]["properties"]["v1"]["minimum"], \
        schema["components"]["schemas"]["PlanRequest"]["properties"]["v1"]["maximum"]
    plan = httpx.post(f"{base}/v1/plans", json={"v1": lo, "v2": hi, "method": "connecting"}, timeout=HTTP_TIMEOUT)
    assert plan.status_code == 200, plan.text
    # a request inside every limit, per request schema (answered from the library where it can be)
    valid = {"PlanRequest": {"v1": lo, "v2": hi, "steps": 3, "method": "ramp"},
             "CompareRequest": {"v1": lo, "v2": hi, "steps": 3},
             "ValidateRequest": {"plan": plan.json(), "steps": 0}}
    # the envelope applies to optimal plans only: its bounds are probed on an optimal request
    optimal = {"v1": lo, "v2": hi, "steps": 3, "method": "optimal", "envelope": [lo, hi]}

    probed: list[str] = []
    for path, operations in schema["paths"].items():
        for method, op in operations.items():
            if "requestBody" not in op:
                continue
            body_schema = op["requestBody"]["content"]["application/json"]["schema"]
            name = body_schema["$ref"].rsplit("/", 1)[1]
            assert name in valid, f"{method.upper()} {path} takes {name}, which this test does not probe yet"
            for field, bounds in _bounded(_resolve(schema, body_schema)):
                start = optimal if field[0] == "envelope" else valid[name]
                for which, inside, outside in _probes(bounds):
                    label = f"{path} {'.'.join(map(str, field))} {which}"
                    r = httpx.post(base + path, json=_with(start, field, inside), timeout=HTTP_TIMEOUT)
                    assert r.status_code in ACCEPTED, (label, inside, r.status_code, r.text)
                    if name == "PlanRequest" and field[0] != "envelope":
                        assert r.status_code == 200, (label, inside, r.text)  # answered from the library
                    r = httpx.post(base + path, json=_with(start, field, outside), timeout=HTTP_TIMEOUT)
                    assert r.status_code == 422, (label, outside, r.status_code, r.text)
                    detail = r.json()["detail"]
                    assert str(field[0]) in detail and repr(outside).lower() in detail.lower(), (label, detail)
                    probed.append(label)
    # the bounds that must be there: speeds (the library's range), steps (1..max_steps; 0..20 for a replay)
    for label in ("/v1/plans v1 minimum", "/v1/plans v2 maximum", "/v1/plans steps minimum",
                  "/v1/plans steps maximum", "/v1/compare steps maximum", "/v1/plans/validate steps minimum",
                  "/v1/plans/validate steps maximum", "/v1/plans envelope.0 minimum"):
        assert label in probed, (label, probed)
