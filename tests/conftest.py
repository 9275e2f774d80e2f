"""Shared fixtures: the 16-speed sweep of (26) is solved once per test session."""

from __future__ import annotations

import pytest

from gaitlib import GaitSolution
from gaitlib.family import FIG2_SPEEDS, solve_sweep


@pytest.fixture(scope="session")
def sweep_solutions() -> list[GaitSolution]:
    """(26) at the 16 speeds 0.15..0.30 m/s (default robot and settings), sorted by speed."""
    return solve_sweep(FIG2_SPEEDS)
