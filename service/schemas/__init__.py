"""The HTTP boundary's data: one schema family per resource (``*Request`` in, ``*Public`` out).

pydantic lives here and nowhere in gaitlib. Responses carry plain floats and lists, never numpy values;
a number that is not finite (a failed solve can leave one) is sent as ``null``, which JSON can carry and
the schemas below allow where it can happen.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, JsonValue, field_validator

from gaitlib.limits import Chain, Method
from gaitlib.transitions.optimal import Envelope

from .common import (
    ENVELOPE_RULE,
    STRICT,
    Alpha,
    Num,
    RequestEnvelope,
    RequestSpeed,
    RequestSteps,
    plain,
)
from .verdicts import (
    MAX_VALIDATE_STEPS,
    FidelityPartPublic,
    FidelityStepPublic,
    PhysicalPartPublic,
    PhysicalReportedPublic,
    StepVerdictPublic,
    StoredVerdictPublic,
    ValidateRequest,
    ValidationSummaryPublic,
    VerdictPublic,
    VerdictTolerancesPublic,
)

__all__ = [
    "Method",
    "Chain",
    "ErrorPublic",
    "FieldErrorPublic",
    "HealthPublic",
    "ReadyPublic",
    "CacheStatusPublic",
    "SolverProcessPublic",
    "MethodSupportPublic",
    "LibraryPublic",
    "StoredVerdictPublic",
    "PhysicalPartPublic",
    "PhysicalReportedPublic",
    "FidelityPartPublic",
    "FidelityStepPublic",
    "RefinementPublic",
    "ValidationSummaryPublic",
    "GaitPublic",
    "PlanRequest",
    "FromStateRequest",
    "ReplanOriginPublic",
    "CompareRequest",
    "SurfacePublic",
    "ProfilePublic",
    "PlanStepPublic",
    "PlanPublic",
    "PLAN_SCHEMA_VERSION",
    "MethodComparisonPublic",
    "ComparePublic",
    "ValidateRequest",
    "StepVerdictPublic",
    "VerdictTolerancesPublic",
    "VerdictPublic",
    "MAX_VALIDATE_STEPS",
    "ENVELOPE_RULE",
    "plain",
]
# ------------------------------------------------------------------------------------------------- errors
class FieldErrorPublic(BaseModel):
    """One rejected field of a request."""

    field: str = Field(description="where: 'v1', 'steps', 'body', 'speed', ...")
    message: str
    input: JsonValue = Field(default=None, description="the value given as JSON ('NaN', 'Infinity'); null: none")


class ErrorPublic(BaseModel):
    """Every 4xx/5xx answer: a message a person can act on, and the fields at fault if any."""

    detail: str
    errors: list[FieldErrorPublic] = Field(default_factory=list)

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "detail": "v1 must be in [0.15, 0.3] m/s (the library's speed range), got 0.5",
        "errors": [{"field": "v1", "message": "must be in [0.15, 0.3] m/s (the library's speed range)",
                    "input": 0.5}]}]})


# ------------------------------------------------------------------------------------------------- health
class HealthPublic(BaseModel):
    """Liveness: the process answers."""

    status: Literal["ok"] = "ok"
    version: str = Field(description="gaitlib version of the service")

    model_config = ConfigDict(json_schema_extra={"examples": [{"status": "ok", "version": "0.3.0"}]})


class CacheStatusPublic(BaseModel):
    """The plan cache of this worker process."""

    entries: int
    capacity: int
    hits: int = Field(description="plan requests answered from the cache since the start")
    misses: int = Field(description="plan requests that were composed or solved (not in the cache) since the start")


class SolverProcessPublic(BaseModel):
    """The solvers one solver process holds ((29) and optimal), as of its last answer."""

    pid: int
    built: int = Field(description="solvers held now, of both kinds (at most capacity of each)")
    capacity: int = Field(description="the solver cache's size per kind, (29) and optimal (GAITLIB_SOLVER_CACHE)")
    builds: int = Field(description="solvers built since the process started (a rebuild after eviction counts)")
    steps: list[int] = Field(description="the N of the (29) solvers held, least recently used first")
    optimal_steps: list[int] = Field(description="the N of the optimal-transition solvers held, least recently "
                                                 "used first")


class ReadyPublic(BaseModel):
    """Readiness: the library is loaded and verified, and the version served is still on disk as verified."""

    ready: bool
    reason: str | None = Field(default=None, description="why it is not ready (null when it is): the served version "
                                                         "is gone or was changed on disk")
    library_version: str
    speeds: int = Field(description="grid speeds in the library")
    cache: CacheStatusPublic
    solvers: list[SolverProcessPublic] = Field(
        description="per solver process that has answered since it started: its built solvers")

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "ready": True, "library_version": "20260101T000000000000Z-7e081b84c7fea6b4", "speeds": 16,
        "cache": {"entries": 127, "capacity": 4096, "hits": 120, "misses": 127},
        "solvers": [{"pid": 4242, "built": 2, "capacity": 2, "builds": 3, "steps": [3, 5],
                     "optimal_steps": []}]}]})


# ------------------------------------------------------------------------------------------------ library
class MethodSupportPublic(BaseModel):
    """What one planning method answers from the library and what it solves on demand."""

    method: Method
    controller: str = Field(description="the seed's name for it (u1, u2, u3)")
    description: str
    library_speeds: list[float] = Field(description="speeds answered from the library (v1 and v2 both among them)")
    library_steps: list[int] = Field(description="numbers of transition steps answered from the library")
    on_demand: bool = Field(description="whether other speeds / step counts are solved on demand")
    on_demand_speeds: str = Field(description="which requests are solved on demand, or why they are refused")


class RobotPublic(BaseModel):
    """One robot the service serves, with its library."""

    name: str = Field(description="the robot's name (BipedParams.name): the `robot` of a request")
    default: bool = Field(description="requests without `robot` plan for it (when it is the only one)")
    nq: int = Field(description="pinned coordinates = actuators: 5 without a torso, 6 with one")
    torso: bool
    outputs: int = Field(description="rows of alpha (15)")
    total_mass: float = Field(description="[kg]")
    torque_limits: dict[str, float | None] = Field(description="per joint kind (hip, knee, ankle) [N m]; null: none")
    library_version: str
    speed_range: list[float] = Field(description="[lo, hi] of its library's grid [m/s]")


class RobotsPublic(BaseModel):
    """Every robot the service serves."""

    robots: list[RobotPublic]


class LibraryPublic(BaseModel):
    """The loaded orbit library: what it was made for, what it holds, what each method supports."""

    version: str = Field(description="the published version's id")
    created: str | None
    code_version: str | None
    schema_version: int | None
    counts: dict[str, int]
    speeds: list[float] = Field(description="the speed grid [m/s]")
    speed_range: Annotated[list[float], Field(min_length=2, max_length=2)] = Field(
        description="[lowest, highest] speed accepted [m/s]")
    max_jump: float = Field(description="connecting surfaces are stored for grid pairs at most this far apart [m/s]")
    v_f: float = Field(description="the surface PZ_alpha(v_f) carrying ramp and same-surface plans [m/s]")
    steps: int = Field(description="N of the stored same-surface profiles")
    max_steps: int = Field(description="the most transition steps a request may ask for")
    params: dict[str, Any] = Field(description="robot parameters")
    settings: dict[str, Any] = Field(description="problem settings of (26)")
    options: dict[str, Any] = Field(description="solver options the library was made with")
    gait_status: dict[str, str] = Field(description="solver status of (26) at every grid speed")
    methods: list[MethodSupportPublic]
    validation: ValidationSummaryPublic | None = Field(
        default=None, description="the library's plans replayed in MuJoCo (null: built without --validate)")

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "version": "20260101T000000000000Z-7e081b84c7fea6b4", "created": "2026-01-01T00:00:00+00:00",
        "code_version": "0.1.0", "schema_version": 1,
        "counts": {"gaits": 3, "connections": 4, "same_surface": 6}, "speeds": [0.28, 0.29, 0.3],
        "speed_range": [0.28, 0.3], "max_jump": 0.01, "v_f": 0.3, "steps": 3, "max_steps": 10,
        "params": {"name": "default", "g": 9.81, "mu": 0.6}, "settings": {"epsilon": 8.0, "clearance": 0.02},
        "options": {"linear_solver": "mumps"},
        "gait_status": {"0.28": "Solve_Succeeded", "0.29": "Solve_Succeeded", "0.3": "Solve_Succeeded"},
        "methods": [{"method": "ramp", "controller": "u1", "description": "v_d ramps linearly on PZ_alpha(v_f)",
                     "library_speeds": [0.28, 0.29, 0.3], "library_steps": list(range(1, 11)), "on_demand": True,
                     "on_demand_speeds": "any speed in [0.28, 0.3] m/s off the grid"}]}]})


class GaitPublic(BaseModel):
    """The optimal gait alpha(v) of (26) at one grid speed, as stored."""

    speed: float = Field(description="[m/s]")
    alpha: Alpha
    z1_plus: float = Field(description="hip x at the start of the step [m]")
    z1_minus: float = Field(description="hip x at the end of the step [m]")
    z2_plus: Num = Field(description="hip velocity after impact on the orbit [m/s]")
    period: Num = Field(description="step duration on the orbit [s]")
    step_length: float = Field(description="[m]")
    J1: Num = Field(description="the cost (25) of the orbit")
    multiplier: Num = Field(description="stability multiplier of the step-to-step map of z2 (|.| < 1: stable)")
    status: str = Field(description="solver status of (26)")
    iterations: int
    margins: dict[str, Num] = Field(description="smallest constraint margins on the fine grid")

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "speed": 0.29, "alpha": [[0.0] * 7] * 4, "z1_plus": -0.125, "z1_minus": 0.075, "z2_plus": 0.22,
        "period": 0.72, "step_length": 0.2, "J1": 1.26, "multiplier": 0.002, "status": "Solve_Succeeded",
        "iterations": 40, "margins": {"clearance": 0.0}}]})


# -------------------------------------------------------------------------------------------------- plans


class FromStateRequest(BaseModel):
    """The state measured just after the impact that begins transition step ``step`` of the plan asked for: the hip
    speed z2+, or the whole post-impact pinned state (q, dq), projected onto the step's surface."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"step": 2, "z2_plus": 0.27},
                                                                              {"step": 2, "q": [0.0] * 5,
                                                                               "dq": [0.0] * 5}]})

    step: Annotated[int, Field(strict=True, description="the plan step the measured impact begins, counted as the "
                                                        "runtime controller counts them (0 the initial-orbit step): "
                                                        "a transition step, 1..N")]
    z2_plus: float | None = Field(default=None, allow_inf_nan=False, description=(
        "the measured post-impact hip speed z2+ (12) [m/s], 0.5 to 1.5 times the plan's at that step"))
    q: list[float] | None = Field(default=None, description=(
        "the measured post-impact pinned configuration, nq entries, in the new stance leg's coordinates [rad] "
        "(with dq, instead of z2_plus); its output errors |y2| (13) must be at most 0.05 rad and its phase (16) "
        "within 0.05 of 0"))
    dq: list[float] | None = Field(default=None, description=(
        "the measured post-impact joint velocities, nq entries [rad/s]; output rate errors |dy2| at most 0.5 rad/s"))


