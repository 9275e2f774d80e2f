"""Every bad request gets a 4xx whose message names the field, the allowed values and the value given;
none gets a 5xx. Against the real server (raw httpx for bodies JSON cannot express, the client otherwise)."""

from __future__ import annotations

import httpx
import pytest
from _service_support import HTTP_TIMEOUT

from gaitlib.client import _error as client_error
from gaitlib.errors import GaitServiceError, GaitServiceInputError, GaitServiceNotFoundError


def _post(server, path: str, body: str | bytes) -> httpx.Response:
    return httpx.post(f"{server.base_url}{path}", content=body, headers={"content-type": "application/json"},
                      timeout=HTTP_TIMEOUT)


def _detail(r: httpx.Response) -> str:
    body = r.json()
    assert set(body) >= {"detail", "errors"}
    return str(body["detail"])


def test_plan_outside_library_range_is_422_naming_field_range_and_value(client):
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.5, 0.30)
    assert exc.value.status_code == 422
    assert isinstance(exc.value, ValueError)
    for part in ("v1", "[0.28, 0.3]", "0.5"):
        assert part in exc.value.message


@pytest.mark.parametrize("text", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_speed_is_422(server, text):
    r = _post(server, "/v1/plans", f'{{"v1": {text}, "v2": 0.30}}')
    assert r.status_code == 422
    detail = _detail(r)
    assert "v1" in detail and "finite" in detail and "[0.28, 0.3]" in detail


def test_unknown_method_is_422_listing_the_methods(client):
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.28, 0.30, method="teleport")
    msg = exc.value.message
    assert exc.value.status_code == 422
    assert "method" in msg and "teleport" in msg and "same_surface" in msg and "connecting" in msg


def test_unknown_chain_is_422(client):
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.28, 0.30, method="connecting", chain="longest")
    assert "chain" in exc.value.message and "longest" in exc.value.message and "equal" in exc.value.message


@pytest.mark.parametrize("steps", [0, 11, 1000])
def test_too_many_or_too_few_steps_is_422(client, steps):
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.28, 0.30, steps=steps)
    assert "steps" in exc.value.message and "[1, 10]" in exc.value.message and str(steps) in exc.value.message


@pytest.mark.parametrize("body", ['{"v1": 0.28,', "not json", '{"v1": 0.28 "v2": 0.3}', "\xff\xfe"])
def test_malformed_json_body_is_400(server, body):
    r = _post(server, "/v1/plans", body.encode("latin-1"))
    assert r.status_code == 400
    assert "malformed JSON" in _detail(r)


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data"])
@pytest.mark.parametrize("path", ["/v1/plans", "/v1/compare", "/v1/plans/validate"])
def test_a_body_sent_without_a_json_content_type_is_415_saying_so(server, path, content_type):
    """What curl -d sends: the answer names the Content-Type to send and the one given (not 'a valid dictionary')."""
    r = httpx.post(f"{server.base_url}{path}", content='{"v1": 0.28, "v2": 0.30}',
                   headers={"content-type": content_type}, timeout=HTTP_TIMEOUT)
    assert r.status_code == 415, r.text
    detail = _detail(r)
    assert "Content-Type: application/json" in detail and content_type in detail, detail
    assert r.json()["errors"] == [{"field": "Content-Type", "message": detail, "input": content_type}]
    assert isinstance(client_error(r), GaitServiceInputError)  # what GaitClient raises for it


def test_a_body_without_a_content_type_is_415_saying_so(server):
    r = httpx.post(f"{server.base_url}/v1/plans", content='{"v1": 0.28, "v2": 0.30, "steps": 3}', timeout=HTTP_TIMEOUT)
    assert r.status_code == 415, r.text
    assert "got no Content-Type" in _detail(r) and r.json()["errors"][0]["input"] is None


