"""MJCF in and out: :func:`from_mjcf` reads a planar biped with a torso and flat feet with MuJoCo's own parser
(``mujoco.MjModel``: masses, CoMs and inertias as MuJoCo computes them, joints, damping, armature, ranges, the feet's
collision geoms, the motors' gears and control ranges as torque limits, friction, gravity); :func:`to_mjcf` writes
:class:`~gaitlib.parameters.BipedParams` of a robot with a torso as MJCF of the same layout (a torso root with a
planar base, two legs), so that ``from_mjcf(to_mjcf(p))`` returns ``p``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..parameters import BipedParams
from .links import TOLERANCE, Joint, LegMap, Link, RobotDescriptionError, Sole, inertia_about_y, params_from_links

__all__ = ["from_mjcf", "to_mjcf", "load_mjcf", "mjcf_links", "ROOT_JOINTS"]

#: The planar base a replay or a check needs at the root: slide along x, slide along z, hinge about y (any order)
ROOT_JOINTS = ("slide_x", "slide_z", "hinge_y")


def load_mjcf(path: str | Path) -> Any:
    """``mujoco.MjModel`` of an MJCF file (its includes resolved from its folder)."""
    import mujoco

    path = Path(path)
    if not path.is_file():
        raise RobotDescriptionError(f"no MJCF file at {path}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise RobotDescriptionError(f"MuJoCo cannot read {path}: {exc}") from exc


def _sole_of(model: Any, data: Any, body: int) -> Sole | None:
    """The flat bottom of a body's collision geoms in the zero pose: the lowest points, which must span a line."""
    import mujoco

    lows: list[tuple[float, float]] = []  # (x, z) of the lowest points of each geom
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        kind, size = model.geom_type[g], model.geom_size[g]
        centre, R = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE or kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            axis = R[:, 2] * size[1]
            ends = [centre - axis, centre + axis]
            depth = size[0] if kind == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
            if kind == mujoco.mjtGeom.mjGEOM_CYLINDER and abs(R[2, 2]) > TOLERANCE:
                continue
            lows += [(float(e[0]), float(e[2] - depth)) for e in ends]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            signs = np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3)
            corners = [centre + R @ (size * s) for s in signs]
            lows += [(float(c[0]), float(c[2])) for c in corners]
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            lows.append((float(centre[0]), float(centre[2] - size[0])))
    if not lows:
        return None
    z = min(p[1] for p in lows)
    xs = [p[0] for p in lows if p[1] <= z + TOLERANCE]
    if max(xs) - min(xs) <= TOLERANCE:
        return None  # a point contact, not a flat sole
    return Sole(heel_x=min(xs), toe_x=max(xs), z=z)


def _top_of(model: Any, data: Any, body: int) -> float | None:
    tops = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == body:
            R = data.geom_xmat[g].reshape(3, 3)
            half = model.geom_size[g][1] if model.geom_type[g] in (3, 5) else 0.0  # capsule, cylinder
            tops.append(float(data.geom_xpos[g][2] + abs(R[2, 2]) * half))
    return max(tops) if tops else None


def _torque_limits(model: Any) -> dict[int, float | None]:
    """Per joint id: gear x max |control| of the motor driving it (and its force range), None if unbounded."""
    import mujoco

    out: dict[int, float | None] = {}
    for a in range(model.nu):
        name = model.actuator(a).name
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise RobotDescriptionError(f"actuator {name!r} does not drive a joint directly (rule: one motor per "
                                        "joint)")
        if model.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE \
                or model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED:
            raise RobotDescriptionError(f"actuator {name!r} is not a torque motor (rule: motors give torque = gear x "
                                        "control; position or velocity servos are not torque sources)")
        joint = int(model.actuator_trnid[a][0])
        if joint in out:
            raise RobotDescriptionError(f"joint {model.joint(joint).name!r} has two actuators (rule: one motor per "
                                        "joint)")
        gear = abs(float(model.actuator_gear[a][0])) * float(model.actuator_gainprm[a][0])
        limit: float | None = None
        if model.actuator_ctrllimited[a]:
            lo, hi = model.actuator_ctrlrange[a]
            if abs(lo + hi) > TOLERANCE * max(1.0, abs(hi)):
                raise RobotDescriptionError(f"actuator {name!r} has an asymmetric ctrlrange {lo, hi} (rule: torque "
                                            "limits are symmetric, |u| <= limit)")
            limit = gear * float(hi)
        if model.actuator_forcelimited[a]:
            lo, hi = model.actuator_forcerange[a]
            if abs(lo + hi) > TOLERANCE * max(1.0, abs(hi)):
                raise RobotDescriptionError(f"actuator {name!r} has an asymmetric forcerange {lo, hi}")
            limit = float(hi) if limit is None else min(limit, float(hi))
        out[joint] = limit
    return out


