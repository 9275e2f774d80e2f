"""Closed-loop replay of a gait or a transition plan in MuJoCo, with the controller (17)-(18) in the loop.

Every control period the runtime controller of the plan (:class:`gaitlib.control.PlanController`: (17) of the
step's surface and speed command v_d, the expressions the model's own closed loop integrates,
:mod:`gaitlib.simulation`) is evaluated on the *measured* MuJoCo state, and its torques drive the five motors; the
controller switches steps when the replay reports the swing foot's contact. MuJoCo knows
nothing of PHZD: the stance foot is a box held by friction and a stiff contact, the impact is MuJoCo's
contact resolution, and the step switches when the swing foot really touches the floor.

Three details make the replay faithful to the robot rather than to the numerics (measured on this robot):

- the kinematic tree is re-rooted at the new stance foot after each touch-down (:func:`~.mjcf.reroot`); a
  stance foot at a leaf of the chain wanders by ~10 um, its contacts flicker and it rocks;
- the measured stance-foot pitch th0 is folded into the ankle coordinate (q1 + th0, the absolute shin
  angle), since (17) assumes a flat foot; otherwise the light foot and the controller diverge at the first
  impact;
- the robot starts 1 um inside the floor (``start_depth``): at exactly 0 the first step has no contact force.

The step's own quantities are compared with what the reduced model predicted for it (:class:`StepPrediction`)
in a :class:`~.verdict.Verdict`. A replay that falls returns a verdict saying so; it does not raise.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..control.controller import GUARD_PHASE, ControllerFactory, PlanController
from ..dynamics.impact import impact_function
from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError
from ..parameters import BipedParams
from ..runs import StepPrediction, predictions_of
from .mjcf import SITE_NAMES, MjcfOptions, build_model, reroot
from .verdict import StepVerdict, Verdict, VerdictTolerances

__all__ = ["IMPACT_WINDOW", "ReplayOptions", "scaled_plant", "StepPrediction", "Replay", "replay", "predictions_of",
           "ImpactAction", "ImpactHook"]

log = logging.getLogger(__name__)

#: How long a landing lasts on the MJCF's floor [s] (:attr:`ReplayOptions.impact_window`). Measured on the
#: default library's plans (README, "Validation in MuJoCo"): after a touch-down the normal force peaks, then
#: undershoots its settled value by up to 15% (about 89 N against 104 N, with mg = 100 N) while the ankle
#: moment holds the model's value, so the centre of pressure sits at the heel for a few milliseconds; it
#: has left the edge by 13 ms after every one of 144 touch-downs measured (stance pitch <= 3e-4 rad), and stays
#: within 0.93 of the half sole from 20 ms on. 20 ms covers the transient with margin and keeps the
#: back-extrapolated post-impact speed closest to the prediction (it drifts up with a longer window).
IMPACT_WINDOW = 0.02
#: Swing-foot contacts at phases in (EARLY_CONTACT_FROM, GUARD_PHASE] are early swing contacts (scuffing);
#: before it the trailing foot is still lifting off.
EARLY_CONTACT_FROM = 0.05


@dataclass(frozen=True)
class ReplayOptions:
    """How the replay runs (simulation settings, not the robot's or the plan's).

    Attributes:
        mjcf: MuJoCo time step and contact (:class:`~.mjcf.MjcfOptions`).
        control_period: the controller runs every this many MuJoCo steps (zero-order hold) [-].
        start_depth: the stance foot starts this far inside the floor [m].
        impact_window: time after a touch-down during which the landing is under way [s]: the post-impact
            speed is measured at its end, and the stance-foot slip, friction ratio and centre of pressure are
            judged after it (inside it the largest centre-of-pressure ratio is reported as
            ``landing_zmp_ratio``, not judged; the stance-foot pitch is judged throughout). The model's impact
            (4) is instantaneous; MuJoCo's compliant floor takes a while to settle after it (see
            :data:`IMPACT_WINDOW`).
        max_step_time: a step without touch-down after this long ends the replay [s].
        fall_hip_height: the robot has fallen when the hip is below this fraction of the leg length [-].
        fall_pitch: the robot has fallen when the stance foot has rotated by more than this [rad].
        record: keep the sampled trajectory (for plots and animations).
        plant_mass_scale: every link's mass and rotational inertia in the MJCF times this (the controller keeps the
            nominal model): a robot heavier or lighter than modelled [-] (:mod:`.robustness`).
        entry_speed_scale: the first step's post-impact velocity times this: the hip speed off at one impact [-].
        touchdown_reset: evaluate each step's first control sample (at the touch-down) on the state measured then,
            taken through the model's impact map (3)-(5) (:meth:`gaitlib.control.PlanController.reset`), as the
            runtime controllers' ``torques(q, dq, contact)`` and ``phzd_torques`` do on a robot; from the next
            sample on the measured state (the default). False (how libraries validated before 0.3.0 were
            replayed): every sample on the measured state, the first one while MuJoCo's impact has only begun,
            held for a control period (docs/developer-notes.md, "The touch-down sample").
    """

    mjcf: MjcfOptions = MjcfOptions()
    control_period: int = 2
    start_depth: float = 1e-6
    impact_window: float = IMPACT_WINDOW
    max_step_time: float = 5.0
    fall_hip_height: float = 0.6
    fall_pitch: float = 0.3
    record: bool = True
    plant_mass_scale: float = 1.0
    entry_speed_scale: float = 1.0
    touchdown_reset: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.control_period, bool) or not isinstance(self.control_period, int) \
                or self.control_period < 1:
            raise InvalidInputError(f"ReplayOptions.control_period must be an integer >= 1, got "
                                    f"{self.control_period!r}")
        for name in ("start_depth", "impact_window", "max_step_time", "fall_hip_height", "fall_pitch"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise InvalidInputError(f"ReplayOptions.{name} must be a finite number >= 0, got {value!r}")
        for name in ("plant_mass_scale", "entry_speed_scale"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.5 <= value <= 2.0):
                raise InvalidInputError(f"ReplayOptions.{name} must be a finite number in [0.5, 2], got {value!r}")


@dataclass(frozen=True)
class Replay:
    """A MuJoCo replay: the verdict and, if recorded, the trajectory (one sample per control period).

    Attributes:
        verdict: the :class:`~.verdict.Verdict`.
        t: sample times [s].
        qpos, qvel: MuJoCo state (x, y, th0, q1..q5) rooted at the stance foot of the sample's step.
        u: torques applied [N m].
        v_d: desired speed [m/s]; z2: measured hip speed relative to the stance sole (12) [m/s].
        step_index: step of every sample.
        points: world (x, y) of the named points of :data:`~.mjcf.SITE_NAMES`, shape (n, 11, 2) [m].
        lam: generalised constraint force on the root (Fx [N], Fy [N], moment about the stance sole mid-point
            [N m]): the stance foot's contact wrench of (D1)-(D2) while the swing foot is off the floor.
        predictions: the per-step predictions replayed.
    """

    verdict: Verdict
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    u: np.ndarray
    v_d: np.ndarray
    z2: np.ndarray
    step_index: np.ndarray
    points: np.ndarray
    lam: np.ndarray
    predictions: tuple[StepPrediction, ...]


class _Recorder:
    def __init__(self, enabled: bool, sites: np.ndarray) -> None:
        self.enabled = enabled
        self.sites = sites
        self.rows: dict[str, list[Any]] = {k: [] for k in ("t", "qpos", "qvel", "u", "v_d", "z2", "k", "pts", "lam")}

    def add(self, t: float, data: mujoco.MjData, u: np.ndarray, v_d: float, z2: float, k: int) -> None:
        if not self.enabled:
            return
        r = self.rows
        r["t"].append(t)
        r["qpos"].append(data.qpos.copy())
        r["qvel"].append(data.qvel.copy())
        r["u"].append(u.copy())
        r["v_d"].append(v_d)
        r["z2"].append(z2)
        r["k"].append(k)
        r["pts"].append(data.site_xpos[self.sites][:, [0, 2]])
        r["lam"].append(data.qfrc_constraint[:3].copy())

    def arrays(self) -> dict[str, np.ndarray]:
        r = self.rows
        n = len(r["t"])
        if n == 0:
            return {"t": np.zeros(0), "qpos": np.zeros((0, 8)), "qvel": np.zeros((0, 8)), "u": np.zeros((0, 5)),
                    "v_d": np.zeros(0), "z2": np.zeros(0), "k": np.zeros(0, dtype=int), "pts": np.zeros((0, 11, 2)),
                    "lam": np.zeros((0, 3))}
        return {"t": np.array(r["t"]), "qpos": np.array(r["qpos"]), "qvel": np.array(r["qvel"]),
                "u": np.array(r["u"]), "v_d": np.array(r["v_d"]), "z2": np.array(r["z2"]),
                "k": np.array(r["k"], dtype=int), "pts": np.array(r["pts"]),
                "lam": np.array(r["lam"])}


@dataclass
class _StepLog:
    """What is measured while one step runs."""

    t_start: float
    effort: float = 0.0
    z2_minus: float = math.nan
    z2_plus: float = math.nan  # back-extrapolated from the end of the impact window
    max_pitch: float = 0.0
    slip: float = 0.0
    sole_x0: float = math.nan
    early_contact: bool = False
    max_friction_ratio: float = 0.0
    max_zmp_ratio: float = 0.0
    landing_zmp_ratio: float = 0.0  # inside the impact window: reported, not judged
    touchdown_phase: float = math.nan

    def stance_sample(self, Fx: float, Fy: float, Mz: float, x: float, window_done: bool, min_normal: float,
                      half: float) -> None:
        """One sample of the stance foot's wrench (Fx [N], Fy [N], moment about its sole mid-point [N m]) and sole
        position x [m], taken while the swing foot is off the floor: slip, friction ratio and centre of pressure
        after the impact window, the centre of pressure inside it (reported, not judged)."""
        if window_done:
            self.slip = max(self.slip, abs(x - self.sole_x0))
            if Fy > min_normal:
                self.max_friction_ratio = max(self.max_friction_ratio, abs(Fx) / Fy)
                self.max_zmp_ratio = max(self.max_zmp_ratio, abs(Mz) / (half * Fy))
        elif Fy > min_normal:
            self.landing_zmp_ratio = max(self.landing_zmp_ratio, abs(Mz) / (half * Fy))

    def swing_contact(self, contact: bool, lifted: bool, tau: float) -> None:
        """A swing-foot contact after lift-off (``lifted``) at a phase ``tau`` (16) in (EARLY_CONTACT_FROM,
        GUARD_PHASE] is an early swing contact (scuffing); past GUARD_PHASE the controller takes it as the
        touch-down (:meth:`gaitlib.control.PlanController.touchdown`)."""
        if contact and lifted and EARLY_CONTACT_FROM < tau <= GUARD_PHASE:
            self.early_contact = True


def scaled_plant(params: BipedParams, scale: float) -> BipedParams:
    """``params`` with every link's mass and rotational inertia times ``scale`` (the MJCF of a plant heavier or
    lighter than the model; an inertia left to its default m L^2 / 12 follows its mass). ``scale == 1``: ``params``
    itself."""
    if scale == 1.0:
        return params
    changes: dict[str, Any] = {}
    for link in ("foot", "shin", "thigh", "pelvis", "torso"):
        changes[f"{link}_mass"] = getattr(params, f"{link}_mass") * scale
        if link != "pelvis" and getattr(params, f"{link}_inertia") is not None:
            changes[f"{link}_inertia"] = getattr(params, f"{link}_inertia") * scale
    return dataclasses.replace(params, **changes)


@dataclass(frozen=True)
class ImpactAction:
    """What an :data:`ImpactHook` does at a touch-down: push the robot (every MuJoCo velocity scaled by
    ``velocity_scale`` as the landing begins, so the hip speed z2+ after the impact is scaled by about as much and
    the state stays on the surface: the outputs' rates scale with it), and/or run ``plan`` from this step on (its
    step 0 is the step beginning: a re-plan, :meth:`gaitlib.planner.Planner.replan`), whose predictions the
    verdict then judges those steps by."""

    velocity_scale: float = 1.0
    plan: Any = None


#: Called at every touch-down with (k, q+, dq+): the step beginning and the post-impact pinned state a robot would
#: measure (the model's impact map (3)-(5) of the last measured pre-impact state, in the new stance leg's
#: coordinates); returns an :class:`ImpactAction` or None.
ImpactHook = Callable[[int, np.ndarray, np.ndarray], "ImpactAction | None"]


def fall_reason(k: int, hip_z: float, fall_height: float, pitch: float, fall_pitch: float) -> str | None:
    """Why step ``k`` ends in a fall (the hip below ``fall_height`` [m], the stance foot pitched more than
    ``fall_pitch`` [rad]), or None."""
    if hip_z < fall_height:
        return f"step {k}: fell (hip at {hip_z:.3f} m, below {fall_height:.3f} m)"
    if pitch > fall_pitch:
        return (f"step {k}: fell by foot rotation (stance foot pitched {pitch:.3f} rad, more than "
                f"{fall_pitch:g} rad)")
    return None


def replay(plan_or_gait: Any, steps: int = 20, *, options: ReplayOptions | None = None,
           tolerances: VerdictTolerances | None = None, controller: ControllerFactory | None = None,
           at_impact: ImpactHook | None = None) -> Replay:
    """Replay a gait or a transition plan in MuJoCo under the controller (17) on the measured state.

    Args:
        plan_or_gait: a :class:`~gaitlib.TransitionPlan`, a ``GaitSolution`` or a ``StoredGait``.
        steps: steps to walk (for a plan at least its N + 2; the final orbit is repeated after it).
        options: simulation settings (:class:`ReplayOptions`).
        tolerances: what the verdict accepts (:class:`~.verdict.VerdictTolerances`).
        controller: builds the runtime controller from (plan_or_gait, control period [s]); default
            :class:`gaitlib.control.PlanController` (e.g. the exported C controller,
            :class:`gaitlib.control.compiled.CompiledController`).
        at_impact: called at every touch-down (:data:`ImpactHook`): pushes and re-plans
            (:mod:`gaitlib.mujoco.push`). The re-plan takes no simulated time (it is computed between two control
            periods; its latency on a robot is in benchmarks/bench_replan.py).

    Returns:
        The :class:`Replay` (verdict and trajectory). A fall is a verdict (``fell``), not an exception.

    Raises:
        InvalidInputError: not a gait or a plan, or bad ``steps`` / options.
    """
    opts = options or ReplayOptions()
    tol = tolerances or VerdictTolerances()
    preds, params, q0, dq0 = predictions_of(plan_or_gait, steps)
    if params.has_torso:
        raise InvalidInputError(f"replay() regenerates the torso-free robot's MJCF; {params.name!r} has a torso: "
                                "use validate(..., mjcf=PATH) with its own MJCF, or gaitlib.mujoco.replay_mjcf")
    wall0 = time.perf_counter()
    m = build_model(scaled_plant(params, opts.plant_mass_scale), opts.mjcf)
    d = mujoco.MjData(m)
    sites = np.array([m.site(name).id for name in SITE_NAMES])
    hip_z = d.site_xpos[m.site("hip").id, 2:3]  # views: they follow the state
    toe_z, heel_z = d.site_xpos[m.site("swing_toe").id, 2:3], d.site_xpos[m.site("swing_heel").id, 2:3]
    # Generalised constraint force on the root (x, y, th0) at the stance sole mid-point: while the swing foot
    # is off the floor, the stance foot's contact wrench lambda = (Fx, Fy, moment) of (D1)-(D2).
    lam = d.qfrc_constraint[:3]
    half = 0.5 * params.foot_length
    h = m.opt.timestep * opts.control_period
    ctrl = controller(plan_or_gait, h) if controller is not None else PlanController(plan_or_gait, dt=h)
    impact = impact_function(symbolic_model(params)) if at_impact is not None or opts.touchdown_reset else None
    reset: tuple[np.ndarray, np.ndarray] | None = None  # the touch-down sample's state (touchdown_reset)
    fall_height = opts.fall_hip_height * params.leg_length
    min_normal = tol.min_normal_force_fraction * params.total_mass * params.g
    qpos, qvel = d.qpos, d.qvel
    q, dq = np.zeros(params.nq), np.zeros(params.nq)

    qpos[:] = np.concatenate([[0.0, -opts.start_depth, 0.0], q0])
    qvel[:] = np.concatenate([[0.0, 0.0, 0.0], dq0 * opts.entry_speed_scale])
    mujoco.mj_forward(m, d)
    rec = _Recorder(opts.record, sites)
    logs: list[_StepLog] = []
    fell, reason = False, ""
    t = 0.0
    for k, pred in enumerate(preds):  # the controller runs step k (it switched at the last touch-down)
        lg = _StepLog(t_start=t, z2_plus=pred.z2_plus if k == 0 else math.nan, sole_x0=float(qpos[0]))
        logs.append(lg)
        window_done = k == 0  # step 0 starts on the predicted post-impact state
        while True:
            s = t - lg.t_start
            if s > opts.max_step_time:
                reason = f"step {k}: no touch-down within max_step_time = {opts.max_step_time:g} s"
                break
            # (17) on the measured state, the stance-foot pitch folded into the ankle (absolute shin angle)
            q[:] = qpos[3:]
            dq[:] = qvel[3:]
            q[0] += qpos[2]
            dq[0] += qvel[2]
            if reset is not None:
                q[:], dq[:] = reset
                reset = None
            u = ctrl.evaluate(q, dq)
            v_d, tau, z2 = ctrl.v_d, ctrl.tau, ctrl.z2
            effort_rate = float(u @ u)
            if not (math.isfinite(effort_rate) and math.isfinite(z2)):
                reason = f"step {k}: non-finite control at t = {s:.4g} s into the step (singular decoupling)"
                break
            rec.add(t, d, u, v_d, z2, k)
            if not window_done and s >= opts.impact_window:
                # (O1): dz2/dt = -eps (z2 - v_d) in closed loop, so z2+ = v_d + (z2(s) - v_d) e^{eps s}
                lg.z2_plus = v_d + (z2 - v_d) * math.exp(pred.epsilon * s)
                lg.sole_x0 = float(qpos[0])
                window_done = True
            lg.z2_minus = z2
            d.ctrl[:] = u
            mujoco.mj_step(m, d, opts.control_period)
            t += h
            lg.effort += effort_rate * h
            pitch = abs(float(qpos[2]))
            if pitch > lg.max_pitch:
                lg.max_pitch = pitch
            # the box sole touches the plane when a bottom corner is below it (MuJoCo's box-plane contact)
            swing_contact = toe_z[0] < 0.0 or heel_z[0] < 0.0
            if not swing_contact:
                lg.stance_sample(float(lam[0]), float(lam[1]), float(lam[2]), float(qpos[0]), window_done,
                                 min_normal, half)
            lg.swing_contact(swing_contact, ctrl.lifted, tau)
            if ctrl.touchdown(swing_contact):
                lg.touchdown_phase = tau
                break
            why = fall_reason(k, float(hip_z[0]), fall_height, pitch, opts.fall_pitch)
            if why is not None:
                fell, reason = True, why
                break
            if not math.isfinite(float(qpos.sum())):
                fell, reason = True, f"step {k}: the MuJoCo state became non-finite"
                break
        if math.isnan(lg.touchdown_phase):
            break
        if opts.touchdown_reset:
            assert impact is not None
            q_now, dq_now = qpos[3:].copy(), qvel[3:].copy()  # the state at the touch-down, old stance leg's
            q_now[0] += qpos[2]
            dq_now[0] += qvel[2]
            q_r, dq_r = impact(q_now, dq_now)[:2]
            reset = np.asarray(q_r, dtype=float).ravel(), np.asarray(dq_r, dtype=float).ravel()
        reroot(m, d)
        if at_impact is not None and k + 1 < len(preds):
            assert impact is not None
            q_plus, dq_plus = impact(q, dq)[:2]  # the state of the last evaluation, before touch-down
            act = at_impact(k + 1, np.asarray(q_plus, dtype=float).ravel(), np.asarray(dq_plus, dtype=float).ravel())
            if act is not None and act.velocity_scale != 1.0:
                qvel[:] *= act.velocity_scale
                mujoco.mj_forward(m, d)
                if reset is not None:  # the touch-down sample sees the push too
                    reset = reset[0], reset[1] * act.velocity_scale
            if act is not None and act.plan is not None:
                preds[k + 1:] = predictions_of(act.plan, len(preds) - k - 1)[0]
                ctrl = controller(act.plan, h) if controller is not None else PlanController(act.plan, dt=h)
    wall = time.perf_counter() - wall0
    verdict = step_verdicts(preds, logs, t, wall, fell=fell, reason=reason, mu=params.mu, tolerances=tol)
    log.info("MuJoCo replay: %.2f s of motion in %.2f s wall; %s", t, wall, verdict.summary())
    a = rec.arrays()
    return Replay(verdict=verdict, t=a["t"], qpos=a["qpos"], qvel=a["qvel"], u=a["u"], v_d=a["v_d"], z2=a["z2"],
                  step_index=a["k"], points=a["pts"], lam=a["lam"], predictions=tuple(preds))


def step_verdicts(preds: list[StepPrediction], logs: list[_StepLog], t: float, wall: float, *, fell: bool,
                  reason: str, mu: float, tolerances: VerdictTolerances,
                  torque_limited: int | None = None) -> Verdict:
    """The :class:`~.verdict.Verdict` of a replay from what was measured of each step started (``logs``) against
    its prediction; ``t`` is the simulated time at the end [s], ``wall`` the computation's [s]; ``torque_limited``:
    control samples a motor's range clipped after the landing windows (None: motors without limits)."""
    ends = [lg.t_start for lg in logs[1:]] + [t]
    return Verdict(
        steps_requested=len(preds), fell=fell, reason=reason, simulated_time=t, wall_time=wall, mu=mu,
        tolerances=tolerances, torque_limited=torque_limited,
        steps=tuple(StepVerdict(
            index=k, role=pred.role, completed=not math.isnan(lg.touchdown_phase),
            duration=end - lg.t_start, duration_predicted=pred.duration, effort=lg.effort,
            effort_predicted=pred.effort, z2_plus=lg.z2_plus, z2_plus_predicted=pred.z2_plus,
            z2_minus=lg.z2_minus, z2_minus_predicted=pred.z2_minus, max_stance_pitch=lg.max_pitch,
            stance_slip=lg.slip, early_swing_contact=lg.early_contact, touchdown_phase=lg.touchdown_phase,
            max_friction_ratio=lg.max_friction_ratio, max_zmp_ratio=lg.max_zmp_ratio,
            landing_zmp_ratio=lg.landing_zmp_ratio)
            for k, (pred, lg, end) in enumerate(zip(preds, logs, ends, strict=False))))