class PlanRequest(BaseModel):
    """A transition from O(v1) to O(v2) in ``steps`` steps with one method (with ``from_state``: its steps from a
    measured state on, re-planned)."""

    model_config = ConfigDict(**STRICT, json_schema_extra={"examples": [
        {"v1": 0.28, "v2": 0.30, "steps": 3, "method": "same_surface", "chain": "equal"},
        {"v1": 0.28, "v2": 0.30, "steps": 3, "method": "optimal", "envelope": [0.25, 0.35]}]})

    v1: RequestSpeed
    v2: RequestSpeed
    steps: RequestSteps = 3
    robot: str | None = Field(default=None, description="the robot to plan for, by name (GET /v1/robots); "
                                                        "default: the only robot the service serves")
    method: Method = Field(default=Method.SAME_SURFACE, strict=False, description=(
        "ramp (u1), same_surface (u2, (29)), connecting (u3, chained (30)), best (least J2 of those three and of the "
        "optimal plan where the library stores it, in the library's envelope) or optimal (the whole transition as "
        "one NLP: read from a library built with optimal transitions for its N and envelope, else solved on demand, "
        "tens of seconds)"))
    chain: Chain = Field(default=Chain.EQUAL, strict=False, description=(
        "connecting: equally spaced intermediate speeds (equal) or the grid chain of least J2 (best)"))
    envelope: RequestEnvelope | None = Field(
        default=None, description="method optimal only: [lo, hi] [m/s] bounding each transition step's v_d and "
                                  "mean speed; 0 < lo < hi, holding v1 and v2, and may be narrower or wider than "
                                  "the library's range. Default (null): the library's speed range (GET "
                                  "/v1/library: speed_range), the envelope of its stored optimal plans; any "
                                  "other envelope is solved on demand. The plan's envelope says which was used")
    from_state: FromStateRequest | None = Field(default=None, description=(
        "re-plan from a measured state: the plan's steps from from_state.step on, planned again from the state "
        "measured at the impact that begins it and ending on O(v2) (methods same_surface: (29) solved again, on "
        "demand; ramp: re-ramped on the library's tables; others are refused). The answer holds the steps left "
        "and the final orbit step; its from_state says where it starts"))

    @field_validator("envelope")
    @classmethod
    def _envelope_is_an_interval(cls, value: list[float] | None) -> list[float] | None:
        """lo < hi (gaitlib's :class:`~gaitlib.transitions.optimal.Envelope` judges it, with its message)."""
        if value is not None:
            Envelope(*value)
        return value


