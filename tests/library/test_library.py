"""The orbit library format (gaitlib.library): write -> read round trips of every entry type (records made
up by hypothesis, and real solves), refusal of corrupted, tampered, foreign and missing libraries, stored
gaits that re-evaluate to their stored J1, staging that never trusts a damaged file, atomic publish."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zarr
from _libraries import drop_group
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gaitlib.constraints import IMPACT_MARGIN_NAMES
from gaitlib.errors import EntryNotFoundError, LibraryCorruptError, LibraryError, LibraryMismatchError
from gaitlib.hzd.bezier import BEZIER_DEGREE
from gaitlib.hzd.outputs import N_OUTPUTS
from gaitlib.hzd.profiles import PROFILE_DEGREE
from gaitlib.library.build import solve_connection_entry, solve_gait_entry, solve_same_surface_entry
from gaitlib.library.format import PLAN_STEP_FIELDS, SCHEMA_VERSION, LibrarySpec
from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.staging import Staging
from gaitlib.library.writer import publish, write_version
from gaitlib.parameters import BipedParams
from gaitlib.settings import GaitSettings
from gaitlib.transitions.surrogate import N_SERIES
from gaitlib.transitions.tables import GEOMETRY_MARGINS, TABLE_DEGREE

# --- tolerances ---
J1_REL_TOL = 1e-9  # stored J1 vs J1 of the orbit re-evaluated from the stored surface

# --- the documented layout (gaitlib/library.py docstring) ---
ALPHA_SHAPE = (N_OUTPUTS, BEZIER_DEGREE + 1)
GAIT_FIELDS = ["speed", "found", "status", "reason", "alpha", "z1_plus", "z1_minus", "z2_plus", "z2_minus", "period",
               "step_length", "J1", "effort", "multiplier", "iterations", "solve_time"]
CONNECTION_FIELDS = ["v", "v_next", "found", "status", "beta", "z1_plus", "z1_minus", "profile", "duration", "J1",
                     "z2_plus", "z2_minus", "tr1_residual", "step_length", "iterations", "solve_time"]
SAME_SURFACE_FIELDS = ["v1", "v2", "ok", "status", "profile", "duration", "J2", "final_orbit_residual", "solve_time"]
OPTIMAL_FIELDS = ["v1", "v2", "ok", "status", "start", "J2", "final_orbit_residual", "solve_time", "iterations",
                  "envelope", "alpha", "z1_plus", "z1_minus", "profile", "duration", "violations"]
GRID = [0.15, 0.16, 0.2, 0.25, 0.28, 0.29, 0.3]  # [m/s] speeds the made-up libraries pick from
SMALL_SPEEDS = (0.28, 0.29, 0.30)  # [m/s] the grid of the small made-up libraries
REAL_SPEEDS = (0.26, 0.27)  # [m/s] the grid of the real solves: 2 gaits, 2 connections, 2 same-surface pairs


# ------------------------------------------------------------------------------------------ made-up records
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(min_value=-1e3, max_value=1e3, width=64)
positive = st.floats(min_value=1e-3, max_value=1e3, width=64)
words = st.text(st.characters(blacklist_categories=("Cs",)), max_size=24)  # any unicode but lone surrogates
iterations = st.integers(min_value=-1, max_value=10**6)
MARGIN_NAMES = ("clearance", "friction", "zmp_heel", "zmp_toe")


def float_list(shape: tuple[int, ...], elements: st.SearchStrategy[float] = any_float) -> st.SearchStrategy[list[Any]]:
    return arrays(np.float64, shape, elements=elements).map(lambda a: a.tolist())


# An entry that was found must make a valid Surface / SpeedProfile when read (finite, z1+ < z1-, T > 0);
# a failed one may hold anything its solver left, NaN and inf included.
@st.composite
def gait_records(draw: st.DrawFn, speed: float) -> dict[str, Any]:
    found = draw(st.booleans())
    rec = {name: draw(any_float) for name in ("z2_plus", "z2_minus", "period", "step_length", "J1", "effort",
                                              "multiplier", "solve_time")}
    rec.update(speed=speed, found=found, status=draw(words), reason=draw(words), iterations=draw(iterations),
               margins={k: draw(any_float) for k in MARGIN_NAMES})
    if found:
        rec.update(z1_plus=draw(st.floats(-1.0, -1e-3)), z1_minus=draw(st.floats(1e-3, 1.0)),
                   alpha=draw(float_list(ALPHA_SHAPE, finite)))
    else:
        rec.update(z1_plus=draw(any_float), z1_minus=draw(any_float), alpha=draw(float_list(ALPHA_SHAPE)))
    return rec


@st.composite
def connection_records(draw: st.DrawFn, v: float, v_next: float) -> dict[str, Any]:
    found = draw(st.booleans())
    rec = {name: draw(any_float) for name in ("J1", "z2_plus", "z2_minus", "tr1_residual", "step_length",
                                              "solve_time")}
    rec.update(v=v, v_next=v_next, found=found, status=draw(words), iterations=draw(iterations))
    if found:
        rec.update(z1_plus=draw(st.floats(-1.0, -1e-3)), z1_minus=draw(st.floats(1e-3, 1.0)),
                   beta=draw(float_list(ALPHA_SHAPE, finite)), profile=draw(float_list((PROFILE_DEGREE + 1,), finite)),
                   duration=draw(positive))
    else:
        rec.update(z1_plus=draw(any_float), z1_minus=draw(any_float), beta=draw(float_list(ALPHA_SHAPE)),
                   profile=draw(float_list((PROFILE_DEGREE + 1,))), duration=draw(any_float))
    return rec


@st.composite
def same_surface_records(draw: st.DrawFn, v1: float, v2: float, steps: int) -> dict[str, Any]:
    ok = draw(st.booleans())
    rec = {name: draw(any_float) for name in ("J2", "final_orbit_residual", "solve_time")}
    rec.update(v1=v1, v2=v2, ok=ok, status=draw(words))
    if ok:
        rec.update(profile=draw(float_list((steps, PROFILE_DEGREE + 1), finite)),
                   duration=draw(float_list((steps,), positive)))
    else:
        rec.update(profile=draw(float_list((steps, PROFILE_DEGREE + 1))), duration=draw(float_list((steps,))))
    return rec


@st.composite
def table_records(draw: st.DrawFn, n_orbits: int) -> dict[str, Any]:
    """A made-up surface table (:meth:`gaitlib.transitions.tables.SurfaceTable.to_record`)."""
    return {"h_max": 0.02, "series": draw(float_list((N_SERIES, TABLE_DEGREE + 1), finite)),
            "geometry": draw(float_list((len(GEOMETRY_MARGINS), TABLE_DEGREE + 1), finite)),
            "impact": draw(float_list((len(IMPACT_MARGIN_NAMES), 2), finite)), "delta": draw(positive),
            "landing": draw(positive), "invariance": draw(positive), "error": draw(positive),
            "orbit_z2_plus": draw(float_list((n_orbits,), positive)),
            "orbit_period": draw(float_list((n_orbits,), positive)),
            "orbit_J1": draw(float_list((n_orbits,), positive))}


@st.composite
def plan_records(draw: st.DrawFn, steps: int, method: str = "same_surface") -> dict[str, Any]:
    """A made-up "plan steps" record (:func:`gaitlib.library.format.plan_record`) of steps + 2 steps: a same-surface
    plan or ramp on v_f (no chain, no envelope), or an optimal transition (its kept start, intermediate speeds and
    envelope, no v_f)."""
    n = steps + 2
    if method == "optimal":
        lo = draw(st.floats(0.05, 0.3))
        plan_meta = {"status": {"optimal_transition": draw(words)}, "chain": draw(words),
                     "intermediate_speeds": draw(float_list((steps,), positive)),
                     "envelope": [lo, lo + draw(st.floats(1e-3, 1.0))], "v_f": None}
    else:
        plan_meta = {"status": {"same_surface_29": draw(words)}, "chain": "", "intermediate_speeds": [],
                     "envelope": None, "v_f": 0.3}
    record = {"alpha": draw(float_list((n, *ALPHA_SHAPE), finite)),
              "z1_plus": draw(float_list((n,), st.floats(-1.0, -1e-3))),
              "z1_minus": draw(float_list((n,), st.floats(1e-3, 1.0))),
              "profile": draw(float_list((n, PROFILE_DEGREE + 1), finite)),
              "profile_duration": draw(float_list((n,), positive)), "J2": draw(any_float),
              "final_orbit_residual": draw(any_float),
              "meta": {"method": method, "roles": ["initial_orbit"] + ["transition"] * steps + ["final_orbit"],
                       "epsilon": [8.0] * n,
                       "violations": {f"step{k}.zmp_front": draw(finite) for k in range(draw(st.integers(0, 2)))},
                       "warnings": draw(st.lists(words, max_size=2)), **plan_meta}}
    record.update({name: draw(float_list((n,), any_float)) for name in PLAN_STEP_FIELDS})
    return record


@st.composite
def optimal_records(draw: st.DrawFn, v1: float, v2: float, steps: int) -> dict[str, Any]:
    """A made-up optimal transition (:func:`gaitlib.library.format.optimal_record`), with or without its whole plan
    (a record without one stands for a library written before optimal plans were stored whole)."""
    rec = {name: draw(any_float) for name in ("J2", "final_orbit_residual", "solve_time")}
    rec.update(v1=v1, v2=v2, ok=draw(st.booleans()), status=draw(words), start=draw(words), iterations=draw(iterations),
               envelope=draw(float_list((2,))), alpha=draw(float_list((steps, *ALPHA_SHAPE), finite)),
               z1_plus=draw(float_list((steps,), st.floats(-1.0, -1e-3))),
               z1_minus=draw(float_list((steps,), st.floats(1e-3, 1.0))),
               profile=draw(float_list((steps, PROFILE_DEGREE + 1), finite)),
               duration=draw(float_list((steps,), positive)),
               violations=json.dumps({f"step{k}.knee": draw(finite) for k in range(draw(st.integers(0, 2)))}),
               plan=draw(plan_records(steps, "optimal")) if draw(st.booleans()) else None)
    return rec


@st.composite
def library_contents(draw: st.DrawFn) -> tuple[LibrarySpec, list[dict[str, Any]], list[dict[str, Any]],
                                               list[dict[str, Any]], list[dict[str, Any]]]:
    speeds = tuple(sorted(draw(st.lists(st.sampled_from(GRID), min_size=2, max_size=4, unique=True))))
    spec = LibrarySpec(speeds, max_jump=draw(st.sampled_from([0.005, 0.01, 0.05, 0.2])),
                       v_f=draw(st.sampled_from(speeds)), steps=draw(st.integers(1, 3)), optimal=draw(st.booleans()))
    gaits = [draw(gait_records(v)) for v in speeds]
    connections = [draw(connection_records(a, b)) for a, b in spec.connection_pairs() if draw(st.booleans())]
    same = [draw(same_surface_records(a, b, spec.steps)) for a, b in spec.same_surface_pairs() if draw(st.booleans())]
    for g in gaits:  # a found entry has a table, a failed one none (a record made without one has none either)
        g["table"] = draw(table_records(len(speeds))) if g["found"] and draw(st.booleans()) else None
    for c in connections:
        c["table"] = draw(table_records(0)) if c["found"] and draw(st.booleans()) else None
    for r in same:
        r["plan"] = draw(plan_records(spec.steps)) if draw(st.booleans()) else None
        r["ramp"] = draw(plan_records(spec.steps)) if draw(st.booleans()) else None
    optimal = [draw(optimal_records(a, b, spec.steps)) for a, b in spec.optimal_pairs() if draw(st.booleans())]
    return spec, gaits, connections, same, optimal


def stored_arrays(version_dir: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every array of a version, read with zarr itself (not through the library's reader)."""
    root = zarr.open_group(str(version_dir), mode="r")
    return {group: {name: np.asarray(arr[...]) for name, arr in root[group].arrays()}
            for group in ("gaits", "connections", "same_surface", "optimal")}


