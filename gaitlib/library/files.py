"""A library version's files: each read once, hashed against the version's manifest, and what the reader decodes
from them (:class:`VersionFiles`, :class:`LazyArrays`).

What the reader serves is decoded from the very bytes whose SHA-256 was taken, so what the manifest checks is what
is served. Opened eagerly (the default) every file's bytes are held and every array is decoded at once; opened
lazily (``OrbitLibrary.open(..., lazy=True)``) every file is still read and hashed at open, but only the metadata's
bytes are held: each chunk file stays open (one descriptor) and an array is read again, checked against the hash
taken at open, and decoded when it is first asked for. A version removed from disk after it was opened is still
served whole (its files stay open), and a chunk changed in place after the open is refused, naming it.
"""

from __future__ import annotations

import hashlib
import os
import stat
import threading
import weakref
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LibraryCorruptError
from .format import ROOT_METADATA

__all__ = ["FileStamp", "VersionFiles", "LazyArrays", "read_version_files", "stamp_version_files", "manifest_of",
           "file_manifest", "METADATA_NAME", "is_metadata", "files_by_array", "read_only_store",
           "decode_array"]

METADATA_NAME = "zarr.json"  # the name of every Zarr v3 node's metadata file (the root's is ROOT_METADATA)


#: A file's identity and state when it was read: (device, inode, size, mtime_ns, ctime_ns).
FileStamp = tuple[int, int, int, int, int]


def _stamp(st: os.stat_result) -> FileStamp:
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns


def _refuse_entry(directory: Path, rel: str, mode: int) -> LibraryCorruptError:
    path = directory / rel
    if stat.S_ISLNK(mode):
        try:
            target = os.readlink(path)
        except OSError:
            target = "?"
        return LibraryCorruptError(
            f"{directory} holds a symbolic link, {rel} -> {target}: a library version must consist of regular files "
            "and folders only (a link would serve bytes that the version's manifest does not cover); replace the "
            "link by a copy of what it points to and rebuild the library, or use a good copy")
    return LibraryCorruptError(f"{directory} holds {rel}, which is neither a regular file nor a folder: a library "
                               "version must consist of regular files and folders only")


def _walk(directory: Path) -> list[tuple[str, os.DirEntry[str]]]:
    """Every regular file below ``directory`` (relative posix path, its entry), sorted; links are not followed.

    Raises:
        LibraryCorruptError: a symbolic link (to a file or a folder) or any other kind of entry, naming it.
        FileNotFoundError: ``directory`` is gone.
    """
    files: list[tuple[str, os.DirEntry[str]]] = []
    todo = [""]
    while todo:
        prefix = todo.pop()
        with os.scandir(directory / prefix if prefix else directory) as entries:
            for entry in entries:
                rel = f"{prefix}{entry.name}"
                mode = entry.stat(follow_symlinks=False).st_mode
                if stat.S_ISDIR(mode):
                    todo.append(f"{rel}/")
                elif stat.S_ISREG(mode):
                    files.append((rel, entry))
                else:
                    raise _refuse_entry(directory, rel, mode)
    return sorted(files, key=lambda f: f[0])


def _close_all(fds: dict[str, int]) -> None:
    for fd in fds.values():
        try:
            os.close(fd)
        except OSError:
            pass
    fds.clear()


