"""Liveness and readiness (issue 29): HEAD on /v1/health and /v1/ready; /v1/ready is a 503 with the reason once
the served library version is gone from disk (as ``precompute --keep 1`` leaves it) or changed, while /v1/health
stays 200; on-demand requests are then answered 503 at once with that reason, without starting solver processes;
SIGHUP serves the library's newer current version, verified first (a damaged one is refused and the service goes
on serving what it served)."""

from __future__ import annotations

import os
import shutil
import signal
from pathlib import Path

import httpx
import pytest
from _service_support import HTTP_TIMEOUT, NO_LIMIT, Server, run_server, wait_for, worker_processes

OFF_GRID = {"v1": 0.285, "v2": 0.30, "steps": 3, "method": "same_surface"}  # solved on demand
ON_GRID = {"v1": 0.28, "v2": 0.30, "steps": 3, "method": "same_surface"}  # answered from the library


def test_head_on_health_and_ready_answers_their_status_without_a_body(server: Server) -> None:
    for path in ("/v1/health", "/v1/ready"):
        r = httpx.head(server.base_url + path, timeout=HTTP_TIMEOUT)
        assert r.status_code == 200, (path, r.status_code)
        assert r.content == b""
    r = httpx.get(server.base_url + "/v1/ready", timeout=HTTP_TIMEOUT)
    assert r.status_code == 200 and r.json()["ready"] is True and r.json()["reason"] is None


def _new_version(root: Path, source: Path, name: str, *, damaged: bool = False) -> Path:
    """A copy of the version ``source`` published as ``name`` (``current`` switched to it), as a newer job would."""
    version = root / "versions" / name
    shutil.copytree(source, version)
    if damaged:
        chunk = next(p for p in sorted((version / "gaits" / "alpha").rglob("*")) if p.is_file() and
                     p.name != "zarr.json")
        data = bytearray(chunk.read_bytes())
        data[len(data) // 2] ^= 0x10
        chunk.write_bytes(bytes(data))
    link = root / ".current.test"
    link.symlink_to(Path("versions") / name)
    os.replace(link, root / "current")
    return version


def _ready(server: Server) -> httpx.Response:
    return httpx.get(server.base_url + "/v1/ready", timeout=HTTP_TIMEOUT)


@pytest.mark.slow
def test_ready_is_503_once_the_served_version_is_gone_and_sighup_serves_the_new_one(
        library_path: Path, tmp_path: Path) -> None:
    root = tmp_path / "lib"
    shutil.copytree(library_path, root, symlinks=True)
    served = (root / "current").resolve()
    with run_server(root, tmp_path, solve_timeout=NO_LIMIT) as server:
        assert _ready(server).json()["library_version"] == served.name

        # a newer version that is damaged: SIGHUP refuses it, the service goes on serving (and is ready)
        _new_version(root, served, "29990101T000000000000Z-damaged", damaged=True)
        server.process.send_signal(signal.SIGHUP)
        wait_for(lambda: "reload failed" in server.output(), "the damaged version refused")
        assert "29990101T000000000000Z-damaged" in server.output() or "checksum" in server.output()
        r = _ready(server)
        assert r.status_code == 200 and r.json()["library_version"] == served.name, r.text

        # precompute --keep 1: a good newer version becomes current and the served one is removed
        newer = _new_version(root, served, "29990101T000000000001Z-newer")
        shutil.rmtree(served)
        r = _ready(server)
        assert r.status_code == 503, r.text
        assert r.json()["ready"] is False and "is gone" in r.json()["reason"] and served.name in r.json()["reason"]
        assert "SIGHUP" in r.json()["reason"]
        assert httpx.head(server.base_url + "/v1/ready", timeout=HTTP_TIMEOUT).status_code == 503
        assert httpx.get(server.base_url + "/v1/health", timeout=HTTP_TIMEOUT).status_code == 200  # alive
        assert httpx.head(server.base_url + "/v1/health", timeout=HTTP_TIMEOUT).status_code == 200

        # on demand: 503 at once with the reason, and no solver process started; library plans still served
        for _ in range(3):
            r = httpx.post(server.base_url + "/v1/plans", json=OFF_GRID, timeout=HTTP_TIMEOUT)
            assert r.status_code == 503, r.text
            assert "is gone" in r.json()["detail"] and "Retry-After" in r.headers
        assert worker_processes(server) == []
        r = httpx.post(server.base_url + "/v1/plans", json=ON_GRID, timeout=HTTP_TIMEOUT)
        assert r.status_code == 200 and r.json()["source"] == "library"

        # SIGHUP: the current version is verified and served; on-demand plans are solved again
        server.process.send_signal(signal.SIGHUP)
        wait_for(lambda: _ready(server).status_code == 200, "ready again after SIGHUP")
        assert _ready(server).json()["library_version"] == newer.name
        r = httpx.post(server.base_url + "/v1/plans", json=OFF_GRID, timeout=HTTP_TIMEOUT)
        assert r.status_code == 200 and r.json()["source"] == "on_demand", r.text
        assert server.process.poll() is None
