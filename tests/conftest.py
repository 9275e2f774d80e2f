"""Shared fixtures: the 16-speed sweep of (26) is solved once per test session, and so is the two-speed library
with optimal transitions (a real precompute job) that the library and service tests read.

Three rules keep the suite independent of the machine's speed, give it a fast path and run it on two cores:

- hypothesis has no deadline and no too-slow health check (on a loaded machine either fails tests that are
  right); the number of examples is what each test says;
- a test that needs the 16-speed sweep (16 solves of (26), 20 s on an idle machine, minutes on a busy one) or the
  library with optimal transitions (a real job, minutes) is marked ``slow``, so ``pytest -m "not slow"`` skips it;
  ``pytest`` runs everything;
- the suite runs on pytest-xdist workers (``addopts`` in pyproject.toml: ``-n 2 --dist loadgroup``). Tests that
  share a module- or session-scoped fixture of this test tree are put in one ``xdist_group``
  (``tests/_xdist_groups.py``), so each such fixture is computed once, on one worker, as in a serial run;
  every other test goes to whichever worker is free. Each worker (and every job or service a test starts)
  uses one BLAS/OpenMP thread, as the precompute job does: two workers on two cores, not four threads each.
  ``pytest -n 0`` runs the suite serially in one process.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from _xdist_groups import shared_setup_groups
from hypothesis import HealthCheck, settings

from gaitlib import GaitSolution
from gaitlib.environment import environment
from gaitlib.experiments.fig2 import FIG2_SPEEDS
from gaitlib.library.format import LibrarySpec
from gaitlib.optimization.sweep import solve_sweep
from precompute._env import SINGLE_THREAD_ENV

pytest_plugins = ["pytester"]  # tests/test_xdist_groups.py collects a made-up test tree

settings.register_profile("gaitlib", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("gaitlib")


def pytest_configure(config: pytest.Config) -> None:
    """One BLAS/OpenMP thread in the xdist workers, which start after this and inherit the environment, and in the
    jobs and services the tests start (a variable already set is kept)."""
    for name, value in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(name, value)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if {"sweep_solutions", "optimal_library_path"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
    for item, group in shared_setup_groups(items).items():
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(autouse=True)
def _environment_read_afresh():
    """gaitlib reads its environment once per process (gaitlib.environment): a test that sets a variable
    (monkeypatch.setenv) sees it, and the next test sees the environment as restored."""
    environment.cache_clear()
    yield
    environment.cache_clear()


@pytest.fixture(scope="session")
def sweep_solutions() -> list[GaitSolution]:
    """(26) at the 16 speeds 0.15..0.30 m/s (default robot and settings), sorted by speed."""
    return solve_sweep(FIG2_SPEEDS)


#: The library of :func:`optimal_library_path`: two grid speeds, N = 3, every ordered pair's optimal transition.
OPTIMAL_LIBRARY_SPEC = LibrarySpec(speeds=(0.26, 0.27), max_jump=0.01, v_f=0.27, steps=3, optimal=True)


@pytest.fixture(scope="session")
def optimal_library_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A library with optimal transitions (:data:`OPTIMAL_LIBRARY_SPEC`) built by the real precompute job, serially
    (real IPOPT: 2-3 minutes on an idle machine), once per session. Tests using it are slow."""
    from precompute.job import JobConfig, run_job

    out = tmp_path_factory.mktemp("optimal") / "lib"
    result = run_job(JobConfig(spec=OPTIMAL_LIBRARY_SPEC, out=out, workers=1))
    assert result.published, result.failures
    assert result.counts["optimal"].total == len(OPTIMAL_LIBRARY_SPEC.optimal_pairs())
    return out
