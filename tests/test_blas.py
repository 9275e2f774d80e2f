"""CasADi's bundled OpenBLAS runs one thread in every process that imports gaitlib (gaitlib._blas)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import gaitlib  # noqa: F401  (the import sets the thread count)
from gaitlib import _blas
from gaitlib.errors import InvalidInputError

pytestmark = pytest.mark.skipif(_blas.casadi_openblas() is None, reason="this CasADi bundles no OpenBLAS")

PROBE = "import gaitlib, gaitlib._blas as b; print(b.solver_blas_threads())"


def _probe(env_value: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, _blas.BLAS_THREADS_ENV: env_value}
    return subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=300)


def test_importing_gaitlib_leaves_ipopt_one_blas_thread() -> None:
    assert _blas.solver_blas_threads() == 1


def test_the_environment_sets_another_count() -> None:
    run = _probe("2")
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["2"]


@pytest.mark.parametrize("bad", ["0", "-3", "two"])
def test_a_bad_count_in_the_environment_warns_and_keeps_one_thread(bad: str) -> None:
    run = _probe(bad)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1"]
    assert f"${_blas.BLAS_THREADS_ENV} must be a positive integer number of threads, got {bad!r}" in run.stderr


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_a_bad_count_is_refused_with_the_value(bad: object) -> None:
    with pytest.raises(InvalidInputError, match="positive integer"):
        _blas.set_solver_blas_threads(bad)  # type: ignore[arg-type]
    assert _blas.solver_blas_threads() == 1


def test_setting_the_count_takes_effect() -> None:
    try:
        assert _blas.set_solver_blas_threads(2) == 2
        assert _blas.solver_blas_threads() == 2
    finally:
        assert _blas.set_solver_blas_threads(1) == 1
