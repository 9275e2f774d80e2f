"""What the package accepts, in one place: the speed ranges, the step cap, the paper's fixed speed v_f, the
plan methods, and the validators of speeds and step counts.

Every validator raises :class:`~gaitlib.errors.InvalidInputError` whose message starts with the field's
name and names the allowed range and the value given (the service maps the first word to the field).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "SPEED_RANGE",
    "DEFAULT_SPEED_RANGE",
    "V_F",
    "MAX_STEPS",
    "MAX_JUMP_RANGE",
    "Method",
    "Chain",
    "METHODS",
    "CHAINS",
    "PlanRequest",
    "MeasuredState",
    "parse_state",
    "SPEED_MATCH",
    "check_speed",
    "check_speeds",
    "check_steps",
    "check_choice",
]

SPEED_RANGE = (0.01, 2.0)  # [m/s] speeds (26) and a library's grid accept
DEFAULT_SPEED_RANGE = (0.15, 0.30)  # [m/s] the speeds the default problem is validated for (Table I's range)
V_F = 0.30  # [m/s] the seed's fixed speed v_f: the surface of Fig. 2, of the ramp u1 and of the profiles u2
MAX_STEPS = 10  # transition steps N a plan (and a library's same-surface entries) may have
MAX_JUMP_RANGE = (0.0, 10.0)  # [m/s] a library's max jump between connected speeds: the open interval


class Method(StrEnum):  # the one definition of the method names: planner, library, service and compare
    """How a transition is planned: ramp (u1), same_surface (u2, (29)), connecting (u3, chained (30)), best (the
    least J2 of those and of the stored optimal plan) or optimal (the whole transition as one NLP)."""

    RAMP = "ramp"  # u1: v_d ramps from v1 to v2 on PZ_alpha(v_f)
    SAME_SURFACE = "same_surface"  # u2: v_d optimised by (29) on PZ_alpha(v_f)
    CONNECTING = "connecting"  # u3: connecting surfaces (30) chained through intermediate speeds
    BEST = "best"  # the least J2 of u1, u2, u3 (and of the stored optimal transition)
    OPTIMAL = "optimal"  # the whole transition optimised as one NLP


class Chain(StrEnum):
    """How a connecting plan picks its intermediate speeds: equally spaced (equal) or the grid chain of least J2
    (best)."""

    EQUAL = "equal"  # equally spaced, as in the seed
    BEST = "best"  # the grid chain of least J2


METHODS = tuple(Method)
CHAINS = tuple(Chain)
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


@dataclass(frozen=True)
class PlanRequest:
    """One plan request, parsed once (:meth:`gaitlib.planner.Planner.request`): speeds as grid keys [m/s], the
    step count checked, the method and chain as their enums, v_f and the envelope resolved (the envelope is
    [lo, hi] for method optimal, its default filled in, and None for every other method)."""

    v1: float
    v2: float
    steps: int
    method: Method
    chain: Chain
    v_f: float
    envelope: tuple[float, float] | None
    from_state: MeasuredState | None = None  # a re-plan of this request's plan from a measured state

    @property
    def key(self) -> tuple[Any, ...]:
        """What makes two requests the same plan: the chain matters only to plans that chain connecting surfaces
        (connecting, best), v_f only to plans on PZ_alpha(v_f) (ramp, same_surface, best); a re-plan is keyed by
        its measured state too."""
        chain = self.chain if self.method in (Method.CONNECTING, Method.BEST) else Chain.EQUAL
        v_f = self.v_f if self.method in (Method.RAMP, Method.SAME_SURFACE, Method.BEST) else 0.0
        return (self.v1, self.v2, self.steps, str(self.method), str(chain), v_f, self.envelope, self.from_state)

    @property
    def solve_steps(self) -> int:
        """The transition steps the plan's solve has: N, or for a re-plan from step k the N - k + 1 left."""
        return self.steps if self.from_state is None else self.steps - self.from_state.step + 1


