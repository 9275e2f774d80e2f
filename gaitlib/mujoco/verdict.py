"""What a MuJoCo replay says about a gait or a plan: per-step measurements against the reduced model's prediction.

A :class:`Verdict` is in two parts, each against named :class:`VerdictTolerances`:

- **physical** (:meth:`Verdict.physical_failures`, :attr:`Verdict.physical`): what a robot would feel. The robot
  fell; a foot rotated beyond ``pitch`` [rad]; the stance foot slipped more than ``slip`` [m]; it never reached the
  final orbit (it did not walk every step asked for, or its last post-impact hip speed is more than
  ``final_orbit`` off the orbit's); a motor's torque limit was exceeded (an own MJCF's control range clipped the
  command after a landing window). This part alone decides :attr:`Verdict.passed`.
- **fidelity** (:meth:`Verdict.fidelity_failures`, :attr:`Verdict.fidelity`): how well the reduced model predicted
  the replay, per step: effort (the integral of u^T u), duration and post-impact hip speed, each as a relative
  error against ``effort``, ``duration``, ``z2_plus``. Reported as figures against these tolerances; a plan off by
  6% in one step's effort still walks.

The centre of pressure at the toe or the heel (``zmp_edge``), the friction ratio against mu and early swing-foot
contacts are reported with the physical part but do not decide it: the foot's rotation and slip are what they lead
to, and those are judged. Verdicts round-trip through plain dicts (for JSON, the service and the library).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from ..errors import InvalidInputError

__all__ = ["VerdictTolerances", "StepVerdict", "Verdict"]


@dataclass(frozen=True)
class VerdictTolerances:
    """What a replay must achieve to pass.

    Attributes:
        effort: largest relative error of a step's integral of u^T u against the prediction [-].
        duration: largest relative error of a step's duration [-].
        z2_plus: largest relative error of the post-impact hip speed [-].
        pitch: largest stance-foot pitch [rad] (the model's stance foot is flat).
        slip: largest horizontal travel of the stance sole after the impact window [m].
        min_normal_force_fraction: the friction ratio |Fx| / Fy is measured while the stance foot carries at
            least this fraction of the weight [-] (lift-off makes it 0 / 0).
        zmp_edge: a centre of pressure this far out (a fraction of L/2) is at the toe or the heel [-]. MuJoCo's
            centre of pressure cannot leave the foot, so a foot that starts to rotate shows a ratio of 1 up to
            rounding, never more. Reported, not judged (the foot's pitch is).
        final_orbit: largest relative error of the last walked step's post-impact hip speed against the final
            orbit's [-] (physical: beyond it the robot never reached the orbit).

    effort, duration and z2_plus are the fidelity part's tolerances; pitch, slip and final_orbit the physical part's.
    """

    effort: float = 0.05
    duration: float = 0.05
    z2_plus: float = 0.05
    pitch: float = 1e-2
    slip: float = 1e-3
    min_normal_force_fraction: float = 0.05
    zmp_edge: float = 0.999
    final_orbit: float = 0.05

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise InvalidInputError(f"VerdictTolerances.{f.name} must be a finite number > 0, got {value!r}")

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def _rel(measured: float, predicted: float) -> float:
    return abs(measured - predicted) / abs(predicted) if predicted else math.inf


@dataclass(frozen=True)
class StepVerdict:
    """One replayed step against its prediction.

    Attributes:
        index, role: step number and its role in the plan ("gait", "initial_orbit", "transition", "final_orbit").
        completed: the swing foot touched down (after phase 0.5).
        duration, duration_predicted: touch-down to touch-down [s].
        effort, effort_predicted: integral of u^T u [N^2 m^2 s].
        z2_plus, z2_plus_predicted: hip speed just after the step's starting impact [m/s] (the measured one
            back-extrapolated from the end of the impact window by (O1); step 0 starts on the prediction).
        z2_minus, z2_minus_predicted: hip speed just before touch-down [m/s].
        max_stance_pitch: largest |th0| of the stance foot [rad].
        stance_slip: largest horizontal travel of the stance sole after the impact window [m].
        early_swing_contact: the swing foot touched the floor after lifting off and before phase 0.5.
        touchdown_phase: the phase (16) at touch-down (1 on the model) [-].
        max_friction_ratio: largest |Fx| / Fy on the stance foot after the impact window [-] (<= mu, (D4)).
        max_zmp_ratio: largest |moment| / (L/2 Fy), the centre of pressure's distance from the sole mid-point
            over half the foot length, after the impact window [-] (<= 1, (D5); at 1 the foot rotates).
        landing_zmp_ratio: the same ratio inside the impact window, while the landing settles [-]: reported,
            not judged (the rigid impact (4) predicts no centre of pressure there; NaN in verdicts stored
            before it was measured).
    """

    index: int
    role: str
    completed: bool
    duration: float
    duration_predicted: float
    effort: float
    effort_predicted: float
    z2_plus: float
    z2_plus_predicted: float
    z2_minus: float
    z2_minus_predicted: float
    max_stance_pitch: float
    stance_slip: float
    early_swing_contact: bool
    touchdown_phase: float
    max_friction_ratio: float
    max_zmp_ratio: float
    landing_zmp_ratio: float = math.nan

    @property
    def effort_error(self) -> float:
        """|effort / predicted - 1| [-]."""
        return _rel(self.effort, self.effort_predicted)

    @property
    def duration_error(self) -> float:
        return _rel(self.duration, self.duration_predicted)

    @property
    def z2_plus_error(self) -> float:
        return _rel(self.z2_plus, self.z2_plus_predicted)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StepVerdict:
        return cls(**d)


@dataclass(frozen=True)
class Verdict:
    """The outcome of a MuJoCo replay.

    Attributes:
        steps_requested: steps the replay was asked to walk.
        steps: one :class:`StepVerdict` per step started.
        fell: the robot fell (hip too low, or the stance foot rotated, see ``reason``).
        reason: why the replay stopped early ("" if it walked every step).
        simulated_time, wall_time: seconds of motion and of computation [s].
        mu: the friction coefficient of the floor [-].
        tolerances: what the two parts are judged against.
        torque_limited: control samples at which a motor's range clipped the command, after each landing window
            (an own MJCF's motors, :func:`gaitlib.mujoco.own_mjcf.replay_mjcf`); None when the motors have no
            limits (the MJCF regenerated from the robot).
    """

    steps_requested: int
    steps: tuple[StepVerdict, ...]
    fell: bool
    reason: str
    simulated_time: float
    wall_time: float
    mu: float
    tolerances: VerdictTolerances = field(default_factory=VerdictTolerances)
    torque_limited: int | None = None  # control samples clipped by a motor's range after a landing window (None:
    # the replay's motors have no limits, as the regenerated MJCF's)

    @property
    def completed(self) -> tuple[StepVerdict, ...]:
        return tuple(s for s in self.steps if s.completed)

    @property
    def steps_completed(self) -> int:
        return len(self.completed)

    def _max(self, attr: str, steps: tuple[StepVerdict, ...] | None = None) -> float:
        values = [float(getattr(s, attr)) for s in (self.completed if steps is None else steps)]
        values = [v for v in values if not math.isnan(v)]
        return max(values) if values else math.nan

    @property
    def max_effort_error(self) -> float:
        return self._max("effort_error")

    @property
    def max_duration_error(self) -> float:
        return self._max("duration_error")

    @property
    def max_z2_plus_error(self) -> float:
        return self._max("z2_plus_error")

    @property
    def max_stance_pitch(self) -> float:
        """Over every step started, the last (unfinished) one included [rad]."""
        return self._max("max_stance_pitch", self.steps)

    @property
    def max_slip(self) -> float:
        return self._max("stance_slip", self.steps)

    @property
    def max_friction_ratio(self) -> float:
        return self._max("max_friction_ratio", self.steps)

    @property
    def max_zmp_ratio(self) -> float:
        return self._max("max_zmp_ratio", self.steps)

    @property
    def max_landing_zmp_ratio(self) -> float:
        """Inside the impact windows (reported, not judged; see :attr:`StepVerdict.landing_zmp_ratio`)."""
        return self._max("landing_zmp_ratio", self.steps)

    @property
    def early_swing_contacts(self) -> int:
        return sum(1 for s in self.steps if s.early_swing_contact)

    @property
    def real_time_factor(self) -> float:
        """Seconds of motion per second of computation [-]."""
        return self.simulated_time / self.wall_time if self.wall_time > 0.0 else math.inf

    @property
    def final_orbit_error(self) -> float:
        """Relative error of the last completed step's post-impact hip speed against its prediction (the final
        orbit's, once a plan has been walked) [-]; NaN if no step was completed."""
        done = self.completed
        return done[-1].z2_plus_error if done else math.nan

    def physical_failures(self) -> list[str]:
        """What a robot would feel, each a reason the replay does not pass (see the module's text); empty if it
        passes."""
        tol = self.tolerances
        out = []
        if self.fell or self.steps_completed < self.steps_requested:
            out.append(self.reason or f"walked {self.steps_completed} of {self.steps_requested} steps")
        checks = (("a foot rotated beyond the stated angle: stance-foot pitch [rad]", self.max_stance_pitch,
                   tol.pitch),
                  ("the stance foot slipped [m]", self.max_slip, tol.slip),
                  ("never reached the final orbit: relative error of its post-impact speed", self.final_orbit_error,
                   tol.final_orbit))
        for what, value, limit in checks:
            if value > limit:
                out.append(f"{what} {value:.4g} > {limit:.4g}")
        if self.torque_limited:
            out.append(f"a torque limit exceeded: the command clipped at {self.torque_limited} control samples")
        return out

    def fidelity_failures(self) -> list[str]:
        """Every step whose effort, duration or post-impact speed is further from the prediction than its tolerance
        (reported; it does not decide :attr:`passed`)."""
        tol = self.tolerances
        out = []
        for s in self.completed:
            for what, value, limit in (("effort", s.effort_error, tol.effort),
                                       ("duration", s.duration_error, tol.duration),
                                       ("post-impact speed", s.z2_plus_error, tol.z2_plus)):
                if value > limit:
                    out.append(f"step {s.index} ({s.role}): relative {what} error {value:.4g} > {limit:.4g}")
        return out

    def failures(self) -> list[str]:
        """Every reason the replay does not pass: :meth:`physical_failures` (the fidelity part is reported apart,
        :meth:`fidelity_failures`)."""
        return self.physical_failures()

    @property
    def passed(self) -> bool:
        """The physical part passes: the robot walked (the fidelity part does not decide it)."""
        return not self.physical_failures()

    @property
    def fidelity_within(self) -> bool:
        """Every completed step's effort, duration and post-impact speed within their tolerances."""
        return not self.fidelity_failures()

    @property
    def physical(self) -> dict[str, Any]:
        """The physical part as plain data: passed, the reasons it did not, each judged figure with its limit, and
        the figures reported beside them (not judged)."""
        tol = self.tolerances
        return {"passed": self.passed, "failures": self.physical_failures(), "fell": self.fell,
                "steps_requested": self.steps_requested, "steps_completed": self.steps_completed,
                "max_stance_pitch": self.max_stance_pitch, "pitch_limit": tol.pitch,
                "max_slip": self.max_slip, "slip_limit": tol.slip,
                "final_orbit_error": self.final_orbit_error, "final_orbit_limit": tol.final_orbit,
                "torque_limited": self.torque_limited,
                "reported": {"max_zmp_ratio": self.max_zmp_ratio, "zmp_edge": tol.zmp_edge,
                             "max_landing_zmp_ratio": self.max_landing_zmp_ratio,
                             "max_friction_ratio": self.max_friction_ratio, "mu": self.mu,
                             "early_swing_contacts": self.early_swing_contacts}}

    @property
    def fidelity(self) -> dict[str, Any]:
        """The fidelity part as plain data: per completed step its relative errors, their maxima, the tolerances and
        the steps beyond them."""
        tol = self.tolerances
        return {"within": self.fidelity_within, "failures": self.fidelity_failures(),
                "tolerances": {"effort": tol.effort, "duration": tol.duration, "z2_plus": tol.z2_plus},
                "max_effort_error": self.max_effort_error, "max_duration_error": self.max_duration_error,
                "max_z2_plus_error": self.max_z2_plus_error,
                "steps": [{"index": s.index, "role": s.role, "effort_error": s.effort_error,
                           "duration_error": s.duration_error, "z2_plus_error": s.z2_plus_error}
                          for s in self.completed]}

    def summary(self) -> str:
        """One line: passed or the physical failures, with the headline numbers and the fidelity part."""
        head = (f"{self.steps_completed}/{self.steps_requested} steps, effort error <= {self.max_effort_error:.2%}, "
                f"pitch <= {self.max_stance_pitch:.2e} rad, friction ratio <= {self.max_friction_ratio:.3f}")
        fid = self.fidelity_failures()
        fidelity = "fidelity within its tolerances" if not fid else f"fidelity: {len(fid)} figure(s) beyond"
        return (f"passed ({head}; {fidelity})" if self.passed
                else f"failed: {'; '.join(self.failures())} ({head}; {fidelity})")

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready), with the derived figures and ``passed`` for readers."""
        return {"steps_requested": self.steps_requested, "steps_completed": self.steps_completed,
                "fell": self.fell, "reason": self.reason, "passed": self.passed, "failures": self.failures(),
                "simulated_time": self.simulated_time, "wall_time": self.wall_time, "mu": self.mu,
                "max_effort_error": self.max_effort_error, "max_duration_error": self.max_duration_error,
                "max_z2_plus_error": self.max_z2_plus_error, "max_stance_pitch": self.max_stance_pitch,
                "max_slip": self.max_slip, "max_friction_ratio": self.max_friction_ratio,
                "max_zmp_ratio": self.max_zmp_ratio,
                "early_swing_contacts": self.early_swing_contacts, "tolerances": self.tolerances.to_dict(),
                "torque_limited": self.torque_limited, "physical": self.physical, "fidelity": self.fidelity,
                "steps": [s.to_dict() for s in self.steps]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Verdict:
        """Inverse of :meth:`to_dict` (derived figures are recomputed, not read)."""
        return cls(steps_requested=int(d["steps_requested"]),
                   steps=tuple(StepVerdict.from_dict(s) for s in d["steps"]), fell=bool(d["fell"]),
                   reason=str(d["reason"]), simulated_time=float(d["simulated_time"]),
                   wall_time=float(d["wall_time"]), mu=float(d["mu"]),
                   tolerances=VerdictTolerances(**d.get("tolerances", {})),
                   torque_limited=None if d.get("torque_limited") is None else int(d["torque_limited"]))
