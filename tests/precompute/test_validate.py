"""``python -m precompute --validate``, run for real on a tiny grid: every plan the library answers is replayed in
MuJoCo and its verdict published inside the version; a current library without verdicts is validated without
solving; a job killed while replaying resumes without replaying what it staged; on a 2-worker Dask
LocalCluster the solves and the replays give the serial library and verdicts.

Grid: 0.25, 0.26, 0.27 m/s, max jump 0.01, v_f = 0.27, N = 2, so that the equally spaced chain 0.25 -> 0.26 ->
0.27 exists: 3 gaits, 6 ramp, 6 same-surface and 2 connecting plans (17 replays of N + 2 + 1 steps)."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zarr
from _jobs import GRID_ARGS, ReferenceRun, signal_job_when

from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.validation import plan_digest
from gaitlib.planner import Planner, library_plans

VALIDATE_ARGS = ["--validate", "--validate-steps", "1"]
# no optimal transitions stored, none replayed
VERDICT_COUNTS = {"gait": 3, "ramp": 6, "same_surface": 6, "connecting": 6, "optimal": 0}
SOLVED_GROUPS = ("gaits", "connections", "same_surface")
JOB_TIMEOUT = 1800.0  # [s] hang guard of one job (about a minute on an idle 2-core machine)
KILL_AFTER_VERDICTS = 5  # SIGKILL the replaying job once this many verdicts are staged
CLUSTER_REL_TOL = 1e-8  # Dask workers vs the serial run (both single-threaded BLAS)
NOT_COMPARED = {"solve_time", "wall_time"}  # wall-clock, not results


def job_command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "precompute", *GRID_ARGS, "--out", str(out), "--no-progress", "--log-level",
            "INFO", *extra]


def run_job(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(job_command(out, *extra), capture_output=True, text=True, timeout=JOB_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def groups(out: Path, names: tuple[str, ...]) -> dict[str, dict[str, np.ndarray]]:
    root = zarr.open_group(str(OrbitLibrary.open(out).path), mode="r")
    return {g: {n: np.asarray(a[...]) for n, a in root[g].arrays() if n not in NOT_COMPARED} for g in names}


def assert_same(got: dict[str, Any], want: dict[str, Any], rel: float = 0.0) -> None:
    assert got.keys() == want.keys()
    for group in want:
        assert got[group].keys() == want[group].keys(), group
        for name, w in want[group].items():
            if w.dtype.kind == "f":
                np.testing.assert_allclose(got[group][name], w, rtol=rel, atol=1e-12 if rel else 0.0,
                                           equal_nan=True, err_msg=f"{group}/{name}")
            else:
                np.testing.assert_array_equal(got[group][name], w, err_msg=f"{group}/{name}")


def staged_verdicts(out: Path) -> list[Path]:
    return [p for p in out.glob("staging/*/verdicts/*/*.json") if not p.name.startswith(".")]


@pytest.fixture(scope="module")
def plain_library(reference: ReferenceRun) -> Path:
    """The tiny grid built without --validate (serially): the package's reference run (conftest.py), read-only."""
    return reference.out


@pytest.fixture(scope="module")
def validated_library(plain_library: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, str]:
    """A copy of the plain library, then ``--validate`` on it (serially): (library, job stdout, job stderr)."""
    out = tmp_path_factory.mktemp("validated") / "lib"
    shutil.copytree(plain_library, out, symlinks=True)
    proc = run_job(out, "--workers", "1", *VALIDATE_ARGS)
    return out, proc.stdout, proc.stderr


@pytest.mark.slow
def test_validate_replays_every_plan_the_library_answers_and_publishes_the_verdicts(
        plain_library: Path, validated_library: tuple[Path, str, str]) -> None:
    out, stdout, stderr = validated_library
    assert "validating it (nothing to solve)" in stderr and "solving every entry" not in stderr, stderr
    lib = OrbitLibrary.open(out)
    assert lib.path != OrbitLibrary.open(plain_library).path  # a new version, published atomically
    assert_same(groups(out, SOLVED_GROUPS), groups(plain_library, SOLVED_GROUPS))  # its entries untouched
    assert lib.validation is not None
    stored = {(v.method, v.v1, v.v2) for v in lib.validation}
    assert stored == set(library_plans(lib)) and len(lib.validation) == sum(VERDICT_COUNTS.values())
    summary = lib.validation_summary()
    assert summary is not None
    assert {m: c["validated"] for m, c in summary["by_method"].items()} == VERDICT_COUNTS
    assert re.search(r"connecting\s+6\s+\d+\s+\d+\s+0\s+0\s+6\s", stdout), stdout  # the job's table
    planner = Planner(lib)
    for method, v1, v2 in library_plans(lib):
        v = lib.verdict(v1, v2, method)
        assert not v.error and v.steps_requested == 2 + 2 + 1, v
        if method != "gait":  # what a reader of the published library is served is what was replayed
            assert v.plan_sha256 == plan_digest(planner.plan(v1, v2, steps=2, method=method).to_dict())
    # every tiny-grid plan walks; the verdict's numbers are a replay's, not defaults
    assert summary["passed"] == summary["validated"], summary["failures"]
    # stored in two parts: the physical part passed, the fidelity part's figures per step
    assert summary["format"] == "two-part" and 0 <= summary["fidelity_within"] <= summary["validated"]
    assert all(len(r.step_effort_errors) == r.steps_completed for r in lib.validation)
    v = lib.verdict(0.25, 0.27, "connecting")
    assert 0.0 < v.max_effort_error < 0.05 and 0.0 < v.max_stance_pitch < 1e-2 and v.simulated_time > 3.0

    again = run_job(out, "--workers", "1", *VALIDATE_ARGS)  # same spec, code and replay settings: up to date
    assert "is up to date" in again.stderr and "holds verdicts replayed the same way" in again.stderr
    assert OrbitLibrary.open(out).path == lib.path


