"""The job's unit of work: one library entry, solved by :mod:`gaitlib.library.build` from plain data.

This module is what the Dask workers import; it holds no state beyond gaitlib's own per-process solver
caches, which is what makes each worker build each solver once.
"""

from __future__ import annotations

import functools
import hashlib
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from gaitlib.library.format import LibrarySpec, code_hash, code_version
from gaitlib.library.staging import Staging

__all__ = ["KINDS", "PRIORITY", "VERDICTS", "Key", "Task", "priority", "solve_entry", "solve_checked", "spec_key",
           "code_identity", "describe_code", "CodeMismatch", "INPUTS_FIELD", "TASK_TIME_FIELD", "plain",
           "inputs_digest", "timed_entry"]

KINDS: tuple[str, ...] = tuple(Staging.KINDS)  # ("gaits", "connections", "same_surface", "optimal")
# higher runs first: gaits unlock the rest, the long optimal transitions start early, and the short (29)
# solves fill the tail of the schedule
PRIORITY = {"gaits": 3, "optimal": 2, "connections": 1, "same_surface": 0}
VERDICTS = "verdicts/"  # the kind of a MuJoCo replay task: this prefix and the method (precompute.validation)

Key = tuple[float, ...]
INPUTS_FIELD = "_inputs"  # staged-only field: digest of the records an entry was solved from
TASK_TIME_FIELD = "_task_seconds"  # staged-only field: the task's wall time on its worker [s] (solver builds included)


def plain(record: Mapping[str, Any]) -> dict[str, Any]:
    """The record as JSON would give it back (so in-memory and staged records are the same values)."""
    return json.loads(json.dumps(record, allow_nan=True))


def inputs_digest(*records: Any) -> str:
    """SHA-256 of the records (or plain data) an entry is solved from: its staged record is reused only for these."""
    return hashlib.sha256(json.dumps(list(records), sort_keys=True, allow_nan=True).encode()).hexdigest()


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
            window, digest, robustness, touchdown_reset): a MuJoCo replay,
            :func:`gaitlib.library.validation.validate_entry`).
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


class CodeMismatch(RuntimeError):  # noqa: N818 -- raised on a worker, turned into CodeMismatchError by the job
    """A task reached a worker that runs another gaitlib than the job."""


def code_identity(spec: dict[str, Any]) -> dict[str, str]:
    """Which gaitlib this process runs: its version, the hash of its sources
    (:func:`~gaitlib.library.format.code_hash`) and the key it computes for ``spec`` (empty: none)."""
    return {"version": code_version(), "code_hash": code_hash(), "spec_key": _spec(spec).key() if spec else ""}


def describe_code(identity: dict[str, str]) -> str:
    return f"gaitlib {identity.get('version')} (code hash {identity.get('code_hash')}, spec key " \
           f"{identity.get('spec_key')})"


def solve_checked(kind: str, spec: dict[str, Any], args: tuple[Any, ...],
                  identity: dict[str, str] | None) -> dict[str, Any]:
    """:func:`solve_entry` on a Dask worker, refused (:class:`CodeMismatch`, naming both codes) if this worker's
    :func:`code_identity` is not ``identity``, the job's."""
    if identity is not None:
        mine = code_identity(spec)
        if mine != identity:
            raise CodeMismatch(f"this worker runs {describe_code(mine)}, the job {describe_code(identity)}")
    return timed_entry(kind, spec, args)


def timed_entry(kind: str, spec: dict[str, Any], args: tuple[Any, ...]) -> dict[str, Any]:
    """:func:`solve_entry`, with the task's wall time in the record (:data:`TASK_TIME_FIELD`, not published): the
    job's schedule prediction uses it (the entry's own ``solve_time`` leaves out solver builds and tables)."""
    t0 = time.perf_counter()
    record = solve_entry(kind, spec, args)
    return {**record, TASK_TIME_FIELD: time.perf_counter() - t0}
