"""Property-based fuzzing of the OpenAPI schema, in process (ASGI transport): no input gives a 5xx, every
response matches the schema, and its status code, content type and headers are declared.

The operations are driven through ``APIOperation.as_strategy`` with hypothesis rather than
``schemathesis.pytest.from_fixture``: the latter reads ``request.node._nodeid``, which pytest 9 removed
(schemathesis 4.32.5 + pytest 9.2: AttributeError).

No time limit here can be reached by a slow machine: the service's solve_timeout is far above any solve (a 504
is a 5xx, which would fail ``not_a_server_error``), and so is the read timeout of each call (schemathesis
defaults to 10 s, which a loaded machine reached).
"""

from __future__ import annotations

import os

import pytest
import schemathesis
from _service_support import HTTP_TIMEOUT, NO_LIMIT
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from service.app import create_app
from service.config import ServiceSettings

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_headers_conformance,
          response_schema_conformance]
OPERATIONS = ["GET /v1/health", "GET /v1/ready", "GET /v1/robots", "GET /v1/library", "GET /v1/gaits/{speed}",
              "POST /v1/plans", "POST /v1/compare", "POST /v1/plans/validate"]
EXAMPLES = {"POST /v1/plans": 30, "POST /v1/compare": 15, "GET /v1/gaits/{speed}": 30,
            "POST /v1/plans/validate": 30}  # others: 5
READ_TIMEOUT = 4 * NO_LIMIT + HTTP_TIMEOUT  # [s] hang guard: /v1/compare may wait for 4 plans in turn
SCALE = int(os.environ.get("GAITLIB_SERVICE_FUZZ_SCALE", "1"))  # more examples for a longer hunt


@pytest.fixture(scope="module")
def api_schema(library_path):
    # no time limit a solve reaches (a 504 is a 5xx) and N <= 3, whose solvers build in about a second
    app = create_app(ServiceSettings(library_path=library_path, solve_timeout=NO_LIMIT, max_steps=3))
    yield schemathesis.openapi.from_asgi("/openapi.json", app)
    from schemathesis.python.asgi import shutdown_lifespans

    shutdown_lifespans()  # stops the app's worker processes


def test_schema_lists_every_operation(api_schema):
    labels = {result.ok().label for result in api_schema.get_all_operations()}
    assert labels == set(OPERATIONS)


# the others take no input
WITH_INPUT = ["GET /v1/library", "GET /v1/gaits/{speed}", "POST /v1/plans", "POST /v1/compare",
              "POST /v1/plans/validate"]
CASES = [(label, GenerationMode.POSITIVE) for label in OPERATIONS] + [
    (label, GenerationMode.NEGATIVE) for label in WITH_INPUT]


@pytest.mark.slow
@pytest.mark.parametrize(("label", "mode"), CASES, ids=[f"{label}-{mode}" for label, mode in CASES])
def test_api_never_5xx_and_matches_its_schema(api_schema, label, mode):
    operation = next(r.ok() for r in api_schema.get_all_operations() if r.ok().label == label)

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=SCALE * EXAMPLES.get(label, 5), deadline=None, suppress_health_check=list(HealthCheck),
              database=None)
    def check(case):
        case.call_and_validate(checks=CHECKS, timeout=READ_TIMEOUT)

    check()
