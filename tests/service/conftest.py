"""Fixtures of the service tests: a small orbit library built once per session, and a real uvicorn server
started with ``python -m service`` on a free loopback port.

Set GAITLIB_SERVICE_TEST_LIBRARY to an existing library directory to skip the ~20 s build while developing.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from _service_support import GRID, HTTP_TIMEOUT, MAX_JUMP, NO_LIMIT, Server, build_records, run_server

from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.writer import publish
from gaitlib.planner import Planner


@dataclass
class LibraryBuild:
    """The test library and the records it was published from."""

    path: Path
    spec: LibrarySpec | None
    records: tuple[list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]]] | None


@pytest.fixture(scope="session")
def test_library(tmp_path_factory: pytest.TempPathFactory) -> LibraryBuild:
    """A three-speed library (0.28, 0.29, 0.30 m/s; max jump 0.01 m/s; v_f = 0.30; N = 3)."""
    given = os.environ.get("GAITLIB_SERVICE_TEST_LIBRARY")
    if given:
        return LibraryBuild(Path(given), None, None)
    spec = LibrarySpec(speeds=GRID, max_jump=MAX_JUMP)
    records = build_records(spec)
    root = tmp_path_factory.mktemp("orbit_library")
    publish(root, spec, *records)
    return LibraryBuild(root, spec, records)


@pytest.fixture(scope="session")
def library_path(test_library: LibraryBuild) -> Path:
    return test_library.path


@pytest.fixture(scope="session")
def planner(library_path: Path) -> Planner:
    """The in-process planner the service's answers are checked against."""
    return Planner(OrbitLibrary.open(library_path))


@pytest.fixture(scope="session")
def server(library_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """The service with its default settings, serving the test library (no time limit that a slow machine could
    reach: no on-demand plan is a 504)."""
    with run_server(library_path, tmp_path_factory.mktemp("logs"), solve_timeout=NO_LIMIT) as s:
        yield s


@pytest.fixture
def client(server: Server) -> Iterator[Any]:
    from gaitlib.client import GaitClient

    with GaitClient(server.base_url, timeout=HTTP_TIMEOUT) as c:
        yield c
