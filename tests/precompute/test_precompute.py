"""The precompute job (``python -m precompute``), run for real: a job killed with SIGKILL and restarted
ends with the same library and reuses what it had staged; a job interrupted with SIGINT or SIGTERM at any
moment publishes nothing, stages no solve the signal cut short, exits 130 / 143 and resumes; a reader never
sees a partial library; a re-run of a finished job with the same spec and code solves nothing and adds no
version (--rebuild solves it again, --keep N removes old versions); bad arguments exit 2 naming the flag. (That a
2-worker LocalCluster builds the serial run's library, solves and verdicts alike, is tested in test_validate.py.)

The uninterrupted serial run of the small grid is made once (the package fixture ``reference`` of conftest.py,
watched by a reader while it runs) and shared with test_validate.py, whose library it also is."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _jobs import (
    COUNTS,
    GRID_ARGS,
    JOB_TIMEOUT,
    N_ENTRIES,
    SPEEDS,
    ReferenceRun,
    assert_same_library,
    job_command,
    library_arrays,
    poll_reader_during_job,
    run_job,
    signal_job_when,
    staged_entries,
)

from gaitlib.errors import LibraryError
from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import OrbitLibrary
from precompute import main
from precompute.cli import summary
from precompute.interrupt import INTERRUPTED_STATUSES
from precompute.job import library_lock
from precompute.results import JobResult, KindCounts
from precompute.tasks import KINDS

# --- timing (the time limits guard against hangs; nothing asserts how fast a job is) ---
RESUME_REL_TOL = 1e-9  # restarted vs uninterrupted serial run (same process kind: expected exact)
KILL_AFTER_ENTRIES = 4  # SIGKILL once this many entries are staged: all gaits and a connection


# ---------------------------------------------------------------------------------------- interruption
@pytest.mark.slow
def test_killed_job_resumes_to_the_same_library_reusing_its_staged_entries(tmp_path: Path,
                                                                           reference: ReferenceRun) -> None:
    out = tmp_path / "lib"
    rc = signal_job_when(job_command(out, "--workers", "1"), tmp_path / "first.log", signal.SIGKILL,
                         lambda: len(staged_entries(out)) >= KILL_AFTER_ENTRIES, "entries staged", JOB_TIMEOUT)
    assert rc == -signal.SIGKILL
    staged = staged_entries(out)
    assert KILL_AFTER_ENTRIES <= len(staged) < N_ENTRIES
    with pytest.raises(LibraryError):
        OrbitLibrary.open(out)  # nothing published yet
    # and one staged entry is damaged meanwhile: it must be solved again, not trusted
    damaged = sorted(p for p in staged if p.parent.name == "connections")[0]
    damaged.write_bytes(damaged.read_bytes()[:-10])

    resumed = run_job(out, "--workers", "1")
    reuse = re.search(r"reusing (\d+) staged entries", resumed.stderr)
    assert reuse is not None, resumed.stderr
    assert int(reuse.group(1)) == len(staged) - 1
    assert "ignoring damaged staged entry" in resumed.stderr
    assert re.search(r"gaits\s+3\s+3\s+0\s+0\s+0\s+3\s+0\s", resumed.stdout), resumed.stdout  # all 3 reused
    assert_same_library(library_arrays(out), reference.arrays, RESUME_REL_TOL)
    assert not staged_entries(out), "staging is removed once published"


# the grid of the interrupt test (issue 11): 2 gaits, 2 connections, 2 same-surface pairs
SMALL_GRID_ARGS = ["--speeds", "0.25:0.27:0.02", "--max-jump", "0.02", "--v-f", "0.27", "--steps", "3"]
MID_SOLVE_DELAY = 0.3  # [s] after an entry is staged the next solve runs (a gait takes 1 s or more to solve)
SOLVING_DELAY = 2.0  # [s] after the job says it is solving, its first entry (the gaits' multi-start sweep) runs


def current_target(out: Path) -> str | None:
    link = out / "current"
    return os.readlink(link) if link.is_symlink() else None


def staged_statuses(out: Path) -> list[str]:
    return [json.loads(p.read_text())["record"]["status"] for p in staged_entries(out)]


def interrupted_job(out: Path, log_path: Path, sig: signal.Signals, *extra: str, after_log: str | None = None,
                    after_entries: int | None = None, delay: float = 0.0) -> tuple[int, str]:
    """Start a serial job on the small grid (with the arguments ``extra``), send ``sig`` once its log shows
    ``after_log`` or once ``after_entries`` entries are staged (then ``delay`` seconds later), and return its exit
    status and log."""
    command = [sys.executable, "-m", "precompute", *SMALL_GRID_ARGS, "--out", str(out), "--workers", "1",
               "--no-progress", "--log-level", "INFO", *extra]
    rc = signal_job_when(command, log_path, sig,
                         lambda: (after_log is not None and after_log in log_path.read_text())
                         or (after_entries is not None and len(staged_entries(out)) >= after_entries),
                         "the job never got there", JOB_TIMEOUT, delay)
    return rc, log_path.read_text()


@pytest.mark.slow
def test_signal_at_any_moment_publishes_nothing_and_the_job_resumes(tmp_path: Path) -> None:
    """SIGINT / SIGTERM before the first solve finished, in the middle of a later solve, and in the middle of a
    rebuild while a library is published: exit 130 / 143, nothing published (current unchanged), nothing that
    came back after the signal staged (CasADi turns the KeyboardInterrupt into a failed solve,
    NonIpopt_Exception_Thrown); then the same command resumes from the staged entries and publishes."""
    out = tmp_path / "lib"
    # 1. SIGINT while the first gait is being solved: nothing is kept
    rc, log = interrupted_job(out, tmp_path / "1.log", signal.SIGINT, after_log="building orbit library")
    assert rc == 130, log
    assert current_target(out) is None and not staged_entries(out), log
    assert "nothing published" in log and "published at" not in log

    # 2. SIGTERM in the middle of the next solve: what was staged stays, the solve cut short is not staged
    rc, log = interrupted_job(out, tmp_path / "2.log", signal.SIGTERM, after_entries=len(staged_entries(out)) + 1,
                              delay=MID_SOLVE_DELAY)
    assert rc == 143, log
    assert current_target(out) is None, log
    staged = staged_statuses(out)
    assert staged and not INTERRUPTED_STATUSES & set(staged), (staged, log)

    # 3. the same command resumes from what is staged and publishes
    resumed = subprocess.run([sys.executable, "-m", "precompute", *SMALL_GRID_ARGS, "--out", str(out), "--workers",
                              "1", "--no-progress"], capture_output=True, text=True, timeout=JOB_TIMEOUT)
    assert resumed.returncode == 0, resumed.stderr[-4000:]
    assert f"reusing {len(staged)} staged entries" in resumed.stderr, resumed.stderr
    published = current_target(out)
    assert published is not None
    lib = OrbitLibrary.open(out)
    assert lib.attrs["counts"] == {"gaits": 2, "connections": 2, "same_surface": 2, "optimal": 0}
    assert not INTERRUPTED_STATUSES & set(lib.gait_statuses().values())

    # 4. a rebuild interrupted in the middle of its first solves: the published library stays current
    versions = sorted(p.name for p in (out / "versions").iterdir())
    rc, log = interrupted_job(out, tmp_path / "4.log", signal.SIGINT, "--rebuild", after_log="solving every entry",
                              delay=SOLVING_DELAY)
    assert rc == 130, log
    assert current_target(out) == published and sorted(p.name for p in (out / "versions").iterdir()) == versions
    assert not INTERRUPTED_STATUSES & set(staged_statuses(out)), log
    assert OrbitLibrary.open(out).path == lib.path  # readers still get the complete library


# the cheapest grid a job can build (issue 29): 2 gaits, no connection, 2 same-surface pairs of N = 1
TINY_GRID_ARGS = ["--speeds", "0.25,0.27", "--max-jump", "0.01", "--v-f", "0.27", "--steps", "1"]
PUBLISH_POLL = 0.002  # [s] how often the test looks for the version being written (versions/.*.partial)


def _filled_pipe() -> tuple[int, int]:
    """A pipe whose buffer is full: a process writing to it blocks until the reader drains it."""
    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        while True:
            os.write(w, b"x" * 4096)
    except BlockingIOError:
        pass
    os.set_blocking(w, True)
    return r, w


def _published_line(log_path: Path) -> bool:
    """The job's log says its version is published (the publish step is over)."""
    text = log_path.read_text()
    return "the publish was completed" in text or "received after version" in text