@pytest.mark.parametrize("content_type", ["application/json; charset=utf-8", "application/merge-patch+json"])
def test_a_json_content_type_with_parameters_or_a_json_suffix_is_json(server, content_type):
    r = httpx.post(f"{server.base_url}/v1/plans", content='{"v1": 0.28, "v2": 0.30, "steps": 3}',
                   headers={"content-type": content_type}, timeout=HTTP_TIMEOUT)
    assert r.status_code == 200, r.text


@pytest.mark.parametrize(("path", "body", "field", "given"), [
    ("/v1/plans", '{"v1": 0.28, "v2": "fast"}', "v2", "fast"),
    ("/v1/plans", '{"v1": 0.28, "v2": 0.30, "steps": [3]}', "steps", [3]),
    ("/v1/plans", '{"v1": 0.28, "v2": 0.30, "steps": 30}', "steps", 30),
    ("/v1/plans", '{"v1": 0.5, "v2": 0.30}', "v1", 0.5),  # refused by gaitlib (InvalidInputError), not by the schema
    ("/v1/plans", '{"v1": NaN, "v2": 0.30}', "v1", "NaN"),
    ("/v1/plans", '{"v1": 0.28, "v2": 0.30, "method": "optimal", "envelope": [0.30, 0.28]}', "envelope",
     [0.30, 0.28]),
    ("/v1/plans", '{"v1": 0.28, "v2": 0.30, "extra": {"a": null}}', "extra", {"a": None}),
    ("/v1/plans", '{"v2": 0.30}', "v1", None),  # missing: nothing was given
    ("/v1/plans/validate", '{"plan": {"v1": 1}}', "plan", {"v1": 1}),
])
def test_errors_input_is_the_json_value_given(server, path, body, field, given):
    r = _post(server, path, body)
    assert r.status_code == 422, r.text
    errors = {e["field"]: e for e in r.json()["errors"]}
    assert field in errors, r.json()
    assert errors[field]["input"] == given and type(errors[field]["input"]) is type(given), errors[field]


@pytest.mark.parametrize("body", ["[0.28, 0.3]", '"x"', "{}", '{"v1": "0.28", "v2": 0.3}', '{"v1": true, "v2": 0.3}',
                                  '{"v1": 0.28, "v2": 0.3, "steps": 3.5}', '{"v1": 0.28, "v2": 0.3, "steps": "3"}',
                                  '{"v1": 0.28, "v2": 0.3, "steps": true}', '{"v1": 0.28, "v2": 0.3, "steps": NaN}',
                                  '{"v1": 0.28, "v2": 0.3, "v_f": 0.29}'])
def test_body_of_the_wrong_shape_is_422(server, body):
    r = _post(server, "/v1/plans", body)
    assert r.status_code == 422, r.text
    assert r.json()["errors"]


@pytest.mark.parametrize(("path", "body", "steps"), [
    ("/v1/plans", '{"v1": 0.28, "v2": 0.3, "steps": 4.0, "method": "ramp"}', 4),
    ("/v1/plans", '{"v1": 0.28, "v2": 0.3, "steps": 3.0, "method": "connecting"}', 3),
    ("/v1/plans", '{"v1": 0.28, "v2": 0.3, "steps": 2e0, "method": "connecting", "chain": "best"}', 2),
])
def test_steps_given_as_an_integral_number_is_an_integer(server, path, body, steps):
    """JSON Schema's "integer" includes 4.0; the OpenAPI schema says integer, so 4.0 is accepted as 4."""
    r = _post(server, path, body)
    assert r.status_code == 200, r.text
    assert r.json()["n_transition_steps"] == steps


def test_compare_accepts_steps_as_an_integral_number(server):
    r = _post(server, "/v1/compare", '{"v1": 0.28, "v2": 0.3, "steps": 3.0}')
    assert r.status_code == 200, r.text
    assert r.json()["steps"] == 3


