"""Robot parameters as data (docs/design.md section 1).

:class:`BipedParams` is a frozen, validated description of a planar biped with flat feet: stance foot,
shin, thigh, an optional torso, swing thigh, shin and foot. It round-trips through plain dicts and JSON
files, so another robot is one file away; :mod:`gaitlib.robots` reads it from MJCF or URDF.

The structure follows from the numbers: a robot with ``torso_mass > 0`` has a torso hinged at the hip and
two hip joints (each actuated against the torso), so ``nq = 6`` pinned coordinates; without a torso the two
thighs meet in one hip joint (``nq = 5``), the default robot of docs/design.md with its pelvis point mass.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from .errors import InvalidInputError

__all__ = ["BipedParams", "JOINT_KINDS"]

#: The kinds of joint of one leg, from the hip down; damping, armature, torque limits and ranges are per kind.
JOINT_KINDS = ("hip", "knee", "ankle")

_OPTIONAL_POSITIVE = ("foot_inertia", "shin_inertia", "thigh_inertia", "torso_inertia",
                      "hip_torque_limit", "knee_torque_limit", "ankle_torque_limit")
_NONNEGATIVE = ("pelvis_mass", "torso_mass", "torso_com_from_hip", "torso_length",
                "hip_damping", "knee_damping", "ankle_damping", "hip_armature", "knee_armature", "ankle_armature")
_SIGNED = ("ankle_x", "foot_com_x")
_RANGES = ("hip_range", "knee_range", "ankle_range")
#: The fields beyond the six-link torso-free robot; :meth:`BipedParams.to_dict` writes them only when they differ
#: from their defaults, so that the default robot's dict (and every hash of it: library keys, verdict digests) is
#: the one written before these fields existed.
_GENERAL_FIELDS = ("ankle_x", "foot_com_x", "torso_mass", "torso_com_from_hip", "torso_length", "torso_inertia",
                   "hip_damping", "knee_damping", "ankle_damping", "hip_armature", "knee_armature", "ankle_armature",
                   "hip_torque_limit", "knee_torque_limit", "ankle_torque_limit") + _RANGES


@dataclasses.dataclass(frozen=True)
class BipedParams:
    """Geometry, inertia, joint properties and limits of the planar biped, in SI units.

    Inertias left as ``None`` take the slender-rod value ``m L^2 / 12`` about the link's CoM (the foot
    uses its length ``foot_length``), as docs/design.md section 1 prescribes.

    Joint conventions (damping, armature, limits): each is given per kind of joint of one leg (hip, knee,
    ankle) and applies to both legs. A joint's angle is the child link's angle relative to its parent's,
    counter-clockwise positive, the chain running from the torso (or, without a torso, the other thigh)
    down to the foot: hip = thigh - torso, knee = shin - thigh, ankle = foot - shin, so a knee bending
    backwards is negative. A torso-free biped's hip joins the two thighs: its range must be symmetric.
    """

    foot_length: float = 0.20  # [m] sole length L_foot, heel to toe
    ankle_height: float = 0.05  # [m] ankle above the sole (the sole's depth below it)
    foot_mass: float = 0.4  # [kg]
    foot_com_height: float = 0.025  # [m] foot CoM above the sole
    shin_length: float = 0.40  # [m]
    shin_mass: float = 1.2  # [kg]
    shin_com_from_knee: float = 0.20  # [m]
    thigh_length: float = 0.40  # [m]
    thigh_mass: float = 2.0  # [kg]
    thigh_com_from_hip: float = 0.20  # [m]
    pelvis_mass: float = 3.0  # [kg] point mass at the hip
    g: float = 9.81  # [m/s^2]
    mu: float = 0.6  # [-] friction coefficient
    foot_inertia: float | None = None  # [kg m^2] about the foot CoM
    shin_inertia: float | None = None  # [kg m^2] about the shin CoM
    thigh_inertia: float | None = None  # [kg m^2] about the thigh CoM
    name: str = "default"
    ankle_x: float = 0.0  # [m] ankle forward of the sole's mid-point (heel L/2 + ankle_x behind the ankle)
    foot_com_x: float = 0.0  # [m] foot CoM forward of the sole's mid-point
    torso_mass: float = 0.0  # [kg] 0: no torso
    torso_com_from_hip: float = 0.0  # [m] torso CoM above the hip, along the torso
    torso_length: float = 0.0  # [m] hip to the torso's top (drawing, default inertia)
    torso_inertia: float | None = None  # [kg m^2] about the torso CoM (None: m L^2 / 12)
    hip_damping: float = 0.0  # [N m s/rad] viscous joint damping
    knee_damping: float = 0.0
    ankle_damping: float = 0.0
    hip_armature: float = 0.0  # [kg m^2] rotor inertia reflected to the joint
    knee_armature: float = 0.0
    ankle_armature: float = 0.0
    hip_torque_limit: float | None = None  # [N m] |u| bound, None: unbounded
    knee_torque_limit: float | None = None
    ankle_torque_limit: float | None = None
    hip_range: tuple[float, float] | None = None  # [rad] (lower, upper) joint angle, None: unbounded
    knee_range: tuple[float, float] | None = None
    ankle_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(f"BipedParams.name must be a non-empty string, got {self.name!r}")
        for f in dataclasses.fields(self):
            if f.name == "name":
                continue
            value = getattr(self, f.name)
            if f.name in _RANGES:
                object.__setattr__(self, f.name, _check_range(f.name, value))
                continue
            if value is None and f.name in _OPTIONAL_POSITIVE:
                continue
            x = _number(f.name, value)
            if f.name in _NONNEGATIVE:
                if x < 0.0:
                    raise InvalidInputError(f"BipedParams.{f.name} must be >= 0, got {value!r}")
            elif f.name not in _SIGNED and x <= 0.0:
                raise InvalidInputError(f"BipedParams.{f.name} must be > 0, got {value!r}")
            object.__setattr__(self, f.name, x)
        if not self.foot_com_height <= self.ankle_height:
            raise InvalidInputError(
                f"BipedParams.foot_com_height must be in (0, ankle_height={self.ankle_height}], "
                f"got {self.foot_com_height}"
            )
        half = 0.5 * self.foot_length
        for fname in ("ankle_x", "foot_com_x"):
            if not -half < getattr(self, fname) < half:
                raise InvalidInputError(f"BipedParams.{fname} must be over the sole, in (-{half}, {half}) "
                                        f"(half the foot_length), got {getattr(self, fname)}")
        for link, com in (("shin", self.shin_com_from_knee), ("thigh", self.thigh_com_from_hip)):
            length = getattr(self, f"{link}_length")
            if com > length:
                raise InvalidInputError(
                    f"BipedParams.{link}_com_{'from_knee' if link == 'shin' else 'from_hip'} must be in "
                    f"(0, {link}_length={length}], got {com}"
                )
        for link in ("foot", "shin", "thigh") + (("torso",) if self.has_torso else ()):
            if not self.inertia(link) > 0.0:
                raise InvalidInputError(
                    f"BipedParams.{link}_inertia must be > 0; with {link}_mass={getattr(self, f'{link}_mass')!r} "
                    f"the default m L^2 / 12 is {self.inertia(link)!r}"
                )
        if not self.has_torso:
            for fname in ("torso_com_from_hip", "torso_length", "torso_inertia"):
                if getattr(self, fname):
                    raise InvalidInputError(f"BipedParams.{fname} is given but torso_mass is 0 (no torso): "
                                            f"got {fname}={getattr(self, fname)!r}")
            if self.hip_range is not None and self.hip_range[0] != -self.hip_range[1]:
                raise InvalidInputError(
                    "BipedParams.hip_range of a biped without a torso joins the two thighs, so it must be "
                    f"symmetric (lower = -upper), got {self.hip_range}")

    # ------------------------------------------------------------------------------------------ structure
    @property
    def has_torso(self) -> bool:
        """A torso hinged at the hip (``torso_mass > 0``), with a hip joint per leg."""
        return self.torso_mass > 0.0

    @property
    def nq(self) -> int:
        """Pinned coordinates (= actuators, B = I): 5 without a torso, 6 with one."""
        return 6 if self.has_torso else 5

    @property
    def n_outputs(self) -> int:
        """Relative-degree-two outputs y2 of (14): every joint but the stance ankle, which z1 (10) sets."""
        return self.nq - 1

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The pinned coordinates in chain order (stance foot up to the hip, then down the swing leg)."""
        hips = ("stance_hip", "swing_hip") if self.has_torso else ("hip",)
        return ("stance_ankle", "stance_knee", *hips, "swing_knee", "swing_ankle")

    @property
    def joint_kinds(self) -> tuple[str, ...]:
        """The kind (:data:`JOINT_KINDS`) of each pinned coordinate."""
        return tuple(name.split("_")[-1] for name in self.joint_names)

    @property
    def joint_signs(self) -> tuple[int, ...]:
        """+1 where a pinned coordinate is its joint's angle (swing leg, torso-free hip), -1 where it is minus it
        (the stance leg's joints, whose chain runs up from the foot)."""
        return tuple(-1 if name.startswith("stance") else 1 for name in self.joint_names)

    def joint_values(self, kind_suffix: str) -> tuple[Any, ...]:
        """``{kind}_{kind_suffix}`` of each pinned coordinate, e.g. ``joint_values("damping")``."""
        return tuple(getattr(self, f"{kind}_{kind_suffix}") for kind in self.joint_kinds)

    @property
    def has_limits(self) -> bool:
        """Any torque limit or joint range (extra constraint rows of every problem)."""
        return any(v is not None for v in self.joint_values("torque_limit") + self.joint_values("range"))

    # ------------------------------------------------------------------------------------------ derived
    def inertia(self, link: str) -> float:
        """Rotational inertia of ``link`` ("foot", "shin", "thigh" or "torso") about its CoM [kg m^2].

        An inertia left as ``None`` is the slender-rod value m L^2 / 12 (the foot uses L_foot); it is
        derived, not stored, so that changing a mass or length changes it too.
        """
        given = getattr(self, f"{link}_inertia")
        if given is not None:
            return float(given)
        mass = getattr(self, f"{link}_mass")
        length = self.foot_length if link == "foot" else getattr(self, f"{link}_length")
        return mass * length**2 / 12.0

    @property
    def total_mass(self) -> float:
        """Total mass m of the robot [kg] (the m of (25) and (31))."""
        return 2.0 * (self.foot_mass + self.shin_mass + self.thigh_mass) + self.pelvis_mass + self.torso_mass

    @property
    def leg_length(self) -> float:
        """Hip height above the sole with the leg straight and vertical [m]."""
        return self.ankle_height + self.shin_length + self.thigh_length

    @property
    def heel_distance(self) -> float:
        """Horizontal distance from the ankle back to the heel end of the sole [m]."""
        return 0.5 * self.foot_length + self.ankle_x

    @property
    def toe_distance(self) -> float:
        """Horizontal distance from the ankle forward to the toe end of the sole [m]."""
        return 0.5 * self.foot_length - self.ankle_x

    # ------------------------------------------------------------------------------------------ data
    def to_dict(self) -> dict[str, Any]:
        """Plain-data form; :meth:`from_dict` inverts it exactly. The fields of general robots (torso, ankle offset,
        joint damping, armature and limits) are left out where they hold their defaults."""
        d = dataclasses.asdict(self)
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for fname in _GENERAL_FIELDS:
            if d[fname] == defaults[fname]:
                del d[fname]
            elif fname in _RANGES:
                d[fname] = list(d[fname])
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BipedParams:
        """Build from :meth:`to_dict` output; unknown keys are an error, not silently dropped. Fields a file
        written before they existed lacks take their defaults (which are the older robot's)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidInputError(f"unknown BipedParams fields {unknown}; allowed: {sorted(known)}")
        return cls(**data)

    def to_file(self, path: str | Path) -> None:
        """Write the parameters as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")

    @classmethod
    def from_file(cls, path: str | Path) -> BipedParams:
        """Read parameters written by :meth:`to_file`."""
        return cls.from_dict(json.loads(Path(path).read_text()))


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidInputError(f"BipedParams.{name} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise InvalidInputError(f"BipedParams.{name} must be finite, got {value!r}")
    return x


def _check_range(name: str, value: object) -> tuple[float, float] | None:
    if value is None:
        return None
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise InvalidInputError(f"BipedParams.{name} must be None or (lower, upper) [rad], got {value!r}")
    lo, hi = _number(f"{name}[0]", value[0]), _number(f"{name}[1]", value[1])
    if not lo < hi:
        raise InvalidInputError(f"BipedParams.{name} must have lower < upper, got {value!r}")
    return (lo, hi)
