"""Replay of a gait or a plan in MuJoCo on the robot's *own* MJCF (e.g. the dm_control walker's walker.xml), not
on a model regenerated from gaitlib's parameters: its contacts (capsule feet on its floor), damping, armature,
time step and actuator limits are the file's.

The description must have the structure :func:`gaitlib.robots.from_mjcf` reads (a torso root with a planar base:
slide x, slide z, hinge y; two legs), and the plan must be for the robot imported from that file. Each MuJoCo step
the measured state is mapped to gaitlib's pinned coordinates of the current stance leg (its foot's measured pitch
folded into the ankle, as in :mod:`gaitlib.mujoco.replay`), the controller (17) of the step's surface and v_d gives
the joint torques, and they drive the file's motors through their gears, clipped to their control ranges as the
robot's motors are: a clipped torque is recorded (``torque_limited``). The stance leg swaps when the swing foot's
geoms touch the floor past the phase :data:`~gaitlib.control.GUARD_PHASE` (the runtime controller of the plan,
:class:`gaitlib.control.PlanController`, runs the steps and switches them).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ..control.controller import ControllerFactory, PlanController
from ..dynamics.impact import impact_function
from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError
from ..robots.check import mjcf_map
from ..robots.links import LegMap
from ..robots.mjcf import from_mjcf_model, load_mjcf
from ..runs import predictions_of
from .replay import ReplayOptions, _StepLog, fall_reason, step_verdicts
from .verdict import Verdict, VerdictTolerances

__all__ = ["OwnReplay", "replay_mjcf", "validate_mjcf"]


@dataclass(frozen=True)
class OwnReplay:
    """The verdict of a replay on a robot's own MJCF, and what was measured beside it.

    Attributes:
        verdict: the :class:`~.verdict.Verdict` (the same judge as the regenerated model's replay).
        timestep: the MuJoCo time step used [s] (the file's unless overridden).
        torque_limited: samples at which a motor's command was clipped to its control range.
        torque_limited_landing: those of them inside the impact window after a touch-down.
        max_torque_ratio: the largest |u| / limit asked over the joints with limits [-].
        max_torque_ratio_after_landing: the same after the impact windows [-].
    """

    verdict: Verdict
    timestep: float
    torque_limited: int
    torque_limited_landing: int
    max_torque_ratio: float
    max_torque_ratio_after_landing: float


class _Legs:
    """MuJoCo qpos/qvel <-> gaitlib's pinned (q, dq) for either stance leg, and the motor of every joint."""

    def __init__(self, model: Any, params: Any, legs: LegMap) -> None:
        self.model = model
        self.root = legs.root + 1
        jnt = {b: next(j for j in range(model.njnt) if model.jnt_bodyid[j] == b) for b in range(1, model.nbody)}
        self.legs = [[jnt[b + 1] for b in leg] for leg in legs.legs]  # per leg: hip, knee, ankle joint ids
        self.sign = {j: -float(model.jnt_axis[j][1]) for j in jnt.values()}  # gaitlib angle = sign * qpos
        roots = [j for j in range(model.njnt) if model.jnt_bodyid[j] == self.root]
        self.pitch = next(j for j in roots if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE)
        self.motor = {int(model.actuator_trnid[a][0]): a for a in range(model.nu)}
        self.gear = {a: float(model.actuator_gear[a][0]) for a in range(model.nu)}
        self.maps = [mjcf_map(model, params, legs),
                     mjcf_map(model, params, dataclasses.replace(legs, legs=(legs.legs[1], legs.legs[0])))]
        self.feet = [legs.legs[0][2] + 1, legs.legs[1][2] + 1]

    def pinned(self, qpos: np.ndarray, qvel: np.ndarray, stance: int) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(q, dq) of the pinned model with the stance foot's pitch folded into q1, and that pitch and its rate."""
        a, b = self.legs[stance], self.legs[1 - stance]
        adr, dadr = self.model.jnt_qposadr, self.model.jnt_dofadr
        sp = -float(self.model.jnt_axis[self.pitch][1])  # the torso's pitch is sp x the root hinge's qpos
        thT, dthT = sp * qpos[adr[self.pitch]], sp * qvel[dadr[self.pitch]]
        ang = {j: self.sign[j] * qpos[adr[j]] for j in a + b}
        rate = {j: self.sign[j] * qvel[dadr[j]] for j in a + b}
        # absolute angles: stance thigh, shin, foot (from the torso down), swing likewise
        th_thigh_a = thT + ang[a[0]]
        th_shin_a = th_thigh_a + ang[a[1]]
        th_foot_a = th_shin_a + ang[a[2]]
        w_thigh_a = dthT + rate[a[0]]
        w_shin_a = w_thigh_a + rate[a[1]]
        w_foot_a = w_shin_a + rate[a[2]]
        q = np.array([th_shin_a, th_thigh_a - th_shin_a, thT - th_thigh_a, ang[b[0]], ang[b[1]], ang[b[2]]])
        dq = np.array([w_shin_a, w_thigh_a - w_shin_a, dthT - w_thigh_a, rate[b[0]], rate[b[1]], rate[b[2]]])
        return q, dq, th_foot_a, w_foot_a

    def actuate(self, data: Any, u: np.ndarray, stance: int) -> float:
        """Drive the motors with the pinned torques ``u``; returns the largest |ctrl| asked (1 is the limit)."""
        a, b = self.legs[stance], self.legs[1 - stance]
        # u_i is the generalised force of q_i; q_i = -(joint angle) on the stance leg, +(joint angle) on the swing
        joints = (a[2], a[1], a[0], b[0], b[1], b[2])
        signs = (-1.0, -1.0, -1.0, 1.0, 1.0, 1.0)
        worst = 0.0
        for ui, j, c in zip(u, joints, signs, strict=True):
            act = self.motor[j]
            ctrl = c * self.sign[j] * ui / self.gear[act]
            if self.model.actuator_ctrllimited[act]:
                worst = max(worst, abs(ctrl) / float(self.model.actuator_ctrlrange[act][1]))
                lo, hi = self.model.actuator_ctrlrange[act]
                ctrl = min(max(ctrl, lo), hi)
            data.ctrl[act] = ctrl
        return worst


def replay_mjcf(plan_or_gait: Any, path: str | Path, steps: int = 20, *, options: ReplayOptions | None = None,
                tolerances: VerdictTolerances | None = None, timestep: float | None = None,
                controller: ControllerFactory | None = None) -> OwnReplay:
    """Walk a gait or a plan ``steps`` steps in MuJoCo on the MJCF at ``path`` (see the module docstring);
    ``controller`` builds the runtime controller from (plan_or_gait, time step [s]) (default PlanController).

    Raises:
        InvalidInputError: the plan is for another robot than the file's, or the file is not such a biped.
    """
    opts = options or ReplayOptions()
    tol = tolerances or VerdictTolerances()
    model = load_mjcf(path)
    if timestep is not None:
        model.opt.timestep = timestep
    preds, params, q0, dq0 = predictions_of(plan_or_gait, steps)
    imported, legs = from_mjcf_model(model, params.name)
    if imported != params:
        raise InvalidInputError(f"the plan is for robot {params.name!r}, not for the robot of {path} (import it with "
                                "gaitlib.robots.from_mjcf and plan for that)")
    wall0 = time.perf_counter()
    d = mujoco.MjData(model)
    L = _Legs(model, params, legs)
    h = model.opt.timestep
    ctrl = controller(plan_or_gait, h) if controller is not None else PlanController(plan_or_gait, dt=h)
    impact = impact_function(symbolic_model(params)) if opts.touchdown_reset else None
    reset: tuple[np.ndarray, np.ndarray] | None = None  # the touch-down sample's state (touchdown_reset)
    # the initial state: stance = leg 0, its sole flat at the origin, start_depth inside the floor
    qf = np.concatenate([[0.0, -opts.start_depth, 0.0], q0])
    d.qpos[:] = np.array(L.maps[0].qpos(qf)).ravel()
    d.qvel[:] = np.array(L.maps[0].jacobian(qf)) @ np.concatenate([[0.0, 0.0, 0.0], dq0])
    mujoco.mj_forward(model, d)
    floor = {g for g in range(model.ngeom) if model.geom_bodyid[g] == 0}
    foot_geoms = [{g for g in range(model.ngeom) if model.geom_bodyid[g] == f} for f in L.feet]
    half = 0.5 * params.foot_length
    fall_height = opts.fall_hip_height * params.leg_length
    min_normal = tol.min_normal_force_fraction * params.total_mass * params.g
    hip_joint = L.legs[0][0]
    force = np.zeros(6)
    stance, t = 0, 0.0
    logs: list[_StepLog] = []
    fell, reason = False, ""
    limited, limited_landing, worst_ratio, worst_after = 0, 0, 0.0, 0.0

    def contacts(foot: int) -> list[int]:
        return [i for i in range(d.ncon) if {d.contact[i].geom1, d.contact[i].geom2} & foot_geoms[foot]
                and {d.contact[i].geom1, d.contact[i].geom2} & floor]

    def stance_wrench(foot: int) -> tuple[float, float, float, float]:
        """(Fx, Fy, moment about the sole mid-point, sole mid-point x) of the floor on the stance foot."""
        body = L.feet[foot]
        R = d.xmat[body].reshape(3, 3)
        ankle = d.xanchor[L.legs[foot][2]]
        mid = ankle + R @ np.array([-params.ankle_x, 0.0, -params.ankle_height])
        Fx = Fy = M = 0.0
        for i in contacts(foot):
            mujoco.mj_contactForce(model, d, i, force)
            frame = d.contact[i].frame.reshape(3, 3)
            f = frame.T @ force[:3]  # in world axes, on geom2 from geom1: on the foot unless the foot is geom1
            if d.contact[i].geom2 in floor:
                f = -f
            r = d.contact[i].pos - mid
            Fx += f[0]
            Fy += f[2]
            M += r[2] * f[0] - r[0] * f[2]  # moment about +y: z Fx - x Fz
        return Fx, Fy, -M, float(mid[0])  # about -y: counter-clockwise in gaitlib's plane

    for k, pred in enumerate(preds):  # the controller runs step k (it switched at the last touch-down)
        lg = _StepLog(t_start=t, z2_plus=pred.z2_plus if k == 0 else math.nan)
        logs.append(lg)
        window_done = k == 0
        while True:
            s = t - lg.t_start
            if s > opts.max_step_time:
                reason = f"step {k}: no touch-down within max_step_time = {opts.max_step_time:g} s"
                break
            q, dq, pitch_abs, _ = L.pinned(d.qpos, d.qvel, stance)
            if reset is not None:
                q, dq = reset
                reset = None
            u = ctrl.evaluate(q, dq)
            v_d, tau, z2 = ctrl.v_d, ctrl.tau, ctrl.z2
            if not (math.isfinite(float(u @ u)) and math.isfinite(z2)):
                reason = f"step {k}: non-finite control at t = {s:.4g} s into the step"
                break
            ratio = L.actuate(d, u, stance)
            worst_ratio = max(worst_ratio, ratio)
            limited += ratio > 1.0
            if window_done:
                worst_after = max(worst_after, ratio)
            else:
                limited_landing += ratio > 1.0
            if not window_done and s >= opts.impact_window:
                lg.z2_plus = v_d + (z2 - v_d) * math.exp(pred.epsilon * s)
                window_done = True
            lg.z2_minus = z2
            mujoco.mj_step(model, d)
            t += h
            lg.effort += float(u @ u) * h
            pitch = abs(pitch_abs)
            lg.max_pitch = max(lg.max_pitch, pitch)
            swing_contact = bool(contacts(1 - stance))
            Fx, Fy, Mz, mid_x = stance_wrench(stance)
            if math.isnan(lg.sole_x0) and window_done:
                lg.sole_x0 = mid_x
            if not swing_contact:
                lg.stance_sample(Fx, Fy, Mz, mid_x, window_done, min_normal, half)
            lg.swing_contact(swing_contact, ctrl.lifted, tau)
            if ctrl.touchdown(swing_contact):
                lg.touchdown_phase = tau
                break
            why = fall_reason(k, float(d.xanchor[hip_joint][2]), fall_height, pitch, opts.fall_pitch)
            if why is not None:
                fell, reason = True, why
                break
        if math.isnan(lg.touchdown_phase):
            break
        if impact is not None:  # touchdown_reset: the state at the touch-down through the impact map
            q, dq, _, _ = L.pinned(d.qpos, d.qvel, stance)
            q_r, dq_r = impact(q, dq)[:2]
            reset = np.asarray(q_r, dtype=float).ravel(), np.asarray(dq_r, dtype=float).ravel()
        stance = 1 - stance
    wall = time.perf_counter() - wall0
    verdict = step_verdicts(preds, logs, t, wall, fell=fell, reason=reason, mu=params.mu, tolerances=tol,
                            torque_limited=limited - limited_landing)
    return OwnReplay(verdict=verdict, timestep=h, torque_limited=limited, torque_limited_landing=limited_landing,
                     max_torque_ratio=worst_ratio, max_torque_ratio_after_landing=worst_after)


def validate_mjcf(plan_or_gait: Any, path: str | Path, steps: int = 20, **kwargs: Any) -> Verdict:
    """:func:`replay_mjcf`'s verdict."""
    return replay_mjcf(plan_or_gait, path, steps, **kwargs).verdict
