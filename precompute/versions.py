"""The library directory's versions as the job sees them: one writing job at a time (an advisory lock), the
leftovers of a publish that was killed, the current version if it is of this spec and code, old versions pruned."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from gaitlib.errors import LibraryError
from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import OrbitLibrary, resolve_version

from .errors import JobLockedError

__all__ = ["library_lock", "remove_stale_partials", "current_version_of", "prune_versions", "LOCK_NAME"]

log = logging.getLogger("precompute.job")

LOCK_NAME = ".precompute.lock"  # in the library directory: one writing job at a time


@contextlib.contextmanager
def library_lock(out: Path) -> Iterator[None]:
    """One writer per library directory (an advisory flock; the kernel drops it if the job is killed)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            holder = path.read_text().strip() or "?"
            raise JobLockedError(f"another precompute job (pid {holder}) is writing to {out}; wait for it or "
                                 f"use another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        os.close(fd)  # releases the lock


def remove_stale_partials(out: Path) -> None:
    """Leftovers of a publish that was killed half-way (never visible to readers: ``current`` did not move)."""
    versions = out / "versions"
    if not versions.is_dir():
        return
    for p in versions.glob(".*.partial"):
        log.warning("removing %s, left by a publish that was interrupted", p)
        shutil.rmtree(p, ignore_errors=True)


def current_version_of(out: Path, spec: LibrarySpec) -> Path | None:
    """The current version at ``out`` if it was made from ``spec`` with this code and verifies, else None."""
    if not (out / "current").exists():
        return None
    try:
        version = OrbitLibrary.open(out).path
    except LibraryError as exc:
        log.warning("the current version at %s cannot be used (%s): building a new one", out, exc)
        return None
    return out / "versions" / version.name if version.name.endswith(f"-{spec.key()}") else None


def prune_versions(out: Path, keep: int) -> list[Path]:
    """Remove the oldest versions at ``out`` beyond the newest ``keep``; the current one is never removed.

    A reader that still has a removed version open loses it: keep at least 2 where readers may hold the
    previous version while a new one is published."""
    current = resolve_version(out).resolve() if (out / "current").exists() else None
    versions = sorted(p for p in (out / "versions").iterdir() if p.is_dir() and not p.name.startswith("."))
    removed = []
    for old in versions[: max(0, len(versions) - keep)]:
        if old.resolve() == current:
            continue
        log.info("removing old version %s (--keep %d)", old.name, keep)
        shutil.rmtree(old)
        removed.append(old)
    return removed
