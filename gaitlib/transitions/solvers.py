"""The built transition solvers a process keeps: one per number of steps N (and robot, settings, options) for
problem (29) (:mod:`.same_surface`) and for the optimal transition (:mod:`.optimal`, with its warm-start variant).

Each is an LRU cache. A (29) solver is small (a few MB: its derivatives are one step's, shared by every N,
:mod:`gaitlib.optimization.chained`); an optimal-transition solver holds its structured derivatives' expression
graphs and IPOPT's work space, about 30 MB per step (320 MB for N = 10; ``benchmarks/bench_solver_memory.py``). A
long-running process that is asked for many N (the planning service) caps them with :func:`limit_built_solvers`:
its caches evict the least recently used solver *before* building a new one, and give the freed memory back to
the system, so that a process never holds more than ``maxsize`` solvers of a kind, not even while it builds.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import gc
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any

from ..errors import InvalidInputError
from . import optimal_nlp, same_surface

__all__ = ["limit_built_solvers", "built_solvers", "release_freed_memory", "SolverCache", "SOLVER_KINDS"]

SOLVER_KINDS = ("same_surface", "optimal")


def release_freed_memory() -> None:
    """Collect unreachable objects (a structured solver's Callbacks refer back to their owner: a cycle) and give
    the freed heap back to the system (glibc keeps freed pages otherwise); nothing to give back on other C
    libraries."""
    gc.collect()
    try:
        ctypes.CDLL(ctypes.util.find_library("c")).malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


class SolverCache:
    """An LRU cache of ``build(*args)`` holding at most ``maxsize`` results, the least recently used evicted (and
    its memory released, :func:`release_freed_memory`) before a new one is built, and the build's temporary
memory released after it. ``cache_info()`` as
    :func:`functools.lru_cache`'s (a build is a miss)."""

    def __init__(self, build: Callable[..., Any], maxsize: int) -> None:
        functools.update_wrapper(self, build)
        self.__wrapped__ = build
        self.maxsize = maxsize
        self._held: OrderedDict[Hashable, Any] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        key = functools._make_key(args, kwargs, False)
        with self._lock:
            if key in self._held:
                self.hits += 1
                self._held.move_to_end(key)
                return self._held[key]
            self.misses += 1
            evicted = False
            while len(self._held) >= self.maxsize:
                self._held.popitem(last=False)
                evicted = True
        if evicted:
            release_freed_memory()
        value = self.__wrapped__(*args, **kwargs)
        release_freed_memory()  # the build's temporary expression graphs
        with self._lock:
            self._held[key] = value
            self._held.move_to_end(key)
            while len(self._held) > self.maxsize:  # another thread built meanwhile
                self._held.popitem(last=False)
        return value

    def cache_info(self) -> functools._CacheInfo:
        with self._lock:
            return functools._CacheInfo(self.hits, self.misses, self.maxsize, len(self._held))

    def cache_clear(self) -> None:
        with self._lock:
            self._held.clear()
            self.hits = self.misses = 0
        release_freed_memory()


def limit_built_solvers(maxsize: int) -> None:
    """Keep at most ``maxsize`` built solvers of each kind in this process, the least recently used evicted before
    another is built (:class:`SolverCache`). The caches are replaced: the solvers they held are freed."""
    if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 1:
        raise InvalidInputError(f"maxsize must be an integer >= 1, got {maxsize!r}")
    same_surface._build29 = SolverCache(same_surface._build29.__wrapped__, maxsize)  # type: ignore[assignment]
    optimal_nlp._built = SolverCache(optimal_nlp._built.__wrapped__, maxsize)  # type: ignore[assignment]
    release_freed_memory()


def built_solvers() -> dict[str, functools._CacheInfo]:
    """Per kind: how many solvers this process holds (``currsize``), the cap (``maxsize``), how many it built
    (``misses``, a rebuild after an eviction included) or reused (``hits``)."""
    return {"same_surface": same_surface._build29.cache_info(), "optimal": optimal_nlp._built.cache_info()}