class CompareRequest(BaseModel):
    """The same transition planned with every method but optimal. Its best weighs the optimal plan where the
    library stores it, in the library's own envelope (the default of POST /v1/plans); a comparison takes no
    envelope (POST /v1/plans with method optimal does)."""

    model_config = ConfigDict(**STRICT, json_schema_extra={"examples": [{"v1": 0.28, "v2": 0.30, "steps": 3}]})

    v1: RequestSpeed
    v2: RequestSpeed
    steps: RequestSteps = 3
    robot: str | None = Field(default=None, description="the robot to plan for, by name (GET /v1/robots); "
                                                        "default: the only robot the service serves")


class SurfacePublic(BaseModel):
    """A surface PZ: alpha (or beta) with the step's z1+ and z1-."""

    alpha: Alpha
    z1_plus: float = Field(description="z1 (10), the hip's horizontal position relative to the stance foot, at the "
                                       "start of the step: the phase (16) is 0 there [m]")
    z1_minus: float = Field(description="z1 (10) at the end of the step: the phase (16) is 1 there, and the swing "
                                        "foot touches down [m]")


class ProfilePublic(BaseModel):
    """v_d on one step: a Bezier polynomial in normalised step time s = t / duration, s in [0, 1]."""

    kind: Literal["bezier_in_normalised_step_time"] = Field(
        description="v_d(t) = sum_k c_k C(K, k) s^k (1 - s)^(K - k), s = min(t / duration, 1), t the time since the "
                    "step's impact [s]")
    coefficients: list[float] = Field(description="the K + 1 Bezier coefficients c_k of v_d [m/s]")
    duration: Num = Field(description="the profile's duration [s]; v_d is held at its last coefficient after it")


