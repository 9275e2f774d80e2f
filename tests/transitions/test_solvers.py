"""The built-solver caches of a long-running process (gaitlib.transitions.solvers)."""

from __future__ import annotations

import pytest

from gaitlib.errors import InvalidInputError
from gaitlib.library import open_default_library
from gaitlib.transitions import optimal_nlp, same_surface
from gaitlib.transitions.solvers import SolverCache, built_solvers, limit_built_solvers


def test_cache_evicts_the_least_recently_used_before_it_builds():
    held_while_building = []

    def build(n: int) -> list[int]:
        held_while_building.append(cache.cache_info().currsize)
        return [n]

    cache = SolverCache(build, maxsize=2)
    a = cache(1)
    assert cache(1) is a  # held: no build
    cache(2)
    cache(1)  # 1 is now the most recently used
    cache(3)  # evicts 2, before building 3
    cache(1)
    cache(2)  # built again, evicting 3
    assert held_while_building == [0, 1, 1, 1]  # never more than maxsize - 1 held while a build runs
    info = cache.cache_info()
    assert (info.hits, info.misses, info.maxsize, info.currsize) == (3, 4, 2, 2)
    cache.cache_clear()
    assert cache.cache_info().currsize == 0


def test_limit_built_solvers_caps_both_kinds(monkeypatch):
    monkeypatch.setattr(same_surface, "_build29", same_surface._build29)  # restored after the test
    monkeypatch.setattr(optimal_nlp, "_built", optimal_nlp._built)
    with pytest.raises(InvalidInputError, match="maxsize must be an integer >= 1, got 0"):
        limit_built_solvers(0)
    limit_built_solvers(1)
    gait = open_default_library().gait(0.30)
    for n in (1, 2, 1):
        same_surface.SameSurfaceProblem(gait, steps=n).built  # noqa: B018 (the build: a property)
    info = built_solvers()
    assert info["same_surface"].currsize == 1 and info["same_surface"].misses == 3
    assert info["optimal"].maxsize == 1 and info["optimal"].currsize == 0
