"""The library's MuJoCo verdicts (``validation/`` group): which plans are validated, the records of real replays,
and their round trip through a real published Zarr version (checksummed, covered by the manifest).

The version used is a copy of the shipped default library with verdicts of a few of its plans added by
:func:`publish_validated`, the code path ``python -m precompute --validate`` publishes with (the job itself is
run for real in tests/precompute/test_validate.py)."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from pathlib import Path

import pytest

from gaitlib.errors import EntryNotFoundError, InvalidInputError, LibraryCorruptError
from gaitlib.library.reader import OrbitLibrary, default_library_path, open_default_library
from gaitlib.library.validation import (
    ValidationSpec,
    gait_subject,
    plan_digest,
    publish_validated,
    validate_entry,
)
from gaitlib.planner import Planner, equal_chain, library_plans

EXTRA_STEPS = 1  # final-orbit steps after each plan: short replays, the record's fields are what is tested
# the shipped library: 16 grid speeds 0.15..0.30 in 0.01, max jump 0.05, N = 3
SHIPPED_COUNTS = {"gait": 16, "ramp": 240, "same_surface": 240, "connecting": 240, "optimal": 240}


@pytest.fixture(scope="module")
def library() -> OrbitLibrary:
    return open_default_library()


@pytest.fixture(scope="module")
def validated(library: OrbitLibrary, tmp_path_factory: pytest.TempPathFactory) -> tuple[OrbitLibrary, list[dict]]:
    """A published copy of the shipped library holding the verdicts of five real replays (every method's plan
    0.30 -> 0.24 m/s and the gait at 0.20, the gait's with its robustness figures) and of one that raised."""
    vspec = ValidationSpec.default(EXTRA_STEPS)
    planner = Planner(library)
    records = []
    for method, v1, v2 in [("ramp", 0.30, 0.24), ("same_surface", 0.30, 0.24), ("connecting", 0.30, 0.24)]:
        plan = planner.plan(v1, v2, steps=library.spec.steps, method=method)
        records.append(validate_entry(library.spec, method, v1, v2, plan.to_dict(), vspec.steps(len(plan.steps))))
    records.append(validate_entry(library.spec, "gait", 0.2, 0.2, gait_subject(library.gait(0.2)),
                                  vspec.steps(library.spec.steps + 2), robustness=True))  # replayed off its model
    short = planner.plan(0.15, 0.30, steps=library.spec.steps, method="same_surface")
    records.append(validate_entry(library.spec, "same_surface", 0.15, 0.30, short.to_dict(), 2))  # < N + 2 steps
    optimal = planner.plan(0.30, 0.24, steps=library.spec.steps, method="optimal")  # what best answers there
    records.append(validate_entry(library.spec, "optimal", 0.30, 0.24, optimal.to_dict(),
                                  vspec.steps(len(optimal.steps))))
    root = tmp_path_factory.mktemp("validated")
    publish_validated(root, library.spec, default_library_path(), vspec, records)
    return OrbitLibrary.open(root), records


# ------------------------------------------------------------------------------------------ what is validated
def test_library_plans_are_the_gaits_and_the_plans_answered_at_the_library_n(library: OrbitLibrary) -> None:
    plans = library_plans(library)
    assert Counter(m for m, _, _ in plans) == SHIPPED_COUNTS
    assert len(set(plans)) == len(plans)
    # every ordered pair has a connecting plan at N = 3 (three hops of up to 0.05 m/s span the grid), answered
    # through the equally spaced chain where it is stored, else through the least-J2 grid chain
    planner = Planner(library)
    chains = {(a, b): planner.plan(a, b, steps=3, method="connecting").chain for m, a, b in plans if m == "connecting"}
    equal = {pair for pair, chain in chains.items() if chain == "equal"}
    assert len(chains) == 240 and len(equal) == 70 and set(chains.values()) == {"equal", "best"}
    assert (0.30, 0.24) in equal and (0.15, 0.30) in equal  # equal hops of 0.02 and 0.05 m/s
    assert chains[(0.30, 0.25)] == "best"  # 0.2833, 0.2667 are off the grid
    assert all(round(abs(a - b), 6) in (0.03, 0.06, 0.09, 0.12, 0.15) for a, b in equal)


def test_every_listed_plan_is_composed_from_the_library_as_the_planner_answers_it(library: OrbitLibrary) -> None:
    planner = Planner(library)
    plan = planner.plan(0.30, 0.24, steps=3, method="connecting")
    assert plan.chain == "equal" and list(plan.intermediate_speeds) == equal_chain(0.30, 0.24, 3)[1:-1]
    unlisted = planner.plan(0.30, 0.25, steps=3, method="connecting")  # falls back to the least-J2 chain
    assert unlisted.chain == "best"


# ------------------------------------------------------------------------------------------ records
def test_a_replay_record_carries_the_verdicts_key_numbers(validated: tuple[OrbitLibrary, list[dict]]) -> None:
    _, records = validated
    ramp = records[0]
    assert ramp["method"] == "ramp" and (ramp["v1"], ramp["v2"]) == (0.30, 0.24)
    assert ramp["passed"] and not ramp["fell"] and not ramp["error"], ramp
    assert ramp["steps_completed"] == ramp["steps_requested"] == 3 + 2 + EXTRA_STEPS
    assert 0.0 < ramp["max_effort_error"] < 0.05 and 0.0 < ramp["max_z2_plus_error"] < 0.05
    assert 0.0 < ramp["max_stance_pitch"] < 1e-2 and 0.0 < ramp["max_friction_ratio"] < 0.6
    gait = records[3]
    assert gait["method"] == "gait" and gait["steps_completed"] == 3 + 2 + EXTRA_STEPS and gait["passed"]


def test_a_replay_that_raises_is_a_record_with_its_error(validated: tuple[OrbitLibrary, list[dict]]) -> None:
    raised = validated[1][4]
    assert not raised["passed"] and not raised["fell"]
    assert raised["error"].startswith("the replay raised InvalidInputError: steps must be an integer >= 5, got 2"), \
        raised["error"]
    assert raised["failures"] == [raised["error"]] and raised["reason"] == raised["error"]
    assert math.isnan(raised["max_effort_error"]) and raised["steps_completed"] == 0


# ------------------------------------------------------------------------------------------ in the version
def test_stored_verdicts_read_back_as_written(validated: tuple[OrbitLibrary, list[dict]]) -> None:
    lib, records = validated
    for r in records:
        v = lib.verdict(r["v1"], r["v2"], r["method"])
        for name, value in r.items():
            got = getattr(v, name)
            if isinstance(value, list):  # failures and the per-step figures: JSON lists, read as tuples
                assert list(got) == value, name
            elif isinstance(value, float) and math.isnan(value):
                assert math.isnan(got), name
            else:
                assert got == value, name


def test_summary_counts_the_validated_and_passed_and_lists_the_failures(
        validated: tuple[OrbitLibrary, list[dict]]) -> None:
    summary = validated[0].validation_summary()
    assert summary is not None
    assert (summary["validated"], summary["passed"], summary["failed"], summary["errors"]) == (6, 5, 1, 1)
    assert summary["by_method"]["same_surface"] == {"validated": 2, "passed": 1, "fidelity_within": 1}
    assert summary["format"] == "two-part"
    assert summary["fidelity_within"] == sum(bool(r["fidelity_within"]) for r in validated[1])
    assert summary["extra_steps"] == EXTRA_STEPS
    assert summary["failures"] == [{"method": "same_surface", "v1": 0.15, "v2": 0.30,
                                    "reason": validated[1][4]["error"]}]


def test_a_served_plan_carries_the_verdict_of_exactly_that_plan(validated: tuple[OrbitLibrary, list[dict]]) -> None:
    lib, records = validated
    planner = Planner(lib)
    same = planner.plan(0.30, 0.24, steps=3, method="same_surface")
    stored = lib.stored_verdict(same)
    assert stored is not None and stored.plan_sha256 == plan_digest(same.to_dict()) == records[1]["plan_sha256"]
    best = planner.plan(0.30, 0.24, steps=3, method="best")  # one method's plan with more warnings
    stored = lib.stored_verdict(best)
    assert stored is not None and stored.method == best.method
    assert lib.stored_verdict(planner.plan(0.30, 0.24, steps=2, method="ramp")) is None  # not the replayed plan
    assert lib.stored_verdict(planner.plan(0.30, 0.25, steps=3, method="ramp")) is None  # not validated


def test_verdicts_are_covered_by_the_manifest(validated: tuple[OrbitLibrary, list[dict]], tmp_path: Path) -> None:
    import shutil

    lib = validated[0]
    copy = tmp_path / "version"
    shutil.copytree(lib.path, copy)
    assert OrbitLibrary.open(copy).validation is not None
    chunk = copy / "validation" / "max_effort_error" / "c" / "0"
    data = bytearray(chunk.read_bytes())
    data[0] ^= 0xFF
    chunk.write_bytes(bytes(data))
    with pytest.raises(LibraryCorruptError, match="does not match its manifest"):
        OrbitLibrary.open(copy)


OLD_VERDICTS = Path(__file__).resolve().parents[1] / "data" / "old_verdicts" / "validation"


def unvalidated_copy(library: OrbitLibrary, directory: Path, validation: Path | None = None) -> OrbitLibrary:
    """A copy of ``library``'s version without its ``validation/`` group (or with the group ``validation``
    instead), re-sealed (manifest and digest)."""
    import shutil

    import zarr

    from gaitlib.library.files import file_manifest
    from gaitlib.library.format import attrs_digest

    shutil.copytree(library.path, directory)
    shutil.rmtree(directory / "validation", ignore_errors=True)
    if validation is not None:
        shutil.copytree(validation, directory / "validation")
    root = zarr.open_group(str(directory), mode="r+")
    attrs = dict(root.attrs)
    attrs.pop("digest", None)
    attrs["manifest"] = file_manifest(directory)
    attrs["digest"] = attrs_digest(attrs)
    root.attrs.update(attrs)
    return OrbitLibrary.open(directory)


def test_a_library_without_verdicts_says_how_to_get_them(library: OrbitLibrary, tmp_path: Path) -> None:
    bare = unvalidated_copy(library, tmp_path / "bare")
    assert bare.validation_summary() is None
    with pytest.raises(EntryNotFoundError, match="built without --validate"):
        bare.verdict(0.30, 0.25, "ramp")


def test_an_unvalidated_plan_or_method_is_named(validated: tuple[OrbitLibrary, list[dict]]) -> None:
    lib = validated[0]
    with pytest.raises(EntryNotFoundError, match="no stored verdict of the ramp plan 0.3 -> 0.2 m/s"):
        lib.verdict(0.30, 0.20, "ramp")
    with pytest.raises(EntryNotFoundError, match="got method 'best'"):
        lib.verdict(0.30, 0.25, "best")
    with pytest.raises(EntryNotFoundError, match="no stored verdict of the optimal plan 0.3 -> 0.25 m/s"):
        lib.verdict(0.30, 0.25, "optimal")  # the copy holds the verdicts of a few plans only, not this one


def test_the_spec_records_the_replays_landing_window() -> None:
    from gaitlib.library.validation import LEGACY_IMPACT_WINDOW
    from gaitlib.mujoco import IMPACT_WINDOW

    assert ValidationSpec().impact_window == IMPACT_WINDOW == ValidationSpec.default().impact_window
    assert ValidationSpec.from_dict(ValidationSpec(impact_window=0.03).to_dict()).impact_window == 0.03
    # a library validated before the window was recorded was replayed with 10 ms: it is not the default's spec
    old = ValidationSpec.from_dict({"extra_steps": 4, "tolerances": ValidationSpec.default().tolerances})
    assert old.impact_window == LEGACY_IMPACT_WINDOW and old != ValidationSpec.default()
    for bad in (-0.01, 1.0, math.nan, True):
        with pytest.raises(InvalidInputError, match=r"impact_window must be a number of seconds in \[0, 0.2\]"):
            ValidationSpec(impact_window=bad)


def test_a_verdict_names_its_plan_by_the_replays_inputs_not_by_its_predictions(library: OrbitLibrary) -> None:
    """The default digest ("replay_inputs") covers what the replay is given (robot, each step's role, surface,
    v_d profile, epsilon): the predictions, which another machine rounds differently in the last bit when it
    composes the plan, and the duration of a constant profile (the same v_d(t)) do not change it; one ulp of a
    surface or of a varying profile does. The legacy digest ("plan") covers the predictions too."""
    import numpy as np

    plan = Planner(library).plan(0.30, 0.24, steps=3, method="connecting").to_dict()
    base = {kind: plan_digest(plan, kind) for kind in ("replay_inputs", "plan")}

    def changed(edit) -> dict[str, bool]:
        import copy

        other = copy.deepcopy(plan)
        edit(other)
        return {kind: plan_digest(other, kind) != base[kind] for kind in base}

    def ulp(value: float) -> float:
        return float(np.nextafter(value, np.inf))

    orbit, transition = plan["steps"][0], plan["steps"][1]
    assert len(set(orbit["profile"]["coefficients"])) == 1 and len(set(transition["profile"]["coefficients"])) > 1

    def prediction(d):
        d["steps"][1]["z2_plus"] = ulp(d["steps"][1]["z2_plus"])
        d["steps"][2]["effort"] = ulp(d["steps"][2]["effort"])
        d["J2"] = ulp(d["J2"])

    def orbit_duration(d):
        d["steps"][0]["profile"]["duration"] = ulp(d["steps"][0]["profile"]["duration"])

    def surface(d):
        d["steps"][1]["surface"]["alpha"][2][3] = ulp(d["steps"][1]["surface"]["alpha"][2][3])

    def profile(d):
        d["steps"][1]["profile"]["coefficients"][2] = ulp(d["steps"][1]["profile"]["coefficients"][2])

    def varying_duration(d):
        d["steps"][1]["profile"]["duration"] = ulp(d["steps"][1]["profile"]["duration"])

    assert changed(prediction) == {"replay_inputs": False, "plan": True}
    assert changed(orbit_duration) == {"replay_inputs": False, "plan": True}
    for edit in (surface, profile, varying_duration):
        assert changed(edit) == {"replay_inputs": True, "plan": True}, edit.__name__
    with pytest.raises(InvalidInputError, match="digest must be one of replay_inputs, plan, got 'sha1'"):
        plan_digest(plan, "sha1")


def test_the_spec_records_how_verdicts_name_their_plans() -> None:
    from gaitlib.library.validation import LEGACY_DIGEST

    assert ValidationSpec().digest == "replay_inputs" == ValidationSpec.default().digest
    assert ValidationSpec.from_dict(ValidationSpec(digest="plan").to_dict()).digest == "plan"
    # a library validated before the digest was recorded named its plans with the whole plan dict
    old = ValidationSpec.from_dict({"extra_steps": 4, "tolerances": {}, "impact_window": 0.02})
    assert old.digest == LEGACY_DIGEST == "plan"
    with pytest.raises(InvalidInputError, match="digest must be one of replay_inputs, plan, got 'md5'"):
        ValidationSpec(digest="md5")


def test_a_legacy_table_looks_its_plans_up_by_the_legacy_digest(library: OrbitLibrary, tmp_path: Path) -> None:
    """Verdicts stored with the legacy digest are found by it (on the machine that composed them), not by the
    new one."""
    plan = Planner(library).plan(0.30, 0.24, steps=3, method="ramp")
    record = validate_entry(library.spec, "ramp", 0.30, 0.24, plan.to_dict(), 2, digest="plan")  # raises: short
    assert record["plan_sha256"] == plan_digest(plan.to_dict(), "plan") != plan_digest(plan.to_dict())
    publish_validated(tmp_path / "lib", library.spec, default_library_path(),
                      dataclasses.replace(ValidationSpec.default(EXTRA_STEPS), digest="plan"), [record])
    legacy = OrbitLibrary.open(tmp_path / "lib")
    stored = legacy.stored_verdict(Planner(legacy).plan(0.30, 0.24, steps=3, method="ramp"))
    assert stored is not None and stored.plan_sha256 == record["plan_sha256"]


def test_best_passes_over_a_candidate_whose_stored_replay_failed(library: OrbitLibrary,
                                                                 tmp_path: Path) -> None:
    """``best`` is the least J2 of the walkable candidates whose stored MuJoCo verdict did not fail. In a copy of
    the shipped library whose only verdict is a failed one of the plan ``best`` chooses for 0.15 -> 0.30 (a
    replay too short for the plan, which raises), the next cheapest is chosen and the warning names the failure."""
    plain = Planner(library).plan(0.15, 0.30, steps=3, method="best")
    assert plain.ok
    failed = validate_entry(library.spec, plain.method, 0.15, 0.30, plain.to_dict(), 2)
    assert not failed["passed"] and failed["error"]
    publish_validated(tmp_path / "lib", library.spec, default_library_path(), ValidationSpec.default(EXTRA_STEPS),
                      [failed])
    planner = Planner(OrbitLibrary.open(tmp_path / "lib"))
    best = planner.plan(0.15, 0.30, steps=3, method="best")
    others = [planner.plan(0.15, 0.30, steps=3, method=m) for m in ("ramp", "same_surface", "connecting")
              if m != plain.method]
    assert best.ok and best.method != plain.method
    assert best.J2 == min(p.J2 for p in others if p.ok) > plain.J2
    assert f"{plain.method}: J2={plain.J2:.5g} (failed in MuJoCo: {failed['error']})" in best.warnings[-1]
    assert best.warnings[-1].endswith(f"chose {best.method}")


# ------------------------------------------------------------------------------------------ the two parts
def test_a_two_part_record_keeps_the_physical_decision_and_the_fidelity_figures_per_step(
        validated: tuple[OrbitLibrary, list[dict]]) -> None:
    lib, records = validated
    ramp = lib.verdict(0.30, 0.24, "ramp")
    assert ramp.format == "two-part" and ramp.passed == ramp.stored_passed and ramp.physical["passed"]
    assert len(ramp.step_effort_errors) == ramp.steps_completed and ramp.fidelity["steps"]
    assert max(ramp.step_effort_errors) == pytest.approx(ramp.max_effort_error)
    assert ramp.torque_limited == -1 and ramp.physical["torque_limited"] is None  # the regenerated MJCF: no limits
    assert 0.0 <= ramp.final_orbit_error < ramp.physical["final_orbit_limit"]


def test_old_format_verdicts_are_read_in_two_parts_derived_from_their_figures(library: OrbitLibrary,
                                                                                tmp_path: Path) -> None:
    """Verdicts stored before the two parts (the shipped library's until 0.3.0, tests/data/old_verdicts) mix the
    parts (their ``passed``: every tolerance); read, the physical part is derived from the stored fall, steps, pitch
    and slip, the fidelity part from the stored largest errors."""
    from gaitlib.library.validation import _DEFAULT_TOLERANCES
    from gaitlib.mujoco import VerdictTolerances

    assert _DEFAULT_TOLERANCES == VerdictTolerances().to_dict()
    old = unvalidated_copy(library, tmp_path / "old", validation=OLD_VERDICTS)
    table = old.validation
    assert table is not None and table.format == "old"
    tol = table.tolerances
    mixed_only = 0
    for r in table:
        walked = not r.error and not r.fell and r.steps_completed == r.steps_requested
        physical = walked and r.max_stance_pitch <= tol["pitch"] and r.max_slip <= tol["slip"]
        assert r.passed == physical and r.format == "old", (r.method, r.v1, r.v2)
        fidelity = all(getattr(r, f"max_{k}_error") <= tol[k]
                       for k in ("effort", "duration", "z2_plus"))
        assert r.fidelity_within == fidelity and (not r.fidelity_failures) == fidelity
        assert not r.step_effort_errors and math.isnan(r.final_orbit_error)  # not recorded in the old format
        if r.stored_passed:  # the mixed verdict passed: both parts pass
            assert r.passed and r.fidelity_within
        elif r.passed:
            mixed_only += 1
            assert r.stored_failures  # failed on a figure the physical part does not judge
    summary = old.validation_summary()
    assert summary is not None and summary["format"] == "old"
    assert summary["stored_passed"] == sum(r.stored_passed for r in table) < summary["passed"]
    assert mixed_only == summary["passed"] - summary["stored_passed"]


def test_the_robustness_figures_are_stored_where_measured(validated: tuple[OrbitLibrary, list[dict]]) -> None:
    from gaitlib.mujoco.robustness import MASS_ERRORS, SPEED_ERRORS

    lib, records = validated
    gait = lib.verdict(0.2, 0.2, "gait")
    assert gait.robustness == (records[3]["robustness_mass"], records[3]["robustness_speed"])
    assert gait.robustness[0] in (0.0, *MASS_ERRORS) and gait.robustness[1] in (0.0, *SPEED_ERRORS)
    assert lib.verdict(0.30, 0.24, "ramp").robustness is None  # not measured


def test_best_breaks_a_near_tie_towards_the_more_robust_plan(validated: tuple[OrbitLibrary, list[dict]],
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """The rule of ``Planner._more_robust`` on the real replayed plans 0.30 -> 0.24, their J2 set to a near-tie and
    their stored verdicts given robustness figures (the replays of those figures are test_robustness's)."""
    lib, _ = validated
    planner = Planner(lib)
    plans = {m: planner.plan(0.30, 0.24, steps=3, method=m) for m in ("same_surface", "connecting")}
    stored = {m: lib.stored_verdict(p) for m, p in plans.items()}
    assert all(v is not None and v.passed for v in stored.values())
    figures = {"same_surface": (0.05, 0.10), "connecting": (0.01, 0.10)}
    monkeypatch.setattr(lib, "stored_verdict", lambda plan: dataclasses.replace(
        stored[plan.method], robustness_mass=figures[plan.method][0], robustness_speed=figures[plan.method][1]))
    near = {"connecting": dataclasses.replace(plans["connecting"], J2=1.000),
            "same_surface": dataclasses.replace(plans["same_surface"], J2=1.009)}
    chosen, note = planner._more_robust(near, "connecting")
    assert chosen == "same_surface" and "survives mass errors of 5%" in note
    far = {**near, "same_surface": dataclasses.replace(plans["same_surface"], J2=1.011)}  # not a near-tie
    assert planner._more_robust(far, "connecting") == ("connecting", "")
    figures["same_surface"] = (0.01, 0.05)  # less robust: the cheaper one stands
    assert planner._more_robust(near, "connecting") == ("connecting", "")
