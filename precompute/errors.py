"""Errors of the precompute job (they subclass gaitlib's library error and the matching builtin)."""

from __future__ import annotations

from gaitlib.errors import LibraryError, LibraryLockedError

__all__ = ["JobError", "JobLockedError"]


class JobError(LibraryError, RuntimeError):
    """The job cannot run: the cluster is unreachable, its workers run other code, a task misbehaved."""


class JobLockedError(JobError, LibraryLockedError):
    """Another job is writing to the same library directory."""
