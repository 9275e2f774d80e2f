"""The service refuses to start, with a clear message and a non-zero exit, on a missing, a corrupted and a
mismatched library."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from _service_support import START_TIMEOUT, service_env

from gaitlib.library import LibrarySpec, publish, resolve_version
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
