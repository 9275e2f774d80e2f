"""The service refuses to start, with a clear message and a non-zero exit, on a missing, a corrupted and a
mismatched library (1) and on bad settings files (2); it shuts down on SIGTERM/SIGINT with exit status 0, with
one worker process or several; the flags of the removed warm-up still start it, with a warning; a test's service
whose free port was taken before it listened is started again on another."""

from __future__ import annotations

import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from _service_support import HTTP_TIMEOUT, START_TIMEOUT, run_server, service_env

from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import resolve_version
from gaitlib.library.writer import publish
from gaitlib.parameters import BipedParams


def _start(library: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "service", "--port", "0", *extra], env=service_env(library),
                          capture_output=True, text=True, timeout=START_TIMEOUT)


def test_missing_library_refuses_to_start(tmp_path):
    r = _start(tmp_path / "nowhere")
    assert r.returncode == 1
    assert "cannot start" in r.stderr and "no orbit library" in r.stderr and "nowhere" in r.stderr


def test_corrupted_library_refuses_to_start(library_path, tmp_path):
    copy = tmp_path / "lib"
    shutil.copytree(library_path, copy, symlinks=True)
    chunks = sorted(p for p in (resolve_version(copy) / "gaits" / "alpha").rglob("*")
                    if p.is_file() and p.name != "zarr.json")
    assert chunks
    data = bytearray(chunks[0].read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunks[0].write_bytes(bytes(data))
    r = _start(copy)
    assert r.returncode == 1
    assert "cannot start" in r.stderr and "corrupt" in r.stderr.lower()


def test_library_for_other_parameters_refuses_to_start(test_library, tmp_path):
    if test_library.records is None:
        pytest.skip("needs the records of a library built in this session")
    spec = LibrarySpec(speeds=test_library.spec.speeds, max_jump=test_library.spec.max_jump,
                       params=BipedParams(thigh_mass=2.5))
    publish(tmp_path / "other", spec, *test_library.records)
    r = _start(tmp_path / "other")
    assert r.returncode == 1
    assert "cannot start" in r.stderr and "other robot parameters" in r.stderr and "thigh_mass" in r.stderr


def test_service_configured_for_other_parameters_refuses_the_library(library_path, tmp_path):
    params = tmp_path / "params.json"
    BipedParams(pelvis_mass=4.0).to_file(params)
    r = _start(library_path, "--params-file", str(params))
    assert r.returncode == 1
    assert "pelvis_mass" in r.stderr


def test_invalid_settings_exit_2(library_path):
    r = _start(library_path, "--max-concurrent-solves", "0")
    assert r.returncode == 2
    assert "max_concurrent_solves" in r.stderr


@pytest.mark.parametrize(("flag", "field"), [("--params-file", "params_file"), ("--settings-file", "settings_file")])
def test_missing_settings_file_exits_2_naming_it(library_path, tmp_path, flag, field):
    missing = tmp_path / "missing.json"
    r = _start(library_path, flag, str(missing))
    assert r.returncode == 2, r.stderr
    assert "invalid settings" in r.stderr and field in r.stderr and flag in r.stderr, r.stderr
    assert "no such file" in r.stderr and str(missing) in r.stderr
    assert "orbit library" not in r.stderr and "precompute" not in r.stderr  # not the library's fault


def test_unreadable_params_file_exits_2_naming_the_field(library_path, tmp_path):
    bad = tmp_path / "robot.json"
    bad.write_text('{"foot_mass": 0.4, "wings": 2}')
    r = _start(library_path, "--params-file", str(bad))
    assert r.returncode == 2, r.stderr
    assert "params_file" in r.stderr and "wings" in r.stderr and "orbit library" not in r.stderr


@pytest.mark.parametrize(("workers", "sig"), [
    (1, signal.SIGTERM), (1, signal.SIGINT),
    pytest.param(2, signal.SIGTERM, marks=pytest.mark.slow), pytest.param(2, signal.SIGINT, marks=pytest.mark.slow)])
def test_signal_shuts_down_cleanly_with_exit_status_0(library_path, tmp_path, workers, sig):
    with run_server(library_path, tmp_path, workers=workers, max_concurrent_solves=1) as server:
        server.process.send_signal(sig)
        rc = server.process.wait(timeout=START_TIMEOUT)
    assert rc == 0, f"exit status {rc} after {sig.name} with {workers} worker(s):\n{server.output()}"
    assert "Traceback" not in server.output()


@pytest.mark.parametrize("flag", [["--no-warm-cache"], ["--warm-budget", "0"], ["--warm-budget=0"]])
def test_a_removed_warm_up_flag_exits_2_saying_it_was_removed(library_path, flag):
    """The flags typed on a command line are refused at once (exit status 2, before the library is opened)."""
    r = _start(library_path, *flag)
    assert r.returncode == 2, r.stderr
    assert f"{flag[0].split('=')[0]} was removed in 0.3.0" in r.stderr and "drop it" in r.stderr, r.stderr


def test_removed_warm_up_variables_are_ignored_with_a_warning(library_path, tmp_path):
    """An environment outlives upgrades: GAITLIB_WARM_CACHE/GAITLIB_WARM_BUDGET start the service, each with a
    warning that it is ignored."""
    with run_server(library_path, tmp_path, warm_cache="false", warm_budget=0) as server:
        r = httpx.post(f"{server.base_url}/v1/plans", json={"v1": 0.30, "v2": 0.28, "method": "best"},
                       timeout=HTTP_TIMEOUT)
        assert r.status_code == 200 and r.json()["source"] == "library", r.text
        out = server.output()
    for name, flag in (("GAITLIB_WARM_CACHE", "--no-warm-cache"), ("GAITLIB_WARM_BUDGET", "--warm-budget")):
        assert f"{name} is set, but it was removed in 0.3.0 (with {flag}) and is ignored" in out, out


def test_a_service_whose_port_was_taken_is_started_again_on_another(library_path, tmp_path, monkeypatch):
    """The test helper's answer to a port taken between choosing it and listening (as a service another xdist
    worker starts could): the service exits 3 at once and run_server starts it again on a free port."""
    import _service_support

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))  # bound, not listening: the service cannot bind it, a connection is refused
        port = taken.getsockname()[1]
        ports = iter([port, _service_support.free_port()])
        monkeypatch.setattr(_service_support, "free_port", lambda: next(ports))
        with run_server(library_path, tmp_path) as server:
            assert server.base_url != f"http://127.0.0.1:{port}"
            assert httpx.get(f"{server.base_url}/v1/health", timeout=HTTP_TIMEOUT).status_code == 200
    refused = (tmp_path / f"service-{port}.log").read_text()
    assert f"cannot listen on 127.0.0.1:{port}" in refused and "in use" in refused, refused
