"""Progress of a job: a rich bar per kind of entry on a terminal, plain log lines elsewhere (CI logs)."""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from typing import Any, Protocol

__all__ = ["Reporter", "NullReporter", "LogReporter", "RichReporter"]

log = logging.getLogger("precompute.progress")

LABELS = {"gaits": "gaits (26)", "connections": "connections (30)", "same_surface": "same surface (29)",
          "optimal": "optimal transitions",
          "verdicts/gait": "MuJoCo: gaits", "verdicts/ramp": "MuJoCo: ramp", "verdicts/same_surface": "MuJoCo: u2",
          "verdicts/connecting": "MuJoCo: u3", "verdicts/optimal": "MuJoCo: optimal"}


def _not_ok(kind: str) -> str:
    """What an entry that is not ok is: a solve not found, a replay that did not pass."""
    return "not passed" if kind.startswith("verdicts/") else "not found"


class Reporter(Protocol):
    """Receives the job's progress events."""

    def start(self, totals: Mapping[str, int]) -> None:
        """A phase begins (the solves, then with --validate the replays) with these entries to do."""

    def advance(self, kind: str, *, reused: bool, ok: bool) -> None: ...

    def skip(self, kind: str, n: int) -> None: ...

    def close(self) -> None: ...


class NullReporter:
    """Reports nothing."""

    def start(self, totals: Mapping[str, int]) -> None:
        pass

    def advance(self, kind: str, *, reused: bool, ok: bool) -> None:
        pass

    def skip(self, kind: str, n: int) -> None:
        pass

    def close(self) -> None:
        pass


class LogReporter:
    """One INFO line at the start of a phase, then every ``interval`` seconds while entries come, and one whenever
    a kind of entry is complete. (The sweep (26), one long task, reports each gait itself:
    :data:`precompute.cli.PROGRESS_LOGGERS`.)"""

    def __init__(self, interval: float = 10.0) -> None:
        self.interval = interval  # [s]
        self.totals: dict[str, int] = {}
        self.done: dict[str, int] = {}
        self.not_ok: dict[str, int] = {}
        self._t0 = self._last = time.perf_counter()

    def start(self, totals: Mapping[str, int]) -> None:
        """A phase begins: a line at once (0 done), so that a log shows the job at work from its start."""
        self.totals = dict(totals)
        self.done = dict.fromkeys(totals, 0)
        self.not_ok = dict.fromkeys(totals, 0)
        self._t0 = self._last = time.perf_counter()
        log.info(self._line())

    def _line(self) -> str:
        parts = [f"{k} {self.done[k]}/{self.totals[k]}"
                 + (f" ({self.not_ok[k]} {_not_ok(k)})" if self.not_ok[k] else "") for k in self.totals
                 if self.totals[k] or self.done[k]]  # a kind the spec does not ask for is left out
        return f"progress: {', '.join(parts)}; {time.perf_counter() - self._t0:.0f} s"

    def _complete(self, kind: str) -> bool:
        return self.done[kind] == self.totals[kind]

    def advance(self, kind: str, *, reused: bool, ok: bool) -> None:
        self.done[kind] += 1
        self.not_ok[kind] += not ok
        now = time.perf_counter()
        if self._complete(kind) or now - self._last >= self.interval:
            self._last = now
            log.info(self._line())

    def skip(self, kind: str, n: int) -> None:
        self.totals[kind] -= n
        if self._complete(kind):
            log.info(self._line())

    def close(self) -> None:
        pass


class RichReporter:
    """A live bar per kind of entry on ``console`` (the same console the log handler writes to)."""

    def __init__(self, console: Any) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(TextColumn("{task.description:<18}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[note]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                                 console=console, transient=False)
        self.tasks: dict[str, Any] = {}
        self.not_ok: dict[str, int] = {}
        self.reused: dict[str, int] = {}

    def start(self, totals: Mapping[str, int]) -> None:
        for kind, n in totals.items():
            self.tasks[kind] = self.progress.add_task(LABELS.get(kind, kind), total=n, note="")
            self.not_ok[kind] = self.reused[kind] = 0
        self.progress.start()

    def _note(self, kind: str) -> str:
        bits = [f"{self.reused[kind]} reused"] if self.reused[kind] else []
        bits += [f"{self.not_ok[kind]} {_not_ok(kind)}"] if self.not_ok[kind] else []
        return ", ".join(bits)

    def advance(self, kind: str, *, reused: bool, ok: bool) -> None:
        self.reused[kind] += reused
        self.not_ok[kind] += not ok
        self.progress.update(self.tasks[kind], advance=1, note=self._note(kind))

    def skip(self, kind: str, n: int) -> None:
        task = self.progress.tasks[self.tasks[kind]]
        self.progress.update(self.tasks[kind], total=(task.total or 0) - n)

    def close(self) -> None:
        self.progress.stop()
