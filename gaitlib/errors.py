"""Project exceptions, all in one place.

Every error a user can trigger subclasses both :class:`GaitlibError` and the matching builtin, so that
``except ValueError`` keeps working for callers who do not know this package.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "GaitlibError",
    "InvalidInputError",
    "SolverFailedError",
    "OrbitNotFoundError",
    "GaitOptimizationError",
    "TransitionError",
    "SimulationError",
    "LibraryError",
    "LibraryCorruptError",
    "LibraryMismatchError",
    "LibraryLockedError",
    "EntryNotFoundError",
    "GaitServiceError",
    "GaitServiceInputError",
    "GaitServiceNotFoundError",
    "GaitServiceUnavailableError",
    "check_finite_positive",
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
        self.message = message
        self.status = status
        self.result = result

    def __reduce__(self) -> tuple[Any, ...]:  # keyword-only arguments: pickled (across processes) by name
        return _rebuild, (type(self), (self.message,), {"status": self.status, "result": self.result})


class OrbitNotFoundError(GaitlibError, ValueError):
    """No periodic orbit of (22)/(24) exists on the surface for the requested speed."""


class GaitOptimizationError(SolverFailedError):
    """(26) did not produce a gait that passes its own checks; ``result`` is the
    :class:`~gaitlib.optimization.gait.GaitSolution`."""


class TransitionError(SolverFailedError):
    """A transition problem failed; ``result`` carries what was found."""


class SimulationError(GaitlibError, RuntimeError):
    """The full-order integration failed (the integrator's own message says why)."""


class LibraryError(GaitlibError):
    """Base class of orbit-library errors."""


class LibraryCorruptError(LibraryError, ValueError):
    """The library's bytes do not match their checksums, or its metadata is unreadable."""


class LibraryMismatchError(LibraryError, ValueError):
    """The library was made for other parameters, settings or a different schema."""


class LibraryLockedError(LibraryError, RuntimeError):
    """Another process holds the library directory's writer lock (:meth:`gaitlib.library.root.LibraryRoot.lock`)."""


class EntryNotFoundError(LibraryError, KeyError):
    """No stored entry for the requested speed or pair."""


class GaitServiceError(GaitlibError):
    """The service answered with an error (or could not be reached: ``status_code`` 0).

    Attributes:
        status_code: the HTTP status (0 if there was no answer).
        message: the server's ``detail`` (or the transport error).
        errors: the server's per-field errors, if any.
    """

    def __init__(self, message: str, *, status_code: int, errors: list[dict[str, Any]] | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.status_code = status_code
        self.errors = errors or []

    def __reduce__(self) -> tuple[Any, ...]:
        return _rebuild, (type(self), (self.message,), {"status_code": self.status_code, "errors": self.errors})

    def __str__(self) -> str:
        return f"{self.message} (HTTP {self.status_code})" if self.status_code else self.message


class GaitServiceInputError(GaitServiceError, ValueError):
    """400 / 413 / 415 / 422: the request was refused; the message names the field, the allowed range and the value."""


class GaitServiceNotFoundError(GaitServiceError, KeyError):
    """404: not in the library (a gait off the grid; the message names the nearest grid speeds)."""

    __str__ = GaitServiceError.__str__  # not KeyError's repr


class GaitServiceUnavailableError(GaitServiceError, RuntimeError):
    """503 / 504 after the retries, or no answer at all."""


def check_finite_positive(name: str, value: Any) -> float:
    """Return ``value`` as a float or raise :class:`InvalidInputError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a finite number > 0, got {value!r}") from None
    if not (x > 0.0 and x < float("inf")):
        raise InvalidInputError(f"{name} must be a finite number > 0, got {value!r}")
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


def _rebuild(cls: type[Exception], args: tuple[Any, ...], kwargs: dict[str, Any]) -> Exception:
    """An error with keyword-only arguments, unpickled (its ``__reduce__``)."""
    return cls(*args, **kwargs)
