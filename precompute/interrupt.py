"""SIGINT and SIGTERM end the job without publishing, whatever it is doing when they come.

Why a flag and not just KeyboardInterrupt: IPOPT, run by CasADi inside this process, checks Python's signals
during a solve, and CasADi turns the KeyboardInterrupt raised there into an ordinary failed solve (status
``NonIpopt_Exception_Thrown``): the exception never reaches the job, which would then record the gait as
failed, skip what depends on it, and publish. So the handler first notes the signal (:class:`Interruption`),
then raises KeyboardInterrupt to cut the running solve short. After every solve the job asks
:meth:`Interruption.discards`: a result that is not a success, coming back after a signal, is taken as cut
short and not staged. Where an interruption would leave a half-done step (staging an entry, publishing), the
handler only notes the signal (:meth:`Interruption.deferred`) and the job stops right after the step.

The job ends with :class:`JobInterrupted` (a KeyboardInterrupt) and exit status 128 + the signal's number:
130 for SIGINT, 143 for SIGTERM. Every entry staged before is kept, so the same command resumes.
"""

from __future__ import annotations

import contextlib
import logging
import signal
from collections.abc import Iterator
from types import FrameType
from typing import Any

__all__ = ["Interruption", "JobInterrupted", "INTERRUPTED_STATUSES"]

log = logging.getLogger(__name__)

SIGNALS = (signal.SIGINT, signal.SIGTERM)
# what a solve cut short by KeyboardInterrupt reports (IPOPT through CasADi; CasADi's own stop)
INTERRUPTED_STATUSES = frozenset({"NonIpopt_Exception_Thrown", "User_Requested_Stop", "Interrupted"})


class JobInterrupted(KeyboardInterrupt):
    """The job stopped on a signal; nothing was published (unless it came while publishing)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class Interruption:
    """The signals received by the job (the first one counts) and the handler that records them."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._deferring = 0

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        """128 + the signal's number (130 SIGINT, 143 SIGTERM); 130 if none was recorded."""
        return 128 + (self.signum if self.signum is not None else signal.SIGINT)

    def handle(self, signum: int, frame: FrameType | None) -> None:
        """The signal handler: note the signal; outside a deferred step, stop what runs now."""
        first = self.signum is None
        if first:
            self.signum = signum
            log.warning("%s received: stopping (the entries staged so far are kept)", signal.Signals(signum).name)
        if self._deferring == 0:
            raise JobInterrupted(self.signum if self.signum is not None else signum)

    def check(self) -> None:
        """Raise JobInterrupted if a signal came."""
        if self.signum is not None:
            raise JobInterrupted(self.signum)

    def discards(self, kind: str, record: dict[str, Any] | None, ok: bool) -> bool:
        """Whether a solve that came back is to be dropped (not staged): after a signal, anything but a success
        may have been cut short by it (status ``NonIpopt_Exception_Thrown`` and the like)."""
        if self.signum is None or (record is not None and ok):
            return False
        status = None if record is None else record.get("status")
        why = "its solver was interrupted" if status in INTERRUPTED_STATUSES else "it may have been cut short"
        log.warning("not staging the %s entry that ended after the signal with status %s: %s; it is solved again "
                    "on the next run", kind, status, why)
        return True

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
            for sig, handler in previous.items():
                signal.signal(sig, handler)