@pytest.mark.slow
def test_killed_validation_resumes_without_replaying_what_it_staged(
        plain_library: Path, validated_library: tuple[Path, str, str], tmp_path: Path) -> None:
    out = tmp_path / "lib"
    shutil.copytree(plain_library, out, symlinks=True)
    rc = signal_job_when(job_command(out, "--workers", "1", *VALIDATE_ARGS), tmp_path / "killed.log",
                         signal.SIGKILL, lambda: len(staged_verdicts(out)) >= KILL_AFTER_VERDICTS, "verdicts staged",
                         JOB_TIMEOUT)
    assert rc == -signal.SIGKILL
    staged = len(staged_verdicts(out))
    assert KILL_AFTER_VERDICTS <= staged < sum(VERDICT_COUNTS.values())
    assert OrbitLibrary.open(out).validation is None  # still the version without verdicts

    resumed = run_job(out, "--workers", "1", *VALIDATE_ARGS)
    assert f"reusing {staged} staged verdicts" in resumed.stderr, resumed.stderr
    verdict_table = resumed.stdout[resumed.stdout.index("MuJoCo verdicts"):]
    rows = re.findall(r"^(gait|ramp|same_surface|connecting|optimal)\s+(\d+)\s+\d+\s+\d+\s+\d+\s+(\d+)\s+(\d+)\s",
                      verdict_table, re.MULTILINE)
    assert len(rows) == len(VERDICT_COUNTS), resumed.stdout
    assert sum(int(reused) for _, _, reused, _ in rows) == staged, resumed.stdout
    assert sum(int(replayed) for _, _, _, replayed in rows) == sum(VERDICT_COUNTS.values()) - staged
    assert_same(groups(out, ("validation",)), groups(validated_library[0], ("validation",)))
    assert not staged_verdicts(out), "staging is removed once published"


@pytest.mark.slow
def test_solves_and_replays_on_a_two_worker_cluster_give_the_serial_library(
        plain_library: Path, validated_library: tuple[Path, str, str], tmp_path: Path) -> None:
    out = tmp_path / "lib"
    command = [c for c in job_command(out, "--workers", "2", *VALIDATE_ARGS) if c != "--no-progress"]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=JOB_TIMEOUT)  # with progress lines
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "Dask LocalCluster (2 worker processes x 1 thread)" in proc.stdout
    # the sweep (26) of a worker reports each gait in the job's log as it finishes (precompute.forward)
    for k in (1, 2, 3):
        assert re.search(rf"gaitlib.optimization.sweep: worker \S+: sweep \(26\): gait {k} of 3, ", proc.stderr), \
            proc.stderr[-4000:]
    # a normal end: the cluster is closed without distributed logging that it kills its workers
    assert not re.search(r"killing", proc.stderr, re.IGNORECASE), proc.stderr[-4000:]
    assert f"validating {sum(VERDICT_COUNTS.values())} plans in MuJoCo" in proc.stderr, proc.stderr
    assert_same(groups(out, SOLVED_GROUPS), groups(plain_library, SOLVED_GROUPS), CLUSTER_REL_TOL)
    assert_same(groups(out, ("validation",)), groups(validated_library[0], ("validation",)), CLUSTER_REL_TOL)
    assert not (out / "staging").exists()  # the unpublished candidate version went with the staging


def test_validate_steps_needs_validate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from precompute import main

    assert main(["--out", str(tmp_path / "lib"), *GRID_ARGS, "--validate-steps", "3"]) == 2
    assert "argument --validate-steps: only with --validate, got --validate-steps 3" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "lib"), *GRID_ARGS, "--validate", "--validate-steps", "51"]) == 2
    assert "argument --validate-steps: must be an integer [0, 50], got '51'" in capsys.readouterr().err