def assert_records_stored(stored: dict[str, np.ndarray], records: list[dict[str, Any]], fields: list[str]) -> None:
    for name in fields:
        want = np.array([r[name] for r in records], dtype=object if isinstance(records[0][name], str) else None)
        np.testing.assert_array_equal(stored[name].astype(want.dtype), want, err_msg=name)


def canonical_digest(attrs: dict[str, Any]) -> str:
    """The documented digest, written out independently: SHA-256 of the canonical JSON of the other attrs."""
    body = {k: v for k, v in attrs.items() if k != "digest"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def edit_root_attrs(version_dir: Path, change: Any, *, reseal: bool) -> None:
    meta_path = version_dir / "zarr.json"
    meta = json.loads(meta_path.read_text())
    change(meta["attributes"])
    if reseal:
        meta["attributes"]["digest"] = canonical_digest(meta["attributes"])
    meta_path.write_text(json.dumps(meta))


def made_up_gaits(spec: LibrarySpec) -> list[dict[str, Any]]:
    """Constructed (not solved) gait records, all found."""
    rng = np.random.default_rng(0)
    return [{"speed": v, "found": True, "status": "Solve_Succeeded", "reason": "", "iterations": 20,
             "solve_time": 0.5, "alpha": rng.normal(size=ALPHA_SHAPE).tolist(), "z1_plus": -0.1, "z1_minus": 0.15,
             "z2_plus": v, "z2_minus": v, "period": 0.8, "step_length": 0.25, "J1": 0.1, "effort": 1.0,
             "multiplier": 0.5, "margins": {k: float(x) for k, x in zip(MARGIN_NAMES, rng.random(4), strict=True)}}
            for v in spec.speeds]


def made_up_library(directory: Path, spec: LibrarySpec) -> Path:
    return write_version(directory, spec, made_up_gaits(spec), [], [])


# ------------------------------------------------------------------------------------------ real solves
@pytest.fixture(scope="module")
def solved() -> tuple[LibrarySpec, list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]]]:
    """(26) at 0.26 and 0.27 m/s, (30) both ways between them, (29) on PZ_alpha(0.27): every kind of record."""
    spec = LibrarySpec(REAL_SPEEDS, max_jump=0.01, v_f=0.27, steps=3)
    gaits = [solve_gait_entry(spec, v) for v in spec.speeds]
    by_speed = {g["speed"]: g for g in gaits}
    assert all(g["found"] for g in gaits), [(g["speed"], g["reason"]) for g in gaits]
    connections = [solve_connection_entry(spec, by_speed[a], by_speed[b]) for a, b in spec.connection_pairs()]
    same = [solve_same_surface_entry(spec, by_speed[spec.v_f], a, b) for a, b in spec.same_surface_pairs()]
    return spec, gaits, connections, same


