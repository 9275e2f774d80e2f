"""The library directory (gaitlib.library.root.LibraryRoot): the one owner of current / versions / staging, the
writer lock and pruning. Real directories, real symlinks, a real flock held by another process."""

from __future__ import annotations

import multiprocessing
import multiprocessing.synchronize
import os
import pickle
from pathlib import Path

import pytest

from gaitlib.errors import LibraryError, LibraryLockedError
from gaitlib.library.root import LibraryRoot


def _version(root: LibraryRoot, key: str) -> Path:
    """A published version holding one file (what install() needs: a complete directory)."""
    tmp = root.partial_version(key)
    tmp.mkdir()
    (tmp / root.MANIFEST).write_text("{}")
    return root.install(tmp)


def test_an_empty_directory_is_no_library(tmp_path: Path) -> None:
    root = LibraryRoot(tmp_path)
    assert not root.is_library() and not root.has_current()
    assert root.current_version() is None and root.versions() == []
    with pytest.raises(LibraryError, match=r"no orbit library at .*neither .*current nor .*zarr\.json"):
        root.resolve()


def test_a_bare_version_directory_is_a_library(tmp_path: Path) -> None:
    (tmp_path / LibraryRoot.MANIFEST).write_text("{}")
    root = LibraryRoot(tmp_path)
    assert root.is_library() and not root.has_current()
    assert root.resolve() == tmp_path


def test_install_switches_current_and_keeps_the_previous_version(tmp_path: Path) -> None:
    root = LibraryRoot(tmp_path)
    first = _version(root, "aaaa")
    assert root.current.is_symlink() and root.resolve() == first.resolve()
    assert os.readlink(root.current) == str(Path("versions") / first.name)  # relative: the directory can move
    second = _version(root, "bbbb")
    assert root.resolve() == second.resolve() and root.current_version() == second
    assert root.versions() == [first, second] and first.is_dir()  # readers of the first keep it
    assert not list(tmp_path.glob(".current.tmp")) and not list(root.versions_dir.glob(".*"))


def test_stale_partials_are_removed_and_never_listed(tmp_path: Path) -> None:
    root = LibraryRoot(tmp_path)
    kept = _version(root, "aaaa")
    killed = root.partial_version("bbbb")
    (killed / "half").mkdir(parents=True)
    assert root.versions() == [kept]
    assert root.remove_stale_partials() == [killed]
    assert not killed.exists() and root.resolve() == kept.resolve()


def test_prune_keeps_the_newest_and_never_the_current(tmp_path: Path) -> None:
    root = LibraryRoot(tmp_path)
    v = [_version(root, k) for k in ("a", "b", "c", "d")]
    # point current back at the oldest (a rollback): pruning to 2 must leave it
    link = tmp_path / ".relink"
    os.symlink(Path("versions") / v[0].name, link)
    os.replace(link, root.current)
    removed = root.prune(2)
    assert removed == [v[1]]
    assert root.versions() == [v[0], v[2], v[3]] and root.resolve() == v[0].resolve()
    with pytest.raises(ValueError, match="keep must be >= 1.*got 0"):
        root.prune(0)


def _hold_lock(path: str, ready: multiprocessing.synchronize.Event, release: multiprocessing.synchronize.Event) -> None:
    with LibraryRoot(path).lock():
        ready.set()
        release.wait(30)


def test_one_writer_at_a_time_across_processes(tmp_path: Path) -> None:
    ctx = multiprocessing.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold_lock, args=(str(tmp_path), ready, release))
    holder.start()
    try:
        assert ready.wait(60)
        with pytest.raises(LibraryLockedError, match=rf"another precompute job \(pid {holder.pid}\) is writing") as exc:
            with LibraryRoot(tmp_path).lock():
                pass
        again = pickle.loads(pickle.dumps(exc.value))  # it crosses process boundaries as itself
        assert type(again) is LibraryLockedError and str(again) == str(exc.value)
    finally:
        release.set()
        holder.join(30)
    with LibraryRoot(tmp_path).lock():  # released with the process
        assert (tmp_path / LibraryRoot.LOCK).read_text().strip() == str(os.getpid())
