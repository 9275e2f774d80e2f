"""Command-line ``validate``, ``plot`` and ``animate`` of ``python -m gaitlib`` (registered by gaitlib.__main__).

Each takes a plan JSON (:meth:`~gaitlib.TransitionPlan.to_json`, or a plan response of the service) or, with
``--speed``, the shipped library's optimal gait at that speed. Exit codes: 0 done (``validate``: passed),
1 ``validate`` failed (the verdict says why), 2 bad input (malformed JSON, a plan for other robot parameters,
bad arguments).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
from pathlib import Path
from typing import Any

from .errors import InvalidInputError
from .library.reader import open_default_library
from .parameters import BipedParams
from .transitions.plans import PlanStep, TransitionPlan

__all__ = ["COMMANDS", "add_commands", "run_command", "load_plan", "parse_plan"]

log = logging.getLogger("gaitlib")

COMMANDS = ("validate", "plot", "animate")
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
_PLAN_KEYS = ("v1", "v2", "method", "steps", "J2", "final_orbit_residual")
#: The header of ``validate``'s per-step lines: each pair is MuJoCo's measurement / the reduced model's prediction.
STEP_HEADER = ("per step, MuJoCo / predicted: duration [s], effort = integral of u^T u [N^2 m^2 s] (relative error), "
               "post-impact hip speed z2+ [m/s], largest stance-foot pitch [rad]")


def parse_plan(data: Any, params: BipedParams | None = None, *, source: str = "plan",
               remedy: str = "pass --params-file with that robot's parameters to use it") -> TransitionPlan:
    """A :class:`~gaitlib.TransitionPlan` from its dict form, checked against the robot ``params``.

    Args:
        data: the output of :meth:`~gaitlib.TransitionPlan.to_dict`, or a plan response of the service (whose
            non-finite predictions are null; its extra keys are ignored).
        params: the robot the plan must be for (default the default robot).
        source: how to name the plan in error messages.
        remedy: what the message about a plan for other robot parameters advises.

    Raises:
        InvalidInputError: not a plan (naming the missing or bad field, and its step), or a plan for other robot
            parameters (naming the fields that differ).
    """
    expected = params or BipedParams()
    if not isinstance(data, dict):
        raise InvalidInputError(f"{source} must be a JSON object (a TransitionPlan), got {type(data).__name__}")
    missing = [k for k in _PLAN_KEYS if k not in data]
    if missing:
        raise InvalidInputError(f"{source} is not a transition plan: it lacks {', '.join(missing)}")
    if not isinstance(data["steps"], list) or not data["steps"]:
        raise InvalidInputError(f"{source}: 'steps' must be a non-empty list of plan steps")
    steps = [_parse_step(s, f"{source}.steps[{k}]") for k, s in enumerate(data["steps"])]
    try:
        plan = TransitionPlan.from_dict({**_null_is_nan(data, _NULLABLE_PLAN), "steps": []})
    except InvalidInputError as exc:
        raise InvalidInputError(f"{source}: {exc}") from None
    except _MALFORMED as exc:
        raise InvalidInputError(f"{source} is a malformed transition plan: {_what(exc)}") from None
    plan = dataclasses.replace(plan, steps=tuple(steps))
    if plan.params != expected:
        diff = [f"{f.name}={getattr(plan.params, f.name)!r} (expected {getattr(expected, f.name)!r})"
                for f in dataclasses.fields(BipedParams) if getattr(plan.params, f.name) != getattr(expected, f.name)]
        raise InvalidInputError(f"{source} is for other robot parameters: {', '.join(diff)}; {remedy}")
    return plan


_MALFORMED = (KeyError, TypeError, ValueError, AttributeError, IndexError)
_NULLABLE_PLAN = ("J2", "final_orbit_residual")  # numbers the service sends as null when they are not finite
_NULLABLE_STEP = ("z2_plus", "z2_minus", "duration", "effort")


def _null_is_nan(d: dict[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    return {**d, **{k: math.nan for k in keys if d.get(k, 0.0) is None}}


def _what(exc: Exception) -> str:
    return f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)


def _parse_step(data: Any, where: str) -> PlanStep:
    """One plan step (:meth:`PlanStep.from_dict`) whose gain epsilon of (17) is finite and positive."""
    if not isinstance(data, dict):
        raise InvalidInputError(f"{where} must be a JSON object (a plan step), got {type(data).__name__}")
    try:
        step = PlanStep.from_dict(_null_is_nan(data, _NULLABLE_STEP))
    except InvalidInputError as exc:
        raise InvalidInputError(f"{where}: {exc}") from None
    except _MALFORMED as exc:
        raise InvalidInputError(f"{where} is a malformed plan step: {_what(exc)}") from None
    if not (math.isfinite(step.epsilon) and step.epsilon > 0.0):
        raise InvalidInputError(f"{where}.epsilon (the gain of (17)) must be a finite number > 0, got {step.epsilon}")
    return step


def load_plan(path: str | Path, params: BipedParams | None = None) -> TransitionPlan:
    """Read a plan JSON file (see :func:`parse_plan`)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise InvalidInputError(f"cannot read the plan file {p}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{p} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    return parse_plan(data, params, source=str(p))


def add_commands(sub: Any) -> None:
    """Add the three sub-commands to the ``python -m gaitlib`` sub-parsers ``sub``."""
    def common(p: argparse.ArgumentParser) -> None:
        src = p.add_mutually_exclusive_group(required=True)
        src.add_argument("plan", nargs="?", type=Path, help="a transition plan JSON (TransitionPlan.to_json)")
        src.add_argument("--speed", type=float, help="use the shipped library's optimal gait at this speed [m/s]")
        p.add_argument("--params-file", type=Path, help="the robot the plan is for (default: the default robot)")
        p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                       help="logging to stderr (default INFO)")

    p = sub.add_parser("validate", help="walk a plan or gait in MuJoCo and print the verdict")
    common(p)
    p.add_argument("--steps", type=int, default=20, help="steps to walk (default 20; a plan's own at least)")
    p.add_argument("--out", type=Path, help="also write the verdict as JSON there")
    p = sub.add_parser("plot", help="v_d, hip speed, torques, ZMP, friction and clearance of a plan (PNG/PDF)")
    common(p)
    p.add_argument("--out", type=Path, required=True, help="figure file (.png, .pdf, .svg)")
    p.add_argument("--steps", type=int, help="steps to draw (default: the plan's, 3 of a gait)")
    p.add_argument("--mujoco", action="store_true", help="draw the MuJoCo replay over the model")
    p = sub.add_parser("animate", help="stick-figure animation, the model beside the MuJoCo replay (GIF/MP4)")
    common(p)
    p.add_argument("--out", type=Path, required=True, help="animation file (.gif, or .mp4 with ffmpeg)")
    p.add_argument("--steps", type=int, help="steps to show (default: the plan's, 3 of a gait)")
    p.add_argument("--no-mujoco", action="store_true", help="the model alone")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")


