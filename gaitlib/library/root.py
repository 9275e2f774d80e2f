"""A library directory: its published versions, the ``current`` link readers follow, the staging of the job that
writes it, and the lock that makes that job the only writer.

Layout (one writer, any number of readers)::

    ROOT/
      current -> versions/<stamp>-<spec key>     the version readers open (a symlink, switched atomically)
      versions/<stamp>-<spec key>/               published versions, each complete and checksummed (Zarr v3)
      versions/.<stamp>-<spec key>.partial/      a version being written (readers never look here)
      staging/<spec key>/                        the job's solved entries, one verified JSON file each
      .precompute.lock                           the writing job's advisory lock (its pid inside)

A bare version directory (its own ``zarr.json``, no ``current``) is a library too: readers open it as it is.
:class:`LibraryRoot` is the one place these names are spelled; the writer, the reader, the precompute job and the
service all go through it.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import fcntl
import logging
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from ..errors import LibraryError, LibraryLockedError
from .format import ROOT_METADATA

__all__ = ["LibraryRoot"]

log = logging.getLogger(__name__)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(directory: Path) -> None:
    for path in sorted(directory.rglob("*"), reverse=True):
        if path.is_file():
            with open(path, "rb") as f:
                os.fsync(f.fileno())
        elif path.is_dir():
            _fsync_dir(path)
    _fsync_dir(directory)


class LibraryRoot:
    """The directory ``path`` of an orbit library (see the module docstring for its layout)."""

    CURRENT = "current"
    VERSIONS = "versions"
    STAGING = "staging"
    LOCK = ".precompute.lock"
    MANIFEST = ROOT_METADATA  # a version's root metadata: a bare version directory is a library by itself
    PARTIAL = ".partial"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"LibraryRoot({str(self.path)!r})"

    # ------------------------------------------------------------------------------------------- the layout
    @property
    def current(self) -> Path:
        """The ``current`` link (it may not exist)."""
        return self.path / self.CURRENT

    @property
    def versions_dir(self) -> Path:
        return self.path / self.VERSIONS

    @property
    def staging_dir(self) -> Path:
        return self.path / self.STAGING

    def has_current(self) -> bool:
        """A version is published here (``current`` resolves)."""
        return self.current.exists()

    def is_library(self) -> bool:
        """A published library or a bare version directory."""
        return self.has_current() or (self.path / self.MANIFEST).exists()

    def resolve(self) -> Path:
        """The version directory a reader opens: what ``current`` points at, else the directory itself if it is a
        bare version. LibraryError if it is neither."""
        if self.has_current():
            return self.current.resolve()
        if (self.path / self.MANIFEST).exists():
            return self.path
        raise LibraryError(f"no orbit library at {self.path} (neither {self.current} nor "
                           f"{self.path / self.MANIFEST} exists)")

    def current_version(self) -> Path | None:
        """The published version ``current`` points at, as ``versions/<id>`` (None if nothing is published)."""
        return self.versions_dir / self.current.resolve().name if self.has_current() else None

    def versions(self) -> list[Path]:
        """The published versions, oldest first (their names start with the time they were written)."""
        if not self.versions_dir.is_dir():
            return []
        return sorted(p for p in self.versions_dir.iterdir() if p.is_dir() and not p.name.startswith("."))

    def staging_of(self, spec_key: str) -> Path:
        """Where the job of the spec with key ``spec_key`` stages its entries."""
        return self.staging_dir / spec_key

    # ------------------------------------------------------------------------------------- the one writer
    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the directory's writer lock for the block (an advisory flock, released by the kernel if the
        process dies). LibraryLockedError, naming the holder's pid, if another process holds it."""
        self.path.mkdir(parents=True, exist_ok=True)
        path = self.path / self.LOCK
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                holder = path.read_text().strip() or "?"
                raise LibraryLockedError(f"another precompute job (pid {holder}) is writing to {self.path}; wait "
                                         f"for it or use another --out") from None
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            yield
        finally:
            os.close(fd)  # releases the lock

    def partial_version(self, spec_key: str) -> Path:
        """A new version's directory while it is written, ``versions/.<stamp>-<spec key>.partial`` (absent)."""
        self.versions_dir.mkdir(parents=True, exist_ok=True)
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S%fZ")
        tmp = self.versions_dir / f".{stamp}-{spec_key}{self.PARTIAL}"
        if tmp.exists():
            shutil.rmtree(tmp)
        return tmp

    def install(self, tmp: Path) -> Path:
        """Publish the complete version written at ``tmp`` (:meth:`partial_version`): sync it to disk, move it to
        ``versions/<id>`` and switch ``current`` to it atomically (readers of the previous version keep it)."""
        version = tmp.name.removeprefix(".").removesuffix(self.PARTIAL)
        _fsync_tree(tmp)  # the version's bytes are on disk before anything points at them
        final = self.versions_dir / version
        os.replace(tmp, final)
        _fsync_dir(self.versions_dir)
        link_tmp = self.path / f".{self.CURRENT}.tmp"
        link_tmp.unlink(missing_ok=True)
        os.symlink(Path(self.VERSIONS) / version, link_tmp)
        os.replace(link_tmp, self.current)
        _fsync_dir(self.path)
        log.info("published orbit library version %s at %s", version, self.path)
        return final

    def remove_stale_partials(self) -> list[Path]:
        """Remove what a publish killed half-way left (never visible to readers: ``current`` did not move)."""
        if not self.versions_dir.is_dir():
            return []
        stale = sorted(self.versions_dir.glob(f".*{self.PARTIAL}"))
        for p in stale:
            log.warning("removing %s, left by a publish that was interrupted", p)
            shutil.rmtree(p, ignore_errors=True)
        return stale

    def prune(self, keep: int) -> list[Path]:
        """Remove the oldest versions beyond the newest ``keep``; the current one is never removed.

        A reader that still has a removed version open loses it: keep at least 2 where readers may hold the
        previous version while a new one is published."""
        if keep < 1:
            raise ValueError(f"keep must be >= 1 (the current version always stays), got {keep}")
        current = self.current.resolve() if self.has_current() else None
        versions = self.versions()
        removed = []
        for old in versions[: max(0, len(versions) - keep)]:
            if old.resolve() == current:
                continue
            log.info("removing old version %s (keep %d)", old.name, keep)
            shutil.rmtree(old)
            removed.append(old)
        return removed
