"""The executors' environment and order: what a LocalCluster's workers inherit, and which task runs first."""

from __future__ import annotations

import os

import pytest

from precompute.executors import DaskExecutor, SerialExecutor
from precompute.tasks import Task, priority


def _environment(names: tuple[str, ...]) -> dict[str, str | None]:
    return {name: os.environ.get(name) for name in names}


NAMES = ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")
# a scheduler of another test's cluster may hold Dask's default HTTP port: this one then takes another
pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use")


def test_local_cluster_workers_keep_glibcs_malloc_defaults_and_one_blas_thread(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Dask's default pre-spawn environment sets MALLOC_TRIM_THRESHOLD_=65536, which made every large allocation
    of a solve a fresh mapping (precompute.executors._pre_spawn_environ); the job's workers do not get it."""
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with DaskExecutor(n_workers=1) as ex:
        (env,) = ex._client.run(_environment, NAMES).values()
    assert env == {"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    assert "MALLOC_TRIM_THRESHOLD_" not in os.environ  # nor is it left in this process for later children


def test_a_malloc_setting_the_user_exports_reaches_the_workers(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "1048576")
    with DaskExecutor(n_workers=1) as ex:
        (env,) = ex._client.run(_environment, NAMES).values()
    assert env["MALLOC_TRIM_THRESHOLD_"] == "1048576"


def test_tasks_run_by_kind_then_by_their_order_within_the_kind() -> None:
    def task(kind: str, v: float, order: float = 0.0) -> Task:
        return Task(kind, (v, v + 0.01), (), None, order)

    tasks = [task("same_surface", 0.15), task("optimal", 0.16, 0.2), task("connections", 0.17),
             task("optimal", 0.18, 0.9), task("gaits", 0.19), task("optimal", 0.20, 0.0)]
    ranked = sorted(tasks, key=priority, reverse=True)
    assert [(t.kind, t.order) for t in ranked] == [("gaits", 0.0), ("optimal", 0.9), ("optimal", 0.2),
                                                   ("optimal", 0.0), ("connections", 0.0), ("same_surface", 0.0)]
    serial = SerialExecutor()
    for t in tasks:
        serial.submit(t, {})
    assert [t for _, _, t, _ in sorted(serial._queue)] == ranked  # the heap pops in this order
