"""What the package accepts, in one place: the speed ranges, the step cap, the paper's fixed speed v_f, the
plan methods, and the validators of speeds and step counts.

Every validator raises :class:`~gaitlib.errors.InvalidInputError` whose message starts with the field's
name and names the allowed range and the value given (the service maps the first word to the field).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "SPEED_RANGE",
    "DEFAULT_SPEED_RANGE",
    "V_F",
    "MAX_STEPS",
    "MAX_JUMP_RANGE",
    "METHODS",
    "CHAINS",
    "SPEED_MATCH",
    "check_speed",
    "check_speeds",
    "check_steps",
]

SPEED_RANGE = (0.01, 2.0)  # [m/s] speeds (26) and a library's grid accept
DEFAULT_SPEED_RANGE = (0.15, 0.30)  # [m/s] the speeds the default problem is validated for (Table I's range)
V_F = 0.30  # [m/s] the seed's fixed speed v_f: the surface of Fig. 2, of the ramp u1 and of the profiles u2
MAX_STEPS = 10  # transition steps N a plan (and a library's same-surface entries) may have
MAX_JUMP_RANGE = (0.0, 10.0)  # [m/s] a library's max jump between connected speeds: the open interval
# u1, u2 (29), u3 (30), the least J2 of those three, and the whole transition optimised as one NLP
METHODS = ("ramp", "same_surface", "connecting", "best", "optimal")
CHAINS = ("equal", "best")  # how a connecting plan picks its intermediate speeds
SPEED_MATCH = 1e-9  # [m/s] two speeds closer than this are the same speed


def check_speed(name: str, value: Any, speed_range: tuple[float, float] = SPEED_RANGE, *, where: str = "",
                tol: float = 0.0) -> float:
    """``value`` as a float if it is a number in ``speed_range`` (widened by ``tol``) [m/s].

    Args:
        name: the field's name, the first word of the message.
        value: what was given (a bool is not a speed; NaN is outside every range).
        speed_range: (lo, hi) [m/s].
        where: what the range is, appended to it in the message (e.g. " (the library's speed range)").
        tol: slack on both ends [m/s] (for speeds that are grid keys rounded to 1e-6).

    Raises:
        InvalidInputError: not a number, or outside the range.
    """
    lo, hi = speed_range
    allowed = f"[{lo:g}, {hi:g}] m/s{where}"
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be a number in {allowed}, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number in {allowed}, got {value!r}") from None
    if not (lo - tol <= x <= hi + tol):  # also false for NaN
        raise InvalidInputError(f"{name} must be in {allowed}, got {value!r}")
    return x


def check_speeds(name: str, speeds: Any, speed_range: tuple[float, float] = SPEED_RANGE) -> np.ndarray:
    """``speeds`` as a sorted 1-D float array: every speed finite, in ``speed_range``, none twice.

    Raises:
        InvalidInputError: naming ``name``, the range and the offending values.
    """
    lo, hi = speed_range
    try:
        v = np.atleast_1d(np.asarray(speeds, dtype=float))
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"{name} must be a sequence of numbers in [{lo:g}, {hi:g}] m/s, got {speeds!r}"
        ) from None
    if v.ndim != 1 or v.size == 0:
        raise InvalidInputError(f"{name} must be a non-empty 1-D sequence of speeds [m/s], got {speeds!r}")
    bad = [float(x) for x in v if not (lo <= x <= hi)]  # also catches NaN
    if bad:
        raise InvalidInputError(f"{name} must be finite and in [{lo:g}, {hi:g}] m/s, got {bad}")
    v = np.sort(v)
    dup = v[1:][np.diff(v) < SPEED_MATCH]
    if dup.size:
        raise InvalidInputError(f"{name} must not repeat a speed, got {dup.tolist()} more than once")
    return v


def check_steps(steps: Any, max_steps: int = MAX_STEPS, *, where: str = "") -> int:
    """``steps`` as an int if it is an integer in [1, ``max_steps``] (a bool is not a step count).

    Raises:
        InvalidInputError: naming the range (and ``where`` it comes from) and the value given.
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 1 <= int(steps) <= max_steps:
        raise InvalidInputError(f"steps must be an integer in [1, {max_steps}]{where}, got {steps!r}")
    return int(steps)