@dataclass(frozen=True)
class MeasuredState:
    """The robot's state measured just after the impact that begins step ``step`` of a plan (the index of
    :attr:`gaitlib.control.ControllerState.step`: 0 the initial-orbit step, 1..N the transition steps), from
    which the rest of the plan is planned again (:meth:`gaitlib.planner.Planner.replan`).

    Either the post-impact hip speed ``z2_plus`` (12) [m/s], or the full post-impact pinned state ``q`` [rad]
    and ``dq`` [rad/s] in the new stance leg's coordinates (nq each), which is projected onto the step's surface
    (:func:`gaitlib.transitions.replan.project_state`)."""

    step: int
    z2_plus: float | None = None
    q: tuple[float, ...] | None = None
    dq: tuple[float, ...] | None = None


def _numbers(name: str, value: Any) -> tuple[float, ...]:
    try:
        x = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a list of finite numbers, got {value!r}") from None
    if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x)) or isinstance(value, (str, bytes)):
        raise InvalidInputError(f"{name} must be a non-empty list of finite numbers, got {value!r}")
    return tuple(float(v) for v in x)


def parse_state(value: Any, steps: int, *, nq: int) -> MeasuredState:
    """A measured state as given (a :class:`MeasuredState`, or a dict ``{"step": k, "z2_plus": x}`` or
    ``{"step": k, "q": [...], "dq": [...]}``), checked: the step in [1, ``steps``] (a transition step begins
    there, so at least one is left to re-plan), z2+ a finite number > 0 [m/s], q and dq ``nq`` finite numbers.

    Raises:
        InvalidInputError: naming the field (``from_state.step``, ...), the allowed values and the value given.
    """
    if isinstance(value, MeasuredState):
        value = {k: v for k, v in dataclasses.asdict(value).items() if v is not None}
    if not isinstance(value, dict):
        raise InvalidInputError(f"from_state must be {{step, z2_plus}} or {{step, q, dq}}, got {value!r}")
    extra = sorted(set(value) - {"step", "z2_plus", "q", "dq"})
    if extra:
        raise InvalidInputError(f"from_state takes step and z2_plus, or step, q and dq; got also {extra}")
    step = value.get("step")
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or not 1 <= int(step) <= steps:
        raise InvalidInputError(f"from_state.step must be an integer in [1, {steps}] (the transition step the "
                                f"measured impact begins, of the plan's N = {steps}), got {step!r}")
    has_z2, has_q = value.get("z2_plus") is not None, value.get("q") is not None or value.get("dq") is not None
    if has_z2 == has_q:
        raise InvalidInputError("from_state must give either z2_plus or both q and dq, got "
                                f"{sorted(k for k in value if value[k] is not None and k != 'step')}")
    if has_z2:
        z2 = value["z2_plus"]
        if isinstance(z2, bool) or not isinstance(z2, (int, float, np.floating)) or not (
                math.isfinite(z2) and z2 > 0.0):
            raise InvalidInputError(f"from_state.z2_plus must be a finite hip speed > 0 m/s, got {z2!r}")
        return MeasuredState(step=int(step), z2_plus=float(z2))
    q, dq = _numbers("from_state.q", value.get("q")), _numbers("from_state.dq", value.get("dq"))
    for name, x in (("from_state.q", q), ("from_state.dq", dq)):
        if len(x) != nq:
            raise InvalidInputError(f"{name} must have the robot's nq = {nq} entries, got {len(x)}")
    return MeasuredState(step=int(step), q=q, dq=dq)


def check_choice(name: str, value: Any, choices: type[StrEnum]) -> Any:
    """``value`` as the member of the enum ``choices`` it names.

    Raises:
        InvalidInputError: naming the choices and the value given.
    """
    try:
        return choices(value)
    except ValueError:
        raise InvalidInputError(f"{name} must be one of {', '.join(choices)}, got {value!r}") from None
