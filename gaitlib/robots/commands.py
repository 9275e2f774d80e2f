"""``gaitlib robot import FILE --out robot.json`` and ``gaitlib robot check FILE``."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError
from .check import check_robot, load_robot, report_json

__all__ = ["add_robot_command", "run_robot"]

log = logging.getLogger("gaitlib")
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def add_robot_command(sub: Any) -> None:
    p = sub.add_parser("robot", help="import a robot from MJCF, URDF or JSON, or check an import against its source",
                       description="Robots in: `robot import FILE --out robot.json` writes the BipedParams of a "
                                   "planar biped with feet read from MJCF, URDF (with --mu) or JSON; `robot check "
                                   "FILE` compares the imported model with MuJoCo on an MJCF, or Pinocchio on a URDF "
                                   "(exit 1 above 1e-8).")
    p.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                   help="logging to stderr (default WARNING)")
    rsub = p.add_subparsers(dest="robot_command", required=True, metavar="ACTION")
    imp = rsub.add_parser("import", help="write the robot's BipedParams JSON")
    imp.add_argument("file", type=Path, help="MJCF (.xml), URDF (.urdf) or BipedParams JSON (.json)")
    imp.add_argument("--out", type=Path, required=True, help="the JSON file to write")
    imp.add_argument("--mu", type=float, default=None, help="the feet's friction coefficient (a URDF does not say)")
    chk = rsub.add_parser("check", help="compare the imported model with MuJoCo on the MJCF, or with Pinocchio on "
                                        "the URDF (100 random states)")
    chk.add_argument("file", type=Path, help="MJCF (.xml) or URDF (.urdf)")
    chk.add_argument("--samples", type=int, default=100, help="random states (default 100)")
    chk.add_argument("--json", action="store_true", help="print the report as JSON")


def run_robot(args: argparse.Namespace) -> int:
    try:
        if args.robot_command == "import":
            params = load_robot(args.file, mu=args.mu)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            params.to_file(args.out)
            print(f"{params.name}: nq = {params.nq} ({'torso' if params.has_torso else 'no torso'}), "
                  f"{params.total_mass:.3f} kg, limits: {'yes' if params.has_limits else 'none'} -> {args.out}")
            return EXIT_OK
        if args.samples < 1:
            raise InvalidInputError(f"--samples must be >= 1, got {args.samples}")
        report = check_robot(args.file, samples=args.samples)
        print(report_json(report) if args.json else report.table())
        return EXIT_OK if report.passed else EXIT_FAILED
    except InvalidInputError as exc:
        print(f"gaitlib robot {args.robot_command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
