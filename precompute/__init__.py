"""precompute: the job that builds the orbit library (a thin shell over :mod:`gaitlib.library`).

``python -m precompute --out PATH`` solves (26) on a speed grid, (30) between grid neighbours and (29)
on PZ_alpha(v_f), stages every entry as it arrives, and publishes a new library version at PATH
atomically. See :mod:`precompute.job` for how, :mod:`precompute.cli` for the command line.

The names below load on first use, so that ``python -m precompute`` can pin the BLAS threads (see
:mod:`precompute.__main__`) before numpy and casadi are imported.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["main", "run_job", "JobConfig", "JobResult", "KindCounts", "TaskFailure", "JobError", "JobLockedError",
           "JobInterrupted"]

_WHERE = {"main": "cli", "run_job": "job", "JobConfig": "job", "JobResult": "job", "KindCounts": "job",
          "TaskFailure": "job", "JobError": "errors", "JobLockedError": "errors", "JobInterrupted": "interrupt"}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
