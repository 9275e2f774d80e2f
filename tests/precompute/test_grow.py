"""A library that grows (issue 28): the small grid 0.25..0.27 m/s (the package's reference run, conftest.py) extended
to 0.24..0.28 m/s reuses all 13 entries it has and solves only the 20 new ones; the reused entries are the old
version's, number for number; and the grown library equals a fresh build of 0.24..0.28 m/s as far as a rebuild can:

What "equal" means here, measured: a fresh build solves every gait in one sweep over the 5 speeds, the grown
library keeps the 3 gaits of the 3-speed sweep and solves 0.24 and 0.28 next to them. Both sweeps end in the same
optima, but from other starts, so the gaits agree to round-off (J1 to 1e-14, alpha to 6e-13 rad in the run that
set these tolerances), and what is solved from them (the connections (30)) agrees to IPOPT's tolerance (beta to
2e-8 rad) with the same iteration counts give or take. So: the same entries, the same found / ok flags and solver
statuses, J1 and J2 to 1e-9 relative, the surfaces to 1e-6 rad; not bit for bit.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _jobs import JOB_TIMEOUT, ReferenceRun

from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.reuse import version_records

pytestmark = pytest.mark.slow

GROWN_ARGS = ["--speeds", "0.24:0.28:0.01", "--max-jump", "0.01", "--v-f", "0.27", "--steps", "2"]
REUSED = {"gaits": 3, "connections": 4, "same_surface": 6, "optimal": 0}  # the whole 0.25..0.27 library
TOTAL = {"gaits": 5, "connections": 8, "same_surface": 20, "optimal": 0}
COST_REL = 1e-9  # J1, J2: grown vs fresh
SURFACE_ATOL = 1e-6  # [rad] alpha, beta and the (29) profiles: grown vs fresh (IPOPT's tolerance, see above)
FLAGS = {"gaits": ("found", "status"), "connections": ("found", "status"), "same_surface": ("ok", "status"),
         "optimal": ("ok", "status")}
COSTS = {"gaits": ("J1",), "connections": ("J1",), "same_surface": ("J2",), "optimal": ("J2",)}
SURFACES = {"gaits": ("alpha",), "connections": ("beta", "profile"), "same_surface": ("profile",), "optimal": ()}


def _job(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([sys.executable, "-m", "precompute", *GROWN_ARGS, "--out", str(out), "--workers", "1",
                           "--no-progress", *extra], capture_output=True, text=True, timeout=JOB_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def test_a_grid_extended_by_two_speeds_solves_only_the_new_entries(reference: ReferenceRun, tmp_path: Path) -> None:
    out = tmp_path / "lib"
    shutil.copytree(reference.out, out, symlinks=True)
    old = OrbitLibrary.open(out)
    grown_job = _job(out)
    new = OrbitLibrary.open(out)
    assert new.path != old.path and new.speeds == (0.24, 0.25, 0.26, 0.27, 0.28)
    # the summary: reused and solved, per kind and in all
    n_new = sum(TOTAL.values()) - sum(REUSED.values())
    assert (f"{sum(REUSED.values())} entries reused (same content key: gaits 3, connections 4, same_surface 6, "
            f"optimal 0), {n_new} solved") in grown_job.stdout, grown_job.stdout
    for kind, n in TOTAL.items():
        row = re.search(rf"^{kind}\s+(\d+)\s+\d+\s+\d+\s+\d+\s+\d+\s+(\d+)\s+(\d+)", grown_job.stdout, re.M)
        assert row is not None, grown_job.stdout
        assert tuple(int(g) for g in row.groups()) == (n, REUSED[kind], n - REUSED[kind]), (kind, grown_job.stdout)
    # every reused entry is the old version's, number for number (a gait's table gains the orbits at the new speeds)
    before, after = version_records(old), version_records(new)
    at = [new.speeds.index(v) for v in old.speeds]
    for kind, records in before.items():
        for key, record in records.items():
            got = dict(after[kind][key])
            if kind == "gaits":
                table = dict(got["table"])
                for name in ("orbit_z2_plus", "orbit_period", "orbit_J1"):
                    table[name] = [table[name][i] for i in at]
                got["table"] = table
            assert _same(got, record), (kind, key)

    # the grown library equals a fresh build of the same spec (see the module docstring for "equal")
    fresh_out = tmp_path / "fresh"
    fresh_job = _job(fresh_out)
    assert "entries reused" not in fresh_job.stdout
    fresh = version_records(OrbitLibrary.open(fresh_out))
    for kind, records in fresh.items():
        assert records.keys() == after[kind].keys(), kind
        for key, want in records.items():
            got = after[kind][key]
            for name in FLAGS[kind]:
                assert got[name] == want[name], (kind, key, name)
            for name in COSTS[kind]:
                np.testing.assert_allclose(got[name], want[name], rtol=COST_REL, atol=0, err_msg=f"{kind} {key}")
            for name in SURFACES[kind]:
                np.testing.assert_allclose(got[name], want[name], rtol=0, atol=SURFACE_ATOL,
                                           err_msg=f"{kind} {key} {name}")


def _same(a: object, b: object) -> bool:
    """Equal, NaN equal to NaN (records hold NaN for what a failed solve has not)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (a != a and b != b)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b
