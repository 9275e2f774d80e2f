"""gaitlib's environment variables, read once per process into one frozen value (:func:`environment`).

========================  ==========================================================================
``GAITLIB_CACHE``         where compiled NLPs and node libraries are kept (default
                          ``$XDG_CACHE_HOME/gaitlib`` or ``~/.cache/gaitlib``)
``GAITLIB_COMPILE_NODES`` ``0``: evaluate the node derivatives of (26) on CasADi's virtual machine instead of
                          compiling them (the same numbers, slower)
``GAITLIB_BLAS_THREADS``  threads of CasADi's OpenBLAS (IPOPT's linear algebra; default 1)
``CC``                    the C compiler for compiled NLPs and node libraries (default gcc)
========================  ==========================================================================

The service's own variables (``GAITLIB_*`` of :class:`service.config.ServiceSettings`) are read by its settings
object.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Environment", "environment", "CACHE_ENV", "COMPILE_ENV", "BLAS_THREADS_ENV"]

CACHE_ENV = "GAITLIB_CACHE"
COMPILE_ENV = "GAITLIB_COMPILE_NODES"
BLAS_THREADS_ENV = "GAITLIB_BLAS_THREADS"


@dataclass(frozen=True)
class Environment:
    """What gaitlib reads from the environment (see the module's docstring)."""

    cache_root: Path  # compiled artefacts live below it
    compile_nodes: bool
    blas_threads: str  # as given (validated where it is applied: gaitlib._blas)
    cc: str

    @classmethod
    def read(cls, env: Mapping[str, str] = os.environ) -> Environment:
        root = env.get(CACHE_ENV) or str(Path(env.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "gaitlib")
        return cls(cache_root=Path(root), compile_nodes=env.get(COMPILE_ENV, "1") != "0",
                   blas_threads=env.get(BLAS_THREADS_ENV, "1").strip(), cc=env.get("CC") or "gcc")


@functools.cache
def environment() -> Environment:
    """This process's :class:`Environment`, read on first use (``environment.cache_clear()`` reads it again)."""
    return Environment.read()
