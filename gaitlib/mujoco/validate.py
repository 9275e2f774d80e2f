"""``validate``: walk a gait or a plan in MuJoCo and judge it, on the MJCF regenerated from its robot
(:func:`~.replay.replay`) or on the robot's own MJCF (:func:`~.own_mjcf.replay_mjcf`)."""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any

from ..control.controller import ControllerFactory
from ..errors import InvalidInputError
from ..robots.mjcf import to_mjcf
from ..runs import predictions_of
from .own_mjcf import replay_mjcf
from .replay import ReplayOptions, replay
from .verdict import Verdict, VerdictTolerances

__all__ = ["validate"]


def validate(plan_or_gait: Any, steps: int = 20, *, options: ReplayOptions | None = None,
             tolerances: VerdictTolerances | None = None, mjcf: str | None = None,
             timestep: float | None = None, controller: ControllerFactory | None = None) -> Verdict:
    """Walk a gait or a plan ``steps`` steps in MuJoCo and judge it (:func:`replay` without the trajectory).

    ``mjcf``: the robot's own MJCF file (e.g. the dm_control walker's), replayed as it is, with its contacts,
    damping, armature, actuator limits and (unless ``timestep`` overrides it) time step
    (:func:`gaitlib.mujoco.own_mjcf.replay_mjcf`); default: the MJCF regenerated from the plan's robot.
    ``controller``: the runtime controller's factory (:func:`replay`)."""
    opts = dataclasses.replace(options or ReplayOptions(), record=False)
    if (mjcf is not None or predictions_of(plan_or_gait, steps)[1].has_torso) and (
            opts.plant_mass_scale != 1.0 or opts.entry_speed_scale != 1.0):
        raise InvalidInputError("plant_mass_scale and entry_speed_scale perturb the MJCF regenerated from a torso-free "
                                "robot; an own MJCF is replayed as it is")
    if mjcf is not None:
        return replay_mjcf(plan_or_gait, mjcf, steps, options=opts, tolerances=tolerances, timestep=timestep,
                           controller=controller).verdict
    if timestep is not None:
        opts = dataclasses.replace(opts, mjcf=dataclasses.replace(opts.mjcf, timestep=timestep))
    params = predictions_of(plan_or_gait, steps)[1]
    if params.has_torso:  # regenerated as gaitlib.robots.to_mjcf writes it, and replayed as an own MJCF
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"{params.name}.xml"
            path.write_text(to_mjcf(params, timestep=timestep or 0.001))
            return replay_mjcf(plan_or_gait, path, steps, options=opts, tolerances=tolerances,
                               controller=controller).verdict
    return replay(plan_or_gait, steps, options=opts, tolerances=tolerances, controller=controller).verdict
