"""Entries addressed by their content (gaitlib.library.reuse): which entries of one spec another spec may reuse, and
the records read back from a version, which write the same arrays again."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import zarr

from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import OrbitLibrary, default_library_path
from gaitlib.library.reuse import content_keys, version_records
from gaitlib.library.writer import write_version
from gaitlib.parameters import BipedParams

KINDS = ("gaits", "connections", "same_surface", "optimal")
BASE = LibrarySpec(speeds=(0.25, 0.26, 0.27), max_jump=0.01, v_f=0.27, steps=2)


def _common(a: dict[tuple[float, ...], str], b: dict[tuple[float, ...], str]) -> dict[tuple[float, ...], bool]:
    return {k: a[k] == b[k] for k in a.keys() & b.keys()}


def test_more_speeds_keep_the_keys_of_the_entries_between_the_old_speeds() -> None:
    grown = dataclasses.replace(BASE, speeds=(0.24, 0.25, 0.26, 0.27, 0.28))
    old, new = content_keys(BASE), content_keys(grown)
    for kind in ("gaits", "connections", "same_surface"):
        same = _common(old[kind], new[kind])
        assert same and all(same.values()), kind
        assert len(same) == len(old[kind])  # every old entry is an entry of the grown spec
    assert len(new["connections"]) == 8 and len(new["same_surface"]) == 20


def test_adding_optimal_keeps_every_other_key_and_a_finer_grid_changes_the_continuation() -> None:
    optimal = dataclasses.replace(BASE, optimal=True)
    old, new = content_keys(BASE), content_keys(optimal)
    assert all(old[k] == new[k] for k in ("gaits", "connections", "same_surface"))
    assert not old["optimal"] and len(new["optimal"]) == 6
    # a finer grid with the same range: the gaits keep their keys, the optimal pairs continue from other pairs
    finer = dataclasses.replace(optimal, speeds=(0.25, 0.255, 0.26, 0.265, 0.27))
    fine = content_keys(finer)
    assert all(_common(new["gaits"], fine["gaits"]).values())
    assert not any(_common(new["optimal"], fine["optimal"]).values())
    # another envelope (more speeds outside): every optimal key changes, even between the old speeds
    wider = content_keys(dataclasses.replace(optimal, speeds=(0.24, 0.25, 0.26, 0.27, 0.28)))
    assert not any(_common(new["optimal"], wider["optimal"]).values())


def test_another_robot_other_settings_or_other_code_share_no_key() -> None:
    base = content_keys(BASE)
    heavier = content_keys(dataclasses.replace(BASE, params=BipedParams(foot_mass=BipedParams().foot_mass * 1.01)))
    other_n = content_keys(dataclasses.replace(BASE, steps=3))
    other_code = content_keys(BASE, code=("0.0.0", "0123456789abcdef"))
    for kind in ("gaits", "connections", "same_surface"):
        assert not any(_common(base[kind], heavier[kind]).values()), kind
        assert not any(_common(base[kind], other_code[kind]).values()), kind
    assert all(_common(base["gaits"], other_n["gaits"]).values())  # N is not an input of (26) or (30)
    assert not any(_common(base["same_surface"], other_n["same_surface"]).values())


def _arrays(group: zarr.Group, prefix: str = "") -> dict[str, np.ndarray]:
    out = {prefix + name: np.asarray(arr[...]) for name, arr in group.arrays()}
    for name, sub in group.groups():
        out.update(_arrays(sub, f"{prefix}{name}/"))
    return out


def test_the_records_read_back_from_the_shipped_library_write_the_same_arrays(tmp_path: Path) -> None:
    lib = OrbitLibrary.open(default_library_path())
    records = version_records(lib)
    assert {k: len(v) for k, v in records.items()} == lib.attrs["counts"]
    again = write_version(tmp_path / "v", lib.spec, *[[records[k][key] for key in sorted(records[k])] for k in KINDS])
    want = {k: v for k, v in _arrays(zarr.open_group(str(lib.path), mode="r")).items()
            if not k.startswith("validation/")}  # the verdicts are not entries (a grown library replays them)
    got = _arrays(zarr.open_group(str(again), mode="r"))
    assert got.keys() == want.keys()
    for name, w in want.items():
        assert got[name].dtype == w.dtype, name
        np.testing.assert_array_equal(got[name], w, err_msg=name)  # bit for bit (NaN where NaN)
