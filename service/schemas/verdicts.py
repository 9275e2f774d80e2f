"""The schemas of MuJoCo verdicts: stored with a library's plans (``StoredVerdictPublic`` and its two parts), counted
in ``GET /v1/library`` (``ValidationSummaryPublic``), and answered by ``POST /v1/plans/validate``."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from .common import STRICT, Num, integral

__all__ = ["VerdictFiguresPublic", "PhysicalReportedPublic", "PhysicalPartPublic", "FidelityStepPublic",
           "FidelityPartPublic", "StoredVerdictPublic", "VerdictCountsPublic", "VerdictFailurePublic",
           "ValidationSummaryPublic", "ValidateRequest", "StepVerdictPublic", "VerdictTolerancesPublic",
           "VerdictPublic", "MAX_VALIDATE_STEPS"]


class VerdictFiguresPublic(BaseModel):
    """The figures of a MuJoCo verdict, replayed now (:class:`VerdictPublic`) or stored with the library
    (:class:`StoredVerdictPublic`)."""

    passed: bool = Field(description="the physical part passed: did not fall, no foot rotated beyond the stated "
                                     "angle, no slip, reached the final orbit, no torque limit exceeded (the "
                                     "fidelity part does not decide it)")
    failures: list[str] = Field(description="every reason it did not pass (the physical part's)")
    fell: bool = Field(description="the robot fell (the hip too low, or the stance foot rotated)")
    reason: str = Field(description="why the replay stopped early (empty if it walked every step)")
    steps_requested: int = Field(description="the plan's N + 2 steps and the extra final-orbit steps")
    steps_completed: int = Field(description="steps that ended in a touch-down")
    simulated_time: Num = Field(description="[s] of motion")
    wall_time: Num = Field(description="[s] of computation")
    max_effort_error: Num = Field(description="largest |effort / predicted - 1| over the completed steps (effort: "
                                              "the integral of u^T u)")
    max_duration_error: Num = Field(description="largest |duration / predicted - 1| over the completed steps [-]")
    max_z2_plus_error: Num = Field(description="largest relative error of the post-impact hip speed")
    max_stance_pitch: Num = Field(description="[rad]")
    max_slip: Num = Field(description="[m]")
    max_friction_ratio: Num = Field(description="largest |Fx| / Fy of the stance foot")
    max_zmp_ratio: Num = Field(description="largest |M| / (L/2 Fy): 1 is the toe or the heel")
    early_swing_contacts: int = Field(description="steps whose swing foot touched the floor before phase 0.5")


class PhysicalReportedPublic(BaseModel):
    """Figures reported with the physical part, not judged."""

    max_zmp_ratio: Num = Field(description="largest |M| / (L/2 Fy) after the landing windows: 1 is the toe or heel")
    zmp_edge: float
    max_landing_zmp_ratio: Num = Field(description="the same inside the landing windows (null: not stored)")
    max_friction_ratio: Num
    mu: float | None = Field(description="the floor's friction coefficient (null in a stored verdict: the "
                                         "library's robot's mu)")
    early_swing_contacts: int


class PhysicalPartPublic(BaseModel):
    """What a robot would feel: this part decides passed / failed (``gaitlib.mujoco.Verdict.physical``)."""

    passed: bool
    failures: list[str]
    fell: bool
    steps_requested: int
    steps_completed: int
    max_stance_pitch: Num = Field(description="[rad]")
    pitch_limit: float = Field(description="[rad] a foot rotated beyond this fails")
    max_slip: Num = Field(description="[m]")
    slip_limit: float = Field(description="[m]")
    final_orbit_error: Num = Field(description="relative error of the last walked step's post-impact hip speed "
                                               "against the final orbit's (null: not recorded, old format)")
    final_orbit_limit: float
    torque_limited: int | None = Field(description="control samples a motor's range clipped after the landing "
                                                   "windows (null: the replay's motors have no limits)")
    reported: PhysicalReportedPublic


class FidelityStepPublic(BaseModel):
    index: int
    role: str | None = Field(description="initial_orbit, transition or final_orbit; gait for a gait (null: not known)")
    effort_error: Num
    duration_error: Num
    z2_plus_error: Num


class FidelityPartPublic(BaseModel):
    """How well the reduced model predicted the replay, per step, against stated tolerances (reported, not
    decisive; ``gaitlib.mujoco.Verdict.fidelity``)."""

    within: bool | None = Field(description="every step within its tolerances (null: unknown, the replay raised)")
    failures: list[str] = Field(description="the figures beyond their tolerances")
    tolerances: dict[str, float] = Field(description="relative effort, duration and post-impact speed errors")
    max_effort_error: Num
    max_duration_error: Num
    max_z2_plus_error: Num
    steps: list[FidelityStepPublic] = Field(description="per completed step (empty: not recorded, old format)")


class StoredVerdictPublic(VerdictFiguresPublic):
    """The MuJoCo verdict the library stores for one of its plans (``python -m precompute --validate``;
    ``gaitlib.library.validation.StoredVerdict``), in its two parts."""

    format: str = Field(description="two-part (stored with both parts) or old (one verdict mixing them, as the "
                                    "shipped library's: both parts derived from its figures)")
    stored_passed: bool = Field(description="the passed column as stored (old format: every tolerance of the mixed "
                                            "verdict)")
    stored_failures: list[str] = Field(description="the failures column as stored")
    fidelity_within: bool | None
    final_orbit_error: Num
    torque_limited: int = Field(description="-1: the replay's motors have no limits, or not recorded")
    fidelity_failures: list[str]
    step_effort_errors: list[Num]
    step_duration_errors: list[Num]
    step_z2_plus_errors: list[Num]
    robustness_mass: Num = Field(description="largest relative error of every link's mass and inertia the plan "
                                             "survives in MuJoCo (physical part; null: not measured)")
    robustness_speed: Num = Field(description="the same for the hip speed at one impact (null: not measured)")
    physical: PhysicalPartPublic
    fidelity: FidelityPartPublic

    method: str = Field(description="ramp, same_surface, connecting, optimal, or gait (the orbit itself, v1 == v2)")
    v1: float = Field(description="[m/s]")
    v2: float = Field(description="[m/s]")
    plan_sha256: str = Field(description="SHA-256 of the plan replayed: its robot and each step's role, surface, "
                             "v_d profile and epsilon (the replay's inputs, as the library stores them)")
    error: str = Field(description="the error the replay raised (empty if it did not)")


class VerdictCountsPublic(BaseModel):
    validated: int
    passed: int = Field(description="the physical part passed")
    fidelity_within: int = Field(default=0, description="every step's effort, duration and post-impact speed within "
                                                        "their tolerances")


class VerdictFailurePublic(BaseModel):
    method: str
    v1: float
    v2: float
    reason: str = Field(description="the first failure, or the error the replay raised")


class ValidationSummaryPublic(BaseModel):
    """How many of the library's plans were replayed in MuJoCo and passed."""

    validated: int = Field(description="plans replayed (the gaits, and the plans the library answers at its N)")
    passed: int
    failed: int
    errors: int = Field(description="replays that raised (stored with their error; counted as failed)")
    extra_steps: int = Field(description="steps of the final orbit walked after each plan's N + 2")
    digest: str = Field(description="how a verdict names its plan (plan_sha256): replay_inputs (the robot and each "
                        "step's role, surface, v_d profile, epsilon) or plan (legacy: the whole plan with its "
                        "predictions)")
    format: str = Field(default="old", description="two-part, or old (both parts derived from the figures stored)")
    fidelity_within: int = Field(default=0, description="verdicts whose fidelity part is within its tolerances")
    stored_passed: int = Field(default=0, description="verdicts whose stored passed column is true (old format: "
                                                      "the mixed verdict's)")
    by_method: dict[str, VerdictCountsPublic]
    failures: list[VerdictFailurePublic] = Field(description="the first failures (physical part), briefly")


