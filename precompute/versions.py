"""The library directory's versions as the job sees them (:class:`gaitlib.library.root.LibraryRoot` owns the
layout, its stale partial versions and pruning): one writing job at a time, and the current version if it is of
this spec and code."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from pathlib import Path

from gaitlib.errors import LibraryError, LibraryLockedError
from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.root import LibraryRoot

from .errors import JobLockedError

__all__ = ["library_lock", "current_version_of", "LOCK_NAME"]

log = logging.getLogger("precompute.job")

LOCK_NAME = LibraryRoot.LOCK  # in the library directory: one writing job at a time


@contextlib.contextmanager
def library_lock(out: Path) -> Iterator[None]:
    """One writer per library directory (:meth:`LibraryRoot.lock`); JobLockedError if another job holds it."""
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(LibraryRoot(out).lock())
        except LibraryLockedError as exc:
            raise JobLockedError(str(exc)) from None
        yield


def current_version_of(out: Path, spec: LibrarySpec) -> Path | None:
    """The current version at ``out`` if it was made from ``spec`` with this code and verifies, else None."""
    root = LibraryRoot(out)
    if not root.has_current():
        return None
    try:
        version = OrbitLibrary.open(out).path
    except LibraryError as exc:
        log.warning("the current version at %s cannot be used (%s): building a new one", out, exc)
        return None
    return root.versions_dir / version.name if version.name.endswith(f"-{spec.key()}") else None