def _blocked_writing(pid: int) -> bool:
    """The process waits to write into a pipe (Linux: its wait channel; True where the kernel does not say)."""
    try:
        wchan = Path(f"/proc/{pid}/wchan").read_text().strip()
    except OSError:
        return True
    return wchan in ("", "0") or "pipe_write" in wchan


@pytest.mark.slow
def test_signal_during_or_after_the_publish_exits_0_with_the_version_published(tmp_path: Path) -> None:
    """SIGTERM while the version is written (caught with SIGSTOP once ``versions/.*.partial`` appears) and SIGINT
    once it is published (the job blocked printing its summary into a full pipe): the version is published, the exit
    status is 0 and the log says what happened, not "nothing published"."""
    out = tmp_path / "lib"
    command = [sys.executable, "-m", "precompute", *TINY_GRID_ARGS, "--out", str(out), "--workers", "1",
               "--no-progress", "--log-level", "INFO"]
    log_path = tmp_path / "job.log"
    r, w = _filled_pipe()
    with log_path.open("w") as log:
        proc = subprocess.Popen(command, stdout=w, stderr=log, text=True)
    os.close(w)
    drained = b""
    try:
        deadline = time.monotonic() + JOB_TIMEOUT
        while not list((out / "versions").glob(".*.partial")):  # the publish step begins
            assert proc.poll() is None, f"the job ended before its publish was seen:\n{log_path.read_text()}"
            assert time.monotonic() < deadline, "no publish in time"
            time.sleep(PUBLISH_POLL)
        proc.send_signal(signal.SIGSTOP)
        during = current_target(out) is None  # stopped before `current` was switched: inside the publish step
        proc.send_signal(signal.SIGTERM)
        proc.send_signal(signal.SIGCONT)
        # published: then the job prints its summary into the full pipe and blocks there
        wait_until = time.monotonic() + JOB_TIMEOUT
        # (the log line that the version is published comes once the publish step is over: where the kernel does not
        # say what a process waits on, the switch of `current` alone would let SIGINT land inside the publish step)
        while current_target(out) is None or not _blocked_writing(proc.pid) or not _published_line(log_path):
            assert proc.poll() is None, f"the job ended before it printed its summary:\n{log_path.read_text()}"
            assert time.monotonic() < wait_until, "not published in time"
            time.sleep(PUBLISH_POLL)
        proc.send_signal(signal.SIGINT)
        with os.fdopen(r, "rb") as pipe:
            drained = pipe.read()  # let it go on
        rc = proc.wait(timeout=JOB_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = log_path.read_text()
    assert rc == 0, log
    assert b"published at" in drained, drained[-2000:]
    assert "nothing published" not in log, log
    assert OrbitLibrary.open(out).attrs["counts"] == {"gaits": 2, "connections": 0, "same_surface": 2, "optimal": 0}
    assert not staged_entries(out)
    if during:
        assert "SIGTERM came while publishing; the publish was completed" in log, log
    assert "SIGINT received after version" in log, log
    assert "the library was published; exit status 0" in log, log


# ---------------------------------------------------------------------------------------- readers
@pytest.mark.slow
def test_reader_never_sees_a_partial_library_and_a_rerun_adds_no_identical_version(reference: ReferenceRun,
                                                                                  tmp_path: Path) -> None:
    """A reader polling during the first build and a --rebuild sees nothing, then complete versions only; the
    same command once more solves nothing and publishes no identical version, and --keep 1 leaves only current.
    (The rebuild runs on a copy of the reference library, which the other tests read.)"""
    out = tmp_path / "lib"
    shutil.copytree(reference.out, out, symlinks=True)
    # first build: nothing, then the complete library
    first = reference.outcomes
    kinds = [k for k, _ in first]
    n_missing = kinds.index("ok")
    assert n_missing >= 1 and all(k == "missing" for k in kinds[:n_missing])
    assert all(k == "ok" for k in kinds[n_missing:]), "once published, a library stays readable"
    assert all(counts == COUNTS for _, (_, counts) in first[n_missing:])
    old_version = out / "versions" / first[-1][1][0].name  # the same version, in the copy
    assert OrbitLibrary.open(out).path == old_version

    # rebuild: the old complete version until the switch, then the new one; never anything else
    second = poll_reader_during_job(out, tmp_path / "second.log", "--rebuild")
    assert len(second) >= 2, "the reader polled while the job ran"
    assert all(kind == "ok" and counts == COUNTS for kind, (_, counts) in second)
    versions = [version for _, (version, _) in second]
    new_version = versions[-1]
    assert new_version != old_version
    switch = versions.index(new_version)
    assert switch >= 1 and set(versions[:switch]) == {old_version} and set(versions[switch:]) == {new_version}
    assert OrbitLibrary.open(old_version).path == old_version  # the old version stays for readers holding it

    # the same command again: up to date, nothing solved, no identical version added; --keep 1 removes the old
    again = run_job(out, "--workers", "1", "--keep", "1")
    assert "is up to date" in again.stderr and "solving" not in again.stderr, again.stderr
    assert "nothing solved, no new version" in again.stdout, again.stdout
    assert sorted(p.name for p in (out / "versions").iterdir()) == [new_version.name], "only the current stays"
    assert OrbitLibrary.open(out).path == new_version


# ---------------------------------------------------------------------------------------- arguments
@pytest.mark.parametrize(("args", "flag", "says"), [
    (["--speeds", "0.30:0.20:0.01"], "--speeds", "STOP >= START"),
    (["--speeds", "fast"], "--speeds", "'fast'"),
    (["--speeds", "0.005,0.30"], "--speeds", "[0.01, 2] m/s"),
    (["--speeds", "0.30"], "--speeds", "at least two"),
    (["--speeds", "0.2,0.2000001,0.3"], "--speeds", "strictly increasing"),
    (["--max-jump", "-0.1"], "--max-jump", "(0, 10) m/s, got '-0.1'"),
    (["--max-jump", "nan"], "--max-jump", "got 'nan'"),
    (["--v-f", "0.33"], "--v-f", "got 0.33"),
    (["--steps", "0"], "--steps", "[1, 10], got '0'"),
    (["--steps", "2.5"], "--steps", "got '2.5'"),
    (["--workers", "0"], "--workers", ">= 1, got '0'"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--workers", "not allowed with --scheduler"),
    (["--params", "no_such_robot.json"], "--params", "no such file"),
    (["--worker-timeout", "0"], "--worker-timeout", "> 0, got '0'"),
    (["--worker-timeout", "5", "--workers", "1"], "--worker-timeout", "only on Dask"),
    (["--log-level", "LOUD"], "--log-level", "'LOUD'"),
])
def test_bad_argument_exits_2_naming_the_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                              flag: str, says: str) -> None:
    out = tmp_path / "lib"
    assert main(["--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert f"argument {flag}" in err and says in err, err
    assert not out.exists(), "nothing is written on bad arguments"


def test_missing_out_and_out_that_is_a_file_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(GRID_ARGS) == 2
    assert "--out" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert main([*GRID_ARGS, "--out", str(tmp_path / "file")]) == 2
    assert "argument --out: must be a directory" in capsys.readouterr().err


def test_bad_params_file_exits_2_naming_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    robot = tmp_path / "robot.json"
    robot.write_text('{"foot_mass": 0.4, "wings": 2}')
    assert main([*GRID_ARGS, "--out", str(tmp_path / "lib"), "--params", str(robot)]) == 2
    err = capsys.readouterr().err
    assert "argument --params" in err and "wings" in err


def test_bad_argument_exits_2_from_the_command_line(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "precompute", "--out", str(tmp_path), "--steps", "11"],
                          capture_output=True, text=True, timeout=JOB_TIMEOUT)
    assert proc.returncode == 2
    assert "argument --steps: must be an integer [1, 10], got '11'" in proc.stderr


def test_second_job_on_the_same_library_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with library_lock(tmp_path):  # as a running job holds it
        assert main([*GRID_ARGS, "--out", str(tmp_path), "--workers", "1", "--no-progress"]) == 1
    assert "another precompute job" in capsys.readouterr().err


def test_speed_grid_syntax_includes_the_stop_and_rounds_to_micrometres_per_second() -> None:
    from precompute.cli import parse_speeds

    grid = parse_speeds("0.15:0.30:0.01")
    assert len(grid) == 16 and grid[0] == 0.15 and grid[-1] == 0.30
    assert all(v == round(v, 6) for v in grid)
    assert parse_speeds("0.28, 0.29,0.3") == (0.28, 0.29, 0.30)
    assert parse_speeds("0.2:0.2000025:0.000001") == (0.2, 0.200001, 0.200002)


def test_jit_flag_records_compiled_solver_options_in_the_spec(tmp_path: Path) -> None:
    from precompute.cli import _config, build_parser

    parser = build_parser()
    plain = _config(parser, parser.parse_args([*GRID_ARGS, "--out", str(tmp_path)]))
    jit = _config(parser, parser.parse_args([*GRID_ARGS, "--out", str(tmp_path), "--jit"]))
    assert not plain.spec.options.jit and plain.spec.options.graph == "sx"
    assert jit.spec.options.jit and jit.spec.options.graph == "mx"
    assert jit.spec.key() != plain.spec.key()  # another spec: a --jit run does not reuse a plain run's version
    assert jit.spec.options == type(jit.spec).from_dict(jit.spec.to_dict()).options  # stored with the library


def test_summary_table_says_what_found_and_reused_mean(tmp_path: Path) -> None:
    """The table's columns are explained under it: found is how an entry ended, reused where it came from."""
    counts = {k: KindCounts() for k in KINDS}
    counts["gaits"] = KindCounts(total=3, reused=2, solved=1, found=3)
    result = JobResult(spec=LibrarySpec(speeds=SPEEDS, max_jump=0.01, v_f=0.27, steps=2), out=tmp_path,
                       executor="serial", counts=counts, failures=[], wall_time=1.0, version=tmp_path / "versions/x")
    lines = summary(result).splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("kind "))
    legend = "\n".join(lines[header + 1 + len(KINDS):header + 4 + len(KINDS)])
    assert lines[header + 1].split()[:8] == ["gaits", "3", "3", "0", "0", "0", "2", "1"]
    for column in ("found =", "failed =", "skipped =", "errors =", "reused =", "solved ="):
        assert column in legend, legend
    assert "earlier run" in legend and "not solved again" in legend, legend


@pytest.mark.slow
def test_a_job_logged_to_a_file_shows_progress_from_the_start_and_each_gait_of_the_sweep(
        reference: ReferenceRun) -> None:
    """The reference run's output went to a file (no terminal: progress as log lines): a progress line before any
    entry is solved, then one line per gait of the sweep (26) as it finishes, not silence until the sweep's end."""
    lines = (reference.out.parent / "job.log").read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if "progress: " in line)
    assert "progress: gaits 0/3, connections 0/4, same_surface 0/6; 0 s" in lines[first], lines[first]
    assert "optimal" not in lines[first]  # a kind the spec does not ask for is left out
    gaits = [i for i, line in enumerate(lines) if "sweep (26): gait " in line]
    assert [lines[i].split("sweep (26): gait ")[1].split(",")[0] for i in gaits] == ["1 of 3", "2 of 3", "3 of 3"]
    gait_counted = next(i for i, line in enumerate(lines) if re.search(r"progress: gaits [1-3]/3", line))
    assert first < gaits[0] < gaits[-1] < gait_counted, "\n".join(lines[:gait_counted + 1])
