"""gaitlib.client.GaitClient against a mock transport: retries on 503/504 after Retry-After (bounded), errors
raised as Python exceptions carrying the status code and the server's message."""

from __future__ import annotations

import httpx
import pytest

from gaitlib import client as client_module
from gaitlib.client import GaitClient
from gaitlib.errors import (
    GaitlibError,
    GaitServiceError,
    GaitServiceInputError,
    GaitServiceNotFoundError,
    GaitServiceUnavailableError,
)


def _client(handler, retries: int = 3) -> GaitClient:
    c = GaitClient("http://test", retries=retries)
    c._http = httpx.Client(base_url="http://test", transport=httpx.MockTransport(handler))
    return c


@pytest.fixture
def sleeps(monkeypatch):
    waited: list[float] = []
    monkeypatch.setattr(client_module.time, "sleep", waited.append)
    return waited


def test_503_is_retried_after_retry_after_then_succeeds(sleeps):
    answers = iter([httpx.Response(503, headers={"Retry-After": "2"}, json={"detail": "busy"}),
                    httpx.Response(504, headers={"Retry-After": "1"}, json={"detail": "slow"}),
                    httpx.Response(200, json={"status": "ok", "version": "0"})])
    with _client(lambda request: next(answers)) as c:
        assert c.health()["status"] == "ok"
    assert sleeps == [2.0, 1.0]


def test_retries_are_bounded_and_waits_capped(sleeps):
    calls = []

    def handler(request):
        calls.append(request)
        return httpx.Response(503, headers={"Retry-After": "3600"}, json={"detail": "all slots busy"})

    with _client(handler, retries=2) as c, pytest.raises(GaitServiceUnavailableError) as exc:
        c.ready()
    assert len(calls) == 3 and sleeps == [client_module.MAX_RETRY_WAIT] * 2
    assert exc.value.status_code == 503 and exc.value.message == "all slots busy"


def test_422_raises_a_value_error_with_the_server_message(sleeps):
    body = {"detail": "v1 must be in [0.28, 0.3] m/s, got 0.5", "errors": [{"field": "v1", "message": "x"}]}
    with _client(lambda request: httpx.Response(422, json=body)) as c, pytest.raises(ValueError) as exc:
        c.plan(0.5, 0.3)
    err = exc.value
    assert isinstance(err, GaitServiceInputError) and isinstance(err, GaitlibError)
    assert err.status_code == 422 and err.message == body["detail"] and err.errors[0]["field"] == "v1"
    assert sleeps == []


def test_404_raises_a_key_error_whose_text_is_the_message():
    with _client(lambda request: httpx.Response(404, json={"detail": "no gait at 0.285 m/s"})) as c:
        with pytest.raises(KeyError) as exc:
            c.gait(0.285)
    assert isinstance(exc.value, GaitServiceNotFoundError)
    assert str(exc.value) == "no gait at 0.285 m/s (HTTP 404)"


def test_500_with_a_non_json_body_is_a_service_error():
    with _client(lambda request: httpx.Response(500, text="oops")) as c, pytest.raises(GaitServiceError) as exc:
        c.library()
    assert exc.value.status_code == 500 and "oops" in exc.value.message


def test_no_server_is_unavailable():
    # nothing listens on port 9 (discard): refused at once, whatever the timeout
    with GaitClient("http://127.0.0.1:9", timeout=60.0, retries=0) as c, \
            pytest.raises(GaitServiceUnavailableError) as e:
        c.health()
    assert e.value.status_code == 0


def test_plan_request_body_carries_every_argument():
    seen = {}

    def handler(request):
        import json

        seen.update(json.loads(request.content))
        return httpx.Response(422, json={"detail": "stop here"})

    with _client(handler) as c, pytest.raises(GaitServiceInputError):
        c.plan(0.28, 0.3, steps=4, method="connecting", chain="best")
    assert seen == {"v1": 0.28, "v2": 0.3, "steps": 4, "method": "connecting", "chain": "best"}


def test_retries_must_be_a_non_negative_integer():
    with pytest.raises(ValueError):
        GaitClient(retries=-1)


def test_ready_returns_the_not_ready_answer_without_retrying(sleeps):
    body = {"ready": False, "reason": "the library version /x is gone", "library_version": "x", "speeds": 3,
            "cache": {"entries": 0, "capacity": 1, "hits": 0, "misses": 0}, "solvers": []}
    calls = []

    def handler(request):
        calls.append(request)
        return httpx.Response(503, json=body)

    with _client(handler) as c:
        assert c.ready() == body
    assert len(calls) == 1 and sleeps == []