class PlanStepPublic(BaseModel):
    """One step of a plan: the controller's parameters and the reduced model's predictions."""

    role: Literal["initial_orbit", "transition", "final_orbit"] = Field(
        description="the step's place in the plan: one step of the initial orbit, the N transition steps, one step "
                    "of the final orbit (repeated after the plan)")
    surface: SurfacePublic = Field(description="the step's surface: the outputs (14) follow alpha in the phase (16)")
    profile: ProfilePublic = Field(description="the speed command v_d of (11) on this step")
    epsilon: float = Field(description="gain of (17) [1/s]")
    z2_plus: Num = Field(description="predicted hip velocity after the impact entering the step [m/s]")
    z2_minus: Num = Field(description="predicted hip velocity before the impact ending the step [m/s]")
    duration: Num = Field(description="predicted step duration [s]")
    step_length: float = Field(description="[m]")
    effort: Num = Field(description="predicted integral of u^T u over the step [N^2 m^2 s]")


#: The version of the served plan's layout (docs/plan.schema.json): the minor number grows when a field is added,
#: the major one when a field is removed or changes its meaning or units.
PLAN_SCHEMA_VERSION: Literal["1.1"] = "1.1"  # 1.1: from_state (re-plans)


class ReplanOriginPublic(BaseModel):
    """Where a re-planned plan starts: the plan step, the z2+ measured and planned there, and what the projection of
    a measured (q, dq) left off the surface."""

    step: int = Field(description="the plan step the re-plan starts at (its first step)")
    z2_plus: float = Field(description="the post-impact hip speed the re-plan starts from [m/s]")
    z2_plus_planned: float = Field(description="the plan's z2+ at that step [m/s]")
    y2_max: float | None = Field(default=None, description="largest |y2| (13) of the measured q [rad] (q, dq given)")
    dy2_max: float | None = Field(default=None, description="largest |dy2| of the measured dq [rad/s] (q, dq given)")
    phase: float | None = Field(default=None, description="the phase (16) of the measured q [-] (q, dq given)")


