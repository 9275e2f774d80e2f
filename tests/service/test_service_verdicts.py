"""The library's stored MuJoCo verdicts through a real uvicorn: GET /v1/library says how many plans were validated
and passed, and a plan served from the library carries the verdict stored for exactly that plan.

The validated library is the session's test library with ``python -m precompute --validate`` run on a copy of it
(the job sees its entries are current and only replays: 3 gaits, 6 ramp and 6 same-surface plans)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from _service_support import GRID, HTTP_TIMEOUT, MAX_JUMP, NO_LIMIT, Server, run_server

from gaitlib.library.reader import OrbitLibrary
from service.schemas import plain

JOB_TIMEOUT = 1800.0  # [s] hang guard of the replays (about 10 s on an idle machine)


@pytest.fixture(scope="module")
def validated_path(library_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("validated") / "lib"
    shutil.copytree(library_path, out, symlinks=True)
    grid = ",".join(f"{v:g}" for v in GRID)
    proc = subprocess.run([sys.executable, "-m", "precompute", "--speeds", grid, "--max-jump", str(MAX_JUMP),
                           "--v-f", "0.30", "--steps", "3", "--out", str(out), "--workers", "1", "--no-progress",
                           "--validate", "--validate-steps", "1"], capture_output=True, text=True, timeout=JOB_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


@pytest.fixture(scope="module")
def validated_server(validated_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with run_server(validated_path, tmp_path_factory.mktemp("logs"), solve_timeout=NO_LIMIT) as s:
        yield s


def plan(server: Server, **body: object) -> dict:
    r = httpx.post(f"{server.base_url}/v1/plans", json=body, timeout=HTTP_TIMEOUT)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def test_a_library_without_verdicts_says_so(client) -> None:
    assert client.library()["validation"] is None


@pytest.mark.slow
def test_library_says_how_many_plans_were_validated_and_passed(validated_server: Server,
                                                               validated_path: Path) -> None:
    info = httpx.get(f"{validated_server.base_url}/v1/library", timeout=HTTP_TIMEOUT).json()
    summary = OrbitLibrary.open(validated_path).validation_summary()
    assert summary is not None and info["validation"] == plain(summary)
    # 3 gaits, 6 ramp, 6 same-surface plans, and 6 connecting plans: at N = 3 no equally spaced chain of this grid is
    # stored (0.2867, 0.2933 are off it), each pair is answered through its least-J2 grid chain, and replayed
    assert info["validation"]["validated"] == 21 and info["validation"]["by_method"]["ramp"]["validated"] == 6
    assert info["validation"]["by_method"]["connecting"]["validated"] == 6
    assert info["validation"]["passed"] + info["validation"]["failed"] == 21
    assert info["validation"]["digest"] == "replay_inputs"
    # the verdict's two parts: the physical part decides passed, the fidelity part is counted beside it
    assert info["validation"]["format"] == "two-part"
    assert 0 <= info["validation"]["fidelity_within"] <= info["validation"]["validated"]


@pytest.mark.slow
def test_a_library_plan_carries_its_stored_verdict_and_others_none(validated_server: Server,
                                                                   validated_path: Path) -> None:
    lib = OrbitLibrary.open(validated_path)
    served = plan(validated_server, v1=0.28, v2=0.30, steps=3, method="same_surface")
    assert served["source"] == "library"
    assert served["stored_verdict"] == plain(lib.verdict(0.28, 0.30, "same_surface").to_dict())
    best = plan(validated_server, v1=0.30, v2=0.28, steps=3, method="best")
    assert best["stored_verdict"] == plain(lib.verdict(0.30, 0.28, best["method"]).to_dict())
    assert plan(validated_server, v1=0.28, v2=0.30, steps=2, method="ramp")["stored_verdict"] is None  # N = 2
    off_grid = plan(validated_server, v1=0.285, v2=0.30, steps=3, method="ramp")
    assert off_grid["source"] == "on_demand" and off_grid["stored_verdict"] is None
