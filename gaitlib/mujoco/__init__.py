"""An independent check of gaits and plans in MuJoCo (optional extra ``gaitlib[mujoco]``).

- :mod:`.mjcf`: the robot of a :class:`~gaitlib.BipedParams` as MJCF (masses and inertias exactly the model's).
- :mod:`.replay`: closed-loop replay of a gait or a plan with the controller (17) on the measured state.
- :mod:`.own_mjcf`: the same replay on a robot's own MJCF (e.g. the dm_control walker's walker.xml).
- :mod:`.verdict`: what the replay says, against the reduced model's prediction (physical and fidelity parts).
- :mod:`.robustness`: the plan replayed off its model (masses, hip speed): the largest errors it survives.
"""

from ..runs import StepPrediction, predictions_of
from .mjcf import MjcfOptions, build_model, mjcf_xml, reroot
from .own_mjcf import OwnReplay, replay_mjcf
from .replay import IMPACT_WINDOW, Replay, ReplayOptions, replay, scaled_plant
from .robustness import Robustness, robustness
from .validate import validate
from .verdict import StepVerdict, Verdict, VerdictTolerances

__all__ = [
    "IMPACT_WINDOW",
    "MjcfOptions",
    "OwnReplay",
    "replay_mjcf",
    "Replay",
    "ReplayOptions",
    "Robustness",
    "StepPrediction",
    "StepVerdict",
    "Verdict",
    "VerdictTolerances",
    "build_model",
    "mjcf_xml",
    "predictions_of",
    "replay",
    "reroot",
    "robustness",
    "scaled_plant",
    "validate",
]
