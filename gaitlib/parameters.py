"""Robot parameters as data (docs/design.md section 1).

:class:`BipedParams` is a frozen, validated description of the six-link planar biped with feet. It
round-trips through plain dicts and JSON files, so another robot is one file away.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from .errors import InvalidInputError

__all__ = ["BipedParams"]


@dataclasses.dataclass(frozen=True)
class BipedParams:
    """Geometry and inertia of the planar biped, in SI units.

    Inertias left as ``None`` take the slender-rod value ``m L^2 / 12`` about the link's CoM (the foot
    uses its length ``foot_length``), as docs/design.md section 1 prescribes.
    """

    foot_length: float = 0.20  # [m] sole length L_foot; the ankle sits above its mid-point
    ankle_height: float = 0.05  # [m] ankle above the sole
    foot_mass: float = 0.4  # [kg]
    foot_com_height: float = 0.025  # [m] foot CoM above the sole, under the ankle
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

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "name":
                if not isinstance(self.name, str) or not self.name:
                    raise InvalidInputError(f"BipedParams.name must be a non-empty string, got {self.name!r}")
                continue
            value = getattr(self, f.name)
            if value is None and f.name.endswith("_inertia"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InvalidInputError(f"BipedParams.{f.name} must be a number, got {value!r}")
            x = float(value)
            if not math.isfinite(x):
                raise InvalidInputError(f"BipedParams.{f.name} must be finite, got {value!r}")
            if f.name != "pelvis_mass" and x <= 0.0:
                raise InvalidInputError(f"BipedParams.{f.name} must be > 0, got {value!r}")
            if f.name == "pelvis_mass" and x < 0.0:
                raise InvalidInputError(f"BipedParams.{f.name} must be >= 0, got {value!r}")
            object.__setattr__(self, f.name, x)
        if not self.foot_com_height <= self.ankle_height:
            raise InvalidInputError(
                f"BipedParams.foot_com_height must be in (0, ankle_height={self.ankle_height}], "
                f"got {self.foot_com_height}"
            )
        for link, com in (("shin", self.shin_com_from_knee), ("thigh", self.thigh_com_from_hip)):
            length = getattr(self, f"{link}_length")
            if com > length:
                raise InvalidInputError(
                    f"BipedParams.{link}_com_{'from_knee' if link == 'shin' else 'from_hip'} must be in "
                    f"(0, {link}_length={length}], got {com}"
                )
        for link in ("foot", "shin", "thigh"):
            if not self.inertia(link) > 0.0:
                raise InvalidInputError(
                    f"BipedParams.{link}_inertia must be > 0; with {link}_mass={getattr(self, f'{link}_mass')!r} "
                    f"the default m L^2 / 12 is {self.inertia(link)!r}"
                )

    def inertia(self, link: str) -> float:
        """Rotational inertia of ``link`` ("foot", "shin" or "thigh") about its CoM [kg m^2].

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
        return 2.0 * (self.foot_mass + self.shin_mass + self.thigh_mass) + self.pelvis_mass

    @property
    def leg_length(self) -> float:
        """Hip height above the sole with the leg straight and vertical [m]."""
        return self.ankle_height + self.shin_length + self.thigh_length

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form; :meth:`from_dict` inverts it exactly."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BipedParams:
        """Build from :meth:`to_dict` output; unknown keys are an error, not silently dropped."""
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
