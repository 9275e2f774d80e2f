"""Full-order simulation of the hybrid system (1): the closed loop (9) + (17) through impacts (8), (6).

Each step integrates the pinned single-support dynamics (9) of the current stance foot under the
controller (17) (:func:`gaitlib.hzd.controller.controller_functions`, ``closed_loop``) from any state
x = (q, dq), with the desired speed v_d given per step (constant or a function of the time since the
start of the step, as in (T1)). The ODE is augmented with the running integral of u^T u, so the effort of
a step (the integrand of (25), (27), (31)) is exact to the integrator's tolerance. The step ends at the
guard (8): the swing sole mid-point crossing the ground downward; the crossing is looked for only once
the phase (16) is past ``GUARD_PHASE`` (the sole starts on the ground at lift-off, tau = 0). The reset
(6) (:func:`gaitlib.dynamics.impact.impact_map`) then gives the post-impact state in the new stance frame, and the
next step starts with the next command.

Nothing here re-derives the model: the right-hand side is ``closed_loop`` of the controller, and the
guard height, the phase and the contact wrench of (D1)-(D2) come from the model's own Functions, combined
into one CasADi Function per model in :mod:`gaitlib.simulation.step` (which also integrates one step). Every
shape comes from the robot: nq = 5 pinned coordinates without a torso, 6 with one (the dm_control walker),
alpha (nq - 1) x 7.

Conventions: ``t`` is absolute time, the state of step k is in the pinned coordinates of step k's stance
foot (docs/design.md section 2), and at an impact time the trajectory holds two samples, the pre-impact one
(the last of step k) and the post-impact one (the first of step k + 1).

The full-order Poincare map built on these steps is in :mod:`gaitlib.simulation.poincare`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..dynamics.biped import Biped
from ..dynamics.impact import ImpactResult, impact_map
from ..dynamics.model import POINT_NAMES, SymbolicModel, symbolic_model
from ..errors import InvalidInputError, SimulationError, check_array, check_finite_positive
from ..gait import Gait
from ..hzd.orbits import Orbit
from ..hzd.surface import Surface
from ..parameters import BipedParams
from ..settings import GaitSettings
from .step import (
    DEFAULT_METHOD,
    GUARD_HEIGHT_TOL,
    GUARD_PHASE,
    Buffered,
    SpeedCommand,
    StepCommand,
    StepODE,
    StepRun,
    evaluate_samples,
    passive_function,
    run_step,
    step_layout,
)

__all__ = ["StepCommand", "Simulation", "PassiveSimulation", "simulate", "simulate_passive", "StepODE", "run_step",
           "DEFAULT_METHOD", "GUARD_PHASE", "GUARD_HEIGHT_TOL", "CLEARANCE_WINDOW", "SpeedCommand"]

log = logging.getLogger(__name__)

#: Phase window in which the clearance is measured (both ends are on the ground by design).
CLEARANCE_WINDOW = (0.05, 0.95)
_SOLE = POINT_NAMES.index("swing_sole")


# ---------------------------------------------------------------------------------------------------------
# commands


def _commands(commands: Any, v_d: SpeedCommand | None, steps: int | None, epsilon: float | None,
              params: BipedParams | None, clearance: float | None
              ) -> tuple[list[StepCommand], float, BipedParams, float]:
    """Normalise the ``commands`` argument of :func:`simulate` to one StepCommand per step."""
    if steps is not None:
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise InvalidInputError(f"steps must be an integer >= 1, got {steps!r}")
        steps = int(steps)
    if isinstance(commands, Surface):
        if v_d is None:
            raise InvalidInputError("v_d is required when commands is a Surface")
        seq = [StepCommand(commands, v_d)] * (steps or 1)
    elif isinstance(commands, StepCommand):
        if v_d is not None:
            raise InvalidInputError("v_d must not be given with a StepCommand (it carries its own)")
        seq = [commands] * (steps or 1)
    elif isinstance(commands, Sequence) and not isinstance(commands, (str, bytes)):
        if v_d is not None:
            raise InvalidInputError("v_d must not be given with a sequence of StepCommand")
        seq = list(commands)
        if not seq:
            raise InvalidInputError("commands must not be an empty sequence")
        for i, c in enumerate(seq):
            if not isinstance(c, StepCommand):
                raise InvalidInputError(f"commands[{i}] must be a StepCommand, got {type(c).__name__}")
        if steps is not None:
            if steps > len(seq):
                raise InvalidInputError(f"steps={steps} exceeds the {len(seq)} commands given")
            seq = seq[:steps]
    else:  # a Gait (GaitSolution, stored gait) or an Orbit: its own surface, speed, robot, epsilon, clearance
        try:
            gait: Gait | Orbit = commands
            surface, speed, own_params, own_eps, own_settings = (
                gait.surface, gait.speed, gait.params, gait.epsilon, gait.settings)
        except AttributeError:
            raise InvalidInputError(
                "commands must be a Surface, a Gait (GaitSolution, stored gait), an Orbit, a StepCommand or a "
                f"sequence of StepCommand, got {type(commands).__name__}"
            ) from None
        params = params or own_params
        epsilon = own_eps if epsilon is None else epsilon
        clearance = own_settings.clearance if clearance is None else clearance
        seq = [StepCommand(surface, speed if v_d is None else v_d)] * (steps or 1)
    defaults = GaitSettings()
    eps = check_finite_positive("epsilon", defaults.epsilon if epsilon is None else epsilon)
    h_max = check_finite_positive("clearance", defaults.clearance if clearance is None else clearance)
    return seq, eps, params or BipedParams(), h_max



# ---------------------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class Simulation:
    """A full-order run of the hybrid system (1) under (17).

    Per-sample arrays (``n`` samples, absolute time; an impact time appears twice, pre- and post-impact):
    ``t``, ``q``, ``dq``, ``u`` (joint torques (17)), ``lam`` (contact wrench (D1)-(D2): Fx, Fy, moment),
    ``tau`` (16), ``z1`` (10), ``z2`` (12), ``y2`` (13), ``dy2``, ``v_d`` and ``step_index``.

    Per-step arrays have one entry per step started (``n_steps``); quantities that need the step's impact
    are NaN for a step that did not reach it:

    - ``step_efforts``: integral of u^T u over the step [N^2 m^2 s] (partial for an unfinished step);
    - ``step_lengths``: x of the swing sole at impact in that step's stance frame [m];
    - ``step_durations`` [s]; ``impact_times`` (completed steps only, absolute) [s];
    - ``z1_plus``, ``z2_plus``: hip position and velocity (10), (12) at the start of the step (the initial
      state for step 0, the post-impact state of the previous impact after) [m], [m/s];
    - ``z2_minus``: hip velocity just before the step's impact [m/s];
    - ``contact_margins``: dict with "normal_force" [N], "friction" (mu Fy - |Fx|) [N] and "zmp"
      (L/2 Fy - |M|) [N m], the minimum over the step's samples of the (D3)-(D5) margins;
    - ``min_swing_clearance``: min over samples with tau in CLEARANCE_WINDOW of min(toe, heel height) -
      h_max sin(pi tau), h_max = 0.02 m by default (docs/design.md section 4) [m] (NaN if no sample fell in
      the window);
    - ``max_output_error``: max over the step's samples of |y2| (13) [rad].

    ``impacts`` holds the :class:`~gaitlib.dynamics.impact.ImpactResult` of every impact, ``q_final``/``dq_final``
    the last state (post-impact if the last step completed). ``completed`` is false when a step failed to
    reach the guard within ``max_step_time``, violated the contact constraints beyond the allowed limit,
    touched down early or produced a non-finite state; ``reason`` says which.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    tau: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    y2: np.ndarray
    dy2: np.ndarray
    v_d: np.ndarray
    step_index: np.ndarray
    impact_times: np.ndarray
    step_efforts: np.ndarray
    step_lengths: np.ndarray
    step_durations: np.ndarray
    z1_plus: np.ndarray
    z2_plus: np.ndarray
    z2_minus: np.ndarray
    contact_margins: dict[str, np.ndarray]
    min_swing_clearance: np.ndarray
    max_output_error: np.ndarray
    impacts: tuple[ImpactResult, ...]
    q_final: np.ndarray
    dq_final: np.ndarray
    completed: bool
    reason: str
    params: BipedParams
    epsilon: float
    n_rhs_evaluations: int = 0
    wall_time: float = 0.0  # [s] integration and post-processing
    commands: tuple[StepCommand, ...] = field(default=(), repr=False)

    @property
    def n_steps(self) -> int:
        """Steps started."""
        return len(self.step_efforts)

    @property
    def n_completed(self) -> int:
        """Steps that reached their impact."""
        return len(self.impact_times)

    @property
    def effort_total(self) -> float:
        """Integral of u^T u over the completed steps [N^2 m^2 s]."""
        return float(np.sum(self.step_efforts[: self.n_completed]))

    @property
    def distance(self) -> float:
        """Sum of the step lengths of the completed steps [m] (d of (25), d_total of (27), (31))."""
        return float(np.sum(self.step_lengths[: self.n_completed]))

    def J(self, params: BipedParams | None = None) -> float:
        """Cost of transport of the completed steps, effort_total / (m g distance), eqs. (25), (31); NaN if
        no step was completed."""
        p = params or self.params
        if not self.distance > 0.0:
            return math.nan
        return self.effort_total / (p.total_mass * p.g * self.distance)

    def step(self, k: int) -> np.ndarray:
        """Boolean mask of the samples of step ``k``."""
        return self.step_index == k


