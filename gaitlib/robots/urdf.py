"""URDF in and out: :func:`from_urdf` reads a planar biped with a torso and flat feet with yourdfpy (links' inertials,
revolute joints with their axes, limits (effort as the torque limit, lower/upper as the range) and damping, the
feet's collision boxes, cylinders or spheres as the soles); :func:`to_urdf` writes :class:`BipedParams` of a robot
with a torso back, so that ``from_urdf(to_urdf(p), mu=p.mu)`` returns ``p``.

URDF has no contact friction and no rotor armature: ``mu`` must be given (never guessed) and the armature is 0
unless given per joint kind. The zero configuration must stand straight (legs vertical, feet flat, torso upright)
in the base link's x-z plane, every joint turning about y.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ..parameters import BipedParams
from .links import TOLERANCE, Joint, LegMap, Link, RobotDescriptionError, Sole, params_from_links

__all__ = ["from_urdf", "to_urdf", "load_urdf", "urdf_links"]


def load_urdf(path: str | Path) -> Any:
    """The parsed URDF (``yourdfpy.URDF``, meshes not loaded)."""
    import yourdfpy

    path = Path(path)
    if not path.is_file():
        raise RobotDescriptionError(f"no URDF file at {path}")
    try:
        return yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises several kinds (XML, missing fields): report them all by file
        raise RobotDescriptionError(f"cannot read the URDF {path}: {exc}") from exc


def _sole(shapes: list[tuple[str, np.ndarray, np.ndarray]]) -> Sole | None:
    """The flat bottom of collision shapes (kind, size, 4x4 world pose): the lowest points spanning a line."""
    lows: list[tuple[float, float]] = []
    for kind, size, T in shapes:
        R, c = T[:3, :3], T[:3, 3]
        if kind == "box":
            for s in np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).T.reshape(-1, 3):
                p = c + R @ (np.asarray(size) * s)
                lows.append((float(p[0]), float(p[2])))
        elif kind == "cylinder":  # radius, length along its z
            r, length = size
            if abs(R[2, 2]) > TOLERANCE:
                continue  # standing on its end: a disc, not a line
            axis = R[:, 2] * 0.5 * length
            lows += [(float(e[0]), float(e[2] - r)) for e in (c - axis, c + axis)]
        elif kind == "sphere":
            lows.append((float(c[0]), float(c[2] - size[0])))
    if not lows:
        return None
    z = min(p[1] for p in lows)
    xs = [p[0] for p in lows if p[1] <= z + TOLERANCE]
    return Sole(heel_x=min(xs), toe_x=max(xs), z=z) if max(xs) - min(xs) > TOLERANCE else None


def urdf_links(robot: Any) -> list[Link]:
    """The links of a parsed URDF in its zero configuration (world = the base link's frame)."""
    base = robot.base_link
    names = list(robot.link_map)
    parent_joint = {j.child: j for j in robot.joint_map.values()}
    index = {n: i for i, n in enumerate(names)}
    out = []
    for name in names:
        link = robot.link_map[name]
        T = robot.get_transform(frame_to=name, frame_from=base)
        if link.inertial is None or link.inertial.mass is None:
            raise RobotDescriptionError(f"link {name!r} has no inertial (rule: every link of the biped has inertia)")
        Ti = T @ (link.inertial.origin if link.inertial.origin is not None else np.eye(4))
        com = Ti[:3, 3]
        inertia = np.asarray(link.inertial.inertia, dtype=float)
        iyy = float((Ti[:3, :3] @ inertia @ Ti[:3, :3].T)[1, 1])
        joint = None
        parent = -1
        if name in parent_joint:
            j = parent_joint[name]
            parent = index[j.parent]
            if j.type == "fixed":
                raise RobotDescriptionError(f"joint {j.name!r} is fixed (rule: one hinge per joint of the biped; merge "
                                            "fixed links into their parent)")
            if j.type not in ("revolute", "continuous"):
                raise RobotDescriptionError(f"joint {j.name!r} is {j.type} (rule: hip, knee and ankle are hinges)")
            axis = T[:3, :3] @ np.asarray(j.axis if j.axis is not None else [1.0, 0.0, 0.0], dtype=float)
            if abs(abs(axis[1]) - 1.0) > TOLERANCE or abs(axis[0]) > TOLERANCE or abs(axis[2]) > TOLERANCE:
                raise RobotDescriptionError(f"joint {j.name!r} has axis {np.round(axis, 6).tolist()} off the sagittal "
                                            "plane's normal (rule: every hinge turns about the y axis)")
            lim = j.limit
            rng = (float(lim.lower), float(lim.upper)) if j.type == "revolute" and lim is not None \
                and lim.lower is not None and lim.upper is not None else None
            effort = float(lim.effort) if lim is not None and lim.effort else None
            damping = float(j.dynamics.damping) if j.dynamics is not None and j.dynamics.damping else 0.0
            joint = Joint(name=j.name, anchor=(float(T[0, 3]), float(T[2, 3])), sign=int(round(-axis[1])),
                          damping=damping, armature=0.0, range=rng, torque_limit=effort)
        shapes = []
        for col in link.collisions:
            g = col.geometry
            Tc = T @ (col.origin if col.origin is not None else np.eye(4))
            if g.box is not None:
                shapes.append(("box", np.asarray(g.box.size, dtype=float), Tc))
            elif g.cylinder is not None:
                shapes.append(("cylinder", np.array([g.cylinder.radius, g.cylinder.length]), Tc))
            elif g.sphere is not None:
                shapes.append(("sphere", np.array([g.sphere.radius]), Tc))
        tops = [float(s[2][2, 3] + (0.5 * s[1][1] if s[0] == "cylinder" else 0.0)) for s in shapes] or None
        visual_tops = []
        for vis in link.visuals:
            if vis.geometry.cylinder is not None:
                Tv = T @ (vis.origin if vis.origin is not None else np.eye(4))
                visual_tops.append(float(Tv[2, 3] + abs(Tv[2, 2]) * 0.5 * vis.geometry.cylinder.length))
        top = max(visual_tops) if visual_tops else (max(tops) if tops else None)
        out.append(Link(name=name, parent=parent, mass=float(link.inertial.mass), com=(float(com[0]), float(com[2])),
                        inertia=iyy, joint=joint, sole=_sole(shapes), top=top))
    return out


def from_urdf_robot(robot: Any, *, mu: float, g: float, name: str,
                    armature: dict[str, float] | None = None) -> tuple[BipedParams, LegMap]:
    """:class:`BipedParams` and the leg map of a parsed URDF; ``armature`` per joint kind (hip, knee, ankle)."""
    params, legs = params_from_links(urdf_links(robot), mu=mu, g=g, name=name)
    extra = armature or {}
    unknown = sorted(set(extra) - {"hip", "knee", "ankle"})
    if unknown:
        raise RobotDescriptionError(f"armature is given per joint kind (hip, knee, ankle), got {unknown}")
    if extra:
        values: dict[str, Any] = {f"{k}_armature": float(v) for k, v in extra.items()}
        params = dataclasses.replace(params, **values)
    return params, legs


def from_urdf(path: str | Path, *, mu: float, g: float = 9.81, name: str | None = None,
              armature: dict[str, float] | None = None) -> BipedParams:
    """Read a planar biped with a torso and flat feet from a URDF (see the module docstring).

    Args:
        mu: the feet's friction coefficient against the floor (URDF does not say).
        g: gravity [m/s^2] (URDF does not say; standard gravity by default).
        armature: rotor inertia per joint kind ("hip", "knee", "ankle") [kg m^2] (URDF has none).
    """
    robot = load_urdf(path)
    return from_urdf_robot(robot, mu=mu, g=g, name=name or robot.robot.name or Path(path).stem,
                           armature=armature)[0]


def _f(x: float) -> str:
    return repr(float(x))


def to_urdf(params: BipedParams) -> str:
    """URDF of a robot with a torso: the torso as the base link (its origin at the hip), two identical legs of
    revolute joints about -y with their ranges, efforts (torque limits) and damping, box feet whose bottoms are
    the soles. Armature and friction are not URDF's: pass them back to :func:`from_urdf`."""
    if not params.has_torso:
        raise RobotDescriptionError(f"to_urdf writes robots with a torso; {params.name!r} has none")
    p = params
    half = 0.5 * p.foot_length
    mid = -p.ankle_x

    def inertial(x: float, z: float, m: float, iyy: float) -> str:
        return (f'<inertial><origin xyz="{_f(x)} 0 {_f(z)}"/><mass value="{_f(m)}"/>'
                f'<inertia ixx="{_f(iyy)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(iyy)}"/></inertial>')

    def joint(name: str, kind: str, parent: str, child: str, z: float) -> str:
        rng = getattr(p, f"{kind}_range")
        limit = getattr(p, f"{kind}_torque_limit")
        kind_xml = "revolute" if rng is not None else "continuous"
        lim = (f'<limit lower="{_f(rng[0])}" upper="{_f(rng[1])}" effort="{_f(limit or 0.0)}" velocity="100"/>'
               if rng is not None else (f'<limit effort="{_f(limit)}" velocity="100"/>' if limit else ""))
        return (f'<joint name="{name}" type="{kind_xml}"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="0 0 {_f(z)}"/><axis xyz="0 -1 0"/>{lim}'
                f'<dynamics damping="{_f(getattr(p, f"{kind}_damping"))}"/></joint>')

    parts = [f'<robot name="{p.name}">',
             f'<link name="torso">{inertial(0.0, p.torso_com_from_hip, p.torso_mass, p.inertia("torso"))}'
             f'<visual><origin xyz="0 0 {_f(0.5 * p.torso_length)}"/><geometry><cylinder radius="0.02" '
             f'length="{_f(p.torso_length)}"/></geometry></visual></link>']
    for side in ("right", "left"):
        parts += [
            f'<link name="{side}_thigh">'
            f'{inertial(0.0, -p.thigh_com_from_hip, p.thigh_mass, p.inertia("thigh"))}</link>',
            joint(f"{side}_hip", "hip", "torso", f"{side}_thigh", 0.0),
            f'<link name="{side}_shin">{inertial(0.0, -p.shin_com_from_knee, p.shin_mass, p.inertia("shin"))}</link>',
            joint(f"{side}_knee", "knee", f"{side}_thigh", f"{side}_shin", -p.thigh_length),
            f'<link name="{side}_foot">'
            f'{inertial(mid + p.foot_com_x, p.foot_com_height - p.ankle_height, p.foot_mass, p.inertia("foot"))}'
            f'<collision><origin xyz="{_f(mid)} 0 {_f(-0.5 * p.ankle_height)}"/><geometry><box '
            f'size="{_f(2 * half)} 0.08 {_f(p.ankle_height)}"/></geometry></collision></link>',
            joint(f"{side}_ankle", "ankle", f"{side}_shin", f"{side}_foot", -p.shin_length)]
    parts.append("</robot>")
    return "\n".join(parts) + "\n"
