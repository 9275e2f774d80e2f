"""An independent Pinocchio model of the planar biped, built by hand from BipedParams (docs/design.md section 1-2).

Nothing here uses gaitlib's kinematics: the robot is written down again as a Pinocchio kinematic tree.
The robot lies in the world x-y plane (x forward, y up), every joint axis is the world z axis, angles are
counter-clockwise positive and leg links are vertical at zero angle.

Joint order (Pinocchio q and v are both 8-vectors, equal to gaitlib's floating-base qf, dqf):

    base_x (PX) -> base_y (PY) -> base_th0 (RZ, at the stance sole mid-point; body: stance foot)
    -> stance_ankle q1 (RZ; body: stance shin, pointing up) -> stance_knee q2 (RZ; body: stance thigh,
    pointing up, plus the pelvis point mass at the hip) -> hip q3 (RZ; body: swing thigh, pointing down)
    -> swing_knee q4 (RZ; body: swing shin, pointing down) -> swing_ankle q5 (RZ; body: swing foot)

Operational frames carry gaitlib's point names (``stance_toe``, ``hip``, ``swing_sole``, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from gaitlib import BipedParams

__all__ = [
    "PinocchioBiped",
    "build_pinocchio_biped",
    "OTHER_PARAMS",
    "Q_RANGE",
    "DQ_RANGE",
    "random_state",
    "flat_foot_configuration",
]

Q_RANGE = 0.6  # [rad] random configurations are drawn from [-Q_RANGE, Q_RANGE]
DQ_RANGE = 2.0  # [rad/s] random velocities (and accelerations, [rad/s^2]) from [-DQ_RANGE, DQ_RANGE]

#: A robot unlike the default one (every length, mass and CoM changed, one inertia given explicitly),
#: to show that the model follows its parameters.
OTHER_PARAMS = BipedParams(
    foot_length=0.24,
    ankle_height=0.06,
    foot_mass=0.55,
    foot_com_height=0.02,
    shin_length=0.45,
    shin_mass=1.5,
    shin_com_from_knee=0.17,
    thigh_length=0.37,
    thigh_mass=2.6,
    thigh_com_from_hip=0.14,
    pelvis_mass=4.5,
    g=9.7,
    shin_inertia=0.031,
    name="other",
)


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random pinned state (q, dq, ddq) of 5-vectors."""
    q = rng.uniform(-Q_RANGE, Q_RANGE, 5)
    dq, ddq = rng.uniform(-DQ_RANGE, DQ_RANGE, (2, 5))
    return q, dq, ddq


def flat_foot_configuration(q1_to_q4: np.ndarray) -> np.ndarray:
    """Pre-impact q with the swing foot flat: q5 = -(q1 + ... + q4), so th5 = 0."""
    q1_to_q4 = np.asarray(q1_to_q4, dtype=float)
    return np.append(q1_to_q4, -q1_to_q4.sum())


_EZ_ROWS = (0, 1, 5)  # rows (vx, vy, wz) of a 6D Jacobian: the planar ones


def _xy(x: float, y: float) -> np.ndarray:
    return np.array([x, y, 0.0])


def _rod_inertia(p: BipedParams, link: str) -> float:
    """The inertia docs/design.md prescribes (m L^2 / 12) unless the parameters give one explicitly."""
    given = getattr(p, f"{link}_inertia")
    if given is not None:
        return float(given)
    length = p.foot_length if link == "foot" else getattr(p, f"{link}_length")
    return getattr(p, f"{link}_mass") * length**2 / 12.0


def _planar_inertia(mass: float, com: np.ndarray, izz: float) -> pin.Inertia:
    """Spatial inertia of a link moving in the x-y plane; only izz matters for motion about z."""
    return pin.Inertia(mass, com, np.diag([izz, izz, izz]))