@pytest.mark.parametrize("path", ["/v1/health/", "/v1/library/", "/v1/gaits/0.29/", "/v1/plans/"])
def test_trailing_slash_is_not_redirected_to_the_host_header(server, path):
    """A redirect would carry the request's Host header into Location (an open redirect / cache poisoning)."""
    r = httpx.request("POST" if "plans" in path else "GET", f"{server.base_url}{path}",
                      headers={"Host": "evil.example"}, timeout=HTTP_TIMEOUT, follow_redirects=False)
    assert r.status_code == 404, (r.status_code, r.headers)
    assert "evil.example" not in r.text and "evil.example" not in str(r.headers)
    assert f"drop the trailing slash ({path.rstrip('/')})" in _detail(r)


def test_docs_are_served_without_a_cdn(server):
    """/docs works offline: the page refers to no other host, and the files it loads are served here."""
    import re

    page = httpx.get(f"{server.base_url}/docs", timeout=HTTP_TIMEOUT)
    assert page.status_code == 200 and "swagger" in page.text.lower()
    refs = re.findall(r"""(?:src|href)=["']([^"']+)["']|url: *["']([^"']+)["']""", page.text)
    urls = [a or b for a, b in refs]
    assert urls and not [u for u in urls if "//" in u], urls
    for url in urls:
        r = httpx.get(f"{server.base_url}{url}", timeout=HTTP_TIMEOUT)
        assert r.status_code == 200 and r.content, url
    assert httpx.get(f"{server.base_url}/docs/oauth2-redirect", timeout=HTTP_TIMEOUT).status_code == 200


def test_oversized_body_is_413(server):
    body = '{"v1": 0.28, "v2": 0.30, "method": "' + "x" * 20_000 + '"}'
    r = _post(server, "/v1/plans", body)
    assert r.status_code == 413
    assert "16384" in _detail(r)


def test_oversized_chunked_body_is_413(server):
    def chunks():
        yield b'{"v1": 0.28, "v2": 0.30, "pad": "'
        for _ in range(40):
            yield b"x" * 1000
        yield b'"}'

    r = httpx.post(f"{server.base_url}/v1/plans", content=chunks(), headers={"content-type": "application/json"},
                   timeout=HTTP_TIMEOUT)
    assert r.status_code == 413


def test_gait_off_grid_is_404_naming_nearest_grid_speeds(client):
    with pytest.raises(GaitServiceNotFoundError) as exc:
        client.gait(0.285)
    assert exc.value.status_code == 404
    assert "0.28" in exc.value.message and "0.29" in exc.value.message and "nearest" in exc.value.message


@pytest.mark.parametrize("speed", ["nan", "inf", "abc"])
def test_gait_speed_that_is_not_a_finite_number_is_422(server, speed):
    r = httpx.get(f"{server.base_url}/v1/gaits/{speed}", timeout=HTTP_TIMEOUT)
    assert r.status_code == 422
    assert "speed" in _detail(r)


def test_connecting_off_grid_is_422_naming_nearest_grid_speeds(client):
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.285, 0.30, method="connecting")
    assert "0.285" in exc.value.message and "nearest grid speeds" in exc.value.message
    assert "0.28" in exc.value.message and "0.29" in exc.value.message


def test_compare_outside_range_is_422(client):
    with pytest.raises(GaitServiceInputError) as exc:
        client.compare(0.1, 0.30)
    assert "v1" in exc.value.message


def test_unknown_path_is_404_and_wrong_verb_405(server):
    assert httpx.get(f"{server.base_url}/v2/plans", timeout=HTTP_TIMEOUT).status_code == 404
    assert httpx.get(f"{server.base_url}/v1/plans", timeout=HTTP_TIMEOUT).status_code == 405


def test_errors_are_gaitlib_errors(client):
    from gaitlib.errors import GaitlibError

    with pytest.raises(GaitlibError):
        client.plan(0.5, 0.3)
    with pytest.raises(GaitServiceError):
        client.gait(0.5)