class RefinementPublic(BaseModel):
    """The exchange loop of a solve (``gaitlib.optimization.certify.Refinement``): the fine-grid judge's violations
    between the nodes made extra constraint points, re-solved warm."""

    rounds: int = Field(description="re-solves after the first solve")
    points: dict[str, list[float]] = Field(description="per step, the phases t / T of the points added")
    n_points: int
    passed: bool = Field(description="the judge passes the result")
    reason: str = Field(description="why the loop stopped with violations left (empty if it passed)")
    history: list[str] = Field(description="per round, the violations found before it")


class PlanPublic(BaseModel):
    """A transition plan. The keys of ``gaitlib.transitions.plans.TransitionPlan.to_dict()`` plus ``ok``, ``J2_parts``,
    ``requested_method``, ``n_transition_steps`` and ``source``: ``TransitionPlan.from_dict`` reads it back."""

    schema_version: Literal["1.1"] = Field(
        default=PLAN_SCHEMA_VERSION, description="the version of this layout (docs/plan.schema.json): the minor "
                                                 "number grows when a field is added, the major one when a field "
                                                 "is removed or changes its meaning or units")
    v1: float = Field(description="initial speed, of the initial orbit O(v1) [m/s]")
    v2: float = Field(description="final speed, of the final orbit O(v2) [m/s]")
    method: str = Field(description="the method used (for method=best: the one chosen)")
    requested_method: Method = Field(description="the method the request asked for")
    chain: str = Field(description="connecting plans: the chain used (equal or best); empty otherwise")
    v_f: float | None = Field(description="the speed whose surface carries ramp / same-surface plans [m/s]")
    envelope: Annotated[list[float], Field(min_length=2, max_length=2)] | None = Field(
        default=None, description="optimal plans: the speed envelope [lo, hi] [m/s] the plan kept to (the "
                                  "request's, or the library's speed range by default); null for other methods")
    J2: Num = Field(description="the predicted index (31), the effort over m g d_total [-]")
    J2_parts: list[Num] = Field(description="each step's share of J2: effort_k / (m g d_total); they sum to J2 [-]")
    ok: bool = Field(description="every solve converged and every constraint holds on the fine grid")
    violations: dict[str, Num] = Field(description="constraints violated on the fine grid, by step (amount in the "
                                                   "constraint's own unit)")
    warnings: list[str] = Field(description="anything the user should know about the plan")
    status: dict[str, str] = Field(description="solver status of every solve behind the plan")
    final_orbit_residual: Num = Field(description="|z2+ after the last transition impact - z2+ of O(v2)| [m/s]")
    intermediate_speeds: list[float] = Field(description="the orbits a connecting plan passes through [m/s]")
    n_transition_steps: int = Field(description="N, the transition steps between the two orbit steps")
    distance: Num = Field(description="d_total of (31) [m]")
    duration: Num = Field(description="predicted duration of all the steps [s]")
    params: dict[str, Any] = Field(description="the robot's parameters (gaitlib.BipedParams.to_dict(), SI units: "
                                               "lengths [m], masses [kg], inertias [kg m^2], g [m/s^2], damping "
                                               "[N m s/rad], torque limits [N m], joint ranges [rad])")
    steps: list[PlanStepPublic] = Field(description="initial orbit step, the N transition steps, final orbit step (a "
                                                    "re-plan: the transition steps left and the final orbit step)")
    from_state: ReplanOriginPublic | None = Field(default=None, description=(
        "a re-plan's origin (null for a plan from the initial orbit): its first step is the plan's step "
        "from_state.step, run from the measured z2+"))
    source: Literal["library", "on_demand"] = Field(description="composed from the library, or solved on demand")
    stored_verdict: StoredVerdictPublic | None = Field(
        default=None, description="the MuJoCo verdict the library stores for exactly this plan (null: none stored; "
                                  "POST /v1/plans/validate replays any plan)")
    refinement: RefinementPublic | None = Field(
        default=None, description="a plan solved on demand and certified between the nodes: the exchange loop's "
                                  "rounds and the constraint points it added (null: the loop did not run)")

    # every field is always sent (null where it has none): the schema lists them all as required
    model_config = ConfigDict(json_schema_serialization_defaults_required=True, json_schema_extra={"examples": [{
        "schema_version": PLAN_SCHEMA_VERSION, "v1": 0.28, "v2": 0.3, "method": "same_surface",
        "requested_method": "same_surface", "chain": "",
        "v_f": 0.3, "envelope": None, "J2": 1.1548, "J2_parts": [0.2, 0.25, 0.25, 0.25, 0.2048], "ok": True,
        "violations": {},
        "warnings": [], "status": {"same_surface_29": "Solve_Succeeded"}, "final_orbit_residual": 1e-12,
        "intermediate_speeds": [], "n_transition_steps": 3, "distance": 1.0, "duration": 3.5,
        "params": {"name": "default"},
        "steps": [{"role": "initial_orbit", "surface": {"alpha": [[0.0] * 7] * 4, "z1_plus": -0.125,
                                                        "z1_minus": 0.075},
                   "profile": {"kind": "bezier_in_normalised_step_time", "coefficients": [0.28] * 4,
                               "duration": 0.74},
                   "epsilon": 8.0, "z2_plus": 0.22, "z2_minus": 0.28, "duration": 0.74, "step_length": 0.2,
                   "effort": 26.7}],
        "source": "library"}]})


