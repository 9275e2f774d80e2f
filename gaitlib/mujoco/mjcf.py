"""MJCF of the planar biped from :class:`~gaitlib.BipedParams` (docs/design.md sections 1-2).

The robot is written down for MuJoCo as a kinematic tree rooted at the stance foot, in the same floating-base
coordinates as gaitlib's (D1): qpos = qvel-coordinates = (x, y, th0, q1..q5), the first two slide joints
carrying the stance sole mid-point, the third the stance foot's absolute angle, then the five motor joints
(stance ankle, stance knee, hip, swing knee, swing ankle). MuJoCo's z axis is gaitlib's y (up); gaitlib's
counter-clockwise angles in the x-y plane are rotations about MuJoCo's -y axis, so every hinge has
axis (0, -1, 0) and leg links are vertical at zero angle, exactly as in docs/design.md section 2.

Masses, CoMs and inertias are the model's: every body has an explicit ``<inertial>`` (geoms carry no mass),
and the pelvis point mass is merged into the stance thigh's inertial (the parallel-axis theorem keeps it
exact). The feet are boxes whose bottom face is the sole; they are the only geoms that collide, with a
floor plane of friction ``mu`` (an elliptic cone: Coulomb's, and its forces read directly in the
contact frame) and a stiff contact (``solref``). The motors are plain torque motors with
gear 1 and no limits, so ``ctrl`` is u of (17) with B = I.

Since both legs are identical, one model serves every step: after a touch-down the state is re-rooted at
the new stance foot (:func:`reroot`), which is the relabelling (3) applied to a physical state, without
any impact map (MuJoCo's contact does the impact).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import InvalidInputError
from ..parameters import BipedParams

__all__ = [
    "MjcfOptions",
    "mjcf_xml",
    "build_model",
    "JOINT_NAMES",
    "FOOT_GEOMS",
    "SITE_NAMES",
    "NQ_FLOAT",
    "reroot",
]

NQ_FLOAT = 8  # (x, y, th0, q1..q5)
JOINT_NAMES = ("base_x", "base_y", "base_th0", "stance_ankle", "stance_knee", "hip", "swing_knee", "swing_ankle")
FOOT_GEOMS = ("stance_foot", "swing_foot")
#: Sites at gaitlib's named points (model.POINT_NAMES plus the stance sole), for kinematics and drawing.
SITE_NAMES = ("stance_sole", "stance_toe", "stance_heel", "stance_ankle", "stance_knee", "hip", "swing_knee",
              "swing_ankle", "swing_sole", "swing_toe", "swing_heel")


@dataclass(frozen=True)
class MjcfOptions:
    """Simulation settings of the MJCF (not of the robot).

    Attributes:
        timestep: MuJoCo's time step [s]; 0.25 ms with the stiff floor below walks the default gaits.
        solref_timeconst: contact time constant of ``solref`` [s] (critically damped); 2 ms is a solid floor.
        foot_width: width of the box feet across the walking plane [m] (the robot is planar; the width
            only spreads the four corner contacts symmetrically).
        foot_thickness: height of the box feet [m]; default the ankle height (the box's top is at the ankle).
        integrator: MuJoCo integrator name.
    """

    timestep: float = 0.00025
    solref_timeconst: float = 0.002
    foot_width: float = 0.10
    foot_thickness: float | None = None
    integrator: str = "Euler"

    def __post_init__(self) -> None:
        for name in ("timestep", "solref_timeconst", "foot_width"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0.0):
                raise InvalidInputError(f"MjcfOptions.{name} must be a finite number > 0, got {value!r}")
        if self.foot_thickness is not None and not self.foot_thickness > 0.0:
            raise InvalidInputError(f"MjcfOptions.foot_thickness must be > 0, got {self.foot_thickness!r}")
        if self.solref_timeconst < 2.0 * self.timestep:
            raise InvalidInputError(
                f"MjcfOptions.solref_timeconst must be >= 2 timestep = {2.0 * self.timestep:g} s (MuJoCo's "
                f"stability limit), got {self.solref_timeconst!r}")


def _f(x: float) -> str:
    return repr(float(x))


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(mass: float, com_z: float, izz: float) -> str:
    """An inertial element with the CoM on the link's axis (frame z), inertia ``izz`` about the hinge axis.

    Only the moment about the (world -y) hinge axis enters the planar dynamics; the two others are set equal
    to it so the 3D inertia is valid.
    """
    return (f'<inertial pos="{_vec(0.0, 0.0, com_z)}" mass="{_f(mass)}" '
            f'diaginertia="{_vec(izz, izz, izz)}"/>')


def mjcf_xml(params: BipedParams | None = None, options: MjcfOptions | None = None) -> str:
    """The MJCF text of the robot of ``params`` on a flat floor (see the module docstring)."""
    p = params or BipedParams()
    o = options or MjcfOptions()
    half = 0.5 * p.foot_length
    t = o.foot_thickness if o.foot_thickness is not None else p.ankle_height
    box = _vec(half, 0.5 * o.foot_width, 0.5 * t)
    solref = _vec(o.solref_timeconst, 1.0)
    friction = _vec(p.mu, 0.0, 0.0)
    i_foot, i_shin, i_thigh = p.inertia("foot"), p.inertia("shin"), p.inertia("thigh")
    # stance thigh and the pelvis point mass at the hip, merged (parallel-axis theorem about their common CoM)
    c_thigh = p.thigh_length - p.thigh_com_from_hip  # from the knee, up the link
    m_st = p.thigh_mass + p.pelvis_mass
    c_st = (p.thigh_mass * c_thigh + p.pelvis_mass * p.thigh_length) / m_st
    i_st = i_thigh + p.thigh_mass * (c_thigh - c_st) ** 2 + p.pelvis_mass * (p.thigh_length - c_st) ** 2
    hinge = 'type="hinge" axis="0 -1 0" pos="0 0 0"'

    def site(name: str, x: float, z: float) -> str:
        return f'<site name="{name}" pos="{_vec(x, 0.0, z)}" size="0.005"/>'

    def foot_geom(name: str, z_sole: float) -> str:
        return (f'<geom name="{name}" type="box" size="{box}" pos="{_vec(0.0, 0.0, z_sole + 0.5 * t)}" '
                f'contype="1" conaffinity="0" condim="3" friction="{friction}" solref="{solref}" '
                f'rgba="0.3 0.3 0.8 1"/>')

    return f"""<mujoco model="gaitlib_biped_{p.name}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(o.timestep)}" gravity="{_vec(0.0, 0.0, -p.g)}" integrator="{o.integrator}"
          cone="elliptic"/>
  <default>
    <geom contype="0" conaffinity="0"/>
    <joint limited="false" damping="0" armature="0" frictionloss="0"/>
    <motor ctrllimited="false" forcelimited="false" gear="1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1" condim="3"
          friction="{friction}" solref="{solref}" rgba="0.8 0.8 0.8 1"/>
    <body name="stance_foot" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0" pos="0 0 0"/>
      <joint name="base_y" type="slide" axis="0 0 1" pos="0 0 0"/>
      <joint name="base_th0" {hinge}/>
      {_inertial(p.foot_mass, p.foot_com_height, i_foot)}
      {foot_geom("stance_foot", 0.0)}
      {site("stance_sole", 0.0, 0.0)}
      {site("stance_toe", half, 0.0)}
      {site("stance_heel", -half, 0.0)}
      {site("stance_ankle", 0.0, p.ankle_height)}
      <body name="stance_shin" pos="{_vec(0.0, 0.0, p.ankle_height)}">
        <joint name="stance_ankle" {hinge}/>
        {_inertial(p.shin_mass, p.shin_length - p.shin_com_from_knee, i_shin)}
        <geom type="capsule" fromto="{_vec(0, 0, 0, 0, 0, p.shin_length)}" size="0.01" rgba="0.2 0.5 0.2 1"/>
        {site("stance_knee", 0.0, p.shin_length)}
        <body name="stance_thigh" pos="{_vec(0.0, 0.0, p.shin_length)}">
          <joint name="stance_knee" {hinge}/>
          {_inertial(m_st, c_st, i_st)}
          <geom type="capsule" fromto="{_vec(0, 0, 0, 0, 0, p.thigh_length)}" size="0.012" rgba="0.2 0.5 0.2 1"/>
          {site("hip", 0.0, p.thigh_length)}
          <body name="swing_thigh" pos="{_vec(0.0, 0.0, p.thigh_length)}">
            <joint name="hip" {hinge}/>
            {_inertial(p.thigh_mass, -p.thigh_com_from_hip, i_thigh)}
            <geom type="capsule" fromto="{_vec(0, 0, 0, 0, 0, -p.thigh_length)}" size="0.012" rgba="0.6 0.3 0.2 1"/>
            {site("swing_knee", 0.0, -p.thigh_length)}
            <body name="swing_shin" pos="{_vec(0.0, 0.0, -p.thigh_length)}">
              <joint name="swing_knee" {hinge}/>
              {_inertial(p.shin_mass, -p.shin_com_from_knee, i_shin)}
              <geom type="capsule" fromto="{_vec(0, 0, 0, 0, 0, -p.shin_length)}" size="0.01" rgba="0.6 0.3 0.2 1"/>
              {site("swing_ankle", 0.0, -p.shin_length)}
              <body name="swing_foot" pos="{_vec(0.0, 0.0, -p.shin_length)}">
                <joint name="swing_ankle" {hinge}/>
                {_inertial(p.foot_mass, p.foot_com_height - p.ankle_height, i_foot)}
                {foot_geom("swing_foot", -p.ankle_height)}
                {site("swing_sole", 0.0, -p.ankle_height)}
                {site("swing_toe", half, -p.ankle_height)}
                {site("swing_heel", -half, -p.ankle_height)}
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="u1" joint="stance_ankle"/>
    <motor name="u2" joint="stance_knee"/>
    <motor name="u3" joint="hip"/>
    <motor name="u4" joint="swing_knee"/>
    <motor name="u5" joint="swing_ankle"/>
  </actuator>
</mujoco>
"""


def build_model(params: BipedParams | None = None, options: MjcfOptions | None = None) -> mujoco.MjModel:
    """Compile :func:`mjcf_xml` into a ``mujoco.MjModel``."""
    return mujoco.MjModel.from_xml_string(mjcf_xml(params, options))


#: Relabelling (3): q+ = R q-, minus the anti-diagonal identity.
_R = -np.eye(5)[::-1]


def reroot(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Re-root the state at the swing foot: the swing foot becomes the stance foot, in place.

    The physical state is unchanged: the new base is the swing sole mid-point (position and velocity from the
    ``swing_sole`` site) and the swing foot's absolute angle th5 = th0 + q1 + ... + q5, and the joints are
    relabelled by (3), q' = R q, dq' = R dq (absolute link angles carry over, th'_i = th_(5-i)). Calls
    ``mj_forward`` so that the derived quantities match the new state.
    """
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    sid = model.site("swing_sole").id
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, None, sid)
    qpos, qvel = data.qpos.copy(), data.qvel.copy()
    pos = data.site_xpos[sid]
    vel = jacp @ qvel
    th5, dth5 = qpos[2] + qpos[3:].sum(), qvel[2] + qvel[3:].sum()
    data.qpos[:] = np.concatenate([[pos[0], pos[2], th5], _R @ qpos[3:]])
    data.qvel[:] = np.concatenate([[vel[0], vel[2], dth5], _R @ qvel[3:]])
    data.qacc_warmstart[:] = 0.0
    mujoco.mj_forward(model, data)
