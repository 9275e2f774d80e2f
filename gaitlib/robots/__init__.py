"""Robots in and out: planar bipeds with flat feet from MJCF (:func:`from_mjcf`, MuJoCo's parser) and URDF
(:func:`from_urdf`, yourdfpy), back to either (:func:`to_mjcf`, :func:`to_urdf`), and the check of an imported model
against its source (:func:`check_robot`: MuJoCo on the MJCF, Pinocchio on the URDF)."""

from .check import CheckReport, check_robot, load_robot
from .links import RobotDescriptionError
from .mjcf import from_mjcf, to_mjcf
from .urdf import from_urdf, to_urdf

__all__ = ["from_mjcf", "to_mjcf", "from_urdf", "to_urdf", "check_robot", "CheckReport", "load_robot",
           "RobotDescriptionError", "walker_xml"]


def walker_xml() -> str:
    """Path of the dm_control suite's planar walker (``walker.xml`` of the installed ``dm-control`` package,
    Apache-2.0; not shipped with gaitlib). Raises :class:`ImportError` with the install command if it is missing."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("dm_control")
    if spec is None or spec.origin is None:
        raise ImportError("the dm_control walker needs the dm-control package: pip install 'gaitlib[robots]'")
    return str(Path(spec.origin).parent / "suite" / "walker.xml")
