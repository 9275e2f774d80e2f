"""A robot description as a tree of rigid links in its zero pose, and the one rule that turns such a tree into
:class:`~gaitlib.parameters.BipedParams` (or refuses it with the body or joint and the rule it breaks).

Both importers (:mod:`gaitlib.robots.mjcf`, :mod:`gaitlib.robots.urdf`) read their format into :class:`Link`
records in the sagittal plane (x forward, z up, the description's zero pose) and call :func:`params_from_links`,
so the rules of what a planar biped with feet is are written once.

The zero pose must be the robot standing straight: legs vertical, feet flat, the torso (if any) upright. A joint's
angle in the description maps to gaitlib's counter-clockwise convention (rotation about -y) by
:attr:`Joint.sign`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError
from ..parameters import BipedParams

__all__ = ["Joint", "Link", "Sole", "RobotDescriptionError", "params_from_links", "LegMap", "TOLERANCE"]

#: [m], [kg], relative: how far a quantity may be from a rule (a vertical leg, matching legs) and still pass
TOLERANCE = 1e-9


class RobotDescriptionError(InvalidInputError):
    """A description that is not a planar biped with feet; the message names the body or joint and the rule."""


@dataclass(frozen=True)
class Joint:
    """The hinge joining a link to its parent.

    Attributes:
        name: the description's name.
        anchor: (x, z) of the joint axis in the zero pose [m].
        sign: +1 if the description's positive angle is gaitlib's counter-clockwise one (axis (0, -1, 0)),
            -1 if it is the opposite (axis (0, 1, 0)).
        damping: [N m s/rad]; armature: [kg m^2].
        range: (lower, upper) in the description's own sign [rad], None if unlimited.
        torque_limit: largest |torque| its actuator can give [N m] (gear times control range), None if unbounded.
    """

    name: str
    anchor: tuple[float, float]
    sign: int
    damping: float = 0.0
    armature: float = 0.0
    range: tuple[float, float] | None = None
    torque_limit: float | None = None

    def gaitlib_range(self) -> tuple[float, float] | None:
        """The range in gaitlib's convention (counter-clockwise positive)."""
        if self.range is None:
            return None
        lo, hi = self.range
        return (lo, hi) if self.sign > 0 else (-hi, -lo)


@dataclass(frozen=True)
class Sole:
    """The flat contact of a foot in the zero pose: heel and toe x and the sole's height z [m]."""

    heel_x: float
    toe_x: float
    z: float


@dataclass(frozen=True)
class Link:
    """One rigid body in the zero pose (world frame, sagittal plane).

    Attributes:
        name: body name. parent: index of the parent link (-1 for the root).
        mass: [kg]; com: (x, z) [m]; inertia: about the CoM, about the y axis [kg m^2].
        joint: the hinge to the parent (None for the root).
        sole: the flat contact of a foot's collision geometry (None if it has none).
        top: highest z of its geometry (the torso's drawing length) [m], None if it has none.
    """

    name: str
    parent: int
    mass: float
    com: tuple[float, float]
    inertia: float
    joint: Joint | None = None
    sole: Sole | None = None
    top: float | None = None


@dataclass(frozen=True)
class LegMap:
    """How the description's bodies and joints map onto gaitlib's: the root (torso) and each leg's
    (thigh, shin, foot) link indices, in the description's order (leg 0 is the first stance leg)."""

    root: int
    legs: tuple[tuple[int, int, int], tuple[int, int, int]]
    joint_names: tuple[tuple[str, str, str], tuple[str, str, str]] = field(default=(("",) * 3, ("",) * 3))


def _children(links: list[Link], i: int) -> list[int]:
    return [k for k, link in enumerate(links) if link.parent == i]


