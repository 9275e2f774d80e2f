"""The serial run of the small grid, made once for the package: test_precompute.py compares interrupted and
restarted jobs against it and checks what a reader saw while it ran; test_validate.py validates copies of it and
compares a 2-worker cluster's library with it."""

from __future__ import annotations

import pytest
from _jobs import ReferenceRun, library_arrays, poll_reader_during_job


@pytest.fixture(scope="package")
def reference(tmp_path_factory: pytest.TempPathFactory) -> ReferenceRun:
    """The uninterrupted serial job (watched by a reader polling the library while it runs). Read-only: a test
    that changes the library works on a copy."""
    out = tmp_path_factory.mktemp("reference") / "lib"
    outcomes = poll_reader_during_job(out, out.parent / "job.log")
    return ReferenceRun(out, library_arrays(out), outcomes)
