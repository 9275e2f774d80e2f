"""What every schema of the HTTP boundary shares: the request field types and bounds, and :func:`plain`
(responses carry plain floats and lists; a number that is not finite is sent as ``null``)."""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator, ConfigDict, Field

from gaitlib.limits import MAX_STEPS

__all__ = ["Num", "Row7", "Alpha", "RequestSpeed", "RequestEnvelope", "RequestSteps", "ENVELOPE_RULE",
           "MIN_ENVELOPE_SPEED", "STRICT", "integral", "plain"]



Num = float | None  # a computed number; null when it is not finite
Row7 = Annotated[list[float], Field(min_length=7, max_length=7)]
Alpha = Annotated[list[Row7], Field(min_length=4, max_length=5,
                                    description="Bezier coefficients of the desired outputs (15), one row of 7 per "
                                                "output: 4 x 7 for a robot without a torso (swing foot, stance "
                                                "knee, hip, swing knee), 5 x 7 with one (swing foot, stance knee, "
                                                "torso pitch, swing hip, swing knee) [rad]")]
RequestSpeed = Annotated[float, Field(allow_inf_nan=False, description="[m/s], inside the library's speed range "
                                                                       "(GET /v1/library: speed_range)")]


def integral(value: Any) -> Any:
    """A JSON number with no fractional part (4.0) is an integer, as JSON Schema's "integer" says; anything else
    is left to the strict integer check (4.5, "4", true and NaN stay refused)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


# speeds are keys rounded to a micrometre per second (gaitlib.library.format.speed_key): the smallest envelope speed
# the planner can take is 1e-6 m/s (a smaller one rounds to 0), and that is the bound the schema states
MIN_ENVELOPE_SPEED = 1e-6  # [m/s]
EnvelopeSpeed = Annotated[float, Field(ge=MIN_ENVELOPE_SPEED, allow_inf_nan=False,
                                       description="[m/s], finite and at least 1e-6 (speeds are rounded to a "
                                                   "micrometre per second)")]
RequestEnvelope = Annotated[list[EnvelopeSpeed], Field(min_length=2, max_length=2)]
ENVELOPE_RULE = "two finite speeds [lo, hi] with 0 < lo < hi m/s, holding v1 and v2, with method optimal only"

# the bounds annotate the integer itself, before the BeforeValidator wraps it: so they are JSON Schema's minimum
# and maximum in the OpenAPI schema (placed after the validator they were dumped as pydantic's own ge / le)
RequestSteps = Annotated[int, Field(ge=1, le=MAX_STEPS), BeforeValidator(integral),
                         Field(description="N, the number of transition steps (at most the service's max_steps); 4 "
                                           "and 4.0 are the same")]


def plain(x: Any) -> Any:
    """``x`` as JSON-able plain data: numpy scalars and arrays to floats and lists, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x




STRICT = ConfigDict(extra="forbid", strict=True)  # request bodies: no unknown field, no coercion