def leg_map(links: list[Link]) -> LegMap:
    """Find the torso and the two legs; refuse anything else by name."""
    roots = [i for i, link in enumerate(links) if link.parent < 0]
    if len(roots) != 1:
        raise RobotDescriptionError(f"a planar biped has one root body (the torso), found "
                                    f"{[links[i].name for i in roots]}")
    root = roots[0]
    for link in links:
        if link.mass <= 0.0:
            raise RobotDescriptionError(f"body {link.name!r} has no mass (rule: every link of the biped has inertia)")
        if link.inertia <= 0.0:
            raise RobotDescriptionError(f"body {link.name!r} has no rotational inertia about y (rule: every link of "
                                        "the biped has inertia)")
    hips = _children(links, root)
    if len(hips) != 2:
        raise RobotDescriptionError(
            f"the root body {links[root].name!r} must carry exactly two legs (a torso with a hip joint per leg; rule: "
            f"planar biped with a torso), found {len(hips)} children {[links[i].name for i in hips]}")
    legs = []
    for hip in hips:
        chain = [hip]
        while len(chain) < 3:
            kids = _children(links, chain[-1])
            if len(kids) != 1:
                what = "a missing foot" if not kids and len(chain) == 2 else f"{len(kids)} children"
                raise RobotDescriptionError(
                    f"leg from {links[hip].name!r}: body {links[chain[-1]].name!r} has {what} (rule: each leg is a "
                    "chain thigh -> shin -> foot, one hinge each)")
            chain.append(kids[0])
        extra = _children(links, chain[-1])
        if extra:
            raise RobotDescriptionError(f"foot {links[chain[-1]].name!r} has child bodies "
                                        f"{[links[i].name for i in extra]}"
                                        " (rule: the foot ends the leg)")
        for i in chain:
            if links[i].joint is None:
                raise RobotDescriptionError(f"body {links[i].name!r} has no hinge to its parent (rule: hip, knee and "
                                            "ankle are hinges)")
        if links[chain[2]].sole is None:
            raise RobotDescriptionError(f"foot {links[chain[2]].name!r} has no flat sole in its collision geometry "
                                        "(rule: flat feet; a capsule or box lying along x, or two spheres at one "
                                        "height)")
        legs.append((chain[0], chain[1], chain[2]))
    names = tuple(tuple(links[i].joint.name for i in leg) for leg in legs)  # type: ignore[union-attr]
    return LegMap(root=root, legs=(legs[0], legs[1]), joint_names=(names[0], names[1]))  # type: ignore[arg-type]


def _leg_params(links: list[Link], leg: tuple[int, int, int], name: str) -> dict[str, object]:
    thigh, shin, foot = (links[i] for i in leg)
    hip, knee, ankle = (link.joint.anchor for link in (thigh, shin, foot))  # type: ignore[union-attr]
    for a, b, what in ((hip, knee, "thigh"), (knee, ankle, "shin")):
        if abs(a[0] - b[0]) > TOLERANCE:
            raise RobotDescriptionError(f"{what} of leg {name!r} is not vertical in the zero pose (joints at x = "
                                        f"{a[0]} "
                                        f"and {b[0]}; rule: the zero pose stands straight)")
    for link, top in ((thigh, hip), (shin, knee)):
        if abs(link.com[0] - top[0]) > TOLERANCE:
            raise RobotDescriptionError(f"the CoM of body {link.name!r} is {link.com[0] - top[0]:+.3g} m off its "
                                        "joint-to-joint line (rule: leg links have their CoM on that line)")
    sole = foot.sole
    assert sole is not None
    mid = 0.5 * (sole.heel_x + sole.toe_x)
    out: dict[str, object] = {
        "thigh_length": hip[1] - knee[1], "thigh_mass": thigh.mass, "thigh_com_from_hip": hip[1] - thigh.com[1],
        "thigh_inertia": thigh.inertia,
        "shin_length": knee[1] - ankle[1], "shin_mass": shin.mass, "shin_com_from_knee": knee[1] - shin.com[1],
        "shin_inertia": shin.inertia,
        "foot_length": sole.toe_x - sole.heel_x, "ankle_x": ankle[0] - mid, "ankle_height": ankle[1] - sole.z,
        "foot_mass": foot.mass, "foot_com_x": foot.com[0] - mid, "foot_com_height": foot.com[1] - sole.z,
        "foot_inertia": foot.inertia,
    }
    for kind, link in zip(("hip", "knee", "ankle"), (thigh, shin, foot), strict=True):
        j = link.joint
        assert j is not None
        out[f"{kind}_damping"] = j.damping
        out[f"{kind}_armature"] = j.armature
        out[f"{kind}_torque_limit"] = j.torque_limit
        out[f"{kind}_range"] = j.gaitlib_range()
    return out


