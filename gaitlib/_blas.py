"""One BLAS thread for IPOPT's linear algebra, in every process that imports gaitlib.

CasADi's wheels link IPOPT and MUMPS against their own OpenBLAS (``libcasadi-tp-openblas``), which starts one
thread per core. On the KKT systems of this project (a few thousand rows) the extra threads buy almost nothing
and spin between calls: measured on the N = 3 optimal transition (0.30 -> 0.21 from O(0.30), 52 iterations, on
this project's 2-core machine), a solve took 4.9-5.0 s of wall time and 9.8-10.2 s of CPU time with the default
two threads (4.0 s of it system time, the waiting threads yielding), against 4.7-5.5 s of wall and CPU time with
one. Two such solves side by side (the precompute job's workers, the test suite's two workers, the service's
solver processes) took 6.4-8.2 s each with two threads and 5.6-6.1 s with one. One thread also makes every
process sum in the same order, so the service, the tests and the precompute job (which sets
``OPENBLAS_NUM_THREADS=1`` for its workers) reach the same floating-point results.

``$GAITLIB_BLAS_THREADS`` overrides the count (e.g. 2 to restore CasADi's default on a 2-core machine). The
setting applies to CasADi's bundled OpenBLAS only; numpy's BLAS is its own library and is left alone.
"""

from __future__ import annotations

import ctypes
import logging
from pathlib import Path

import casadi as ca

from .environment import BLAS_THREADS_ENV, environment
from .errors import InvalidInputError

__all__ = ["BLAS_THREADS_ENV", "casadi_openblas", "set_solver_blas_threads", "solver_blas_threads"]

log = logging.getLogger(__name__)

_LIBRARY: ctypes.CDLL | None = None


def casadi_openblas() -> ctypes.CDLL | None:
    """CasADi's bundled OpenBLAS, loaded (the same instance IPOPT and MUMPS use), or None if this CasADi build
    does not bundle one (e.g. a build against the system's BLAS)."""
    global _LIBRARY
    if _LIBRARY is None:
        folder = Path(ca.__file__).parent
        for path in sorted(folder.glob("libcasadi-tp-openblas*")):
            try:
                lib = ctypes.CDLL(str(path))
                lib.openblas_get_num_threads.restype = ctypes.c_int
                lib.openblas_set_num_threads.argtypes = [ctypes.c_int]
            except (OSError, AttributeError):
                continue
            _LIBRARY = lib
            break
    return _LIBRARY


def solver_blas_threads() -> int | None:
    """How many threads CasADi's OpenBLAS uses now (None if CasADi bundles none)."""
    lib = casadi_openblas()
    return None if lib is None else int(lib.openblas_get_num_threads())


def set_solver_blas_threads(threads: int | None = None) -> int | None:
    """Set CasADi's OpenBLAS to ``threads`` threads (default: ``$GAITLIB_BLAS_THREADS``, else 1); the count in
    force afterwards, or None if CasADi bundles no OpenBLAS.

    Raises:
        InvalidInputError: the count (given, or from the environment) is not a positive integer.
    """
    if threads is None:
        raw = environment().blas_threads
        threads = int(raw) if raw.isdigit() else 0
        if threads < 1:
            raise InvalidInputError(f"${BLAS_THREADS_ENV} must be a positive integer number of threads, "
                                    f"got {raw!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InvalidInputError(f"the solver's BLAS threads must be a positive integer, got {threads!r}")
    lib = casadi_openblas()
    if lib is None:
        log.debug("CasADi bundles no OpenBLAS here: its BLAS threads are left as they are")
        return None
    lib.openblas_set_num_threads(threads)
    return int(lib.openblas_get_num_threads())