def _build_model(p: BipedParams) -> pin.Model:
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -p.g, 0.0])
    eye = pin.SE3.Identity()

    def at(x: float, y: float) -> pin.SE3:
        return pin.SE3(np.eye(3), _xy(x, y))

    half = 0.5 * p.foot_length
    j = model.addJoint(0, pin.JointModelPX(), eye, "base_x")
    j = model.addJoint(j, pin.JointModelPY(), eye, "base_y")
    # stance foot: frame at the sole mid-point, flat at th0 = 0
    foot_st = model.addJoint(j, pin.JointModelRZ(), eye, "base_th0")
    i_foot, i_shin = _rod_inertia(p, "foot"), _rod_inertia(p, "shin")
    model.appendBodyToJoint(foot_st, _planar_inertia(p.foot_mass, _xy(0.0, p.foot_com_height), i_foot), eye)
    # stance shin, from the ankle up to the knee
    shin_st = model.addJoint(foot_st, pin.JointModelRZ(), at(0.0, p.ankle_height), "stance_ankle")
    model.appendBodyToJoint(
        shin_st, _planar_inertia(p.shin_mass, _xy(0.0, p.shin_length - p.shin_com_from_knee), i_shin), eye
    )
    # stance thigh, from the knee up to the hip, and the pelvis point mass at the hip
    thigh_st = model.addJoint(shin_st, pin.JointModelRZ(), at(0.0, p.shin_length), "stance_knee")
    model.appendBodyToJoint(
        thigh_st,
        _planar_inertia(p.thigh_mass, _xy(0.0, p.thigh_length - p.thigh_com_from_hip), _rod_inertia(p, 'thigh')),
        eye,
    )
    model.appendBodyToJoint(thigh_st, pin.Inertia(p.pelvis_mass, _xy(0.0, p.thigh_length), np.zeros((3, 3))), eye)
    # swing thigh, from the hip down to the knee
    thigh_sw = model.addJoint(thigh_st, pin.JointModelRZ(), at(0.0, p.thigh_length), "hip")
    model.appendBodyToJoint(
        thigh_sw, _planar_inertia(p.thigh_mass, _xy(0.0, -p.thigh_com_from_hip), _rod_inertia(p, 'thigh')), eye
    )
    # swing shin, from the knee down to the ankle
    shin_sw = model.addJoint(thigh_sw, pin.JointModelRZ(), at(0.0, -p.thigh_length), "swing_knee")
    model.appendBodyToJoint(shin_sw, _planar_inertia(p.shin_mass, _xy(0.0, -p.shin_com_from_knee), i_shin), eye)
    # swing foot: ankle above the sole mid-point, CoM foot_com_height above the sole
    foot_sw = model.addJoint(shin_sw, pin.JointModelRZ(), at(0.0, -p.shin_length), "swing_ankle")
    model.appendBodyToJoint(
        foot_sw,
        _planar_inertia(p.foot_mass, _xy(0.0, p.foot_com_height - p.ankle_height), _rod_inertia(p, 'foot')),
        eye,
    )

    frames = {
        "stance_sole": (foot_st, at(0.0, 0.0)),
        "stance_toe": (foot_st, at(half, 0.0)),
        "stance_heel": (foot_st, at(-half, 0.0)),
        "stance_ankle": (shin_st, eye),
        "stance_knee": (thigh_st, eye),
        "hip": (thigh_sw, eye),
        "swing_knee": (shin_sw, eye),
        "swing_ankle": (foot_sw, eye),
        "swing_sole": (foot_sw, at(0.0, -p.ankle_height)),
        "swing_toe": (foot_sw, at(half, -p.ankle_height)),
        "swing_heel": (foot_sw, at(-half, -p.ankle_height)),
    }
    for name, (joint, placement) in frames.items():
        model.addFrame(pin.Frame(name, joint, placement, pin.FrameType.OP_FRAME), False)
    return model


@dataclass
class PinocchioBiped:
    """Reference dynamics of one robot in floating-base coordinates qf = (x, y, th0, q1..q5)."""

    model: pin.Model
    data: pin.Data

    def mass_matrix(self, qf: np.ndarray) -> np.ndarray:
        """Floating-base mass matrix (8x8) by CRBA (Pinocchio fills the upper triangle only)."""
        M = pin.crba(self.model, self.data, np.asarray(qf, dtype=float)).copy()
        return np.triu(M) + np.triu(M, 1).T

    def rnea(self, qf: np.ndarray, dqf: np.ndarray, ddqf: np.ndarray) -> np.ndarray:
        """Generalised forces M ddqf + C dqf + G (8) by RNEA."""
        return pin.rnea(self.model, self.data, *(np.asarray(a, dtype=float) for a in (qf, dqf, ddqf))).copy()

    def position(self, name: str, qf: np.ndarray) -> np.ndarray:
        """World (x, y) of a named frame."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(qf, dtype=float))
        return self.data.oMf[self.model.getFrameId(name)].translation[:2].copy()

    def planar_jacobian(self, name: str, qf: np.ndarray) -> np.ndarray:
        """Jacobian (3x8) of (x, y, absolute angle) of a named frame."""
        q = np.asarray(qf, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)
        J = pin.getFrameJacobian(self.model, self.data, self.model.getFrameId(name), pin.LOCAL_WORLD_ALIGNED)
        return J[list(_EZ_ROWS), :].copy()

    def momentum_about(self, point: np.ndarray, qf: np.ndarray, dqf: np.ndarray) -> np.ndarray:
        """(px, py, angular momentum about the world point ``point``) from Pinocchio's centroidal momentum."""
        q, v = np.asarray(qf, dtype=float), np.asarray(dqf, dtype=float)
        hg = pin.computeCentroidalMomentum(self.model, self.data, q, v)
        c = self.data.com[0][:2]
        p = hg.linear[:2]
        r = c - np.asarray(point, dtype=float)
        return np.array([p[0], p[1], hg.angular[2] + r[0] * p[1] - r[1] * p[0]])

    def energy(self, qf: np.ndarray, dqf: np.ndarray) -> tuple[float, float]:
        """(kinetic, potential) energy; the potential is m g y_com (zero at y = 0)."""
        q, v = np.asarray(qf, dtype=float), np.asarray(dqf, dtype=float)
        T = pin.computeKineticEnergy(self.model, self.data, q, v)
        V = pin.computePotentialEnergy(self.model, self.data, q)
        return float(T), float(V)


def build_pinocchio_biped(params: BipedParams) -> PinocchioBiped:
    """Build the reference model of ``params``."""
    model = _build_model(params)
    return PinocchioBiped(model=model, data=model.createData())
