"""Command line of gaitlib: ``python -m gaitlib COMMAND`` (or the ``gaitlib`` script).

``fig2`` solves (26) at every speed, evaluates the orbits on PZ_alpha(v_f) and writes DIR/fig2.png,
DIR/fig2.csv and DIR/fig2.json (Fig. 2 of the seed); ``sweep`` solves (26) at every speed and writes
each solution's summary to DIR/sweep.json. Both exit with 1 if (26) failed at any speed (the failing
speeds and statuses go to stderr), 2 on bad arguments, 0 otherwise. ``table1`` writes the seed's Table I,
``report`` renders docs/results.md from a library and the benchmarks' JSON (:mod:`gaitlib.report`), and
``validate``, ``plot``, ``animate`` take a plan (:mod:`gaitlib.commands`), ``robot`` imports and checks robots
(:mod:`gaitlib.robots.commands`) and ``export`` writes a robot's controller as C99 (:mod:`gaitlib.control.commands`).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .errors import GaitOptimizationError, InvalidInputError
from .experiments.fig2 import FIG2_SPEEDS, V_F, fig2
from .optimization.gait import GaitSolution
from .optimization.sweep import solve_sweep
from .report import RESULTS_DIR
from .settings import SolverOptions

log = logging.getLogger("gaitlib")

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def parse_speeds(text: str) -> np.ndarray:
    """``"0.15:0.30:0.01"`` (start:stop:step, stop included) or ``"0.15,0.2,0.3"`` -> speeds [m/s]."""
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not (math.isfinite(start) and math.isfinite(stop) and math.isfinite(step)):
                raise ValueError
            if not step > 0 or stop < start:
                raise argparse.ArgumentTypeError(
                    f"speeds START:STOP:STEP needs STEP > 0 and STOP >= START, got {text!r}"
                )
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            return np.round(start + step * np.arange(n), 10)
        return np.array([float(p) for p in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"speeds must be START:STOP:STEP (e.g. 0.15:0.30:0.01) or a comma list, got {text!r}"
        ) from None


def _build_parser() -> argparse.ArgumentParser:
    default_speeds = f"{FIG2_SPEEDS[0]:g}:{FIG2_SPEEDS[-1]:g}:0.01"
    parser = argparse.ArgumentParser(prog="gaitlib", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gaitlib {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--out", type=Path, required=True, help="output directory (created if missing)")
        p.add_argument("--speeds", type=parse_speeds, default=parse_speeds(default_speeds),
                       help=f"START:STOP:STEP or a comma list [m/s] (default {default_speeds})")
        p.add_argument("--hessian", choices=["exact", "gauss-newton"], default="exact",
                       help="IPOPT Hessian (default exact)")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                       help="logging to stderr (default INFO)")

    p_fig2 = sub.add_parser("fig2", help="Fig. 2: J1 on the optimal surfaces vs on PZ_alpha(v_f) (minutes)")
    common(p_fig2)
    p_fig2.add_argument("--v-f", type=float, default=V_F, help=f"the fixed surface's speed (default {V_F})")
    p_sweep = sub.add_parser("sweep", help="solve (26) at every speed, write sweep.json (minutes)")
    common(p_sweep)
    p_table = sub.add_parser("table1", help="the seed's Table I on this robot: table1.md, .json, .png (minutes)")
    p_table.add_argument("--out", type=Path, required=True, help="output directory (created if missing)")
    p_table.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                         help="logging to stderr (default INFO)")
    p_table.add_argument("--optimal", action="store_true",
                         help="also the whole transition as one NLP (method optimal): a column 'opt', minutes per row")
    p_table.set_defaults(hessian="exact")
    p_report = sub.add_parser("report", help="render docs/results.md from a library and the benchmarks' JSON")
    p_report.add_argument("--out", type=Path, default=Path("docs") / "results.md",
                          help="the page to write (default docs/results.md)")
    p_report.add_argument("--library", type=Path, default=None,
                          help="the orbit library to read (default: the shipped one)")
    p_report.add_argument("--results", type=Path, default=RESULTS_DIR,
                          help=f"the benchmarks' JSON files (default {RESULTS_DIR})")
    p_report.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                          help="logging to stderr (default WARNING)")
    from .commands import add_commands
    from .control.commands import add_export_command
    from .robots.commands import add_robot_command

    add_commands(sub)  # validate, plot, animate
    add_robot_command(sub)  # robot import / check
    add_export_command(sub)  # export controller / plan / check
    return parser


DESCRIPTION = "gaitlib: optimal walking-speed transitions of a planar biped (PHZD), from the command line."
EPILOG = """Run `gaitlib COMMAND --help` for a command's options. The planning service is `python -m service` and the
precompute job `python -m precompute`.
"""


@contextmanager
def _progress(enabled: bool, total: int) -> Iterator[Callable[[int, int, GaitSolution], None] | None]:
    """A rich progress bar on stderr when rich is installed and stderr is a terminal; else nothing."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    try:
        from rich.console import Console
        from rich.progress import Progress
    except ImportError:
        yield None
        return
    with Progress(console=Console(stderr=True)) as bar:
        task = bar.add_task("solving (26)", total=total)

        def update(done: int, n: int, sol: GaitSolution) -> None:
            bar.update(task, completed=done, total=n, description=f"solving (26): v={sol.speed:.3g} m/s")

        yield update