if PlanPublic.model_fields["schema_version"].annotation.__args__ != (PLAN_SCHEMA_VERSION,):  # type: ignore[union-attr]
    raise ImportError(f"PlanPublic.schema_version must be Literal[{PLAN_SCHEMA_VERSION!r}]")


class MethodComparisonPublic(BaseModel):
    """One method's plan in a comparison, or why it has none."""

    method: Method
    available: bool
    reason: str | None = Field(default=None, description="why there is no plan (e.g. connecting off the grid)")
    chosen_method: str | None = Field(default=None, description="the method whose plan this is (differs for best)")
    chain: str | None = None
    J2: Num = None
    ok: bool | None = None
    violations: dict[str, Num] = Field(default_factory=dict)
    warnings: list[str] = Field(default_factory=list)
    status: dict[str, str] = Field(default_factory=dict)
    final_orbit_residual: Num = None
    intermediate_speeds: list[float] = Field(default_factory=list)
    distance: Num = None
    duration: Num = None
    source: Literal["library", "on_demand"] | None = None


class ComparePublic(BaseModel):
    """Every method side by side, with the seed's improvement percentages (Table I, last two columns)."""

    v1: float
    v2: float
    steps: int
    methods: list[MethodComparisonPublic] = Field(
        description="ramp (u1), same_surface (u2), connecting (u3), optimal (where the library stores it), best")
    improvement_u2_percent: Num = Field(description="100 (J2(u1) - J2(u2)) / J2(u1)")
    improvement_u3_percent: Num = Field(description="100 (J2(u2) - J2(u3)) / J2(u2)")

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "v1": 0.28, "v2": 0.3, "steps": 3,
        "methods": [{"method": "ramp", "available": True, "chosen_method": "ramp", "chain": "", "J2": 1.2738,
                     "ok": True, "violations": {}, "warnings": [], "status": {"ramp": "ok"},
                     "final_orbit_residual": 0.0, "intermediate_speeds": [], "distance": 1.0, "duration": 3.6,
                     "source": "library"}],
        "improvement_u2_percent": 9.34, "improvement_u3_percent": -2.92}]})


