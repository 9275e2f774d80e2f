"""Shared fixtures: the 16-speed sweep of (26) is solved once per test session.

Two rules keep the suite independent of the machine's speed and give it a fast path:

- hypothesis has no deadline and no too-slow health check (on a loaded machine either fails tests that are
  right); the number of examples is what each test says;
- a test that needs the 16-speed sweep (16 solves of (26), 20 s on an idle machine, minutes on a busy one) is
  marked ``slow``, so ``pytest -m "not slow"`` skips it; ``pytest`` runs everything.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

from gaitlib import GaitSolution
from gaitlib.experiments.fig2 import FIG2_SPEEDS
from gaitlib.optimization.sweep import solve_sweep

settings.register_profile("gaitlib", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("gaitlib")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if "sweep_solutions" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def sweep_solutions() -> list[GaitSolution]:
    """(26) at the 16 speeds 0.15..0.30 m/s (default robot and settings), sorted by speed."""
    return solve_sweep(FIG2_SPEEDS)
