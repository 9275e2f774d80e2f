"""What a precompute job is asked to do (:class:`JobConfig`) and what it did (:class:`JobResult`)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gaitlib.errors import InvalidInputError
from gaitlib.library.format import LibrarySpec
from gaitlib.library.validation import ValidationSpec

from .grow import Grown
from .tasks import Key

__all__ = ["JobConfig", "JobResult", "KindCounts", "TaskFailure"]


@dataclass(frozen=True)
class JobConfig:
    """What to build and where.

    Attributes:
        spec: the library to build.
        out: the library directory (``current``, ``versions/``, ``staging/`` live inside).
        workers: worker processes; 1 runs serially in-process without Dask; None means ``os.cpu_count()``.
        scheduler: address of an existing Dask scheduler (then ``workers`` must be None).
        rebuild: solve and publish even if the current version was made from this spec with this code.
        keep: after the job, keep only the newest ``keep`` versions (the current one always); None keeps all.
        validation: replay every plan the library answers in MuJoCo and publish the verdicts with it; None
            does not.
        worker_timeout: on Dask, give up (:class:`JobError`, nothing published, the staged entries kept) once no
            worker has been connected for this many seconds; None waits for ever (warning every 10 s).
    """

    spec: LibrarySpec
    out: Path
    workers: int | None = None
    scheduler: str | None = None
    rebuild: bool = False
    keep: int | None = None
    validation: ValidationSpec | None = None
    worker_timeout: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if self.scheduler is not None and self.workers is not None:
            raise InvalidInputError("give either workers (a local cluster) or scheduler (an existing one), not both")
        if self.workers is not None and (isinstance(self.workers, bool) or not isinstance(self.workers, int)
                                         or self.workers < 1):
            raise InvalidInputError(f"workers must be an integer >= 1, got {self.workers!r}")
        if self.keep is not None and (isinstance(self.keep, bool) or not isinstance(self.keep, int) or self.keep < 1):
            raise InvalidInputError(f"keep must be an integer >= 1 (versions kept), got {self.keep!r}")
        if self.worker_timeout is not None and not (isinstance(self.worker_timeout, (int, float))
                                                    and 0 < self.worker_timeout < float("inf")):
            raise InvalidInputError(f"worker_timeout must be a number of seconds > 0, got {self.worker_timeout!r}")

    @property
    def n_workers(self) -> int:
        return self.workers if self.workers is not None else (os.cpu_count() or 1)


@dataclass
class KindCounts:
    """Per kind of entry: how many there are, where they came from and how they ended."""

    total: int = 0  # entries the spec asks for
    reused: int = 0  # taken from staging
    solved: int = 0  # solved (replayed) by this run
    found: int = 0  # found (gaits, connections), ok (same-surface) or passed (verdicts)
    failed: int = 0  # solved or reused, not found / not ok / not passed (stored with their status)
    skipped: int = 0  # not solved because an input gait failed (not stored)
    errors: int = 0  # the task raised (not stored; the job does not publish)
    solve_times: list[float] = field(default_factory=list)  # [s] the records' solve_time

    @property
    def done(self) -> int:
        return self.reused + self.solved


@dataclass(frozen=True)
class TaskFailure:
    """A task that raised instead of returning a record: an internal fault, logged with its context."""

    kind: str
    key: Key
    message: str


@dataclass
class JobResult:
    """The outcome of :func:`run_job`."""

    spec: LibrarySpec
    out: Path
    executor: str
    counts: dict[str, KindCounts]
    failures: list[TaskFailure]
    wall_time: float  # [s]
    version: Path | None = None  # the published version directory, None if nothing was published
    up_to_date: bool = False  # the current version was made from this spec and code: nothing was solved
    removed: list[Path] = field(default_factory=list)  # old versions removed (``keep``)
    validation: ValidationSpec | None = None  # how the verdicts were replayed (None: not validated)
    verdicts: list[dict[str, Any]] = field(default_factory=list)  # the verdict records published
    grown: Grown | None = None  # the entries staged from the published version (a growing library)
    task_times: dict[Any, float] | None = None  # the task graph's times (_Run.task_times), None if nothing was run
    sweep_measured: bool = False  # task_times' sweep is this run's measured wall time (else a lower bound)

    @property
    def published(self) -> bool:
        """A complete library of this spec is current: published by this run, or already up to date."""
        return self.version is not None


# ------------------------------------------------------------------------------------------- helpers
