"""Verdicts of a library's plans in MuJoCo: the ``validation/`` group of a version.

``python -m precompute --validate`` replays every plan the library answers at its own N
(:func:`gaitlib.planner.library_plans`: the optimal gaits themselves, ramp and same-surface plans between
grid speeds, connecting plans through equally spaced stored chains) with :func:`gaitlib.mujoco.validate`,
and stores one verdict record per plan in the version it publishes. This module is that group's format and
its code path, apart from the solved entries (:mod:`.writer`, :mod:`.reader`):

- :class:`ValidationSpec`: how the plans were replayed (steps of the final orbit after each plan, tolerances);
- :func:`validate_entry`: one replay as a plain-data record, the unit of work of the job (a fall is a verdict,
  an exception is a record carrying its error, never lost);
- :func:`write_validation` / :func:`publish_validated`: the group added to a complete version, whose manifest
  and digest then cover it, and that version published atomically;
- :class:`ValidationTable` / :class:`StoredVerdict`: what :class:`~gaitlib.library.OrbitLibrary` reads back.

Layout of the group (one row per validated plan; every array crc32c-checksummed like the others)::

    validation/   method, v1, v2, plan_sha256, passed, fell, error, reason, failures (a JSON list), steps_requested,
                  steps_completed, max_effort_error, max_duration_error, max_z2_plus_error, max_stance_pitch,
                  max_slip, max_friction_ratio, max_zmp_ratio, early_swing_contacts, simulated_time, wall_time,
                  and with the verdict's two parts: fidelity_within, final_orbit_error, torque_limited (-1: none),
                  fidelity_failures, step_effort_errors, step_duration_errors, step_z2_plus_errors (JSON lists)
                  attrs: spec (ValidationSpec), verdict_format ("two-part"; absent in the old format),
                  counts (validated, passed, fidelity_within)

``passed`` and ``failures`` are the verdict's physical part (:mod:`gaitlib.mujoco.verdict`), the fidelity part is
in the columns after them. A group of the old format (no ``verdict_format``: one verdict mixing the two, as the
shipped library's) is read with both parts derived from its figures (:meth:`ValidationTable._old_row`), its
``passed`` and ``failures`` as stored kept as ``stored_passed`` and ``stored_failures``.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import logging
import math
import shutil
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import EntryNotFoundError, InvalidInputError
from .files import file_manifest
from .format import LibrarySpec, attrs_digest, canonical_json, speed_key

__all__ = ["GROUP", "SUBJECTS", "LEGACY_IMPACT_WINDOW", "MAX_IMPACT_WINDOW", "DIGESTS", "LEGACY_DIGEST",
           "ValidationSpec", "StoredVerdict", "ValidationTable", "plan_digest", "gait_subject",
           "validate_entry", "verdict_record", "write_validation", "publish_validated"]

log = logging.getLogger(__name__)

GROUP = "validation"
#: What a verdict is of: one step pattern of the gait's own orbit ("gait", v1 == v2), or a plan of a method.
SUBJECTS = ("gait", "ramp", "same_surface", "connecting", "optimal")
MAX_EXTRA_STEPS = 50  # steps of the final orbit walked after a plan (a gait walks N + 2 + this many)
MAX_IMPACT_WINDOW = 0.2  # [s] a landing window longer than this would hide the early stance phase
LEGACY_IMPACT_WINDOW = 0.01  # [s] the window of verdicts stored before the spec recorded it
#: How a verdict names the plan it replayed (:attr:`ValidationSpec.digest`, :func:`plan_digest`):
#:
#: - ``"replay_inputs"``: what the replay is given, which a library stores bit for bit: the robot, and each step's
#:   role, surface, v_d profile and epsilon (a constant profile by its speed alone: its duration changes nothing);
#: - ``"plan"``: the whole ``TransitionPlan.to_dict()`` with its predictions (step durations, z2, efforts), as
#:   verdicts were named before. The predictions are recomputed when a plan is composed, and another machine
#:   rounds them differently in the last bit (numpy picks its SIMD code by CPU): on an AMD EPYC the
#:   shipped library's 70 connecting plans, validated on another machine, matched 24 of their 70 digests.
DIGESTS = ("replay_inputs", "plan")
LEGACY_DIGEST = "plan"  # verdicts stored before the spec recorded its digest
FLOAT_FIELDS = ("v1", "v2", "max_effort_error", "max_duration_error", "max_z2_plus_error", "max_stance_pitch",
                "max_slip", "max_friction_ratio", "max_zmp_ratio", "simulated_time", "wall_time")
INT_FIELDS = ("steps_requested", "steps_completed", "early_swing_contacts")
BOOL_FIELDS = ("passed", "fell")
STR_FIELDS = ("method", "plan_sha256", "error", "reason")
#: The verdict in two parts (:mod:`gaitlib.mujoco.verdict`): ``passed`` is the physical part's, and these columns
#: hold the rest. A group without them is of the old format (one verdict mixing both; :class:`ValidationTable`
#: derives the two parts from its figures).
TWO_PART_FLOAT = ("final_orbit_error", "robustness_mass", "robustness_speed")  # NaN: not measured
TWO_PART_INT = ("torque_limited",)  # -1: the replay's motors have no limits
TWO_PART_BOOL = ("fidelity_within",)
TWO_PART_JSON = ("fidelity_failures", "step_effort_errors", "step_duration_errors", "step_z2_plus_errors")
#: The ``verdict_format`` attribute of a group written with the two parts (absent: :data:`OLD_FORMAT`).
VERDICT_FORMAT = "two-part"
OLD_FORMAT = "old"


@dataclass(frozen=True)
class ValidationSpec:
    """How the library's plans are replayed.

    Attributes:
        extra_steps: steps of the final orbit walked after a plan's N + 2 (to see it land on the orbit); a gait
            walks N + 2 + extra_steps steps of its orbit [-].
        tolerances: what a verdict accepts (``VerdictTolerances().to_dict()`` of :mod:`gaitlib.mujoco`).
        impact_window: the replay's ``ReplayOptions.impact_window`` [s] (:data:`gaitlib.mujoco.IMPACT_WINDOW`;
            a library validated before it was recorded was replayed with 10 ms, :data:`LEGACY_IMPACT_WINDOW`).
        digest: how each verdict names its plan, one of :data:`DIGESTS` (a library validated before it was
            recorded: :data:`LEGACY_DIGEST`).
        robustness: each plan also replayed off its model (:func:`gaitlib.mujoco.robustness.robustness`), its
            figures stored as ``robustness_mass`` and ``robustness_speed`` (left out of the spec's dict when off).
        touchdown_reset: the replay's ``ReplayOptions.touchdown_reset``: each step's first control sample on the
            touch-down state through the impact map, as the runtime controller does (a library validated before it
            was recorded was replayed without; left out of the spec's dict when off).
    """

    extra_steps: int = 4
    tolerances: Mapping[str, float] = field(default_factory=dict)
    impact_window: float = 0.02  # == gaitlib.mujoco.IMPACT_WINDOW (tested), without importing MuJoCo here
    digest: str = "replay_inputs"
    robustness: bool = False
    touchdown_reset: bool = False

    def __post_init__(self) -> None:
        k = self.extra_steps
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= MAX_EXTRA_STEPS:
            raise InvalidInputError(f"extra_steps must be an integer in [0, {MAX_EXTRA_STEPS}], got {k!r}")
        object.__setattr__(self, "tolerances", {str(n): float(v) for n, v in dict(self.tolerances).items()})
        w = self.impact_window
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0.0 <= w <= MAX_IMPACT_WINDOW:
            raise InvalidInputError(f"impact_window must be a number of seconds in [0, {MAX_IMPACT_WINDOW:g}], "
                                    f"got {w!r}")
        object.__setattr__(self, "impact_window", float(w))
        if self.digest not in DIGESTS:
            raise InvalidInputError(f"digest must be one of {', '.join(DIGESTS)}, got {self.digest!r}")
        for name in ("robustness", "touchdown_reset"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInputError(f"{name} must be true or false, got {getattr(self, name)!r}")

    @classmethod
    def default(cls, extra_steps: int = 4, robustness: bool = False) -> ValidationSpec:
        """With the verdict's default tolerances (needs MuJoCo: the ``[mujoco]`` extra)."""
        from ..mujoco import IMPACT_WINDOW, ReplayOptions, VerdictTolerances

        return cls(extra_steps=extra_steps, tolerances=VerdictTolerances().to_dict(), impact_window=IMPACT_WINDOW,
                   robustness=robustness, touchdown_reset=ReplayOptions().touchdown_reset)

    def steps(self, plan_steps: int) -> int:
        """Steps replayed for a plan (or a gait) of ``plan_steps`` = N + 2 steps."""
        return plan_steps + self.extra_steps

    def to_dict(self) -> dict[str, Any]:
        return {"extra_steps": self.extra_steps, "tolerances": dict(self.tolerances),
                "impact_window": self.impact_window, "digest": self.digest,
                **({"robustness": True} if self.robustness else {}),
                **({"touchdown_reset": True} if self.touchdown_reset else {})}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ValidationSpec:
        return cls(extra_steps=int(d["extra_steps"]), tolerances=d.get("tolerances", {}),
                   impact_window=float(d.get("impact_window", LEGACY_IMPACT_WINDOW)),
                   digest=str(d.get("digest", LEGACY_DIGEST)), robustness=bool(d.get("robustness", False)),
                   touchdown_reset=bool(d.get("touchdown_reset", False)))


# --------------------------------------------------------------------------------------------- records
def plan_digest(subject: Mapping[str, Any], kind: str = "replay_inputs") -> str:
    """SHA-256 of what a replay walks, named as ``kind`` says (:data:`DIGESTS`): of a plan
    (``TransitionPlan.to_dict()``), its robot and its steps' inputs (``"replay_inputs"``) or its whole steps with
    their predictions (``"plan"``); of a gait subject (:func:`gait_subject`, stored values only), all of it."""
    if kind not in DIGESTS:
        raise InvalidInputError(f"digest must be one of {', '.join(DIGESTS)}, got {kind!r}")
    if "steps" not in subject:
        walked: dict[str, Any] = dict(subject)
    elif kind == "plan":
        walked = {"params": subject["params"], "steps": subject["steps"]}
    else:
        walked = {"params": subject["params"], "steps": [_step_inputs(s) for s in subject["steps"]]}
    return hashlib.sha256(canonical_json(walked).encode()).hexdigest()


def _step_inputs(step: Mapping[str, Any]) -> dict[str, Any]:
    """What a replay is given of one step (:data:`DIGESTS`, ``"replay_inputs"``)."""
    profile = step["profile"]
    c = profile["coefficients"]
    if all(v == c[0] for v in c):  # v_d held constant: the same v_d(t) whatever its duration
        profile = {"kind": profile["kind"], "coefficients": c}
    return {"role": step["role"], "surface": step["surface"], "profile": profile, "epsilon": step["epsilon"]}


def gait_subject(gait: Any) -> dict[str, Any]:
    """A stored gait (:class:`~gaitlib.library.StoredGait`) as the plain record
    :func:`gaitlib.library.build.stored_gait` reads back (what a worker replays), without its wall-clock solve
    time (so that its :func:`plan_digest` is the same for the same gait however long its solve took)."""
    return {"speed": float(gait.speed), "found": bool(gait.found), "status": str(gait.status),
            "reason": str(gait.reason), "alpha": np.asarray(gait.alpha, dtype=float).tolist(),
            "z1_plus": float(gait.z1_plus), "z1_minus": float(gait.z1_minus), "J1": float(gait.J1),
            "period": float(gait.period), "z2_plus": float(gait.z2_plus), "multiplier": float(gait.multiplier),
            "iterations": int(gait.iterations), "solve_time": math.nan,
            "margins": {k: float(v) for k, v in gait.margins.items()}}


def verdict_record(method: str, v1: float, v2: float, plan_sha256: str, verdict: Any = None, *,
                   steps_requested: int, error: str = "", robustness: Any = None) -> dict[str, Any]:
    """Plain-data record of a :class:`~gaitlib.mujoco.Verdict` (or, with ``error``, of a replay that raised), with
    the :class:`~gaitlib.mujoco.robustness.Robustness` figures if measured (NaN if not)."""
    rec: dict[str, Any] = {"method": method, "v1": speed_key(v1), "v2": speed_key(v2), "plan_sha256": plan_sha256,
                           "error": error, "steps_requested": int(steps_requested)}
    if verdict is None:
        if not error:
            raise ValueError("a verdict record needs a verdict or an error")
        return {**rec, "passed": False, "fell": False, "reason": error, "failures": [error],
                "steps_completed": 0, "early_swing_contacts": 0,
                **{k: math.nan for k in FLOAT_FIELDS if k not in ("v1", "v2")},
                "fidelity_within": False, "final_orbit_error": math.nan, "torque_limited": -1,
                "fidelity_failures": [], "step_effort_errors": [], "step_duration_errors": [],
                "step_z2_plus_errors": [], "robustness_mass": math.nan, "robustness_speed": math.nan}
    done = verdict.completed
    return {**rec, "passed": bool(verdict.passed), "fell": bool(verdict.fell), "reason": str(verdict.reason),
            "failures": list(verdict.failures()), "steps_completed": int(verdict.steps_completed),
            "early_swing_contacts": int(verdict.early_swing_contacts),
            **{k: float(getattr(verdict, k)) for k in FLOAT_FIELDS if k not in ("v1", "v2")},
            "fidelity_within": bool(verdict.fidelity_within), "final_orbit_error": float(verdict.final_orbit_error),
            "torque_limited": -1 if verdict.torque_limited is None else int(verdict.torque_limited),
            "fidelity_failures": list(verdict.fidelity_failures()),
            "step_effort_errors": [float(st.effort_error) for st in done],
            "step_duration_errors": [float(st.duration_error) for st in done],
            "step_z2_plus_errors": [float(st.z2_plus_error) for st in done],
            "robustness_mass": math.nan if robustness is None else float(robustness.mass_error),
            "robustness_speed": math.nan if robustness is None else float(robustness.speed_error)}


def validate_entry(spec: LibrarySpec, method: str, v1: float, v2: float, subject: Mapping[str, Any] | None,
                   steps: int, error: str = "", impact_window: float | None = None,
                   digest: str = "replay_inputs", robustness: bool = False,
                   touchdown_reset: bool = False) -> dict[str, Any]:
    """Replay one plan of the library in MuJoCo (:func:`gaitlib.mujoco.validate`) and return its verdict record.

    Args:
        spec: the library's spec (its robot).
        method: one of :data:`SUBJECTS`.
        v1, v2: the plan's speeds [m/s] (v1 == v2 for a gait).
        subject: ``TransitionPlan.to_dict()``, or :func:`gait_subject` for a gait; None if it could not be
            composed (then ``error`` says why, and the record carries it).
        steps: steps to walk (at least the plan's N + 2).
        error: why the plan could not be composed (with ``subject`` None).
        impact_window: the replay's landing window [s] (:attr:`ValidationSpec.impact_window`; None: the
            replay's default).
        digest: how the record names the plan (:attr:`ValidationSpec.digest`, :func:`plan_digest`).
        robustness: also replay it off its model (:func:`gaitlib.mujoco.robustness.robustness`, only if the
            nominal replay passed: a plan that fails as modelled survives no error).
        touchdown_reset: the replay's ``ReplayOptions.touchdown_reset`` (:attr:`ValidationSpec.touchdown_reset`).

    Returns:
        The record (:func:`verdict_record`). A fall is a verdict (``fell``, ``reason``); a replay that raises is
        a record with ``error`` set and ``passed`` false, logged with its context.
    """
    sha = plan_digest(subject, digest) if subject is not None else ""
    if subject is None:
        return verdict_record(method, v1, v2, sha, steps_requested=steps, error=error or "no plan")
    from ..mujoco import ReplayOptions, validate  # the [mujoco] extra: an ImportError here is the job's fault

    try:
        if method == "gait":
            from .build import stored_gait

            target: Any = stored_gait(dict(subject), spec)
        else:
            from ..transitions.plans import TransitionPlan

            target = TransitionPlan.from_dict(dict(subject))
        options = ReplayOptions(touchdown_reset=touchdown_reset) if impact_window is None else ReplayOptions(
            impact_window=impact_window, touchdown_reset=touchdown_reset)
        verdict = validate(target, steps, options=options)
        figures = None
        if robustness:
            from ..mujoco.robustness import Robustness
            from ..mujoco.robustness import robustness as measure

            figures = measure(target, steps, options=options) if verdict.passed else Robustness(0.0, 0.0)
    except Exception as exc:  # any fault of the replay is this plan's verdict, recorded with its error
        log.error("the MuJoCo replay of the %s plan %s -> %s m/s (%d steps) raised: %r", method, v1, v2, steps, exc,
                  exc_info=log.isEnabledFor(logging.DEBUG))
        return verdict_record(method, v1, v2, sha, steps_requested=steps,
                              error=f"the replay raised {type(exc).__name__}: {exc}")
    return verdict_record(method, v1, v2, sha, verdict, steps_requested=steps, robustness=figures)


# --------------------------------------------------------------------------------------------- writing
def write_validation(directory: str | Path, vspec: ValidationSpec, records: list[dict[str, Any]]) -> None:
    """Add the ``validation/`` group (one row per record) to the complete, unpublished version at ``directory``,
    replacing one that is there, and re-seal the version: its manifest then covers the group's files, and the
    metadata digest the new manifest."""
    import zarr

    from .writer import put_array

    directory = Path(directory)
    shutil.rmtree(directory / GROUP, ignore_errors=True)
    root = zarr.open_group(str(directory), mode="r+")
    records = sorted(records, key=lambda r: (SUBJECTS.index(r["method"]), r["v1"], r["v2"]))
    g = root.create_group(GROUP)
    # a record staged before the two parts (a job resumed across the change) has none of their fields: their
    # "not measured" values
    missing: dict[str, Any] = {**dict.fromkeys(TWO_PART_FLOAT, math.nan), **dict.fromkeys(TWO_PART_INT, -1),
                               **dict.fromkeys(TWO_PART_BOOL, False), **{k: [] for k in TWO_PART_JSON}}
    for names, dtype in ((FLOAT_FIELDS + TWO_PART_FLOAT, "f8"), (INT_FIELDS + TWO_PART_INT, "i8"),
                         (BOOL_FIELDS + TWO_PART_BOOL, "bool")):
        for name in names:
            put_array(g, name, np.array([r.get(name, missing.get(name)) for r in records], dtype=dtype))
    for name in STR_FIELDS:
        put_array(g, name, np.array([str(r[name]) for r in records], dtype=object))
    for name in ("failures", *TWO_PART_JSON):  # JSON lists
        put_array(g, name, np.array([json.dumps(list(r.get(name, missing.get(name, [])))) for r in records],
                                    dtype=object))
    g.attrs.update({"spec": vspec.to_dict(), "verdict_format": VERDICT_FORMAT,
                    "counts": {"validated": len(records), "passed": sum(bool(r["passed"]) for r in records),
                               "fidelity_within": sum(bool(r.get("fidelity_within")) for r in records)}})
    attrs = dict(root.attrs)
    attrs.pop("digest", None)
    attrs["manifest"] = file_manifest(directory)
    attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    attrs["digest"] = attrs_digest(attrs)
    root.attrs.update(attrs)


def publish_validated(root: str | Path, spec: LibrarySpec, source: str | Path, vspec: ValidationSpec,
                      records: list[dict[str, Any]]) -> Path:
    """Publish a copy of the complete version ``source`` with the verdicts ``records`` as a new version of the
    library at ``root`` (atomically, as :func:`gaitlib.library.publish`); returns the new version directory."""
    from .writer import install_version, partial_version

    tmp = partial_version(root, spec)
    shutil.copytree(source, tmp, symlinks=True)
    write_validation(tmp, vspec, records)
    return install_version(root, tmp)


# --------------------------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class StoredVerdict:
    """The stored verdict of one plan (the key numbers of its :class:`~gaitlib.mujoco.Verdict`).

    Attributes:
        method, v1, v2: the plan (method "gait": the orbit at v1 == v2) [m/s].
        plan_sha256: :func:`plan_digest` of the plan replayed.
        passed: the replay met every tolerance. fell: the robot fell. error: the replay raised ("" if not).
        reason: why the replay stopped early (or the error). failures: every reason it did not pass.
        steps_requested, steps_completed: steps asked for and walked.
        max_effort_error: largest relative error of a step's effort (the integral of u^T u) [-].
        max_duration_error, max_z2_plus_error: largest relative error of a step's duration and of the
            post-impact hip speed [-].
        max_stance_pitch: [rad]; max_slip: [m]; max_friction_ratio: |Fx| / Fy [-]; max_zmp_ratio: |M| / (L/2 Fy).
        early_swing_contacts: steps with an early swing-foot contact.
        simulated_time, wall_time: seconds of motion and of computation [s].
        format: ``"two-part"`` (written with the verdict's two parts) or ``"old"`` (one verdict mixing both; the
            parts derived from its figures, :meth:`ValidationTable._old_row`).
        stored_passed, stored_failures: the ``passed`` and ``failures`` columns as stored (for the old format, the
            mixed verdict's; for the two-part format, the physical part's, as ``passed`` and ``failures``).
        fidelity_within: every step's effort, duration and post-impact speed within their tolerances (None: not
            known, a replay that raised).
        final_orbit_error: the last walked step's relative post-impact speed error (NaN: not recorded, the old format).
        torque_limited: control samples a motor's range clipped after the landing windows (-1: motors without
            limits, or not recorded).
        fidelity_failures: the fidelity figures beyond their tolerances (per step; the old format: its maxima).
        step_effort_errors, step_duration_errors, step_z2_plus_errors: per completed step (empty in the old format,
            which stored the maxima only).
        robustness_mass, robustness_speed: the largest relative error of every link's mass and inertia, and of the
            hip speed at one impact, the plan survives (physical part; :mod:`gaitlib.mujoco.robustness`); NaN: not
            measured.

    ``passed`` and ``failures`` are the physical part's: the one decision (:meth:`physical`, :meth:`fidelity`).
    """

    method: str
    v1: float
    v2: float
    plan_sha256: str
    passed: bool
    fell: bool
    error: str
    reason: str
    failures: tuple[str, ...]
    steps_requested: int
    steps_completed: int
    max_effort_error: float
    max_duration_error: float
    max_z2_plus_error: float
    max_stance_pitch: float
    max_slip: float
    max_friction_ratio: float
    max_zmp_ratio: float
    early_swing_contacts: int
    simulated_time: float
    wall_time: float
    format: str = VERDICT_FORMAT
    stored_passed: bool = False
    stored_failures: tuple[str, ...] = ()
    fidelity_within: bool | None = None
    final_orbit_error: float = math.nan
    torque_limited: int = -1
    fidelity_failures: tuple[str, ...] = ()
    step_effort_errors: tuple[float, ...] = ()
    step_duration_errors: tuple[float, ...] = ()
    step_z2_plus_errors: tuple[float, ...] = ()
    robustness_mass: float = math.nan
    robustness_speed: float = math.nan
    tolerances: Mapping[str, float] = field(default_factory=dict, compare=False)
    extra_steps: int = field(default=-1, compare=False)  # of the final orbit after the plan's N + 2 (-1: unknown)

    def step_role(self, index: int) -> str | None:
        """The role of completed step ``index`` in the replay (as :class:`gaitlib.mujoco.Verdict`'s steps name
        it): "gait" for a gait; for a plan of N + 2 steps walked with ``extra_steps`` more, "initial_orbit" (step
        0), "transition" (1..N), "final_orbit" (after); None where the walk is not known."""
        if self.method == "gait":
            return "gait"
        n = self.steps_requested - 2 - self.extra_steps
        if self.extra_steps < 0 or n < 1:
            return None
        return "initial_orbit" if index == 0 else "transition" if index <= n else "final_orbit"

    @property
    def robustness(self) -> tuple[float, float] | None:
        """(mass error, hip speed error) the plan survives in MuJoCo (:mod:`gaitlib.mujoco.robustness`), or None if
        not measured."""
        if math.isnan(self.robustness_mass):
            return None
        return self.robustness_mass, self.robustness_speed

    @property
    def physical(self) -> dict[str, Any]:
        """The physical part (what decides ``passed``) as plain data, with its limits."""
        tol = {**_DEFAULT_TOLERANCES, **self.tolerances}
        return {"passed": self.passed, "failures": list(self.failures), "fell": self.fell,
                "steps_requested": self.steps_requested, "steps_completed": self.steps_completed,
                "max_stance_pitch": self.max_stance_pitch, "pitch_limit": tol["pitch"], "max_slip": self.max_slip,
                "slip_limit": tol["slip"], "final_orbit_error": self.final_orbit_error,
                "final_orbit_limit": tol["final_orbit"],
                "torque_limited": None if self.torque_limited < 0 else self.torque_limited,
                "reported": {"max_zmp_ratio": self.max_zmp_ratio, "zmp_edge": tol["zmp_edge"],
                             "max_landing_zmp_ratio": math.nan,  # not stored
                             "max_friction_ratio": self.max_friction_ratio, "mu": None,
                             "early_swing_contacts": self.early_swing_contacts}}

    @property
    def fidelity(self) -> dict[str, Any]:
        """The fidelity part as plain data: figures against their tolerances (reported, not decisive)."""
        tol = {**_DEFAULT_TOLERANCES, **self.tolerances}
        n = len(self.step_effort_errors)
        return {"within": self.fidelity_within, "failures": list(self.fidelity_failures),
                "tolerances": {k: tol[k] for k in ("effort", "duration", "z2_plus")},
                "max_effort_error": self.max_effort_error, "max_duration_error": self.max_duration_error,
                "max_z2_plus_error": self.max_z2_plus_error,
                "steps": [{"index": i, "role": self.step_role(i), "effort_error": self.step_effort_errors[i],
                           "duration_error": self.step_duration_errors[i], "z2_plus_error": self.step_z2_plus_errors[i]}
                          for i in range(n)]}  # the completed steps in order

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.pop("tolerances")
        d.pop("extra_steps")
        return {**d, "failures": list(self.failures), "stored_failures": list(self.stored_failures),
                "fidelity_failures": list(self.fidelity_failures), "physical": self.physical,
                "fidelity": self.fidelity}


#: The verdict's default tolerances (gaitlib.mujoco.VerdictTolerances, without importing MuJoCo here), for a spec
#: that did not record one of them (tested against the class)
_DEFAULT_TOLERANCES = {"effort": 0.05, "duration": 0.05, "z2_plus": 0.05, "pitch": 1e-2, "slip": 1e-3,
                       "min_normal_force_fraction": 0.05, "zmp_edge": 0.999, "final_orbit": 0.05}


class ValidationTable:
    """The ``validation/`` group of a version, read (and so crc-checked) by :meth:`OrbitLibrary.open`."""

    def __init__(self, arrays: Mapping[str, np.ndarray], attrs: Mapping[str, Any]) -> None:
        self.spec = ValidationSpec.from_dict(attrs["spec"])
        self.format = str(attrs.get("verdict_format", OLD_FORMAT))
        self.tolerances = {**_DEFAULT_TOLERANCES, **self.spec.tolerances}
        n = len(arrays["method"])
        row = self._row if self.format == VERDICT_FORMAT else self._old_row
        self._rows = [row(arrays, i) for i in range(n)]
        self._index = {(r.method, r.v1, r.v2): r for r in self._rows}

    def _common(self, a: Mapping[str, np.ndarray], i: int) -> dict[str, Any]:
        failures = tuple(json.loads(str(a["failures"][i])))
        return {"method": str(a["method"][i]), "v1": speed_key(a["v1"][i]), "v2": speed_key(a["v2"][i]),
                "plan_sha256": str(a["plan_sha256"][i]), "fell": bool(a["fell"][i]), "error": str(a["error"][i]),
                "reason": str(a["reason"][i]), "stored_passed": bool(a["passed"][i]), "stored_failures": failures,
                "tolerances": self.tolerances, "extra_steps": self.spec.extra_steps,
                **{k: int(a[k][i]) for k in INT_FIELDS},
                **{k: float(a[k][i]) for k in FLOAT_FIELDS if k not in ("v1", "v2")}}

    def _row(self, a: Mapping[str, np.ndarray], i: int) -> StoredVerdict:
        """A row written with the two parts: read as stored."""
        c = self._common(a, i)
        return StoredVerdict(
            **c, passed=c["stored_passed"], failures=c["stored_failures"], format=VERDICT_FORMAT,
            fidelity_within=bool(a["fidelity_within"][i]), final_orbit_error=float(a["final_orbit_error"][i]),
            torque_limited=int(a["torque_limited"][i]), robustness_mass=float(a["robustness_mass"][i]),
            robustness_speed=float(a["robustness_speed"][i]), **self._json_lists(a, i))

    @staticmethod
    def _json_lists(a: Mapping[str, np.ndarray], i: int) -> dict[str, Any]:
        return {k: tuple(json.loads(str(a[k][i]))) for k in TWO_PART_JSON}

    def _old_row(self, a: Mapping[str, np.ndarray], i: int) -> StoredVerdict:
        """A row of the old format (one verdict mixing the two parts), its two parts derived from its figures with
        the spec's tolerances:

        - physical: the replay raised (its error), the robot fell or did not walk every step asked for (its reason),
          the largest stance-foot pitch above ``pitch``, the largest slip above ``slip``. The final orbit's speed
          was not recorded: walking every step asked for, the final orbit's included, stands for reaching it. No
          torque was limited: the old format's replays ran on the MJCF regenerated from the robot, whose motors
          have no limits (``torque_limited`` -1).
        - fidelity: the largest relative errors of effort, duration and post-impact speed against their
          tolerances (per step they were not recorded); unknown (None) for a replay that raised.
        """
        c = self._common(a, i)
        tol = self.tolerances
        phys: list[str] = []
        if c["error"]:
            phys.append(c["error"])
        elif c["fell"] or c["steps_completed"] < c["steps_requested"]:
            phys.append(c["reason"] or f"walked {c['steps_completed']} of {c['steps_requested']} steps")
        for what, value, limit in (("a foot rotated beyond the stated angle: stance-foot pitch [rad]",
                                    c["max_stance_pitch"], tol["pitch"]),
                                   ("the stance foot slipped [m]", c["max_slip"], tol["slip"])):
            if value > limit:
                phys.append(f"{what} {value:.4g} > {limit:.4g}")
        fid = [f"largest relative {what} error {value:.4g} > {tol[k]:.4g} (per step not recorded: old format)"
               for what, k, value in (("effort", "effort", c["max_effort_error"]),
                                      ("duration", "duration", c["max_duration_error"]),
                                      ("post-impact speed", "z2_plus", c["max_z2_plus_error"])) if value > tol[k]]
        return StoredVerdict(**c, passed=not phys, failures=tuple(phys), format=OLD_FORMAT,
                             fidelity_within=None if c["error"] else not fid, fidelity_failures=tuple(fid))

    def __len__(self) -> int:
        return len(self._rows)

    def __iter__(self) -> Iterator[StoredVerdict]:
        return iter(self._rows)

    def verdict(self, v1: float, v2: float, method: str) -> StoredVerdict:
        """The stored verdict of the library's ``method`` plan v1 -> v2 (method "gait": the orbit at v1 == v2)."""
        row = self._index.get((method, speed_key(v1), speed_key(v2)))
        if row is None:
            if method not in SUBJECTS:
                raise EntryNotFoundError(f"verdicts are stored for {', '.join(SUBJECTS)}, got method {method!r}")
            raise EntryNotFoundError(f"no stored verdict of the {method} plan {v1} -> {v2} m/s: the library "
                                     f"validated {sum(r.method == method for r in self._rows)} {method} plans, the "
                                     "ones it answers at its own N (gaitlib.planner.library_plans)")
        return row

    def for_plan(self, plan: Any) -> StoredVerdict | None:
        """The stored verdict of exactly this plan (same method, speeds and :func:`plan_digest`, of the table's
        :attr:`ValidationSpec.digest`), else None."""
        row = self._index.get((plan.method, speed_key(plan.v1), speed_key(plan.v2)))
        if row is None or row.plan_sha256 != plan_digest(plan.to_dict(), self.spec.digest):
            return None
        return row

    def summary(self, max_failures: int = 20) -> dict[str, Any]:
        """How many plans were validated and passed (in all and by method), and the first failures briefly."""
        by_method = {m: {"validated": sum(r.method == m for r in self._rows),
                         "passed": sum(r.method == m and r.passed for r in self._rows),
                         "fidelity_within": sum(r.method == m and bool(r.fidelity_within) for r in self._rows)}
                     for m in SUBJECTS}
        failed = [r for r in self._rows if not r.passed]
        return {"validated": len(self._rows), "passed": len(self._rows) - len(failed), "failed": len(failed),
                "errors": sum(bool(r.error) for r in self._rows), "extra_steps": self.spec.extra_steps,
                "digest": self.spec.digest, "format": self.format,
                "fidelity_within": sum(bool(r.fidelity_within) for r in self._rows),
                "stored_passed": sum(r.stored_passed for r in self._rows),
                "by_method": by_method,
                "failures": [{"method": r.method, "v1": r.v1, "v2": r.v2,
                              "reason": r.error or (r.failures[0] if r.failures else r.reason)}
                             for r in failed[:max_failures]]}
