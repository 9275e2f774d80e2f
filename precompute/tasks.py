"""The job's unit of work: one library entry, solved by :mod:`gaitlib.library.build` from plain data.

This module is what the Dask workers import; it holds no state beyond gaitlib's own per-process solver
caches, which is what makes each worker build each solver once.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from typing import Any

from gaitlib.library.format import LibrarySpec
from gaitlib.library.staging import Staging

__all__ = ["KINDS", "PRIORITY", "VERDICTS", "Key", "Task", "priority", "solve_entry", "spec_key"]

KINDS: tuple[str, ...] = tuple(Staging.KINDS)  # ("gaits", "connections", "same_surface", "optimal")
# higher runs first: gaits unlock the rest, the long optimal transitions start early, and the short (29)
# solves fill the tail of the schedule
PRIORITY = {"gaits": 3, "optimal": 2, "connections": 1, "same_surface": 0}
VERDICTS = "verdicts/"  # the kind of a MuJoCo replay task: this prefix and the method (precompute.validation)

Key = tuple[float, ...]


@dataclass(frozen=True)
class Task:
    """One entry to solve.

    Attributes:
        kind: "gaits", "connections", "same_surface" or "optimal".
        key: (v,), (v, v'), (v1, v2) or (v1, v2) [m/s].
        args: the arguments of :func:`solve_entry` after the spec.
        inputs: SHA-256 of the gait records the entry is solved from (None for gaits).
        order: among the tasks of its kind, in [0, 1): higher runs first (:func:`priority`).
    """

    kind: str
    key: Key
    args: tuple[Any, ...]
    inputs: str | None
    order: float = 0.0

    @property
    def name(self) -> str:
        return f"{self.kind}-" + "-".join(f"{v:.6f}" for v in self.key)


def priority(task: Task) -> float:
    """Higher runs first: by kind (replays come after every solve: they need the complete library), then by the
    task's order within its kind."""
    return PRIORITY.get(task.kind, 0) + task.order


@functools.lru_cache(maxsize=4)
def _spec_from_json(text: str) -> LibrarySpec:
    return LibrarySpec.from_dict(json.loads(text))


def _spec(spec: dict[str, Any]) -> LibrarySpec:
    return _spec_from_json(json.dumps(spec, sort_keys=True))


def solve_entry(kind: str, spec: dict[str, Any], args: tuple[Any, ...]) -> dict[str, Any]:
    """Solve one library entry in this process (a worker's task: plain data in, plain data out).

    Args:
        kind: "gaits" (args = (speed,)), "connections" (args = (gait record at v, gait record at v')),
            "same_surface" (args = (gait record at v_f, v1, v2)), "optimal" (args = (gait record at v1, gait
            record at v2)) or "verdicts/<method>" (args = (v1, v2, the plan as plain data, steps, error, impact
            window, digest, robustness): a MuJoCo replay, :func:`gaitlib.library.validation.validate_entry`).
        spec: ``LibrarySpec.to_dict()``.
        args: as above.

    Returns:
        The entry's record (:func:`gaitlib.library.gait_record`, ``connection_record``,
        ``same_surface_record``, ``optimal_record``, ``validation.verdict_record``); a failed solve is a record
        too, with its solver status, and so is a replay that falls or raises.
    """
    from gaitlib.library import build as library_build

    s = _spec(spec)
    if kind == "gaits":
        return library_build.solve_gait_entry(s, *args)
    if kind == "connections":
        return library_build.solve_connection_entry(s, *args)
    if kind == "same_surface":
        return library_build.solve_same_surface_entry(s, *args)
    if kind == "optimal":
        return library_build.solve_optimal_entry(s, *args)
    if kind.startswith(VERDICTS):
        from gaitlib.library.validation import validate_entry

        return validate_entry(s, kind.removeprefix(VERDICTS), *args)
    raise ValueError(f"unknown entry kind {kind!r}; expected one of {KINDS}")


def spec_key(spec: dict[str, Any]) -> str:
    """The spec's key as this process computes it (it includes this gaitlib's code and schema versions)."""
    return _spec(spec).key()
