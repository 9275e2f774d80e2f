"""Project exceptions.

Every error a user can trigger subclasses both :class:`GaitlibError` and the matching builtin, so that
``except ValueError`` keeps working for callers who do not know this package.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "GaitlibError",
    "InvalidInputError",
    "SolverFailedError",
    "check_finite_positive",
    "check_range",
    "check_array",
]


class GaitlibError(Exception):
    """Base class of every error raised by gaitlib."""


class InvalidInputError(GaitlibError, ValueError):
    """An argument is outside its allowed range, has the wrong shape or is not finite."""


class SolverFailedError(GaitlibError, RuntimeError):
    """A numerical solve failed; ``status`` is the solver's own word and ``result`` the failed result."""

    def __init__(self, message: str, *, status: str, result: Any = None) -> None:
        super().__init__(f"{message} (solver status: {status})")
        self.status = status
        self.result = result


def check_finite_positive(name: str, value: Any) -> float:
    """Return ``value`` as a float or raise :class:`InvalidInputError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a finite number > 0, got {value!r}") from None
    if not (x > 0.0 and x < float("inf")):
        raise InvalidInputError(f"{name} must be a finite number > 0, got {value!r}")
    return x


def check_range(name: str, value: Any, low: float, high: float, unit: str = "") -> float:
    """Return ``value`` as a float if ``low <= value <= high``, else raise naming the range."""
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be a number in [{low:g}, {high:g}]{unit}, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"{name} must be a number in [{low:g}, {high:g}]{unit}, got {value!r}"
        ) from None
    if not (low <= x <= high):  # also false for NaN
        raise InvalidInputError(f"{name} must be in [{low:g}, {high:g}]{unit}, got {value!r}")
    return x


def check_array(name: str, value: Any, shape: tuple[int, ...]) -> Any:
    """Return ``value`` as a finite float64 array of ``shape`` or raise :class:`InvalidInputError`."""
    import numpy as np

    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a numeric array of shape {shape}, got {value!r}") from None
    if a.shape != shape:
        raise InvalidInputError(f"{name} must have shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{name} must be finite, got {a.tolist()}")
    return a