def _jsonable(x: Any) -> Any:
    """Plain JSON data: numpy to lists and floats, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _report_failures(failed: Sequence[tuple[float, str]]) -> int:
    if not failed:
        return EXIT_OK
    listing = ", ".join(f"{v:g} m/s ({status})" for v, status in failed)
    log.error("(26) found no gait at %d speed(s): %s", len(failed), listing)
    return EXIT_FAILED


def _run_fig2(args: argparse.Namespace, options: SolverOptions) -> int:
    with _progress(not args.no_progress, len(args.speeds)) as progress:
        result = fig2(v_f=args.v_f, speeds=args.speeds, options=options, progress=progress)
    out: Path = args.out
    result.to_json(out / "fig2.json")
    result.to_csv(out / "fig2.csv")
    try:
        result.plot(out / "fig2.png")
    except ImportError as exc:
        log.error("%s; wrote fig2.json and fig2.csv only", exc)
        return EXIT_FAILED
    print(result.table())
    print(f"wrote {out / 'fig2.png'}, {out / 'fig2.csv'}, {out / 'fig2.json'}")
    return _report_failures(result.failed)


def _run_sweep(args: argparse.Namespace, options: SolverOptions) -> int:
    with _progress(not args.no_progress, len(args.speeds)) as progress:
        sols = solve_sweep(args.speeds, options=options, progress=progress)
    first = sols[0]
    data = {
        "params": first.params.to_dict(),
        "settings": first.settings.to_dict(),
        "options": options.to_dict(),
        "solutions": [
            {**s.summary(), "surface": s.surface.to_dict(), "violations": s.violations} for s in sols
        ],
    }
    path = args.out / "sweep.json"
    path.write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")
    print(f"{'v [m/s]':>8} {'found':>5} {'iter':>4} {'time [s]':>8} {'J1':>9}  status")
    for s in sols:
        print(f"{s.speed:8.3f} {str(s.found):>5} {s.iterations:4d} {s.solve_time:8.2f} {s.J1:9.5f}  {s.status}")
    print(f"wrote {path}")
    return _report_failures([(s.speed, s.status) for s in sols if not s.found])


def _run_report(args: argparse.Namespace) -> int:
    from .library.reader import OrbitLibrary
    from .report import write_report

    try:
        library = OrbitLibrary.open(args.library) if args.library is not None else None
        path = write_report(args.out, library=library, results=args.results)
    except (InvalidInputError, OSError) as exc:
        log.error("%s", exc)
        return EXIT_USAGE
    print(f"wrote {path}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m gaitlib`` and the ``gaitlib`` script; returns the exit code."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits on --help/--version (0) and on bad arguments (2)
        return int(exc.code or 0)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger("matplotlib").setLevel(max(logging.WARNING, logging.getLevelName(args.log_level)))
    from .commands import COMMANDS, run_command

    if args.command in COMMANDS:
        return run_command(args)
    if args.command == "report":
        return _run_report(args)
    if args.command == "robot":
        from .robots.commands import run_robot

        return run_robot(args)
    if args.command == "export":
        from .control.commands import run_export

        return run_export(args)
    options = SolverOptions(hessian=args.hessian)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        if args.command == "fig2":
            return _run_fig2(args, options)
        if args.command == "table1":
            from .experiments.table1 import main_table1

            return main_table1(args.out, optimal=args.optimal)
        return _run_sweep(args, options)
    except InvalidInputError as exc:
        log.error("%s", exc)
        return EXIT_USAGE
    except GaitOptimizationError as exc:
        log.error("%s", exc)
        speed = exc.result.speed if exc.result is not None else math.nan
        return _report_failures([(speed, exc.status)])


if __name__ == "__main__":
    raise SystemExit(main())