def test_openapi_declares_errors_and_examples(server):
    spec = httpx.get(f"{server.base_url}/openapi.json", timeout=HTTP_TIMEOUT).json()
    assert {"/v1/health", "/v1/ready", "/v1/library", "/v1/gaits/{speed}", "/v1/plans", "/v1/compare"} <= set(
        spec["paths"])
    responses = spec["paths"]["/v1/plans"]["post"]["responses"]
    assert {"200", "400", "413", "415", "422", "503", "504"} <= set(responses)
    assert "Retry-After" in responses["503"]["headers"]
    schemas = spec["components"]["schemas"]
    assert schemas["PlanRequest"]["properties"]["v1"]["minimum"] == 0.28
    envelope = next(s for s in schemas["PlanRequest"]["properties"]["envelope"]["anyOf"] if s["type"] == "array")
    # speeds are kept to 1e-6 m/s (SPEED_DECIMALS): the smallest speed an envelope may hold is 1e-6 m/s
    assert (envelope["minItems"], envelope["maxItems"], envelope["items"]["minimum"]) == (2, 2, 1e-6)
    assert {"array", "null"} == {s["type"] for s in schemas["PlanPublic"]["properties"]["envelope"]["anyOf"]}
    assert "envelope" in schemas["CompareRequest"]["description"]  # it says which envelope its best weighs
    for name in ("PlanRequest", "PlanPublic", "ComparePublic", "LibraryPublic", "GaitPublic", "ErrorPublic"):
        assert schemas[name].get("examples"), name


@pytest.mark.parametrize(("envelope", "field", "shown"), [
    ("[0.30, 0.28]", "envelope", "[0.3, 0.28]"), ("[0.28, 0.28]", "envelope", "[0.28, 0.28]"),
    ("[0, 0.30]", "envelope.0", "0"), ("[-0.1, 0.30]", "envelope.0", "-0.1"),
    ("[0.28, Infinity]", "envelope.1", "got Infinity"), ("[NaN, 0.30]", "envelope.0", "got NaN"),
    ("[0.28]", "envelope", "[0.28]"), ("[0.2, 0.3, 0.4]", "envelope", "[0.2"),
    ('"0.28-0.30"', "envelope", 'got "0.28-0.30"'), ('[0.28, "0.30"]', "envelope.1", 'got "0.30"'),
])
def test_envelope_that_is_not_two_finite_positive_increasing_speeds_is_422(server, envelope, field, shown):
    r = _post(server, "/v1/plans", f'{{"v1": 0.28, "v2": 0.30, "method": "optimal", "envelope": {envelope}}}')
    assert r.status_code == 422, r.text
    detail = _detail(r)
    assert [e["field"] for e in r.json()["errors"]] == [field], r.json()
    assert "0 < lo < hi" in detail and shown in detail, detail


def test_envelope_that_does_not_hold_both_speeds_is_422_naming_speed_envelope_and_value(client):
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.28, 0.30, method="optimal", envelope=(0.25, 0.29))
    assert exc.value.status_code == 422
    assert exc.value.message == "v2 = 0.3 m/s is outside the speed envelope [0.25, 0.29] m/s"


@pytest.mark.parametrize("method", ["ramp", "same_surface", "connecting", "best"])
def test_envelope_with_another_method_than_optimal_is_422_naming_it(client, method):
    """As in process (``Planner.plan`` raises the same message): the envelope bounds the optimal NLP only."""
    with pytest.raises(GaitServiceInputError) as exc:
        client.plan(0.28, 0.30, method=method, envelope=(0.28, 0.30))
    assert exc.value.status_code == 422
    assert exc.value.message == f"envelope applies to method 'optimal' only, got method '{method}'"
    assert [e["field"] for e in exc.value.errors] == ["envelope"]


def test_compare_takes_no_envelope(server):
    r = _post(server, "/v1/compare", '{"v1": 0.28, "v2": 0.30, "envelope": [0.25, 0.35]}')
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["field"] == "envelope" and "allowed fields: v1, v2, steps" in _detail(r)