class VersionFiles:
    """Every file of a version directory, each read once and hashed, by relative posix path.

    ``keep`` selects the files whose bytes are held (default: every file); the others stay open, one read-only
    descriptor each, and :meth:`read` reads them again and checks them against the hash taken here. A symbolic
    link anywhere inside (to a file or a folder, inside the version or out of it) is refused, and so is anything
    that is not a regular file or a folder (the root directory itself may be reached through links).

    Attributes:
        contents: the held bytes. digests: the SHA-256 of every file. stamps: every file's stamp when it was read.

    Raises:
        LibraryCorruptError: a link or another kind of entry, naming it. FileNotFoundError: nothing at ``directory``.
    """

    def __init__(self, directory: Path, keep: Callable[[str], bool] | None = None) -> None:
        self.directory = directory
        self.contents: dict[str, bytes] = {}
        self.digests: dict[str, str] = {}
        self.stamps: dict[str, FileStamp] = {}
        self._fds: dict[str, int] = {}
        self._finalizer = weakref.finalize(self, _close_all, self._fds)
        try:
            for rel, _ in _walk(directory):
                try:  # O_NOFOLLOW: a file swapped for a link after the walk is refused too
                    fd = os.open(directory / rel, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
                except OSError as exc:
                    if exc.errno == getattr(os, "ELOOP", -1):
                        raise _refuse_entry(directory, rel, stat.S_IFLNK) from None
                    raise LibraryCorruptError(f"cannot read {rel} of {directory}: {exc}") from exc
                st = os.fstat(fd)
                if not stat.S_ISREG(st.st_mode):
                    os.close(fd)
                    raise _refuse_entry(directory, rel, st.st_mode)
                data = _read_fd(fd, st.st_size)
                self.digests[rel] = hashlib.sha256(data).hexdigest()
                self.stamps[rel] = _stamp(st)
                if keep is None or keep(rel):
                    self.contents[rel] = data
                    os.close(fd)
                else:
                    self._fds[rel] = fd
        except BaseException:
            self.close()
            raise

    def manifest(self) -> dict[str, str]:
        """SHA-256 of every file but the root metadata (what the version's manifest lists)."""
        return {rel: h for rel, h in sorted(self.digests.items()) if rel != ROOT_METADATA}

    def read(self, rel: str) -> bytes:
        """The bytes of ``rel``: held, or read again from the file opened and hashed at open, and checked against
        that hash (LibraryCorruptError, naming it, if they changed since)."""
        held = self.contents.get(rel)
        if held is not None:
            return held
        fd = self._fds.get(rel)
        if fd is None:
            raise KeyError(rel)
        data = _read_fd(fd, os.fstat(fd).st_size)
        if hashlib.sha256(data).hexdigest() != self.digests[rel]:
            raise LibraryCorruptError(f"{rel} of {self.directory} changed on disk after the version was opened and "
                                      "verified: its bytes no longer match the manifest; restart or reload the "
                                      "service to open a good version")
        return data

    def close(self) -> None:
        """Close the files still open (what :meth:`read` has not been asked for can then no longer be read)."""
        self._finalizer()


def _read_fd(fd: int, size: int) -> bytes:
    """The whole file from its start, whatever the descriptor's offset (``pread``: safe from several threads)."""
    parts: list[bytes] = []
    offset = 0
    while True:
        chunk = os.pread(fd, max(size - offset, 1 << 16), offset)
        if not chunk:
            return b"".join(parts)
        parts.append(chunk)
        offset += len(chunk)


def read_version_files(directory: Path) -> tuple[dict[str, bytes], dict[str, FileStamp]]:
    """Every file of a version directory, each read once: its bytes and its stamp (:class:`VersionFiles`)."""
    files = VersionFiles(directory)
    return files.contents, files.stamps


def stamp_version_files(directory: Path) -> dict[str, FileStamp]:
    """The stamps of every file of a version directory now (as :func:`read_version_files` records them), without
    reading them: compared with the stamps taken when the version was verified, a file deleted, added, replaced or
    written since shows (a cheap check, made as often as the service is asked whether it is ready).

    Raises:
        LibraryCorruptError: a link or another kind of entry. FileNotFoundError: ``directory`` is gone.
    """
    stamps: dict[str, FileStamp] = {}
    for rel, entry in _walk(directory):
        try:
            stamps[rel] = _stamp(entry.stat(follow_symlinks=False))
        except FileNotFoundError:  # removed while walking: missing
            continue
    return stamps


def manifest_of(contents: dict[str, bytes]) -> dict[str, str]:
    """SHA-256 of every file of a version (:func:`read_version_files`) but its root metadata."""
    return {rel: hashlib.sha256(data).hexdigest() for rel, data in sorted(contents.items()) if rel != ROOT_METADATA}


def file_manifest(directory: Path) -> dict[str, str]:
    """SHA-256 of every file of a version but the root metadata: a missing chunk (which zarr would read
    as fill values) or a deleted array is found, not only a flipped byte. A version holding a symbolic link is
    refused (:class:`VersionFiles`)."""
    files = VersionFiles(Path(directory), keep=lambda rel: False)
    files.close()
    return files.manifest()


# ----------------------------------------------------------------------------------------------- decoding
def read_only_store(contents: dict[str, bytes]) -> Any:
    """The version's files, as read and verified, as a read-only zarr store in memory."""
    from zarr.core.buffer import default_buffer_prototype
    from zarr.storage import MemoryStore

    buffer = default_buffer_prototype().buffer
    return MemoryStore({rel: buffer.from_bytes(data) for rel, data in contents.items()}, read_only=True)


def is_metadata(rel: str) -> bool:
    """A node's metadata file (``zarr.json``), whose bytes a lazily opened version holds."""
    return rel == METADATA_NAME or rel.endswith(f"/{METADATA_NAME}")


def files_by_array(digests: Mapping[str, str]) -> dict[str, list[str]]:
    """Each array's files (its metadata and chunks) by the array's path, from a version's file list: an array is
    a folder whose metadata sits beside a ``c/`` folder of chunks, or holds no chunk at all (an empty array)."""
    out: dict[str, list[str]] = {}
    for rel in digests:
        head, sep, _ = rel.partition("/c/")
        if sep:
            out.setdefault(head, []).append(rel)
        elif rel.endswith(f"/{METADATA_NAME}"):
            out.setdefault(rel.removesuffix(f"/{METADATA_NAME}"), []).append(rel)
    return out


def decode_array(files: VersionFiles, path: str, rels: list[str]) -> np.ndarray:
    """The array at ``path`` (relative to the version) decoded from its files ``rels`` (its metadata and chunks,
    read through ``files``, so checked against the manifest), each chunk's crc32c checked by zarr."""
    import zarr
    from zarr.core.buffer import default_buffer_prototype
    from zarr.storage import MemoryStore

    buffer = default_buffer_prototype().buffer
    prefix = len(path) + 1
    store = MemoryStore({rel[prefix:]: buffer.from_bytes(files.read(rel)) for rel in rels}, read_only=True)
    try:
        return np.asarray(zarr.open_array(store=store, mode="r")[...])
    except (ValueError, KeyError, TypeError) as exc:
        raise LibraryCorruptError(f"{files.directory} is corrupted: cannot decode its array {path}: {exc}") from exc


class LazyArrays(Mapping[str, np.ndarray]):
    """The arrays of one group of a version by name, each decoded (:func:`decode_array`) when first asked for and
    then held; safe from several threads."""

    def __init__(self, files: VersionFiles, group: str, arrays: Mapping[str, list[str]]) -> None:
        self._files, self._group, self._arrays = files, group, dict(arrays)
        self._held: dict[str, np.ndarray] = {}
        self._lock = threading.Lock()

    def __getitem__(self, name: str) -> np.ndarray:
        held = self._held.get(name)
        if held is not None:
            return held
        rels = self._arrays[name]  # KeyError: no such array
        with self._lock:
            if name not in self._held:
                array = decode_array(self._files, f"{self._group}/{name}", rels)
                array.flags.writeable = False  # served read-only
                self._held[name] = array
            return self._held[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    def __contains__(self, name: object) -> bool:
        return name in self._arrays

    def load_all(self) -> LazyArrays:
        for name in self._arrays:
            self[name]
        return self

    @property
    def held(self) -> int:
        """How many of the arrays are decoded so far."""
        return len(self._held)