@pytest.fixture(scope="module")
def published(solved: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("library")
    publish(root, *solved)
    return root


@pytest.fixture()
def version_copy(tmp_path: Path) -> Path:
    """A published version of made-up records, to damage."""
    spec = LibrarySpec(SMALL_SPEEDS, max_jump=0.01)
    return publish(tmp_path / "lib", spec, made_up_gaits(spec), [], [])


# ------------------------------------------------------------------------------------------ round trips
ROUND_TRIP = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large]}


@settings(max_examples=6, **ROUND_TRIP)
@given(contents=library_contents())
def test_every_entry_type_round_trips_exactly(contents: Any) -> None:
    assert_round_trip(contents)


@pytest.mark.slow
@settings(max_examples=14, **ROUND_TRIP)
@given(contents=library_contents())
def test_every_entry_type_round_trips_exactly_over_many_libraries(contents: Any) -> None:
    """The round trip on more drawn libraries (about 1.3 s each: the full suite's share; 20 in all with the fast
    path's)."""
    assert_round_trip(contents)


def assert_round_trip(contents: Any) -> None:
    """Write the drawn records as a version, open it, and check every field as stored and through the reader."""
    spec, gaits, connections, same, optimal = contents
    with tempfile.TemporaryDirectory() as tmp:
        directory = write_version(Path(tmp) / "v", spec, gaits, connections, same, optimal)
        lib = OrbitLibrary.open(directory, params=BipedParams(), settings=GaitSettings())
        stored = stored_arrays(directory)
    assert lib.spec == spec
    assert lib.attrs["counts"] == {"gaits": len(gaits), "connections": len(connections), "same_surface": len(same),
                                   "optimal": len(optimal)}
    # every field of every record, as stored
    assert_records_stored(stored["gaits"], gaits, GAIT_FIELDS)
    np.testing.assert_array_equal(stored["gaits"]["margins"], [[g["margins"][k] for k in MARGIN_NAMES] for g in gaits])
    if connections:
        assert_records_stored(stored["connections"], connections, CONNECTION_FIELDS)
    if same:
        assert_records_stored(stored["same_surface"], same, SAME_SURFACE_FIELDS)
    if optimal:
        assert_records_stored(stored["optimal"], optimal, OPTIMAL_FIELDS)
    # and through the reader's API
    assert lib.gait_statuses() == {g["speed"]: g["status"] for g in gaits}
    for g in gaits:
        if not g["found"]:
            with pytest.raises(EntryNotFoundError, match="failed"):
                lib.gait(g["speed"])
            continue
        s = lib.gait(g["speed"])
        np.testing.assert_array_equal(s.alpha, g["alpha"])
        got = [s.z1_plus, s.z1_minus, s.J1, s.period, s.z2_plus, s.multiplier, s.solve_time]
        np.testing.assert_array_equal(got, [g[k] for k in ("z1_plus", "z1_minus", "J1", "period", "z2_plus",
                                                            "multiplier", "solve_time")])
        assert (s.status, s.reason, s.iterations) == (g["status"], g["reason"], g["iterations"])
        np.testing.assert_array_equal([s.margins[k] for k in MARGIN_NAMES], [g["margins"][k] for k in MARGIN_NAMES])
    for c in connections:
        assert lib.has_connection(c["v"], c["v_next"]) == c["found"]
        if c["found"]:
            sol = lib.connection(c["v"], c["v_next"])
            np.testing.assert_array_equal(sol.surface.alpha, c["beta"])
            np.testing.assert_array_equal(sol.profile.coefficients, c["profile"])
            np.testing.assert_array_equal([sol.J1, sol.profile.duration, sol.tr1_residual],
                                          [c["J1"], c["duration"], c["tr1_residual"]])
    for r in same:
        for method, field in (("same_surface", "plan"), ("ramp", "ramp")):
            assert lib.has_stored_plan(method, r["v1"], r["v2"]) == (r[field] is not None)
            if r[field] is not None:
                assert_plan_stored(lib.stored_plan(method, r["v1"], r["v2"]), r[field])
            else:
                with pytest.raises(EntryNotFoundError, match=f"no stored {method} plan"):
                    lib.stored_plan(method, r["v1"], r["v2"])
        if not r["ok"]:
            continue  # stored as is (checked above); a failed plan's profiles need not be valid profiles
        profiles, status = lib.same_surface_profiles(r["v1"], r["v2"])
        assert status == r["status"]
        np.testing.assert_array_equal([p.coefficients for p in profiles], r["profile"])
        np.testing.assert_array_equal([p.duration for p in profiles], r["duration"])
    for r in optimal:
        assert lib.has_optimal(r["v1"], r["v2"])
        assert lib.has_stored_plan("optimal", r["v1"], r["v2"]) == (r["plan"] is not None)
        if r["plan"] is not None:
            assert_plan_stored(lib.stored_plan("optimal", r["v1"], r["v2"]), r["plan"])
        else:
            with pytest.raises(EntryNotFoundError, match="no stored optimal plan"):
                lib.stored_plan("optimal", r["v1"], r["v2"])
        transition, info = lib.optimal_steps(r["v1"], r["v2"])
        np.testing.assert_array_equal([S.alpha for S, _ in transition], r["alpha"])
        np.testing.assert_array_equal([prof.coefficients for _, prof in transition], r["profile"])
        assert (info["status"], info["start"], info["violations"]) == (r["status"], r["start"],
                                                                       json.loads(r["violations"]))
    # the tables, through the entries that carry them
    for g in gaits:
        if g["found"]:
            assert_table_stored(lib.gait(g["speed"]).table, g["table"], spec.speeds)
    for c in connections:
        if c["found"]:
            assert_table_stored(lib.connection(c["v"], c["v_next"]).table, c["table"], ())


