"""The service under faults (issue 11): a SIGKILLed service leaves no process behind (one worker or several,
also the children of a restarted worker); a killed solver process costs one request a 503 naming the cause,
and the next request is answered; a half-sent request is dropped after a time limit; a shutdown leaks no
semaphore; uvicorn's factory mode on a missing library stops instead of restarting its workers forever."""

from __future__ import annotations

import os
import signal

import pytest
from _service_support import alive, descendants, run_server, wait_for

KILL_GUARD = 60.0  # [s] hang guard: the children of a killed service are gone long before


def spawned(pid: int) -> dict[int, str]:
    """The multiprocessing children below ``pid``: uvicorn workers, solver and composer processes."""
    return {p: cmd for p, cmd in descendants(pid).items() if "spawn_main" in cmd}


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigkilled_service_leaves_no_process_behind(library_path, tmp_path, workers):
    expected = 2 if workers == 1 else workers * 3  # per uvicorn worker: a composer and one solver process
    with run_server(library_path, tmp_path, workers=workers, max_concurrent_solves=1, warm_cache="false") as server:
        master = server.process.pid
        wait_for(lambda: len(spawned(master)) >= expected, f"{expected} worker processes")
        if workers > 1:  # a worker killed and restarted by uvicorn: its new children must go with the service too
            worker = min(p for p in spawned(master) if _parent(p) == master)
            before = set(spawned(master))
            os.kill(worker, signal.SIGKILL)
            wait_for(lambda: len(set(spawned(master)) - before) >= 3, "the restarted worker and its children")
        family = descendants(master)
        assert family, "the service has child processes"
        server.process.kill()
        server.process.wait(timeout=KILL_GUARD)
        wait_for(lambda: not any(alive(p) for p in family), "every process of the killed service gone",
                 KILL_GUARD)


def _parent(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[1])
