"""gaitlib: optimal walking-speed transitions of a fully actuated planar biped (PHZD).

The public names below are the stable API; see README.md and the documentation site (docs/) for a tour.
"""

from . import _blas
from ._version import __version__ as __version__
from .dynamics.biped import Biped
from .dynamics.impact import ImpactResult, R, impact_map
from .dynamics.model import symbolic_model
from .errors import (
    EntryNotFoundError,
    GaitlibError,
    GaitOptimizationError,
    InvalidInputError,
    LibraryCorruptError,
    LibraryError,
    LibraryMismatchError,
    OrbitNotFoundError,
    SimulationError,
    SolverFailedError,
    TransitionError,
)
from .gait import Gait
from .hzd.bezier import bezier, bezier_derivative
from .hzd.controller import controller_functions
from .hzd.orbits import Orbit, evaluate_orbit
from .hzd.outputs import phase
from .hzd.profiles import SpeedProfile
from .hzd.surface import Surface, reset_map
from .library.format import LibrarySpec
from .library.reader import OrbitLibrary, open_default_library
from .limits import DEFAULT_SPEED_RANGE, MAX_STEPS, METHODS, V_F
from .optimization.gait import GaitProblem, GaitSolution, StartReport, solve_gait, solve_gait_global, solve_gait_strict
from .parameters import BipedParams
from .planner import Planner, plan_transition
from .settings import GaitSettings, SolverOptions, Tolerances
from .simulation.closed_loop import Simulation, StepCommand, simulate, simulate_passive
from .simulation.poincare import poincare_eigenvalues
from .transitions.connecting import ConnectingProblem, chain_plan
from .transitions.plans import PlanStep, TransitionPlan
from .transitions.ramp import ramp_plan
from .transitions.same_surface import SameSurfaceProblem

try:  # one BLAS thread for IPOPT in every process (see gaitlib._blas for the measurements)
    _blas.set_solver_blas_threads()
except InvalidInputError as _error:
    import warnings

    warnings.warn(f"{_error}; using one thread", RuntimeWarning, stacklevel=2)
    _blas.set_solver_blas_threads(1)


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
    # added with the layout by layers
    "DEFAULT_SPEED_RANGE",
    "EntryNotFoundError",
    "Gait",
    "MAX_STEPS",
    "METHODS",
    "SimulationError",
    "V_F",
]