# --------------------------------------------------------------------------------------------- validation
MAX_VALIDATE_STEPS = 20  # steps of the final orbit a validation may add after the plan


class ValidateRequest(BaseModel):
    """A plan to walk in MuJoCo, and how many steps of its final orbit to walk after it."""

    model_config = ConfigDict(**STRICT, json_schema_extra={"examples": [
        {"plan": {"v1": 0.28, "v2": 0.3, "method": "same_surface", "steps": ["..."]}, "steps": 4}]})

    plan: dict[str, Any] = Field(description="a plan: the body of a /v1/plans response, or "
                                             "TransitionPlan.to_dict(); for the library's robot parameters")
    steps: Annotated[int, Field(ge=0, le=MAX_VALIDATE_STEPS), BeforeValidator(integral), Field(
        description="steps of the final orbit walked after the plan's own N + 2 (to see it land on the orbit)")] = 4

    @model_validator(mode="before")
    @classmethod
    def _plan_under_plan(cls, data: Any) -> Any:
        """A bare plan as the body is the likeliest mistake: say how to send it."""
        if isinstance(data, dict) and "plan" not in data and "v1" in data and isinstance(data.get("steps"), list):
            raise ValueError('the body is {"plan": <the plan>, "steps": <extra steps>}: send the plan under '
                             '"plan", not as the body itself')
        return data