def assert_table_stored(table: Any, record: dict[str, Any] | None, orbit_speeds: tuple[float, ...]) -> None:
    if record is None:
        assert table is None
        return
    for name in ("series", "geometry", "impact", "delta", "landing", "invariance", "error"):
        np.testing.assert_array_equal(getattr(table, name), record[name], err_msg=name)
    if orbit_speeds:
        assert table.orbit_speeds == orbit_speeds
        for name in ("orbit_z2_plus", "orbit_period", "orbit_J1"):
            np.testing.assert_array_equal(getattr(table, name), record[name], err_msg=name)


def assert_plan_stored(plan: Any, record: dict[str, Any]) -> None:
    """The plan read back is the record, number for number."""
    meta = record["meta"]
    assert [s.role for s in plan.steps] == meta["roles"] and plan.method == meta["method"]
    assert (plan.status, plan.violations, list(plan.warnings), plan.v_f) == (
        meta["status"], meta["violations"], meta["warnings"], meta["v_f"])
    assert (plan.chain, list(plan.intermediate_speeds), [s.epsilon for s in plan.steps]) == (
        meta["chain"], meta["intermediate_speeds"], meta["epsilon"])
    assert (list(plan.envelope) if plan.envelope is not None else None) == meta["envelope"]
    np.testing.assert_array_equal([plan.J2, plan.final_orbit_residual], [record["J2"], record["final_orbit_residual"]])
    np.testing.assert_array_equal([s.surface.alpha for s in plan.steps], record["alpha"])
    np.testing.assert_array_equal([s.surface.z1_plus for s in plan.steps], record["z1_plus"])
    np.testing.assert_array_equal([s.surface.z1_minus for s in plan.steps], record["z1_minus"])
    np.testing.assert_array_equal([s.profile.coefficients for s in plan.steps], record["profile"])
    np.testing.assert_array_equal([s.profile.duration for s in plan.steps], record["profile_duration"])
    for name in PLAN_STEP_FIELDS:
        np.testing.assert_array_equal([getattr(s, name) for s in plan.steps], record[name], err_msg=name)


