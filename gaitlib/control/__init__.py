"""From plan to robot: the runtime PHZD controller of a plan (:class:`PlanController`) and its export as C99
(:mod:`gaitlib.control.export`, ``gaitlib export controller``)."""

from .controller import (
    FLOOR_TOLERANCE,
    GUARD_PHASE,
    ControllerFactory,
    ControllerState,
    ControlStep,
    PlanController,
    RuntimeController,
    control_steps,
    plan_of,
    robot_of,
)

__all__ = ["FLOOR_TOLERANCE", "GUARD_PHASE", "ControlStep", "ControllerFactory", "ControllerState", "PlanController",
           "RuntimeController", "control_steps", "plan_of", "robot_of"]