def _same(a: object, b: object) -> bool:
    if a is None or b is None:
        return a is b
    if isinstance(a, tuple) and isinstance(b, tuple):
        return all(_same(x, y) for x, y in zip(a, b, strict=True))
    x, y = float(a), float(b)  # type: ignore[arg-type]
    return abs(x - y) <= TOLERANCE * max(1.0, abs(x), abs(y))


def params_from_links(links: list[Link], *, mu: float, g: float, name: str) -> tuple[BipedParams, LegMap]:
    """The :class:`BipedParams` of a planar biped with a torso and flat feet described by ``links``, and where its
    bodies are. Raises :class:`RobotDescriptionError` naming the body or joint and the rule it breaks."""
    lm = leg_map(links)
    legs = [_leg_params(links, leg, links[leg[0]].name) for leg in lm.legs]
    for key in legs[0]:
        if not _same(legs[0][key], legs[1][key]):
            raise RobotDescriptionError(
                f"the legs from {links[lm.legs[0][0]].name!r} and {links[lm.legs[1][0]].name!r} differ in {key}: "
                f"{legs[0][key]} and {legs[1][key]} (rule: both legs are the same)")
    hip0 = links[lm.legs[0][0]].joint.anchor  # type: ignore[union-attr]
    hip1 = links[lm.legs[1][0]].joint.anchor  # type: ignore[union-attr]
    if not (_same(hip0[0], hip1[0]) and _same(hip0[1], hip1[1])):
        raise RobotDescriptionError(f"the hips of {links[lm.legs[0][0]].name!r} and {links[lm.legs[1][0]].name!r} are "
                                    f"at {hip0} and {hip1} in the sagittal plane (rule: both hips on one axis)")
    torso = links[lm.root]
    if abs(torso.com[0] - hip0[0]) > TOLERANCE:
        raise RobotDescriptionError(f"the CoM of the torso {torso.name!r} is {torso.com[0] - hip0[0]:+.3g} m ahead of "
                                    "the hip in the zero pose (rule: the upright torso's CoM is above the hip)")
    com_up = torso.com[1] - hip0[1]
    top = torso.top - hip0[1] if torso.top is not None else max(2.0 * com_up, 0.0)
    if not math.isfinite(mu) or mu <= 0.0:
        raise RobotDescriptionError(f"the feet's friction coefficient must be > 0, got {mu}")
    values = dict(legs[0])
    values.update(name=name, mu=mu, g=g, pelvis_mass=0.0, torso_mass=torso.mass,
                  torso_com_from_hip=max(com_up, 0.0), torso_length=max(top, 0.0), torso_inertia=torso.inertia)
    if com_up < 0.0:
        raise RobotDescriptionError(f"the CoM of the torso {torso.name!r} is {-com_up:.3g} m below the hip (rule: the "
                                    "torso stands above the hip)")
    try:
        return BipedParams(**values), lm  # type: ignore[arg-type]
    except InvalidInputError as exc:
        raise RobotDescriptionError(f"{name}: {exc}") from exc


def inertia_about_y(diag: np.ndarray, rotation: np.ndarray) -> float:
    """The yy entry of the inertia tensor R diag(I) R^T (world frame) [kg m^2]."""
    R = np.asarray(rotation, dtype=float).reshape(3, 3)
    return float((R @ np.diag(np.asarray(diag, dtype=float)) @ R.T)[1, 1])
