"""``gaitlib export controller --robot FILE --out DIR [--plan plan.json]``, ``gaitlib export plan plan.json --out
plan.txt`` and ``gaitlib export check DIR --plan plan.json``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError
from .compiled import CHECK_TOLERANCE, check_export
from .export import export_controller, robot_digest, write_plan_file

__all__ = ["add_export_command", "run_export"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def add_export_command(sub: Any) -> None:
    p = sub.add_parser("export", help="the PHZD controller (17) of a robot as C99, plan files, and their check",
                       description="From plan to robot: `export controller --robot FILE --out DIR [--plan plan.json]` "
                                   "writes self-contained C99 (CasADi's code of (17) for that robot, the plan runtime, "
                                   "phzd.h, a Makefile, main.c); `export plan plan.json --out plan.txt` writes a plan "
                                   "as the file the C code reads at run time; `export check DIR --plan plan.json` "
                                   "compiles DIR and compares its torques with Python's along a MuJoCo replay of the "
                                   f"plan (exit 1 above {CHECK_TOLERANCE:g}).")
    p.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                   help="logging to stderr (default WARNING)")
    esub = p.add_subparsers(dest="export_command", required=True, metavar="WHAT")
    ctl = esub.add_parser("controller", help="write the C99 controller of a robot")
    ctl.add_argument("--robot", type=Path, required=True, help="the robot: MJCF (.xml) or BipedParams JSON (.json)")
    ctl.add_argument("--out", type=Path, required=True, help="the directory to write (created if missing)")
    ctl.add_argument("--plan", type=Path, default=None,
                     help="a plan (the JSON of POST /v1/plans or TransitionPlan.to_json()) to compile in as data")
    pln = esub.add_parser("plan", help="write a plan as the C controller's plan file")
    pln.add_argument("plan", type=Path, help="the plan JSON (POST /v1/plans, or TransitionPlan.to_json())")
    pln.add_argument("--out", type=Path, required=True, help="the plan file to write (e.g. plan.txt)")
    chk = esub.add_parser("check", help="compile an exported controller and compare it with Python along a replay")
    chk.add_argument("directory", type=Path, help="the directory `export controller` wrote")
    chk.add_argument("--plan", type=Path, required=True, help="the plan JSON to replay")
    chk.add_argument("--mjcf", type=Path, default=None,
                     help="the robot's own MJCF to replay on (default: the one regenerated from the plan's robot)")
    chk.add_argument("--steps", type=int, default=None, help="steps to walk (default: the plan's and one more)")


def run_export(args: argparse.Namespace) -> int:
    try:
        if args.export_command == "controller":
            done = export_controller(args.robot, args.out, plan=args.plan)
            what = "with its plan compiled in" if done.builtin_plan else "plans read at run time"
            print(f"{done.robot.name}: nq = {done.robot.nq}, digest {robot_digest(done.robot)}, {what} -> "
                  f"{done.directory} ({len(done.files)} files; build with `make -C {done.directory}`)")
            return EXIT_OK
        if args.export_command == "plan":
            path = write_plan_file(args.plan, args.out)
            print(f"wrote {path}")
            return EXIT_OK
        if args.steps is not None and args.steps < 1:
            raise InvalidInputError(f"--steps must be an integer >= 1, got {args.steps}")
        report = check_export(args.directory, args.plan, steps=args.steps, mjcf=args.mjcf)
        print(report.table())
        return EXIT_OK if report.passed else EXIT_FAILED
    except InvalidInputError as exc:  # RobotDescriptionError is one
        print(f"gaitlib export {args.export_command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
