"""A Python client of the planning service (``python -m service``), over httpx.

    >>> from gaitlib.client import GaitClient
    >>> with GaitClient("http://127.0.0.1:8000") as client:          # doctest: +SKIP
    ...     plan = client.plan(0.28, 0.30, method="same_surface")
    ...     print(plan.J2, plan.ok, [s.role for s in plan.steps])
    ...     print(client.validate(plan).summary())                        # walked in MuJoCo

Plans come back as :class:`gaitlib.transitions.plans.TransitionPlan`, exactly as the in-process planner makes them (the
server sends ``TransitionPlan.to_dict()``'s keys; floats survive JSON exactly). A 503 (busy) or 504 (the
solve is still running) is retried after the server's Retry-After, a bounded number of times; every other
error is raised as a :class:`GaitServiceError` carrying the status code and the server's message.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import (
    GaitServiceError,
    GaitServiceInputError,
    GaitServiceNotFoundError,
    GaitServiceUnavailableError,
)
from .transitions.plans import TransitionPlan

if TYPE_CHECKING:
    from .mujoco.verdict import Verdict

__all__ = [
    "GaitClient",
    "GaitInfo",
    "GaitServiceError",
    "GaitServiceInputError",
    "GaitServiceNotFoundError",
    "GaitServiceUnavailableError",
]

MAX_RETRY_WAIT = 10.0  # [s] the longest a single Retry-After is honoured
RETRIED = (503, 504)


@dataclass(frozen=True)
class GaitInfo:
    """A stored optimal gait alpha(v) of (26), as GET /v1/gaits/{speed} returns it."""

    speed: float  # [m/s]
    alpha: np.ndarray  # (4, 7) Bezier coefficients of the desired outputs (15)
    z1_plus: float  # [m]
    z1_minus: float  # [m]
    z2_plus: float  # [m/s]
    period: float  # [s]
    step_length: float  # [m]
    J1: float
    multiplier: float
    status: str
    iterations: int
    margins: dict[str, float]

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GaitInfo:
        return cls(speed=float(d["speed"]), alpha=np.asarray(d["alpha"], dtype=float), z1_plus=float(d["z1_plus"]),
                   z1_minus=float(d["z1_minus"]), z2_plus=_num(d["z2_plus"]), period=_num(d["period"]),
                   step_length=float(d["step_length"]), J1=_num(d["J1"]), multiplier=_num(d["multiplier"]),
                   status=str(d["status"]), iterations=int(d["iterations"]),
                   margins={k: _num(v) for k, v in d["margins"].items()})


def _num(x: Any) -> float:
    """The server sends non-finite numbers as null."""
    return math.nan if x is None else float(x)


_PLAN_NUMBERS = ("J2", "final_orbit_residual", "distance", "duration")
_STEP_NUMBERS = ("z2_plus", "z2_minus", "duration", "effort")


def _nan_to_null(x: Any) -> Any:
    """Non-finite floats to None, which JSON can carry (the server reads them back as NaN)."""
    if isinstance(x, dict):
        return {k: _nan_to_null(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_null(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def _nulls_to_nan(d: dict[str, Any]) -> dict[str, Any]:
    """The plan's computed numbers the server sent as null (not finite) back to NaN."""
    for k in _PLAN_NUMBERS:
        if k in d:
            d[k] = _num(d[k])
    d["J2_parts"] = [_num(x) for x in d.get("J2_parts", [])]
    d["violations"] = {k: _num(v) for k, v in d.get("violations", {}).items()}
    for step in d.get("steps", []):
        for k in _STEP_NUMBERS:
            step[k] = _num(step.get(k))
        step["profile"]["duration"] = _num(step["profile"].get("duration"))
    return d


