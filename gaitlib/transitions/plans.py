"""Transition plans as data: the steps of a plan (:class:`PlanStep`), the plan (:class:`TransitionPlan`) with its
J2 (31), and the seed's improvement percentages. How a plan runs is :mod:`gaitlib.transitions.running`; how one step
is evaluated on its surface, :mod:`gaitlib.transitions.evaluation`.

A plan is an ordered list of steps. Each step names its surface (alpha or beta with z1+, z1-), its speed
profile v_d (a :class:`~gaitlib.hzd.profiles.SpeedProfile`), epsilon, and the predictions: entry and exit hip
velocity, duration, step length and the integral of u^T u. The first step is one step of the initial
orbit, the last one step of the final orbit, and the N in between are the transition.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from ..hzd.profiles import SpeedProfile
from ..hzd.surface import Surface
from ..optimization.certify import Refinement
from ..parameters import BipedParams

__all__ = ["J2_of", "PlanStep", "TransitionPlan", "improvement"]


@dataclass(frozen=True)
class PlanStep:
    """One step of a plan: the controller's parameters and what the reduced model predicts for it.

    Attributes:
        role: "initial_orbit", "transition" or "final_orbit".
        surface: the surface (alpha or beta) with z1+, z1-.
        profile: v_d(t) on the step.
        epsilon: gain of (17) [1/s].
        z2_plus, z2_minus: predicted entry / exit hip velocity [m/s].
        duration: predicted step duration [s].
        effort: predicted integral of u^T u.
    """

    role: str
    surface: Surface
    profile: SpeedProfile
    epsilon: float
    z2_plus: float
    z2_minus: float
    duration: float
    effort: float
    step_length: float  # [m] where the swing sole lands (d of (31)), from the impact geometry

    def to_dict(self) -> dict[str, Any]:
        return {"role": self.role, "surface": self.surface.to_dict(), "profile": self.profile.to_dict(),
                "epsilon": self.epsilon, "z2_plus": self.z2_plus, "z2_minus": self.z2_minus,
                "duration": self.duration, "step_length": self.step_length, "effort": self.effort}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlanStep:
        return cls(role=d["role"], surface=Surface.from_dict(d["surface"]),
                   profile=SpeedProfile.from_dict(d["profile"]), epsilon=float(d["epsilon"]),
                   z2_plus=float(d["z2_plus"]), z2_minus=float(d["z2_minus"]), duration=float(d["duration"]),
                   effort=float(d["effort"]), step_length=float(d["step_length"]))


@dataclass(frozen=True)
class TransitionPlan:
    """A transition from v1 to v2 in N steps, with one step of each orbit around it, and its J2 (31).

    Attributes:
        v1, v2: initial and final speeds [m/s].
        method: "ramp", "same_surface", "connecting" or "optimal".
        steps: the N + 2 steps, as they run.
        J2: (31) over all the steps [-].
        final_orbit_residual: |z2+ after the last transition impact - z2+ of the final orbit| [m/s].
        intermediate_speeds: the orbits the transition passes through (connecting chains).
        status: solver status of every solve that produced the plan.
        violations: constraints violated on the fine grid (empty for a good plan).
        warnings: anything the user should know (e.g. a chain other than the default).
        from_state: a re-plan's origin (None for a plan from the initial orbit): its steps are the plan's steps
            from ``from_state["step"]`` on, run from the measured ``z2_plus``.
    """

    v1: float
    v2: float
    method: str
    steps: tuple[PlanStep, ...]
    J2: float
    final_orbit_residual: float
    intermediate_speeds: tuple[float, ...] = ()
    status: dict[str, str] = field(default_factory=dict)
    violations: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    v_f: float | None = None
    chain: str = ""  # connecting plans: "equal" (equally spaced intermediates) or "best" (least J2 on a grid);
    # optimal plans: the start the kept solve came from
    params: BipedParams = field(default_factory=BipedParams)
    envelope: tuple[float, float] | None = None  # optimal plans: the speed envelope [lo, hi] [m/s] it kept to
    # a solve certified between the nodes: what the exchange loop did (gaitlib.optimization.certify); None when the
    # loop never ran (the judge passed at once, or the plan was read or composed)
    refinement: Refinement | None = None
    from_state: dict[str, float] | None = None  # a re-plan: the measured state it starts from

    @property
    def n_transition_steps(self) -> int:
        return sum(1 for s in self.steps if s.role == "transition")

    @property
    def distance(self) -> float:
        """d_total of (31) [m]."""
        return float(sum(s.step_length for s in self.steps))

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.steps))

    @property
    def ok(self) -> bool:
        """No constraint violated, and every part a solver success or "ok" (a part nothing was solved for:
        the ramp, a chain's orbit step)."""
        return not self.violations and all(v in ("Solve_Succeeded", "ok") for v in self.status.values())

    def to_dict(self) -> dict[str, Any]:
        return {"v1": self.v1, "v2": self.v2, "method": self.method, "J2": self.J2,
                "final_orbit_residual": self.final_orbit_residual,
                "intermediate_speeds": list(self.intermediate_speeds), "status": dict(self.status),
                "violations": dict(self.violations), "warnings": list(self.warnings), "v_f": self.v_f,
                "chain": self.chain, "envelope": list(self.envelope) if self.envelope else None,
                "params": self.params.to_dict(), "steps": [s.to_dict() for s in self.steps],
                "from_state": dict(self.from_state) if self.from_state is not None else None,
                "distance": self.distance, "duration": self.duration,
                **({"refinement": self.refinement.to_dict()} if self.refinement is not None else {})}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TransitionPlan:
        return cls(v1=float(d["v1"]), v2=float(d["v2"]), method=d["method"],
                   steps=tuple(PlanStep.from_dict(s) for s in d["steps"]), J2=float(d["J2"]),
                   final_orbit_residual=float(d["final_orbit_residual"]),
                   intermediate_speeds=tuple(float(v) for v in d.get("intermediate_speeds", ())),
                   status=dict(d.get("status", {})), violations=dict(d.get("violations", {})),
                   warnings=tuple(d.get("warnings", ())), v_f=d.get("v_f"), chain=d.get("chain", ""),
                   envelope=(float(d["envelope"][0]), float(d["envelope"][1])) if d.get("envelope") else None,
                   params=BipedParams.from_dict(d["params"]) if "params" in d else BipedParams(),
                   refinement=Refinement.from_dict(d["refinement"]) if d.get("refinement") else None,
                   from_state=dict(d["from_state"]) if d.get("from_state") else None)

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> TransitionPlan:
        return cls.from_dict(json.loads(text))


def J2_of(steps: list[PlanStep], params: BipedParams) -> float:
    """(31): total effort over m g d_total."""
    return float(sum(s.effort for s in steps) / (params.total_mass * params.g * sum(s.step_length for s in steps)))


def improvement(J_before: float, J_after: float) -> float:
    """The seed's performance improvement (J_before - J_after) / J_before * 100 [%]."""
    return (J_before - J_after) / J_before * 100.0
