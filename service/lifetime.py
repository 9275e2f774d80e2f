"""Child processes of the service end with the process that started them.

A service that is killed (SIGKILL, the OOM killer, a crash) cannot stop its worker processes itself, and
without help they are reparented to init and run on, each holding its CasADi solvers (about 0.4 GB per
killed service, measured). :func:`die_with_parent` is called first thing in every such child (the solver and
composer processes, and the uvicorn worker processes of ``--workers N``): the child then ends as soon as its
parent does, and its own children in turn. Two mechanisms:

- on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the child the moment its parent exits.
  The kernel watches the parent *thread* that started the child, so it is only set when the parent started
  the child from its main thread (the event loop's thread of the service; see ``parent_main_thread``);
- everywhere, a daemon thread that checks ``os.getppid()`` every ``WATCH_PERIOD`` seconds and ends the
  process once the parent is gone (it may wait for a long computation holding the GIL to finish).

multiprocessing's resource tracker needs neither: it exits by itself once every process holding its pipe is
gone.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent", "EXIT_ORPHANED"]

log = logging.getLogger("service.lifetime")

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>
WATCH_PERIOD = 0.5  # [s] how often the watchdog thread looks at the parent
EXIT_ORPHANED = 70  # exit status of a child whose parent is gone (os._exit: no clean-up of a dead service)


def die_with_parent(*, parent_main_thread: bool = True) -> None:
    """End this process when its parent ends (call it in the child, before any work).

    Args:
        parent_main_thread: the parent started this process from its main thread, so the kernel's
            parent-death signal is safe to use (it fires when that *thread* ends).
    """
    parent = multiprocessing.parent_process()
    parent_pid = parent.pid if parent is not None and parent.pid is not None else os.getppid()
    if parent_main_thread and sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            log.warning("prctl(PR_SET_PDEATHSIG) failed (errno %d); relying on the watchdog thread",
                        ctypes.get_errno())
    if os.getppid() != parent_pid:  # the parent died before the signal was set up
        os._exit(EXIT_ORPHANED)
    threading.Thread(target=_watch, args=(parent_pid,), name="parent-watchdog", daemon=True).start()


def _watch(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(WATCH_PERIOD)
    os._exit(EXIT_ORPHANED)