class GaitClient:
    """Client of the planning service.

    Args:
        base_url: where the service listens.
        timeout: seconds per HTTP request.
        retries: how many times a 503/504 is retried (after the server's Retry-After, at most
            ``MAX_RETRY_WAIT`` s each) before :class:`GaitServiceUnavailableError` is raised.
    """

    def __init__(self, base_url: str = "http://127.0.0.1:8000", *, timeout: float = 10.0, retries: int = 3) -> None:
        import httpx

        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries must be an integer >= 0, got {retries!r}")
        self.base_url = base_url.rstrip("/")
        self.retries = retries
        self._http = httpx.Client(base_url=self.base_url, timeout=timeout)

    # lifecycle
    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> GaitClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # endpoints
    def health(self) -> dict[str, Any]:
        """GET /v1/health: {"status": "ok", "version": ...}."""
        return self._request("GET", "/v1/health")

    def ready(self) -> dict[str, Any]:
        """GET /v1/ready: readiness (``ready``, and the ``reason`` when it is false: the server then answers 503
        with this body, which is returned, not retried or raised), the library version and the plan cache's state."""
        return self._request("GET", "/v1/ready", answer=_readiness)

    def robots(self) -> list[dict[str, Any]]:
        """GET /v1/robots: every robot the service serves (name, structure, torque limits, library, speeds)."""
        return self._request("GET", "/v1/robots")["robots"]

    def library(self, robot: str | None = None) -> dict[str, Any]:
        """GET /v1/library: parameters, settings, grid, max jump, v_f, N, and what each method supports (of
        ``robot``'s library: needed when the service serves several robots)."""
        return self._request("GET", "/v1/library", params=_robot(robot))

    def gait(self, speed: float, robot: str | None = None) -> GaitInfo:
        """GET /v1/gaits/{speed}: the stored optimal gait at a grid speed [m/s]."""
        return GaitInfo.from_dict(self._request("GET", f"/v1/gaits/{float(speed)!r}", params=_robot(robot)))

    def plan(self, v1: float, v2: float, *, steps: int = 3, method: str = "same_surface", chain: str = "equal",
             envelope: tuple[float, float] | None = None, robot: str | None = None,
             from_state: dict[str, Any] | None = None) -> TransitionPlan:
        """POST /v1/plans: the transition plan from O(v1) to O(v2) [m/s] in ``steps`` steps.

        ``envelope``: for method "optimal", the speed envelope (lo, hi) in m/s (default: the library's speed
        range); the plan's ``envelope`` says which was used. ``robot``: which robot (:meth:`robots`), needed
        when the service serves several. ``from_state``: re-plan that plan's steps from a measured post-impact
        state on, ``{"step": k, "z2_plus": x}`` or ``{"step": k, "q": [...], "dq": [...]}`` (docs/control.md,
        "Re-planning after a push")."""
        return TransitionPlan.from_dict(self.plan_json(v1, v2, steps=steps, method=method, chain=chain,
                                                       envelope=envelope, robot=robot, from_state=from_state))

    def plan_json(self, v1: float, v2: float, *, steps: int = 3, method: str = "same_surface", chain: str = "equal",
                  envelope: tuple[float, float] | None = None, robot: str | None = None,
                  from_state: dict[str, Any] | None = None) -> dict[str, Any]:
        """POST /v1/plans as the server's JSON (with its extras: ok, J2_parts, source, ...); nulls become NaN."""
        body: dict[str, Any] = {"v1": v1, "v2": v2, "steps": steps, "method": method, "chain": chain,
                                **_robot(robot)}
        if envelope is not None:  # sent only when given: the default is the server's (the library's range)
            body["envelope"] = list(envelope)
        if from_state is not None:
            body["from_state"] = {k: (list(map(float, v)) if k in ("q", "dq") else v) for k, v in from_state.items()}
        return _nulls_to_nan(self._request("POST", "/v1/plans", json=body))

    def compare(self, v1: float, v2: float, steps: int = 3, robot: str | None = None) -> dict[str, Any]:
        """POST /v1/compare: every method side by side with the seed's improvement percentages."""
        return self._request("POST", "/v1/compare",
                             json={"v1": v1, "v2": v2, "steps": steps, **_robot(robot)})

    def validate(self, plan: TransitionPlan | dict[str, Any], steps: int = 4) -> Verdict:
        """POST /v1/plans/validate: the plan's N + 2 steps and ``steps`` more of its final orbit walked in MuJoCo,
        as a :class:`gaitlib.mujoco.Verdict` (which needs the extra ``gaitlib[mujoco]`` on this side; without it
        use :meth:`validate_json`). A plan that falls is a verdict with ``fell``, not an error."""
        from .mujoco.verdict import Verdict

        return Verdict.from_dict(self.validate_json(plan, steps))

    def validate_json(self, plan: TransitionPlan | dict[str, Any], steps: int = 4) -> dict[str, Any]:
        """POST /v1/plans/validate as the server's JSON (with passed, failures, summary); nulls become NaN."""
        body = {"plan": _nan_to_null(plan.to_dict() if isinstance(plan, TransitionPlan) else plan), "steps": steps}
        verdict = self._request("POST", "/v1/plans/validate", json=body)
        verdict["steps"] = [{k: math.nan if v is None else v for k, v in s.items()} for s in verdict["steps"]]
        return verdict

    # transport
    def _request(self, method: str, path: str, *, answer: Any = None, **kwargs: Any) -> Any:
        """The JSON of a successful answer (503/504 retried); ``answer(response)``, if given, may return the body
        of any other response to return as it is (None: handled as usual)."""
        import httpx

        for attempt in range(self.retries + 1):
            try:
                r = self._http.request(method, path, **kwargs)
            except httpx.HTTPError as exc:
                raise GaitServiceUnavailableError(f"no answer from {self.base_url}{path}: {exc}", status_code=0
                                                  ) from exc
            body = answer(r) if answer is not None else None
            if body is not None:
                return body
            if r.status_code in RETRIED and attempt < self.retries:
                time.sleep(_retry_after(r.headers.get("Retry-After")))
                continue
            if r.is_success:
                return r.json()
            raise _error(r)
        raise AssertionError("unreachable")  # the last attempt returns or raises


def _robot(robot: str | None) -> dict[str, str]:
    """The ``robot`` of a request, sent only when given (the default is the service's only robot)."""
    return {} if robot is None else {"robot": robot}


def _readiness(r: Any) -> dict[str, Any] | None:
    """The body of a /v1/ready that says the service is not ready (503 with ``ready`` false), else None."""
    if r.status_code != 503:
        return None
    try:
        body = r.json()
    except ValueError:
        return None
    return body if isinstance(body, dict) and body.get("ready") is False else None


def _retry_after(header: str | None) -> float:
    try:
        wait = float(header) if header is not None else 1.0
    except ValueError:
        wait = 1.0
    return min(max(wait, 0.0), MAX_RETRY_WAIT) if math.isfinite(wait) else 1.0


def _error(r: Any) -> GaitServiceError:
    try:
        body = r.json()
        message, errors = str(body.get("detail", r.text)), list(body.get("errors", []))
    except (ValueError, AttributeError):
        message, errors = r.text or r.reason_phrase, []
    code = r.status_code
    if code in (400, 413, 415, 422):
        cls: type[GaitServiceError] = GaitServiceInputError
    elif code == 404:
        cls = GaitServiceNotFoundError
    elif code in RETRIED:
        cls = GaitServiceUnavailableError
    else:
        cls = GaitServiceError
    return cls(message, status_code=code, errors=errors)
