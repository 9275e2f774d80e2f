"""The error model: every failure is a JSON :class:`~service.schemas.ErrorPublic` with a message naming the
field, the allowed values and the value given.

| cause | status |
| --- | --- |
| malformed JSON body | 400 |
| a body sent without ``Content-Type: application/json`` (or ``application/*+json``) | 415 |
| unknown path | 404; a speed off the library's grid: 404 naming the nearest grid speeds |
| wrong method on a path | 405 |
| the request head or body did not arrive within ``request_timeout`` | 408 |
| body larger than ``max_body_bytes`` | 413 |
| a field of the wrong type, non-finite, out of range, unknown method/chain, too many steps, a plan gaitlib
  refuses (``InvalidInputError``, e.g. connecting off the grid), a malformed plan or one for other robot
  parameters (POST /v1/plans/validate) | 422 |
| every on-demand slot busy, or a worker process died | 503 with Retry-After |
| the plan took longer than ``solve_timeout`` | 504 with Retry-After (the solve goes on; retry) |
| a fault inside gaitlib or the service (a bug: logged with its context) | 500 |
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gaitlib.errors import EntryNotFoundError, InvalidInputError

from .engine import PlanFailedError, ServiceBusyError, SolveTimeoutError, WorkerUnavailableError
from .schemas import ENVELOPE_RULE, MAX_VALIDATE_STEPS, ErrorPublic, FieldErrorPublic

__all__ = ["install_error_handlers", "BodySizeLimit", "error_responses", "allowed_values"]

log = logging.getLogger("service.errors")

MAX_INPUT_REPR = 80
KNOWN_FIELDS = ("v1", "v2", "steps", "method", "chain", "envelope", "speed", "v_f", "plan", "robot", "from_state")


def _error(status: int, detail: str, errors: list[FieldErrorPublic] | None = None,
           headers: dict[str, str] | None = None) -> JSONResponse:
    body = ErrorPublic(detail=detail, errors=errors or []).model_dump(mode="json")
    return JSONResponse(body, status_code=status, headers=headers)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= MAX_INPUT_REPR else text[: MAX_INPUT_REPR - 3] + "..."


_NON_FINITE = {math.inf: "Infinity", -math.inf: "-Infinity"}


def json_input(value: Any) -> Any:
    """The value a request gave, as JSON: what it sent, parsed (a non-finite number as the text JSON has no number
    for: "NaN", "Infinity", "-Infinity"; bytes as text)."""
    if isinstance(value, float) and not math.isfinite(value):
        return _NON_FINITE.get(value, "NaN")
    if isinstance(value, dict):
        return {str(k): json_input(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_input(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).decode("utf-8", "replace")
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return str(value)


def _shown(value: Any) -> str:
    """The value given, for a message: its JSON text as sent (NaN, Infinity unquoted), shortened."""
    if isinstance(value, (bytes, bytearray)):
        value = bytes(value).decode("utf-8", "replace")
    text = json.dumps(value, ensure_ascii=False, default=str)
    return text if len(text) <= MAX_INPUT_REPR else text[: MAX_INPUT_REPR - 3] + "..."


async def _body_value(request: Request, field: str) -> Any:
    """The value the request gave for ``field`` (a path into the JSON body, ``plan.steps[2].epsilon``, or a path
    parameter); None if there is none."""
    if field in request.path_params:
        return request.path_params[field]
    try:
        value: Any = json.loads(await request.body())
    except (ValueError, RuntimeError):  # no JSON body, or its stream already gone
        return None
    for part in field.replace("]", "").replace("[", ".").split("."):
        if isinstance(value, dict) and part in value:
            value = value[part]
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            return None
    return json_input(value)


def allowed_values(app: FastAPI) -> dict[str, str]:
    """What each request field accepts, for messages (depends on the loaded library and the settings)."""
    from gaitlib.limits import CHAINS, METHODS

    lo, hi = app.state.served.library.speed_range
    speed = f"a finite number in [{lo:g}, {hi:g}] m/s (the library's speed range)"
    return {"v1": speed, "v2": speed, "steps": f"an integer in [1, {app.state.settings.max_steps}]",
            "method": "one of " + ", ".join(METHODS), "chain": "one of " + ", ".join(CHAINS),
            "envelope": f"{ENVELOPE_RULE} (default: the library's speed range [{lo:g}, {hi:g}] m/s)",
            "speed": "a finite number [m/s]", "body": "a JSON object",
            "robot": "one of " + ", ".join(app.state.robots.names()) + " (GET /v1/robots)"}


def _field_of(message: str) -> str:
    first = message.split(" ", 1)[0].strip(":=,")  # a field, or a path into one: plan.steps[2].epsilon
    return first if first.split(".", 1)[0].split("[", 1)[0] in KNOWN_FIELDS else "body"


def _is_json(content_type: str) -> bool:
    """Whether a Content-Type names JSON (``application/json``, ``application/*+json``), as FastAPI parses it."""
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (media.startswith("application/") and media.endswith("+json"))


def _not_json(content_type: str | None) -> JSONResponse:
    given = "no Content-Type" if content_type is None else f"Content-Type: {content_type}"
    message = (f"the request body must be JSON sent with Content-Type: application/json, got {given} (curl -d "
               "sends application/x-www-form-urlencoded: add -H 'Content-Type: application/json')")
    return _error(415, message, [FieldErrorPublic(field="Content-Type", message=message, input=content_type)])


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = exc.errors()
    content_type = request.headers.get("content-type")
    if (content_type is None or not _is_json(content_type)) and any(
            tuple(e.get("loc", ()))[:1] == ("body",) for e in errors):
        return _not_json(content_type)  # FastAPI did not parse the body (it fails validation as bytes)
    for e in errors:
        if e.get("type") == "json_invalid":
            ctx = e.get("ctx") or {}
            where = e.get("loc", ("body",))[1:] or ("?",)
            return _error(400, f"malformed JSON body: {ctx.get('error', e.get('msg'))} at position {where[0]}; "
                               "send a JSON object such as "
                               '{"v1": 0.28, "v2": 0.30, "steps": 3, "method": "same_surface"}',
                          [FieldErrorPublic(field="body", message="malformed JSON")])
    allowed = allowed_values(request.app)
    validating = request.url.path.endswith("/plans/validate")
    if validating:
        allowed.update(steps=f"an integer in [0, {MAX_VALIDATE_STEPS}] (steps of the final orbit after the plan)",
                       plan="a JSON object: a /v1/plans response or TransitionPlan.to_dict()")
    out, shown = [], []
    for e in errors:
        loc = [str(p) for p in e.get("loc", ())]
        parts = loc[1:] if loc and loc[0] in ("body", "path", "query", "header") else loc
        field = ".".join(parts) or "body"
        message = str(e.get("msg", "invalid"))
        whole = parts[0] if parts else field  # envelope.0: the first speed of the envelope
        if whole in allowed and e.get("type") != "extra_forbidden":
            message += f"; allowed: {allowed[whole]}"
        if e.get("type") == "extra_forbidden":
            fields = ("v1", "v2", "steps") if request.url.path.endswith("/compare") else ("plan", "steps") if (
                validating) else ("v1", "v2", "steps", "method", "chain", "envelope")
            message += "; allowed fields: " + ", ".join(fields)
        given = e.get("type") != "missing"
        out.append(FieldErrorPublic(field=field, message=message, input=json_input(e.get("input")) if given else None))
        shown.append(f", got {_shown(e.get('input'))}" if given else "")
    detail = "; ".join(f"{f.field}: {f.message}{got}" for f, got in zip(out, shown, strict=True))
    return _error(422, detail, out)


async def _invalid_input(request: Request, exc: Exception) -> JSONResponse:
    message = str(exc)
    field = _field_of(message)
    given = None if field == "body" else await _body_value(request, field)
    return _error(422, message, [FieldErrorPublic(field=field, message=message, input=given)])


async def _not_found(request: Request, exc: Exception) -> JSONResponse:
    message = str(exc.args[0]) if exc.args else str(exc)
    return _error(404, message)


async def _unavailable(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, (ServiceBusyError, WorkerUnavailableError, SolveTimeoutError))
    status = 504 if isinstance(exc, SolveTimeoutError) else 503
    return _error(status, str(exc), headers={"Retry-After": str(exc.retry_after)})


async def _plan_failed(request: Request, exc: Exception) -> JSONResponse:
    log.error("%s %s: %s", request.method, request.url.path, exc)
    return _error(500, f"internal error while planning (logged): {exc}")


def _is_a_path(request: Request, path: str) -> bool:
    """Whether some route answers ``path`` (with this or another method)."""
    scope = {**request.scope, "path": path, "raw_path": path.encode()}
    return any(route.matches(scope)[0] != Match.NONE for route in request.app.router.routes)


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
    if exc.status_code == 404 and detail == "Not Found":
        path = request.url.path
        detail = f"no such path {path}; the API lives under /v1 (see /docs)"
        bare = path.rstrip("/")
        if bare != path and bare and _is_a_path(request, bare):
            detail = f"no such path {path}: drop the trailing slash ({bare})"
    return _error(exc.status_code, detail, headers=getattr(exc, "headers", None))


async def _bad_response(request: Request, exc: Exception) -> JSONResponse:
    log.error("%s %s: a response did not fit its schema: %s", request.method, request.url.path, exc)
    return _error(500, "internal error: a response did not fit its schema (logged)")


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.exception("%s %s failed", request.method, request.url.path, exc_info=exc)
    return _error(500, "internal error (logged)")


def install_error_handlers(app: FastAPI) -> None:
    """Map every failure to an :class:`ErrorPublic` response."""
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(EntryNotFoundError, _not_found)  # before ValueError: it is a KeyError
    app.add_exception_handler(InvalidInputError, _invalid_input)
    app.add_exception_handler(ValueError, _invalid_input)
    app.add_exception_handler(ValidationError, _bad_response)  # a ValueError, but never the user's input
    app.add_exception_handler(ServiceBusyError, _unavailable)
    app.add_exception_handler(WorkerUnavailableError, _unavailable)
    app.add_exception_handler(SolveTimeoutError, _unavailable)
    app.add_exception_handler(PlanFailedError, _plan_failed)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)


_RETRY_AFTER = {"Retry-After": {"description": "seconds to wait before retrying", "schema": {"type": "integer"}}}


def error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI declarations of the error responses a route can give."""
    text = {
        400: "Malformed JSON body",
        415: "The body was not sent with Content-Type: application/json",
        404: "Not in the library (a speed off the grid: the nearest grid speeds are named)",
        413: "Request body too large",
        422: "Invalid input: the message names the field, the allowed values and the value given",
        500: "Internal error (a bug; logged)",
        503: "Every on-demand solve slot is busy, or a worker process stopped: retry after Retry-After seconds",
        504: "The plan did not come within the time limit; it is still being solved: retry after Retry-After",
    }
    out: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        entry: dict[str, Any] = {"model": ErrorPublic, "description": text[code]}
        if code in (503, 504):
            entry["headers"] = _RETRY_AFTER
        out[code] = entry
    return out


class BodySizeLimit:
    """Pure ASGI middleware: a request body over ``max_bytes`` is answered 413 before the app reads it, and one
    that has not wholly arrived ``timeout`` seconds after its head is answered 408."""

    def __init__(self, app: ASGIApp, max_bytes: int, timeout: float) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.timeout = timeout

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = None
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    await self._reply(send, 400, f"Content-Length must be an integer, got {_short(value.decode())}")
                    return
        if length is not None and length > self.max_bytes:
            await self._reply(send, 413, f"request body too large: {length} bytes; at most {self.max_bytes} "
                                         "bytes accepted")
            return
        chunks, total, more = [], 0, True
        try:
            async with asyncio.timeout(self.timeout):
                while more:
                    message = await receive()
                    if message["type"] != "http.request":  # disconnect
                        return
                    chunk = message.get("body", b"")
                    total += len(chunk)
                    if total > self.max_bytes:
                        await self._reply(send, 413, f"request body too large: more than {self.max_bytes} bytes; "
                                                     f"at most {self.max_bytes} bytes accepted")
                        return
                    chunks.append(chunk)
                    more = message.get("more_body", False)
        except TimeoutError:
            expected = f" of the {length} announced" if length is not None else ""
            await self._reply(send, 408, f"the request body did not arrive within {self.timeout:g} s (GAITLIB_REQUEST_"
                                         f"TIMEOUT): {total} bytes{expected} came")
            return
        body, sent = b"".join(chunks), False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    @staticmethod
    async def _reply(send: Send, status: int, detail: str) -> None:
        body = ErrorPublic(detail=detail, errors=[FieldErrorPublic(field="body", message=detail)]
                           ).model_dump_json().encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})
