"""The benchmarks' results as JSON documents (``benchmarks/results/*.json``): the benchmark's name, the machine, the
date, the command and its results, written by each ``benchmarks/*.py --json`` and read by ``python -m gaitlib
report`` (:mod:`gaitlib.report`)."""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._version import __version__

__all__ = ["RESULTS_DIR", "machine", "now", "results_document", "write_results", "load_results", "plain_json"]

#: Where the benchmarks write their JSON (relative to the repository root) and the report reads it.
RESULTS_DIR = Path("benchmarks") / "results"


def machine() -> dict[str, Any]:
    """The machine a measurement ran on: CPU model, CPU count, memory, OS, Python, and the load at the time."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                memory = round(int(line.split()[1]) / 2**20, 1)  # kB -> GiB
                break
    except (OSError, ValueError):
        pass
    try:
        load = round(os.getloadavg()[0], 2)
    except OSError:
        load = None
    return {"cpu": cpu, "cpus": os.cpu_count(), "memory_gib": memory, "os": platform.platform(terse=True),
            "python": platform.python_version(), "load": load}


def now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def results_document(benchmark: str, results: dict[str, Any], argv: Sequence[str] | None = None) -> dict[str, Any]:
    """What a benchmark writes with ``--json``: its name, this machine, now, its command line and its results."""
    args = list(sys.argv if argv is None else argv)
    return {"benchmark": benchmark, "date": now(), "machine": machine(), "gaitlib": __version__,
            "command": " ".join(["python", Path(args[0]).as_posix(), *args[1:]]) if args else "", "results": results}


def write_results(path: str | Path, benchmark: str, results: dict[str, Any],
                  argv: Sequence[str] | None = None) -> Path:
    """Write :func:`results_document` as JSON (NaN as null) to ``path`` (its directory is created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    document = plain_json(results_document(benchmark, results, argv))
    path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    return path


def load_results(directory: str | Path) -> list[dict[str, Any]]:
    """Every benchmark document (``*.json`` with a ``benchmark`` key) in ``directory``, sorted by name; none if the
    directory does not exist."""
    directory = Path(directory)
    docs = []
    for path in sorted(directory.glob("*.json")) if directory.is_dir() else []:
        doc = json.loads(path.read_text())
        if isinstance(doc, dict) and "benchmark" in doc:
            docs.append({**doc, "file": path.as_posix()})
    return docs


def plain_json(x: Any) -> Any:
    """JSON data: numpy scalars and arrays to Python, tuples to lists, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): plain_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain_json(v) for v in x]
    if hasattr(x, "tolist"):  # numpy
        return plain_json(x.tolist())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x
