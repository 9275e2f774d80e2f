"""SIGINT and SIGTERM end the job without publishing, whatever it is doing when they come.

Why a flag and not just KeyboardInterrupt: IPOPT, run by CasADi inside this process (the serial executor),
checks Python's signals during a solve, and CasADi turns the KeyboardInterrupt raised there into an ordinary
failed solve (status ``NonIpopt_Exception_Thrown``). The exception never reaches the job, which would then
record the gait as failed, skip what depends on it, and publish; and an entry made of several solves (the
multi-start sweep of (26)) would simply go on with its next start. So:

- the handler notes the signal (:class:`Interruption`) and raises KeyboardInterrupt (:class:`JobInterrupted`);
- while a solve runs in this process (:meth:`Interruption.solving`), it then keeps interrupting it every
  ``PUMP_PERIOD`` seconds (SIGALRM), so that an entry of many solves ends promptly too;
- every result that comes back after the signal is dropped, not staged, whatever its status: it may have been
  cut short (:meth:`Interruption.discards`);
- where an interruption would leave a half-done step (staging an entry, publishing), the signal is only noted
  (:meth:`Interruption.deferred`) and acted on right after the step.

The job ends with :class:`JobInterrupted` (a KeyboardInterrupt) and exit status 128 + the signal's number:
130 for SIGINT, 143 for SIGTERM. Every entry staged before is kept, so the same command resumes.

Once the version is published (:meth:`Interruption.published`, called by the job inside the deferred publish
step), the job's work is done: a signal that came during the publish, or comes after it (removing old versions,
printing the summary), is logged and changes nothing; the job ends with exit status 0 as it would have without it.
"""

from __future__ import annotations

import contextlib
import logging
import signal
from collections.abc import Iterator
from types import FrameType
from typing import Any

__all__ = ["Interruption", "JobInterrupted", "INTERRUPTED_STATUSES", "PUMP_PERIOD"]

log = logging.getLogger(__name__)

SIGNALS = (signal.SIGINT, signal.SIGTERM)
PUMP_PERIOD = 0.1  # [s] how often a solve running after the signal is interrupted again
# what a solve cut short by KeyboardInterrupt reports (IPOPT through CasADi; CasADi's own stop)
INTERRUPTED_STATUSES = frozenset({"NonIpopt_Exception_Thrown", "User_Requested_Stop", "Interrupted"})


class JobInterrupted(KeyboardInterrupt):
    """The job stopped on a signal; nothing was published (a signal during or after the publish does not
    stop the job: :meth:`Interruption.published`)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class Interruption:
    """The signal received by the job (the first one counts) and the handlers that record it."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._deferring = 0
        self._solving = False
        self._previous_alarm: Any = None  # SIGALRM's handler while the pump runs, else None
        self.version: Any = None  # the version published (a Path), once it is: signals no longer interrupt

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        """128 + the signal's number (130 SIGINT, 143 SIGTERM); 130 if none was recorded."""
        return 128 + (self.signum if self.signum is not None else signal.SIGINT)

    # ------------------------------------------------------------------------------------ handlers
    def handle(self, signum: int, frame: FrameType | None) -> None:
        """SIGINT/SIGTERM: note the signal; outside a deferred step, stop what runs now."""
        if self.version is not None:  # the job's work is done: finish it
            log.warning("%s received after version %s was published: finishing the job (nothing is undone; exit "
                        "status 0)", signal.Signals(signum).name, self.version)
            return
        if self.signum is None:
            self.signum = signum
            log.warning("%s received: stopping%s (the entries staged so far are kept)", signal.Signals(signum).name,
                        " once the step under way (staging an entry, publishing) is complete" if self._deferring
                        else "")
        if self._solving:
            self._start_pump()
        if self._deferring == 0:
            raise JobInterrupted(self.signum)

    def _pump(self, signum: int, frame: FrameType | None) -> None:
        """SIGALRM after the signal: interrupt the solve again (CasADi swallowed the last KeyboardInterrupt)."""
        if not self._solving or self.signum is None:
            self._stop_pump()
        elif self._deferring == 0:
            raise JobInterrupted(self.signum)

    def _start_pump(self) -> None:
        if self._previous_alarm is None:
            self._previous_alarm = signal.signal(signal.SIGALRM, self._pump)
            signal.setitimer(signal.ITIMER_REAL, PUMP_PERIOD, PUMP_PERIOD)

    def _stop_pump(self) -> None:
        if self._previous_alarm is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            # a SIGALRM tripped but not yet handled is skipped by Python once its handler is the default again
            signal.signal(signal.SIGALRM, self._previous_alarm)
            self._previous_alarm = None

    # ------------------------------------------------------------------------------------- the job's side
    def check(self) -> None:
        """Raise JobInterrupted if a signal came (before the version was published)."""
        if self.signum is not None and self.version is None:
            raise JobInterrupted(self.signum)

    def published(self, version: Any) -> None:
        """The version is published (call it inside the deferred publish step): from now on no signal interrupts
        the job; one that came during the publish is logged as such."""
        self.version = version
        if self.signum is not None:
            log.warning("%s came while publishing; the publish was completed: %s (exit status 0)",
                        signal.Signals(self.signum).name, version)

    def discards(self, what: str, record: dict[str, Any] | None) -> bool:
        """Whether a result that came back is to be dropped (not staged): after the signal, any may have been
        cut short by it (a failed solve with status ``NonIpopt_Exception_Thrown``, or the best of the starts
        that were not cut short), so none is staged; it is solved again on the next run."""
        if self.signum is None:
            return False
        status = None if record is None else record.get("status")
        why = "its solver was interrupted" if status in INTERRUPTED_STATUSES else "the signal may have cut it short"
        log.warning("not staging %s, which came back after the signal (status %s): %s; it is solved again on the "
                    "next run", what, status, why)
        return True

    @contextlib.contextmanager
    def solving(self) -> Iterator[None]:
        """A solve running in this process: after a signal it is interrupted again and again until it ends."""
        self._solving = True
        try:
            if self.signum is not None:
                raise JobInterrupted(self.signum)
            yield
        finally:
            self._solving = False  # first: a SIGALRM from now on only stops the pump
            self._stop_pump()

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A step that must not be cut in half: a signal during it is noted, and acted on right after it."""
        self._deferring += 1
        try:
            yield
        finally:
            self._deferring -= 1
        if self._deferring == 0:
            self.check()

    @contextlib.contextmanager
    def installed(self) -> Iterator[Interruption]:
        """Handle SIGINT and SIGTERM for the block (main thread only; elsewhere signals are left alone)."""
        try:
            previous = {sig: signal.signal(sig, self.handle) for sig in SIGNALS}
        except ValueError:  # not the main thread
            yield self
            return
        try:
            yield self
        finally:
            self._solving = False
            self._stop_pump()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