@pytest.mark.slow
def test_real_records_round_trip_through_publish(solved: Any, published: Path) -> None:
    spec, gaits, connections, same = solved
    lib = OrbitLibrary.open(published, params=BipedParams(), settings=GaitSettings())
    assert lib.spec == spec and lib.speeds == REAL_SPEEDS
    assert (len(gaits), len(connections), len(same)) == (2, 2, 2)
    for g in gaits:
        s = lib.gait(g["speed"])
        np.testing.assert_array_equal(s.alpha, g["alpha"])
        assert (s.J1, s.period, s.z2_plus, s.margins) == (g["J1"], g["period"], g["z2_plus"], g["margins"])
    for c in connections:
        sol = lib.connection(c["v"], c["v_next"])
        assert sol.found and sol.J1 == c["J1"] and sol.status == c["status"]
        np.testing.assert_array_equal(sol.surface.alpha, c["beta"])
    for r in same:
        profiles, status = lib.same_surface_profiles(r["v1"], r["v2"])
        assert status == r["status"]
        np.testing.assert_array_equal([p.coefficients for p in profiles], r["profile"])


@pytest.mark.slow
def test_stored_gait_re_evaluates_to_its_stored_J1(solved: Any, published: Path) -> None:
    lib = OrbitLibrary.open(published)
    for g in solved[1]:
        stored = lib.gait(g["speed"])
        assert math.isclose(stored.orbit.J1, g["J1"], rel_tol=J1_REL_TOL), (g["speed"], stored.orbit.J1, g["J1"])
        assert stored.orbit.feasible