def _source(args: argparse.Namespace) -> Any:
    params = BipedParams.from_file(args.params_file) if args.params_file is not None else None
    if args.speed is not None:
        lib = open_default_library()
        if params is not None and params != lib.params:
            raise InvalidInputError("--speed uses the shipped library, which is for the default robot; "
                                    "omit --params-file")
        lo, hi = lib.speed_range
        if not (math.isfinite(args.speed) and lo <= args.speed <= hi and lib.on_grid(args.speed)):
            raise InvalidInputError(f"--speed must be a grid speed of the shipped library {list(lib.speeds)}, "
                                    f"got {args.speed}")
        return lib.gait(args.speed)
    return load_plan(args.plan, params)


def run_command(args: argparse.Namespace) -> int:
    """Run ``validate``, ``plot`` or ``animate``; returns the exit code."""
    try:
        obj = _source(args)
        if args.command == "validate":
            from .mujoco import validate

            verdict = validate(obj, args.steps)
            if args.out is not None:
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(verdict.to_dict(), indent=2) + "\n")
            print(verdict.summary())
            print(STEP_HEADER)
            for s in verdict.steps:
                print(f"step {s.index:2d} {s.role:13s} duration {s.duration:.4f}/{s.duration_predicted:.4f} s, "
                      f"effort {s.effort:8.3f}/{s.effort_predicted:8.3f} ({s.effort_error:.2%}), "
                      f"z2+ {s.z2_plus:.4f}/{s.z2_plus_predicted:.4f} m/s, pitch {s.max_stance_pitch:.1e} rad")
            return EXIT_OK if verdict.passed else EXIT_FAILED
        from .plotting import animate, plot_plan

        args.out.parent.mkdir(parents=True, exist_ok=True)
        steps = args.steps
        with_mujoco = args.mujoco if args.command == "plot" else not args.no_mujoco
        replay = None
        if with_mujoco:
            from .mujoco import replay as run_replay

            replay = run_replay(obj, steps or _default_steps(obj))
        if args.command == "plot":
            plot_plan(obj, args.out, steps=steps, replay=replay)
        else:
            animate(obj, args.out, steps=steps, replay=replay, fps=args.fps)
        print(f"wrote {args.out}")
        return EXIT_OK
    except InvalidInputError as exc:
        log.error("%s", exc)
        return EXIT_USAGE


def _default_steps(obj: Any) -> int:
    return len(obj.steps) if isinstance(obj, TransitionPlan) else 3
