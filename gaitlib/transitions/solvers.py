"""The built transition solvers a process keeps: one per number of steps N (and robot, settings, options) for
problem (29) (:mod:`.same_surface`) and for the optimal transition (:mod:`.optimal`).

Each is an LRU cache; a solver holds its CasADi expression graph and IPOPT workspace, from about 60 MB for a
(29) solver of N = 1 to 800 MB for N = 10 (measured by the service's ``benchmarks/bench_service_memory.py``).
A long-running process that is asked for many N (the planning service) caps them with
:func:`limit_built_solvers`.
"""

from __future__ import annotations

import functools

from ..errors import InvalidInputError
from . import optimal, same_surface

__all__ = ["limit_built_solvers", "built_solvers", "SOLVER_KINDS"]

SOLVER_KINDS = ("same_surface", "optimal")


def limit_built_solvers(maxsize: int) -> None:
    """Keep at most ``maxsize`` built solvers of each kind in this process, the least recently used evicted.
    The caches are replaced: the solvers they held are freed."""
    if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 1:
        raise InvalidInputError(f"maxsize must be an integer >= 1, got {maxsize!r}")
    same_surface._build29 = functools.lru_cache(maxsize=maxsize)(same_surface._build29.__wrapped__)
    optimal._build = functools.lru_cache(maxsize=maxsize)(optimal._build.__wrapped__)


def built_solvers() -> dict[str, functools._CacheInfo]:
    """Per kind: how many solvers this process holds (``currsize``), the cap (``maxsize``), how many it built
    (``misses``, a rebuild after an eviction included) or reused (``hits``)."""
    return {"same_surface": same_surface._build29.cache_info(), "optimal": optimal._build.cache_info()}
