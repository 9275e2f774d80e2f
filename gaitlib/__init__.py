"""gaitlib: optimal walking-speed transitions of a fully actuated planar biped (PHZD).

The public names below are the stable API; see README.md for a tour.
"""

from .controller import controller_functions
from .errors import GaitlibError, InvalidInputError, SolverFailedError
from .impact import ImpactResult, R, impact_map
from .library import (
    LibraryCorruptError,
    LibraryError,
    LibraryMismatchError,
    LibrarySpec,
    OrbitLibrary,
    open_default_library,
)
from .model import Biped, symbolic_model
from .optimization import (
    GaitOptimizationError,
    GaitProblem,
    GaitSolution,
    StartReport,
    solve_gait,
    solve_gait_global,
    solve_gait_strict,
)
from .orbits import Orbit, OrbitNotFoundError, evaluate_orbit
from .outputs import bezier, bezier_derivative, phase
from .parameters import BipedParams
from .planner import Planner, plan_transition
from .plans import PlanStep, TransitionPlan
from .profiles import SpeedProfile
from .settings import GaitSettings, SolverOptions, Tolerances
from .simulation import Simulation, StepCommand, poincare_eigenvalues, simulate, simulate_passive
from .transitions import (
    ConnectingProblem,
    SameSurfaceProblem,
    TransitionError,
    chain_plan,
    ramp_plan,
)
from .zero_dynamics import Surface, reset_map

__version__ = "0.1.0"


def validate(plan_or_gait: object, steps: int = 20, **kwargs: object) -> object:
    """Walk a gait or a plan ``steps`` steps in MuJoCo and return its verdict (:func:`gaitlib.mujoco.validate`;
    needs the optional extra ``gaitlib[mujoco]``)."""
    from .mujoco import validate as _validate

    return _validate(plan_or_gait, steps, **kwargs)  # type: ignore[arg-type]


__all__ = [
    "LibraryCorruptError",
    "LibraryError",
    "LibraryMismatchError",
    "LibrarySpec",
    "OrbitLibrary",
    "open_default_library",
    "validate",
    "Planner",
    "ConnectingProblem",
    "PlanStep",
    "SameSurfaceProblem",
    "SpeedProfile",
    "TransitionError",
    "TransitionPlan",
    "chain_plan",
    "plan_transition",
    "ramp_plan",
    "Biped",
    "BipedParams",
    "GaitlibError",
    "GaitOptimizationError",
    "GaitProblem",
    "GaitSettings",
    "GaitSolution",
    "ImpactResult",
    "InvalidInputError",
    "Orbit",
    "OrbitNotFoundError",
    "R",
    "SolverFailedError",
    "SolverOptions",
    "StartReport",
    "Simulation",
    "StepCommand",
    "Surface",
    "Tolerances",
    "bezier",
    "bezier_derivative",
    "controller_functions",
    "evaluate_orbit",
    "impact_map",
    "phase",
    "poincare_eigenvalues",
    "reset_map",
    "simulate",
    "simulate_passive",
    "solve_gait",
    "solve_gait_global",
    "solve_gait_strict",
    "symbolic_model",
]
