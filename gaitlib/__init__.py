"""gaitlib: optimal walking-speed transitions of a fully actuated planar biped (PHZD).

The public names below are the stable API; see README.md for a tour.
"""

from .dynamics.biped import Biped
from .dynamics.impact import ImpactResult, R, impact_map
from .dynamics.model import symbolic_model
from .errors import GaitlibError, InvalidInputError, SolverFailedError
from .hzd.bezier import bezier, bezier_derivative
from .hzd.controller import controller_functions
from .hzd.orbits import Orbit, OrbitNotFoundError, evaluate_orbit
from .hzd.outputs import phase
from .hzd.profiles import SpeedProfile
from .hzd.surface import Surface, reset_map
from .library.format import LibraryCorruptError, LibraryError, LibraryMismatchError, LibrarySpec
from .library.reader import OrbitLibrary
from .optimization.gait import (
    GaitOptimizationError,
    GaitProblem,
    GaitSolution,
    StartReport,
    solve_gait,
    solve_gait_global,
    solve_gait_strict,
)
from .parameters import BipedParams
from .planner import Planner, plan_transition
from .settings import GaitSettings, SolverOptions, Tolerances
from .simulation.closed_loop import Simulation, StepCommand, simulate, simulate_passive
from .simulation.poincare import poincare_eigenvalues
from .transitions.connecting import ConnectingProblem, chain_plan
from .transitions.plans import PlanStep, TransitionError, TransitionPlan
from .transitions.ramp import ramp_plan
from .transitions.same_surface import SameSurfaceProblem

__version__ = "0.1.0"

__all__ = [
    "LibraryCorruptError",
    "LibraryError",
    "LibraryMismatchError",
    "LibrarySpec",
    "OrbitLibrary",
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