class StepVerdictPublic(BaseModel):
    """One replayed step against the reduced model's prediction (``gaitlib.mujoco.StepVerdict``)."""

    index: int
    role: str = Field(description="initial_orbit, transition or final_orbit")
    completed: bool = Field(description="the swing foot touched down (after phase 0.5)")
    duration: Num = Field(description="touch-down to touch-down [s]")
    duration_predicted: Num = Field(description="[s]")
    effort: Num = Field(description="integral of u^T u [N^2 m^2 s]")
    effort_predicted: Num
    z2_plus: Num = Field(description="hip speed just after the impact starting the step [m/s]")
    z2_plus_predicted: Num
    z2_minus: Num = Field(description="hip speed just before touch-down [m/s]")
    z2_minus_predicted: Num
    max_stance_pitch: Num = Field(description="largest |pitch| of the stance foot [rad]")
    stance_slip: Num = Field(description="largest horizontal travel of the stance sole after the impact [m]")
    early_swing_contact: bool = Field(description="the swing foot touched the floor before phase 0.5")
    touchdown_phase: Num = Field(description="the phase (16) at touch-down (1 on the model)")
    max_friction_ratio: Num = Field(description="largest |Fx| / Fy on the stance foot (<= mu)")
    max_zmp_ratio: Num = Field(description="largest distance of the centre of pressure from the sole's middle, "
                                           "over half the foot length (at 1 the foot rotates)")
    landing_zmp_ratio: Num = Field(description="the same ratio while the landing settles (the replay's impact window, "
                                               "20 ms): reported, not judged; null in verdicts stored before it "
                                               "was measured")


class VerdictTolerancesPublic(BaseModel):
    """What a replay must achieve to pass (``gaitlib.mujoco.VerdictTolerances``)."""

    effort: float
    duration: float
    z2_plus: float
    pitch: float = Field(description="[rad]")
    slip: float = Field(description="[m]")
    min_normal_force_fraction: float
    zmp_edge: float
    final_orbit: float = Field(default=0.05, description="relative post-impact speed error of the last step")


class VerdictPublic(VerdictFiguresPublic):
    """What a closed-loop MuJoCo replay of a plan says (``gaitlib.mujoco.Verdict.to_dict()``; ``Verdict.from_dict``
    reads it back). A replay that falls is a verdict with ``fell`` true, not an error."""

    summary: str = Field(description="one line: passed, or the failures, with the headline numbers")
    mu: float = Field(description="friction coefficient of the floor")
    tolerances: VerdictTolerancesPublic
    torque_limited: int | None = Field(default=None, description="control samples a motor's range clipped")
    physical: PhysicalPartPublic
    fidelity: FidelityPartPublic
    steps: list[StepVerdictPublic]

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "passed": True, "summary": "passed (9/9 steps, effort error <= 1.22%, pitch <= 5.57e-04 rad, friction "
                                   "ratio <= 0.202)",
        "failures": [], "fell": False, "reason": "", "steps_requested": 9, "steps_completed": 9,
        "simulated_time": 7.41, "wall_time": 1.5, "mu": 0.6, "max_effort_error": 0.0122,
        "max_duration_error": 0.004, "max_z2_plus_error": 0.01, "max_stance_pitch": 5.6e-4, "max_slip": 1e-5,
        "max_friction_ratio": 0.202, "max_zmp_ratio": 0.6, "early_swing_contacts": 0,
        "tolerances": {"effort": 0.05, "duration": 0.05, "z2_plus": 0.05, "pitch": 0.01, "slip": 0.001,
                       "min_normal_force_fraction": 0.05, "zmp_edge": 0.999},
        "steps": []}]})