@dataclass(frozen=True)
class PassiveSimulation:
    """Zero-torque motion of the pinned model (stance foot held): samples ``t``, ``q``, ``dq``."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray



# ---------------------------------------------------------------------------------------------------------
# simulation


def simulate(commands: Surface | StepCommand | Sequence[StepCommand] | Any, q0: Any, dq0: Any, *,
             v_d: SpeedCommand | None = None, steps: int | None = None, epsilon: float | None = None,
             params: BipedParams | None = None, rtol: float = 1e-10, atol: float = 1e-10,
             max_step_time: float = 5.0, record_dt: float | None = None, method: str = DEFAULT_METHOD,
             max_contact_violation: float | None = 0.1, clearance: float | None = None) -> Simulation:
    """Simulate the hybrid system (1): (9) under the controller (17), guard (8) and reset (6), step by step.

    Args:
        commands: what each step runs. A :class:`~gaitlib.hzd.surface.Surface` (with ``v_d``), a
            ``GaitSolution`` or :class:`~gaitlib.hzd.orbits.Orbit` (its surface, speed, params and epsilon are the
            defaults), a :class:`StepCommand`, or a sequence of StepCommand (step k runs ``commands[k]``).
        q0: initial joint angles (nq: 5, or 6 with a torso) in the pinned coordinates of the stance foot [rad].
        dq0: initial joint velocities (nq) [rad/s].
        v_d: desired speed [m/s] for a Surface or a gait (constant, or a function of the time since the
            start of each step [s]); a gait's own speed if omitted.
        steps: number of steps; default ``len(commands)`` for a sequence, else 1.
        epsilon: gain of (17) [1/s]; default the gait's own, else ``GaitSettings().epsilon`` (8).
        params: robot; default the gait's own, else the default robot.
        rtol, atol: tolerances of ``scipy.integrate.solve_ivp`` (also for the effort integral).
        max_step_time: a step that has not reached the guard after this long stops the run [s].
        record_dt: if given, samples every ``record_dt`` from the start of each step (plus its end);
            otherwise the integrator's own steps are the samples [s].
        method: ``solve_ivp`` method ("DOP853" measured fastest at these tolerances; "Radau" works too).
        max_contact_violation: the run stops when a (D3)-(D5) margin of the stance foot, in force units
            (the ZMP margin divided by L/2), drops below minus this fraction of the weight m g [-];
            ``None`` never stops on contact (the margins are still reported).
        clearance: h_max of the clearance profile h(tau) = h_max sin(pi tau) that ``min_swing_clearance``
            is measured against [m]; default the gait's own settings, else ``GaitSettings().clearance``.

    Returns:
        The :class:`Simulation`; ``completed`` is False (with ``reason``) if a step could not finish.

    Raises:
        InvalidInputError: q0/dq0 not finite arrays of shape (nq,), or another argument out of range.
    """
    seq, eps, p, h_max = _commands(commands, v_d, steps, epsilon, params, clearance)
    q = check_array("q0", q0, (p.nq,)).copy()
    dq = check_array("dq0", dq0, (p.nq,)).copy()
    for name, val in (("rtol", rtol), ("atol", atol), ("max_step_time", max_step_time)):
        check_finite_positive(name, val)
    if record_dt is not None:
        check_finite_positive("record_dt", record_dt)
    if max_contact_violation is not None:
        check_finite_positive("max_contact_violation", max_contact_violation)
    wall0 = time.perf_counter()
    model = symbolic_model(p)
    biped = Biped(p)
    limit = math.inf if max_contact_violation is None else max_contact_violation * p.total_mass * p.g
    ode = StepODE(model, biped, limit)

    t0 = 0.0
    runs: list[StepRun] = []
    starts: list[float] = []
    impacts: list[ImpactResult] = []
    reason = ""
    for k, cmd in enumerate(seq):
        run = run_step(ode, cmd, eps, q, dq, method=method, rtol=rtol, atol=atol,
                        max_step_time=max_step_time, record_dt=record_dt)
        runs.append(run)
        starts.append(t0)
        if run.failure:
            reason = f"step {k}: {run.failure}"
            q, dq = run.Y[:p.nq, -1].copy(), run.Y[p.nq:2 * p.nq, -1].copy()
            break
        assert run.q_minus is not None and run.dq_minus is not None  # reached the guard
        imp = impact_map(model, run.q_minus, run.dq_minus)
        impacts.append(imp)
        q, dq = imp.q_plus, imp.dq_plus
        t0 += float(run.s[-1])
        log.debug("step %d: impact after %.6f s, effort %.6g", k, run.s[-1], run.effort)

    sim = _assemble(model, biped, runs, starts, impacts, q, dq, reason, p, eps, h_max, ode.n_evals, seq)
    object.__setattr__(sim, "wall_time", time.perf_counter() - wall0)
    if sim.completed:
        log.info("simulated %d steps (%.3f s of motion) in %.3f s wall, %d RHS evaluations",
                 sim.n_steps, sim.t[-1], sim.wall_time, sim.n_rhs_evaluations)
    else:
        log.warning("simulation stopped: %s", reason)
    return sim


def _assemble(model: SymbolicModel, biped: Biped, runs: list[StepRun], starts: list[float],
              impacts: list[ImpactResult], q_final: np.ndarray, dq_final: np.ndarray, reason: str,
              params: BipedParams, eps: float, h_max: float, n_evals: int, seq: list[StepCommand]) -> Simulation:
    lay = step_layout(model)
    X = np.concatenate([r.Y[:lay.nx] for r in runs], axis=1)
    P = np.concatenate([r.p for r in runs], axis=1)
    t = np.concatenate([t0 + r.s for t0, r in zip(starts, runs, strict=True)])
    idx = np.concatenate([np.full(len(r.s), k) for k, r in enumerate(runs)])
    u, lam, y2, dy2, tau, z1, z2, heights = evaluate_samples(model, X, P)
    tau, z1, z2 = tau.ravel(), z1.ravel(), z2.ravel()
    n = len(runs)
    nan = np.full(n, np.nan)
    lengths, durations, z2m = nan.copy(), nan.copy(), nan.copy()
    margins = {k: nan.copy() for k in ("normal_force", "friction", "zmp")}
    clearance, out_err = nan.copy(), nan.copy()
    z1p, z2p = nan.copy(), nan.copy()
    for k, r in enumerate(runs):
        sel = idx == k
        z1p[k], z2p[k] = z1[sel][0], z2[sel][0]
        m = biped.contact_margins(lam[sel])
        for key in margins:
            margins[key][k] = float(np.min(m[key]))
        out_err[k] = float(np.max(np.abs(y2[sel])))
        tk = tau[sel]
        win = (tk > CLEARANCE_WINDOW[0]) & (tk < CLEARANCE_WINDOW[1])
        if np.any(win):
            hk = np.minimum(heights[sel, 1], heights[sel, 2])[win]
            clearance[k] = float(np.min(hk - h_max * np.sin(np.pi * tk[win])))
        if k < len(impacts):
            assert r.q_minus is not None
            durations[k] = float(r.s[-1])
            lengths[k] = float(np.array(model.points(r.q_minus))[0, _SOLE])
            z2m[k] = z2[sel][-1]
    return Simulation(
        t=t, q=X[:lay.nq].T.copy(), dq=X[lay.nq:].T.copy(), u=u, lam=lam, tau=tau, z1=z1, z2=z2, y2=y2, dy2=dy2,
        v_d=P[lay.v_d_index].copy(), step_index=idx,
        impact_times=np.array([starts[k] + runs[k].s[-1] for k in range(len(impacts))]),
        step_efforts=np.array([r.effort for r in runs]), step_lengths=lengths, step_durations=durations,
        z1_plus=z1p, z2_plus=z2p, z2_minus=z2m, contact_margins=margins, min_swing_clearance=clearance,
        max_output_error=out_err, impacts=tuple(impacts), q_final=np.asarray(q_final, dtype=float).copy(),
        dq_final=np.asarray(dq_final, dtype=float).copy(), completed=not reason, reason=reason, params=params,
        epsilon=eps, n_rhs_evaluations=n_evals, commands=tuple(seq),
    )


def simulate_passive(q0: Any, dq0: Any, duration: float, params: BipedParams | None = None, *,
                     rtol: float = 1e-10, atol: float = 1e-10, method: str = DEFAULT_METHOD) -> PassiveSimulation:
    """Zero-torque motion of the pinned model (stance foot held flat), ddq = M^-1 (0 - C dq - G), eq. (9).

    No guard, no contact check: a conservative mechanical system, used to check the model's energy.

    Args:
        q0, dq0: initial joint angles [rad] and velocities [rad/s] (nq each: 5, or 6 with a torso).
        duration: simulated time [s].
        params: robot; default robot if None.
        rtol, atol, method: passed to ``scipy.integrate.solve_ivp``.

    Raises:
        InvalidInputError: bad shapes, non-finite values or a non-positive duration.
        SimulationError: the integrator failed.
    """
    p = params or BipedParams()
    q = check_array("q0", q0, (p.nq,))
    dq = check_array("dq0", dq0, (p.nq,))
    T = check_finite_positive("duration", duration)
    f = Buffered(passive_function(symbolic_model(p)))
    x_in, dx = f.args[0], f.res[0]

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        x_in[:] = y
        f()
        return dx.copy()

    sol = solve_ivp(rhs, (0.0, T), np.concatenate([q, dq]), method=method, rtol=rtol, atol=atol)
    if sol.status != 0:
        raise SimulationError(f"passive integration over {T:g} s failed: {sol.message}")
    return PassiveSimulation(t=sol.t, q=sol.y[:p.nq].T.copy(), dq=sol.y[p.nq:].T.copy())