def mjcf_links(model: Any) -> tuple[list[Link], float]:
    """The links of the bodies under the world in the zero pose (qpos0), and the friction coefficient the feet
    have against the floor (MuJoCo takes the larger of two geoms' sliding friction)."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    if model.neq:
        raise RobotDescriptionError(f"the model has {model.neq} equality constraints (rule: a tree, no closed loop)")
    limits = _torque_limits(model)
    index = {b: i for i, b in enumerate(range(1, model.nbody))}
    links: list[Link] = []
    for b in range(1, model.nbody):
        name = model.body(b).name or f"body{b}"
        joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == b]
        parent = int(model.body_parentid[b])
        joint = None
        if parent == 0:
            root_parent = -1
        else:
            root_parent = index[parent]
            if len(joints) != 1:
                raise RobotDescriptionError(f"body {name!r} has {len(joints)} joints to its parent (rule: one hinge "
                                            "per "
                                            "joint of the biped; weld fixed parts into one body)")
            j = joints[0]
            jname = model.joint(j).name or f"joint{j}"
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise RobotDescriptionError(f"joint {jname!r} is not a hinge (rule: hip, knee and ankle are hinges)")
            axis = data.xaxis[j]
            if abs(abs(axis[1]) - 1.0) > TOLERANCE or abs(axis[0]) > TOLERANCE or abs(axis[2]) > TOLERANCE:
                raise RobotDescriptionError(f"joint {jname!r} has axis {axis.round(6).tolist()} off the sagittal "
                                            "plane's "
                                            "normal (rule: every hinge turns about the y axis)")
            dof = model.jnt_dofadr[j]
            rng = tuple(float(r) for r in model.jnt_range[j]) if model.jnt_limited[j] else None
            if model.jnt_stiffness[j] or model.dof_frictionloss[dof]:
                raise RobotDescriptionError(f"joint {jname!r} has stiffness or friction loss (rule: viscous damping "
                                            "and "
                                            "armature only)")
            joint = Joint(name=jname, anchor=(float(data.xanchor[j][0]), float(data.xanchor[j][2])),
                          sign=int(round(-axis[1])), damping=float(model.dof_damping[dof]),
                          armature=float(model.dof_armature[dof]), range=rng,  # type: ignore[arg-type]
                          torque_limit=limits.get(j))
        links.append(Link(name=name, parent=root_parent, mass=float(model.body_mass[b]),
                          com=(float(data.xipos[b][0]), float(data.xipos[b][2])),
                          inertia=inertia_about_y(model.body_inertia[b], data.ximat[b]), joint=joint,
                          sole=_sole_of(model, data, b), top=_top_of(model, data, b)))
    feet_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] > 0 and model.geom_contype[g]]
    floor = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0]
    mu = max([float(model.geom_friction[g][0]) for g in feet_geoms + floor] or [0.0])
    return links, mu


def _check_gravity(model: Any) -> float:
    gx, gy, gz = (float(v) for v in model.opt.gravity)
    if abs(gx) > TOLERANCE or abs(gy) > TOLERANCE or not gz < 0.0:
        raise RobotDescriptionError(f"gravity {model.opt.gravity.tolist()} is not straight down -z (rule: walking on "
                                    "level ground)")
    return -gz


def from_mjcf_model(model: Any, name: str) -> tuple[BipedParams, LegMap]:
    """:class:`BipedParams` and the leg map of a compiled ``mujoco.MjModel``."""
    links, mu = mjcf_links(model)
    return params_from_links(links, mu=mu, g=_check_gravity(model), name=name)


def from_mjcf(path: str | Path, *, name: str | None = None) -> BipedParams:
    """Read a planar biped with a torso and flat feet from an MJCF file with MuJoCo's parser.

    The zero pose (qpos0) must stand straight: legs vertical, feet flat, the torso upright. Raises
    :class:`~gaitlib.robots.links.RobotDescriptionError` (an :class:`~gaitlib.errors.InvalidInputError`) naming the
    body or joint and the rule, for a description that is not such a biped.
    """
    model = load_mjcf(path)
    return from_mjcf_model(model, name or model.names[:model.names.index(b"\0")].decode() or Path(path).stem)[0]


def _f(x: float) -> str:
    return repr(float(x))


def to_mjcf(params: BipedParams, *, timestep: float = 0.001, solref_timeconst: float | None = None) -> str:
    """MJCF of a robot with a torso: a planar base (slide x, slide z, hinge y) at the hip, two identical legs with
    motors whose gear is the torque limit and control range +-1 (or gear 1, unlimited), capsule-free box feet whose
    bottoms are the soles. :func:`from_mjcf` inverts it exactly (to rounding). ``solref_timeconst``: the
    contacts' time constant [s] (MuJoCo's default 0.02 s if None; a stiff floor, e.g. 0.002 s, needs a time step
    well below it)."""
    solref = f' solref="{_f(solref_timeconst)} 1"' if solref_timeconst is not None else ""
    if not params.has_torso:
        raise RobotDescriptionError(f"to_mjcf writes robots with a torso; {params.name!r} has none (its MJCF for "
                                    "replay is gaitlib.mujoco.mjcf_xml)")
    p = params
    h0 = p.leg_length  # hip height in the zero pose
    half = 0.5 * p.foot_length
    sole_mid = -p.ankle_x  # the sole's mid-point x relative to the ankle

    def inertial(com_x: float, com_z: float, mass: float, iyy: float) -> str:
        return (f'<inertial pos="{_f(com_x)} 0 {_f(com_z)}" mass="{_f(mass)}" '
                f'diaginertia="{_f(iyy)} {_f(iyy)} {_f(iyy)}"/>')

    def joint(name: str, kind: str) -> str:
        rng = getattr(p, f"{kind}_range")
        limited = f' range="{_f(rng[0])} {_f(rng[1])}" limited="true"' if rng is not None else ' limited="false"'
        return (f'<joint name="{name}" type="hinge" axis="0 -1 0" damping="{_f(getattr(p, f"{kind}_damping"))}" '
                f'armature="{_f(getattr(p, f"{kind}_armature"))}"{limited}/>')

    def leg(side: str, y: float) -> str:
        return f"""
      <body name="{side}_thigh" pos="0 {y} 0">
        {joint(f"{side}_hip", "hip")}
        {inertial(0.0, -p.thigh_com_from_hip, p.thigh_mass, p.inertia("thigh"))}
        <geom type="capsule" fromto="0 0 0 0 0 {_f(-p.thigh_length)}" size="0.02" contype="0" conaffinity="0"/>
        <body name="{side}_shin" pos="0 0 {_f(-p.thigh_length)}">
          {joint(f"{side}_knee", "knee")}
          {inertial(0.0, -p.shin_com_from_knee, p.shin_mass, p.inertia("shin"))}
          <geom type="capsule" fromto="0 0 0 0 0 {_f(-p.shin_length)}" size="0.02" contype="0" conaffinity="0"/>
          <body name="{side}_foot" pos="0 0 {_f(-p.shin_length)}">
            {joint(f"{side}_ankle", "ankle")}
            {inertial(sole_mid + p.foot_com_x, p.foot_com_height - p.ankle_height, p.foot_mass, p.inertia("foot"))}
            <geom type="box" pos="{_f(sole_mid)} 0 {_f(-0.5 * p.ankle_height)}"
                  size="{_f(half)} 0.04 {_f(0.5 * p.ankle_height)}"
                  contype="1" conaffinity="0" friction="{_f(p.mu)} 0 0"{solref}/>
          </body>
        </body>
      </body>"""

    motors = []
    for side in ("right", "left"):
        for kind in ("hip", "knee", "ankle"):
            limit = getattr(p, f"{kind}_torque_limit")
            if limit is None:
                motors.append(f'<motor name="{side}_{kind}" joint="{side}_{kind}" gear="1" ctrllimited="false"/>')
            else:
                motors.append(f'<motor name="{side}_{kind}" joint="{side}_{kind}" gear="{_f(limit)}" ctrlrange="-1 1" '
                              'ctrllimited="true"/>')
    motor_lines = "\n    ".join(motors)
    return f"""<mujoco model="{p.name}">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{_f(timestep)}" gravity="0 0 {_f(-p.g)}"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1" friction="{_f(p.mu)} 0 0"{solref}/>
    <body name="torso" pos="0 0 {_f(h0)}">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false"/>
      {inertial(0.0, p.torso_com_from_hip, p.torso_mass, p.inertia("torso"))}
      <geom type="capsule" fromto="0 0 0 0 0 {_f(p.torso_length)}" size="0.02" contype="0" conaffinity="0"/>
      {leg("right", -0.05)}
      {leg("left", 0.05)}
    </body>
  </worldbody>
  <actuator>
    {motor_lines}
  </actuator>
</mujoco>
"""