def test_empty_entry_groups_round_trip(tmp_path: Path) -> None:
    spec = LibrarySpec((0.2, 0.3), max_jump=0.01, v_f=0.3, steps=2)  # no pair within 0.01 m/s
    assert spec.connection_pairs() == []
    made_up_library(tmp_path / "v", spec)
    lib = OrbitLibrary.open(tmp_path / "v")
    assert lib.attrs["counts"] == {"gaits": 2, "connections": 0, "same_surface": 0, "optimal": 0}
    assert not lib.has_connection(0.2, 0.3)
    with pytest.raises(EntryNotFoundError, match="no same-surface profile"):
        lib.same_surface_profiles(0.2, 0.3)


# ------------------------------------------------------------------------------------------ refusals
@pytest.mark.parametrize("lazy", [False, True], ids=["eager", "lazy"])
def test_flipped_byte_in_a_chunk_is_refused_as_corrupt(version_copy: Path, lazy: bool) -> None:
    """Opened lazily too, every file is hashed at open: a damaged version is refused before it serves anything."""
    chunks = [p for p in (version_copy / "gaits" / "alpha" / "c").rglob("*") if p.is_file()]
    assert chunks
    data = bytearray(chunks[0].read_bytes())
    data[len(data) // 2] ^= 0x10
    chunks[0].write_bytes(bytes(data))
    with pytest.raises(LibraryCorruptError, match="checksum|manifest") as err:
        OrbitLibrary.open(version_copy, lazy=lazy)
    assert "gaits/alpha" in str(err.value), "the message names the damaged array"


def test_missing_chunk_is_refused_as_corrupt(version_copy: Path) -> None:
    """zarr alone would read a missing chunk as its fill value (zeros) without complaint."""
    chunks = [p for p in (version_copy / "gaits" / "alpha" / "c").rglob("*") if p.is_file()]
    for p in chunks:
        p.unlink()
    with pytest.raises(LibraryCorruptError, match="missing") as err:
        OrbitLibrary.open(version_copy)
    assert chunks[0].relative_to(version_copy).as_posix() in str(err.value)


def test_version_without_stored_optimal_plans_opens_and_stores_none(version_copy: Path) -> None:
    """A version whose writer predates the stored optimal plans (no ``optimal/plan`` group, none in its manifest)
    is read: its optimal plans, if any, are re-run by the planner (tests/library/test_optimal_entries.py)."""
    drop_group(version_copy, "optimal/plan", reseal=True)
    lib = OrbitLibrary.open(version_copy)
    assert not lib.has_stored_plan("optimal", *SMALL_SPEEDS[:2])
    assert lib.attrs["counts"]["optimal"] == 0


def test_stored_plan_group_missing_from_its_manifest_is_refused_as_corrupt(version_copy: Path) -> None:
    """A version whose manifest lists ``optimal/plan`` and that lacks it is damaged, not old."""
    drop_group(version_copy, "optimal/plan", reseal=False)
    with pytest.raises(LibraryCorruptError, match=r"missing \['optimal/plan/"):
        OrbitLibrary.open(version_copy)


def test_version_without_same_surface_plans_is_refused_as_incomplete(version_copy: Path) -> None:
    """Only the optimal plans were added to schema 3 later: a version without its same-surface plans is refused
    even with a manifest that agrees."""
    drop_group(version_copy, "same_surface/plan", reseal=True)
    with pytest.raises(LibraryCorruptError, match="is incomplete: missing"):
        OrbitLibrary.open(version_copy)


def test_tampered_array_metadata_is_refused_as_corrupt(version_copy: Path) -> None:
    meta_path = version_copy / "gaits" / "J1" / "zarr.json"
    meta = json.loads(meta_path.read_text())
    meta["fill_value"] = 1.0  # still valid zarr metadata; the data would read the same
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(LibraryCorruptError, match="gaits/J1/zarr.json"):
        OrbitLibrary.open(version_copy)


# A symbolic link anywhere in a version is refused, naming it (issue 29): the bytes behind a link are not the
# version's own, and a folder link (which a walk of the tree skips) served another library's verdicts unchecked.
def _link_to_a_copy(version_dir: Path, rel: str) -> None:
    """``rel`` replaced by a link to a copy of itself, elsewhere: the same bytes, behind a link."""
    import shutil

    target = version_dir.parent / f"copy-of-{rel.replace('/', '_')}"
    (shutil.copytree if (version_dir / rel).is_dir() else shutil.copy2)(version_dir / rel, target)
    shutil.rmtree(version_dir / rel) if (version_dir / rel).is_dir() else (version_dir / rel).unlink()
    (version_dir / rel).symlink_to(target)


@pytest.mark.parametrize("link", ["file", "folder_outside_the_manifest", "folder_loop", "folder_alias"])
def test_a_version_holding_a_symbolic_link_is_refused_naming_it(version_copy: Path, link: str) -> None:
    from gaitlib.library.reader import default_library_path

    if link == "file":  # a chunk's bytes, unchanged, behind a link
        rel = "gaits/J1/zarr.json"
        _link_to_a_copy(version_copy, rel)
    elif link == "folder_outside_the_manifest":  # another library's verdicts, not listed in this one's manifest
        rel = "validation"
        (version_copy / rel).symlink_to(default_library_path() / "validation")
    elif link == "folder_loop":
        rel = "gaits/loop"
        (version_copy / rel).symlink_to("..")
    else:
        rel = "gaits/J1alias"
        (version_copy / rel).symlink_to("J1")
    with pytest.raises(LibraryCorruptError, match="symbolic link") as err:
        OrbitLibrary.open(version_copy)
    assert f"{rel} -> " in str(err.value)
    assert isinstance(err.value, LibraryError)


def test_root_metadata_with_consolidated_metadata_is_refused(version_copy: Path) -> None:
    """zarr would read the arrays' metadata from the root's consolidated metadata, which neither the manifest nor the
    digest covers, instead of their own (checked) files."""
    meta_path = version_copy / "zarr.json"
    meta = json.loads(meta_path.read_text())
    meta["consolidated_metadata"] = {"kind": "inline", "must_understand": False, "metadata": {}}
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(LibraryCorruptError, match="consolidated_metadata"):
        OrbitLibrary.open(version_copy)


@pytest.mark.parametrize("lazy", [False, True], ids=["eager", "lazy"])
def test_disk_problem_says_when_the_opened_version_is_removed_or_changed(version_copy: Path, lazy: bool) -> None:
    """What was verified at open is served whatever happens on disk later: held in memory, or (lazily) read from
    the files opened then, which a removal does not take away."""
    import shutil

    lib = OrbitLibrary.open(version_copy, lazy=lazy)
    alpha = np.array(OrbitLibrary.open(version_copy).arrays("gaits")["alpha"])  # type: ignore[index]
    assert lib.disk_problem() is None
    chunk = next(p for p in (version_copy / "gaits" / "J1").rglob("*") if p.is_file() and p.name != "zarr.json")
    chunk.write_bytes(chunk.read_bytes())  # the same bytes, written again: not the file that was verified
    problem = lib.disk_problem()
    assert problem is not None and "changed on disk" in problem and "gaits/J1/c" in problem
    shutil.rmtree(version_copy)
    problem = lib.disk_problem()
    assert problem is not None and "is gone" in problem
    assert lib.gait(SMALL_SPEEDS[0]).found  # what was verified is still served
    arrays = lib.arrays("gaits")
    assert arrays is not None
    np.testing.assert_array_equal(arrays["alpha"], alpha)


def test_a_chunk_changed_after_a_lazy_open_is_refused_when_first_read(version_copy: Path) -> None:
    lib = OrbitLibrary.open(version_copy, lazy=True)
    chunk = next(p for p in (version_copy / "gaits" / "alpha" / "c").rglob("*") if p.is_file())
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x10
    chunk.write_bytes(bytes(data))  # in place: the very file the lazy library holds open
    with pytest.raises(LibraryCorruptError, match=r"gaits/alpha/c/.* changed on disk after the version was opened"):
        lib.gait(SMALL_SPEEDS[0])
    assert "changed on disk" in (lib.disk_problem() or "")


def test_tampered_metadata_attribute_fails_the_digest(version_copy: Path) -> None:
    edit_root_attrs(version_copy, lambda a: a["spec"].update(max_jump=0.02), reseal=False)
    with pytest.raises(LibraryCorruptError, match="digest"):
        OrbitLibrary.open(version_copy)


def test_documented_digest_matches_the_written_one(version_copy: Path) -> None:
    attrs = json.loads((version_copy / "zarr.json").read_text())["attributes"]
    assert attrs["digest"] == canonical_digest(attrs)


def test_other_schema_version_is_refused_as_mismatch(version_copy: Path) -> None:
    edit_root_attrs(version_copy, lambda a: a.update(schema_version=SCHEMA_VERSION + 1), reseal=True)
    with pytest.raises(LibraryMismatchError, match=f"schema version {SCHEMA_VERSION + 1}"):
        OrbitLibrary.open(version_copy)


def test_other_format_is_refused_as_mismatch(version_copy: Path) -> None:
    edit_root_attrs(version_copy, lambda a: a.update(format="something-else"), reseal=True)
    with pytest.raises(LibraryMismatchError, match="something-else"):
        OrbitLibrary.open(version_copy)


def test_library_for_other_robot_parameters_is_refused_naming_the_difference(tmp_path: Path) -> None:
    heavy_feet = dataclasses.replace(BipedParams(), foot_mass=0.55)
    made_up_library(tmp_path / "v", LibrarySpec(SMALL_SPEEDS, max_jump=0.01, params=heavy_feet))
    OrbitLibrary.open(tmp_path / "v", params=heavy_feet)  # its own parameters: fine
    with pytest.raises(LibraryMismatchError, match="robot parameters") as err:
        OrbitLibrary.open(tmp_path / "v", params=BipedParams())
    msg = str(err.value)
    assert "foot_mass" in msg and "0.4" in msg and "0.55" in msg
    assert "shin_mass" not in msg  # only what differs


def test_library_for_other_problem_settings_is_refused_naming_the_difference(tmp_path: Path) -> None:
    made_up_library(tmp_path / "v", LibrarySpec(SMALL_SPEEDS, max_jump=0.01, settings=GaitSettings(epsilon=6.0)))
    with pytest.raises(LibraryMismatchError, match="problem settings") as err:
        OrbitLibrary.open(tmp_path / "v", settings=GaitSettings())
    assert "epsilon" in str(err.value) and "6.0" in str(err.value)


def test_missing_library_is_a_library_error_naming_the_path(tmp_path: Path) -> None:
    for path in (tmp_path / "nowhere", tmp_path):
        with pytest.raises(LibraryError, match=str(path)) as err:
            OrbitLibrary.open(path)
        assert type(err.value) is LibraryError  # not "corrupt", not "mismatch": just absent


def test_library_with_only_staged_entries_is_not_a_library(tmp_path: Path) -> None:
    spec = LibrarySpec(SMALL_SPEEDS, max_jump=0.01)
    Staging(tmp_path, spec).put("gaits", (0.28,), {"speed": 0.28, "found": False})
    with pytest.raises(LibraryError, match="no orbit library"):
        OrbitLibrary.open(tmp_path)


# ------------------------------------------------------------------------------------------ publish
def test_publish_switches_current_and_keeps_the_previous_version(tmp_path: Path) -> None:
    spec = LibrarySpec(SMALL_SPEEDS, max_jump=0.01)
    first = publish(tmp_path, spec, made_up_gaits(spec), [], [])
    second = publish(tmp_path, spec, made_up_gaits(spec), [], [])
    assert first != second
    assert (tmp_path / "current").resolve() == second
    assert OrbitLibrary.open(first).path == first  # a reader holding the old version keeps reading it
    assert OrbitLibrary.open(tmp_path).path == second
    assert not list((tmp_path / "versions").glob(".*")), "no partial version left behind"


def test_margins_of_every_gait_survive_a_failed_first_gait(tmp_path: Path) -> None:
    """A gait whose orbit could not be evaluated has no margins; the others keep theirs."""
    spec = LibrarySpec(SMALL_SPEEDS, max_jump=0.01)
    gaits = made_up_gaits(spec)
    gaits[0] = {**gaits[0], "found": False, "status": "Infeasible_Problem_Detected", "margins": {}}
    directory = write_version(tmp_path / "v", spec, gaits, [], [])
    assert OrbitLibrary.open(directory).gait(0.29).margins == gaits[1]["margins"]


# ------------------------------------------------------------------------------------------ staging
@settings(max_examples=30, deadline=None)
@given(record=gait_records(0.29))
def test_staged_record_round_trips(record: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        staging = Staging(tmp, LibrarySpec(SMALL_SPEEDS, max_jump=0.01))
        staging.put("gaits", (0.29,), record)
        back = staging.get("gaits", (0.29,))
    assert back is not None
    assert json.dumps(back, sort_keys=True) == json.dumps(record, sort_keys=True)  # NaN-aware equality


@pytest.mark.parametrize("damage", ["flip_byte", "truncate", "edit_value", "empty"])
def test_staging_ignores_a_damaged_file(tmp_path: Path, damage: str, caplog: pytest.LogCaptureFixture) -> None:
    staging = Staging(tmp_path, LibrarySpec(SMALL_SPEEDS, max_jump=0.01))
    record = {"speed": 0.29, "found": True, "J1": 0.123456789, "status": "Solve_Succeeded"}
    staging.put("gaits", (0.29,), record)
    path = staging.path("gaits", (0.29,))
    text = path.read_text()
    if damage == "flip_byte":
        data = bytearray(text.encode())
        i = text.index("0.123456789") + 5
        data[i] ^= 0x01  # one digit of J1 changes: still valid JSON, wrong checksum
        path.write_bytes(bytes(data))
    elif damage == "truncate":
        path.write_text(text[: len(text) // 2])
    elif damage == "edit_value":
        wrapper = json.loads(text)
        wrapper["record"]["found"] = False
        path.write_text(json.dumps(wrapper))
    else:
        path.write_text("")
    with caplog.at_level(logging.WARNING, logger="gaitlib.library"):
        assert staging.get("gaits", (0.29,)) is None
    assert "damaged staged entry" in caplog.text
    assert staging.get("gaits", (0.30,)) is None  # absent: None, no warning needed


def test_staging_of_two_specs_never_mixes(tmp_path: Path) -> None:
    a = Staging(tmp_path, LibrarySpec(SMALL_SPEEDS, max_jump=0.01))
    b = Staging(tmp_path, LibrarySpec(SMALL_SPEEDS, max_jump=0.01, steps=2))
    a.put("gaits", (0.29,), {"speed": 0.29})
    assert a.dir != b.dir
    assert b.get("gaits", (0.29,)) is None
