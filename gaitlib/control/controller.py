"""The runtime PHZD controller of a plan: (17) on the measured state, the phase (16), each step's surface and v_d,
the switch at touch-down, and the final orbit held after the plan.

A plan is data (each step's alpha, z1+, z1-, epsilon and v_d profile); :class:`PlanController` is what runs it on a
robot. Every control period it takes the measured pinned state (q, dq) of the current stance leg, evaluates the
controller (17) of the current step with v_d of (11) at the time since the step began, and returns the joint
torques u. (17) is ``gaitlib.controller_functions(...).runtime``: the expressions of ``control``, which the model's
own closed loop integrates, without the decoupling matrix. A step ends at touch-down: the swing foot's contact
reported by the robot's sensors after it lifted off, past the phase :data:`GUARD_PHASE`, or without a sensor the
guard (8) on the state, z1 >= z1- with the swing foot at the floor. The next step's surface and v_d then run, the
legs swap (the stance leg is the step's parity), and after the plan's N + 2 steps its final orbit is held: the last
step repeated with v_d at its end value.

The MuJoCo replays (:mod:`gaitlib.mujoco`) drive their robots with this class; gaitlib's C export
(:mod:`gaitlib.control.export`) mirrors it in C99.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..dynamics.impact import impact_function
from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError
from ..hzd.controller import controller_functions
from ..hzd.surface import Surface
from ..parameters import BipedParams
from ..robots.check import load_robot
from ..transitions.plans import TransitionPlan

__all__ = ["GUARD_PHASE", "FLOOR_TOLERANCE", "ControlStep", "ControllerState", "PlanController", "RuntimeController",
           "ControllerFactory", "control_steps", "plan_of", "robot_of"]

#: A swing-foot contact ends the step once the phase (16) is past this (as the model's guard (8)); before it the
#: trailing foot is still lifting off or the swing foot scuffs.
GUARD_PHASE = 0.5
#: Without a contact sensor the step ends at the guard (8): z1 >= z1- with the swing sole at most this high [m].
FLOOR_TOLERANCE = 1e-3


@dataclass(frozen=True)
class ControlStep:
    """What one step runs: its role, surface PZ (alpha, z1+, z1-), the gain epsilon of (17) [1/s] and v_d of (11)
    as a function of the time since the step began [s] -> [m/s]."""

    role: str
    surface: Surface
    epsilon: float
    v_d: Callable[[float], float]


def _constant(v: float) -> Callable[[float], float]:
    def v_d(_s: float) -> float:
        return v
    return v_d


def plan_of(plan: Any) -> Any:
    """A :class:`~gaitlib.TransitionPlan` or a gait as given; a plan's dict (the served JSON of ``POST /v1/plans``,
    or ``TransitionPlan.to_dict()``) or the path of its JSON file read as a TransitionPlan."""
    if isinstance(plan, (str, Path)):
        try:
            plan = json.loads(Path(plan).read_text())
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"cannot read the plan {plan}: {exc}") from None
    if isinstance(plan, dict):
        version = plan.get("schema_version")
        if version is not None and str(version).split(".")[0] != "1":
            raise InvalidInputError(f"plan schema_version must be 1.x (docs/plan.schema.json), got {version!r}")
        try:
            return TransitionPlan.from_dict(plan)
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidInputError(f"not a plan (the JSON of POST /v1/plans or TransitionPlan.to_dict()): "
                                    f"{type(exc).__name__}: {exc}") from None
    return plan


def control_steps(plan_or_gait: Any) -> tuple[tuple[ControlStep, ...], ControlStep, BipedParams]:
    """The steps a plan or a gait runs, the step held after them, and the robot.

    A :class:`~gaitlib.TransitionPlan` runs its N + 2 steps (v_d its profiles), then holds its final orbit: the last
    step with v_d constant at the profile's end value. A gait (``GaitSolution``, ``StoredGait``) runs its orbit
    O(v, alpha) with v_d = v from the first step on.

    Raises:
        InvalidInputError: not a plan or a gait, or a gait without a periodic orbit.
    """
    if isinstance(plan_or_gait, TransitionPlan):
        steps = tuple(ControlStep(role=s.role, surface=s.surface, epsilon=s.epsilon, v_d=s.profile)
                      for s in plan_or_gait.steps)
        hold = dataclasses.replace(steps[-1], v_d=_constant(plan_or_gait.steps[-1].profile.v_end))
        return steps, hold, plan_or_gait.params
    if all(hasattr(plan_or_gait, a) for a in ("surface", "speed", "params", "epsilon", "orbit")):
        orbit = plan_or_gait.orbit
        if orbit is None:
            raise InvalidInputError(f"the gait at {plan_or_gait.speed} m/s has no periodic orbit to run "
                                    f"(status {getattr(plan_or_gait, 'status', '?')!r})")
        step = ControlStep(role="gait", surface=orbit.surface, epsilon=float(orbit.epsilon),
                           v_d=_constant(float(orbit.speed)))
        return (step,), step, plan_or_gait.params
    raise InvalidInputError("expected a TransitionPlan or a gait (GaitSolution, StoredGait), got "
                            f"{type(plan_or_gait).__name__}")


def robot_of(robot: Any) -> BipedParams:
    """A :class:`~gaitlib.BipedParams` as given, or the robot of a file :func:`gaitlib.robots.load_robot` reads
    (MJCF, URDF is refused here for want of a friction coefficient, BipedParams JSON)."""
    if isinstance(robot, BipedParams):
        return robot
    if isinstance(robot, (str, Path)):
        if not Path(robot).is_file():
            raise InvalidInputError(f"the robot file {robot} does not exist (MJCF .xml or BipedParams .json)")
        return load_robot(robot)
    raise InvalidInputError(f"robot must be a BipedParams or the path of a robot file, got {type(robot).__name__}")


@dataclass(frozen=True)
class ControllerState:
    """The controller after its last evaluation.

    Attributes:
        step: index of the step running (0 = the plan's initial-orbit step); at or past the plan's N + 2 the final
            orbit is held.
        role: "initial_orbit", "transition", "final_orbit" or "gait".
        stance: the stance leg, 0 for the leg that stands in step 0 and 1 for the other (the step's parity).
        time_in_step: time since the step began [s] at the last evaluation.
        tau: the phase (16) at the last evaluation [-] (0 at the step's start, 1 at z1 = z1-).
        v_d: the desired hip speed of (11) [m/s].
        z2: the measured hip speed (12) [m/s].
        y1: the output error z2 - v_d of (11) [m/s].
        y2: the output errors ya(q) - yd(tau, alpha) of (13) [rad], one per output.
        dy2: their rates [rad/s].
        lifted: the swing foot has been off the floor in this step.
    """

    step: int
    role: str
    stance: int
    time_in_step: float
    tau: float
    v_d: float
    z2: float
    y1: float
    y2: tuple[float, ...]
    dy2: tuple[float, ...]
    lifted: bool


class RuntimeController(Protocol):
    """What the MuJoCo replays drive a robot with: :class:`PlanController`, or the exported C controller through
    ctypes (:class:`gaitlib.control.compiled.CompiledController`)."""

    def evaluate(self, q: Any, dq: Any) -> np.ndarray: ...

    def touchdown(self, contact: bool) -> bool: ...

    @property
    def v_d(self) -> float: ...

    @property
    def tau(self) -> float: ...

    @property
    def z2(self) -> float: ...

    @property
    def lifted(self) -> bool: ...


#: Builds the runtime controller of a plan or a gait for a control period dt [s] (default: :class:`PlanController`).
ControllerFactory = Callable[[Any, float], RuntimeController]


class PlanController:
    """Runs a plan or a gait on a robot: ``torques(q, dq, contact=None) -> u`` every control period ``dt``.

    Args:
        plan: a :class:`~gaitlib.TransitionPlan`, a gait (its orbit is held), the served plan JSON of
            ``POST /v1/plans`` as a dict (or the path of such a file).
        robot: a :class:`~gaitlib.BipedParams` or a robot file (:func:`gaitlib.robots.load_robot`); it must be the
            plan's robot. Default: the plan's.
        dt: the control period: the time between two calls of :meth:`torques` (or :meth:`evaluate`) [s].
        floor_tolerance: the guard's swing-sole height at the floor [m] (:data:`FLOOR_TOLERANCE`).

    The state (q, dq) is gaitlib's pinned coordinates of the current stance leg (:attr:`ControllerState.stance`),
    the stance foot flat: q1 is the absolute angle of the stance shin. Not thread-safe (one work space per
    controller, evaluated in place through CasADi's buffer interface).
    """

    def __init__(self, plan: Any, robot: Any = None, *, dt: float, floor_tolerance: float = FLOOR_TOLERANCE) -> None:
        plan = plan_of(plan)
        self.steps, self.hold, params = control_steps(plan)
        if robot is not None:
            given = robot_of(robot)
            if given != params:
                raise InvalidInputError(f"the plan is for robot {params.name!r} (nq = {params.nq}), not for the robot "
                                        f"given ({given.name!r}, nq = {given.nq}): plan for that robot")
        for name, value in (("dt", dt), ("floor_tolerance", floor_tolerance)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0.0):
                raise InvalidInputError(f"PlanController.{name} must be a finite number > 0 [s or m], got {value!r}")
        self.params = params
        self.dt = float(dt)
        self.floor_tolerance = float(floor_tolerance)
        model = symbolic_model(params)
        self._swing_foot = model.swing_foot
        self._impact = impact_function(model)
        fn = controller_functions(model).runtime
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._q, self._dq, self._alpha, self._z1p, self._z1m, self._vd, self._eps = self._args
        self._u, self._y1, self._y2, self._dy2, self._tau = self._res
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))  # type: ignore[call-arg, arg-type]
        self._t = 0.0  # the controller's clock [s], advanced by dt after every evaluation
        self._t_start = 0.0  # the clock when the running step began [s]
        self._s = 0.0
        self._k = -1
        self._lifted = False
        self._set_step(0)

    # ------------------------------------------------------------------------------------------- steps
    @property
    def n_steps(self) -> int:
        """The plan's steps (N + 2; 1 for a gait); from this index on the final orbit is held."""
        return len(self.steps)

    def step_at(self, k: int) -> ControlStep:
        """What step ``k`` runs (the held final orbit from :attr:`n_steps` on)."""
        return self.steps[k] if k < len(self.steps) else self.hold

    def _set_step(self, k: int) -> None:
        self._k = k
        self._step = self.step_at(k)
        surface = self._step.surface
        self._alpha[:] = surface.alpha.ravel(order="F")  # column-major, as CasADi stores alpha
        self._z1p[0], self._z1m[0], self._eps[0] = surface.z1_plus, surface.z1_minus, self._step.epsilon
        self._t_start = self._t
        self._lifted = False
        self._tau[0] = 0.0

    def _next_step(self) -> None:
        self._set_step(self._k + 1)

    # ------------------------------------------------------------------------------------- evaluation
    def _evaluate(self, q: Any, dq: Any) -> np.ndarray:
        """(17) of the running step on (q, dq) at the clock's time; the clock is not advanced."""
        self._q[:] = q
        self._dq[:] = dq
        self._s = s = self._t - self._t_start
        self._vd[0] = float(self._step.v_d(s))
        self._eval()
        return self._u

    def evaluate(self, q: Any, dq: Any) -> np.ndarray:
        """u of (17) for the running step on the measured (q, dq), with no touch-down check; advances the clock.

        The array returned is the controller's work space (overwritten by the next call): copy it to keep it.
        The MuJoCo replays call this and :meth:`touchdown` and swap the legs of their measured state themselves.
        """
        u = self._evaluate(q, dq)
        self._t += self.dt
        return u

    def touchdown(self, contact: bool) -> bool:
        """Report the swing foot's contact measured since the last evaluation: a contact after lift-off at a phase
        past :data:`GUARD_PHASE` is the touch-down, and the next step begins (True is returned). The next state
        given must be in the new stance leg's coordinates."""
        if not contact:
            self._lifted = True
            return False
        if self._lifted and float(self._tau[0]) > GUARD_PHASE:
            self._next_step()
            return True
        return False

    def at_guard(self, q: Any) -> bool:
        """The guard (8) on the configuration of the last evaluation's phase: z1 >= z1- (tau >= 1) and the swing
        sole at the floor (at most ``floor_tolerance`` above it)."""
        if float(self._tau[0]) < 1.0:
            return False
        qf = np.concatenate([np.zeros(3), np.asarray(q, dtype=float).ravel()])
        return float(np.asarray(self._swing_foot(qf)).ravel()[1]) <= self.floor_tolerance

    def reset(self, q: Any, dq: Any) -> tuple[np.ndarray, np.ndarray]:
        """The state at touch-down, in the old stance leg's coordinates, taken to the new one's by the model's
        impact map (3)-(5): q+ = R q, dq+ = R (dq projected by the plastic impact (4)). The projection keeps what an
        impact already did: a velocity measured while the robot's own impact is under way passes through it."""
        q_plus, dq_plus = self._impact(np.asarray(q, dtype=float), np.asarray(dq, dtype=float))[:2]
        return np.asarray(q_plus, dtype=float).ravel(), np.asarray(dq_plus, dtype=float).ravel()

    def torques(self, q: Any, dq: Any, contact: bool | None = None) -> np.ndarray:
        """The joint torques u of (17) [N m] on the measured state, switching steps at touch-down.

        Args:
            q, dq: the measured pinned state in the current stance leg's coordinates (:attr:`state`.stance) [rad,
                rad/s], as measured now.
            contact: the swing foot's contact from the robot's sensors, measured now; None: no sensor, the step
                ends at the guard (8) on the state.

        At a touch-down the step switches, (q, dq) are taken to the new stance leg's coordinates by the impact map
        (:meth:`reset`) and the new step's torques on them are returned; from the next call on the state must be
        given in the new stance leg's coordinates. Returns a new array of length nq.
        """
        if contact is not None:
            if self.touchdown(contact):
                q, dq = self.reset(q, dq)
            u = self._evaluate(q, dq)
        else:
            u = self._evaluate(q, dq)
            if self.at_guard(q):
                self._next_step()
                q, dq = self.reset(q, dq)
                u = self._evaluate(q, dq)
        self._t += self.dt
        return u.copy()

    # ------------------------------------------------------------------------------------------- state
    @property
    def step(self) -> int:
        return self._k

    @property
    def tau(self) -> float:
        """The phase (16) at the last evaluation [-]."""
        return float(self._tau[0])

    @property
    def v_d(self) -> float:
        """v_d of the last evaluation [m/s]."""
        return float(self._vd[0])

    @property
    def z2(self) -> float:
        """The hip speed (12) measured at the last evaluation [m/s]."""
        return float(self._y1[0]) + float(self._vd[0])

    @property
    def lifted(self) -> bool:
        return self._lifted

    @property
    def state(self) -> ControllerState:
        """The controller's state after its last evaluation (:class:`ControllerState`)."""
        return ControllerState(step=self._k, role=self._step.role, stance=self._k % 2, time_in_step=self._s,
                               tau=self.tau, v_d=self.v_d, z2=self.z2, y1=float(self._y1[0]),
                               y2=tuple(float(x) for x in self._y2), dy2=tuple(float(x) for x in self._dy2),
                               lifted=self._lifted)
