"""Command line of the precompute job: ``python -m precompute --out PATH [options]``.

Builds the orbit library (26) + (30) + (29) over a speed grid and publishes it atomically at PATH
(``PATH/current``); with ``--validate``, every plan it answers is replayed in MuJoCo first and the verdicts are
published with it. Killed at any moment, the same command resumes from the staged entries. Exit codes:
0 published, 1 not published (an entry raised, the cluster failed, another job holds PATH), 2 bad
arguments, 130 / 143 interrupted by SIGINT / SIGTERM (nothing published, the staged entries kept; a solve the
signal cut short is not staged, see :mod:`precompute.interrupt`). A signal during the publish step, or after it,
does not change the outcome: the version is published and the exit status is 0.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gaitlib.errors import InvalidInputError
from gaitlib.library.format import LibrarySpec, speed_key
from gaitlib.library.root import LibraryRoot
from gaitlib.library.schedule import SWEEP, critical_path, simulate, spec_graph, spec_graph_nodes
from gaitlib.library.validation import MAX_EXTRA_STEPS, ValidationSpec
from gaitlib.limits import MAX_JUMP_RANGE, MAX_STEPS, SPEED_RANGE, V_F
from gaitlib.parameters import BipedParams
from gaitlib.settings import SolverOptions

from .errors import JobError
from .interrupt import Interruption, JobInterrupted
from .job import JobConfig, JobResult, run_job
from .progress import LogReporter, NullReporter, Reporter, RichReporter
from .tasks import KINDS, VERDICTS

__all__ = ["main", "parse_speeds", "build_parser"]

log = logging.getLogger("precompute")

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2  # interrupted: 128 + the signal (130 SIGINT, 143 SIGTERM)
STEPS_LIMITS = (1, MAX_STEPS)  # N of (29), as LibrarySpec
DEFAULT_SPEEDS = "0.15:0.30:0.01"
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
DEFAULT_EXTRA_STEPS = 4  # --validate-steps: as POST /v1/plans/validate's default
SHOWN_FAILURES = 10  # verdicts that did not pass, listed at the end of a job
PREDICTED_WORKERS = (1, 2, 8, 32, 128)  # the summary's predicted wall times (1 and 2: to compare with measured builds)


def parse_speeds(text: str) -> tuple[float, ...]:
    """``"0.15:0.30:0.01"`` (START:STOP:STEP, STOP included) or ``"0.28,0.29,0.30"`` -> speeds [m/s],
    rounded to 6 decimals (the library's speed keys), each in [0.01, 2.0], strictly increasing."""
    lo, hi = SPEED_RANGE
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or not all(math.isfinite(p) for p in parts):
                raise ValueError
            start, stop, step = parts
            if not step > 0 or stop < start:
                raise argparse.ArgumentTypeError(f"START:STOP:STEP needs STEP > 0 and STOP >= START, got {text!r}")
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            speeds = tuple(speed_key(start + step * i) for i in range(n))
        else:
            speeds = tuple(speed_key(float(p)) for p in text.split(","))
            if not all(math.isfinite(v) for v in speeds):
                raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be START:STOP:STEP (e.g. {DEFAULT_SPEEDS}) or a comma list of speeds in m/s, got {text!r}"
        ) from None
    if len(speeds) < 2:
        raise argparse.ArgumentTypeError(f"needs at least two speeds, got {text!r} -> {list(speeds)}")
    outside = [v for v in speeds if not lo <= v <= hi]
    if outside:
        raise argparse.ArgumentTypeError(f"speeds must be in [{lo:g}, {hi:g}] m/s, got {text!r} (outside: {outside})")
    if any(b <= a for a, b in zip(speeds, speeds[1:], strict=False)):
        raise argparse.ArgumentTypeError(
            f"speeds must be strictly increasing after rounding to 6 decimals, got {text!r} -> {list(speeds)}")
    return speeds


def _max_jump(text: str) -> float:
    lo, hi = MAX_JUMP_RANGE
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not lo < x < hi:
        raise argparse.ArgumentTypeError(f"must be a number in ({lo:g}, {hi:g}) m/s, got {text!r}")
    return x


def _speed(text: str) -> float:
    lo, hi = SPEED_RANGE
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not lo <= x <= hi:
        raise argparse.ArgumentTypeError(f"must be a speed in [{lo:g}, {hi:g}] m/s on the --speeds grid, got {text!r}")
    return speed_key(x)


def _seconds(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not 0 < x < math.inf:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}")
    return x


def _int_in(lo: int, hi: int | None) -> Any:
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            n = lo - 1
        if n < lo or (hi is not None and n > hi):
            allowed = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise argparse.ArgumentTypeError(f"must be an integer {allowed}, got {text!r}")
        return n

    return parse


def _robot(text: str) -> BipedParams:
    """A robot file (MJCF, or BipedParams JSON; a URDF lacks the friction: import it to JSON with `gaitlib robot
    import FILE --mu MU --out robot.json`); an MJCF must pass ``gaitlib robot check`` against MuJoCo."""
    from gaitlib.robots import check_robot, load_robot

    try:
        params = load_robot(text)
        if Path(text).suffix.lower() in (".xml", ".mjcf", ".urdf"):
            report = check_robot(text)
            if not report.passed:
                raise argparse.ArgumentTypeError(f"{text!r} fails the check against MuJoCo:\n{report.table()}")
        return params
    except FileNotFoundError:
        raise argparse.ArgumentTypeError(f"no such file: {text!r}") from None
    except (OSError, ValueError, TypeError) as exc:
        raise argparse.ArgumentTypeError(f"cannot read a robot from {text!r}: {exc}") from None


def _params(text: str) -> BipedParams:
    try:
        return BipedParams.from_file(text)
    except FileNotFoundError:
        raise argparse.ArgumentTypeError(f"no such file: {text!r}") from None
    except (OSError, ValueError, TypeError) as exc:  # unreadable, bad JSON, unknown or invalid fields
        raise argparse.ArgumentTypeError(f"cannot read robot parameters (BipedParams JSON) from {text!r}: {exc}") \
            from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m precompute",
        description="Build the orbit library over a speed grid: optimal gaits (26), connecting surfaces (30) and "
                    "same-surface profiles (29); publish it atomically at --out. Killed, the same command resumes. "
                    "SIGINT (Ctrl-C) or SIGTERM stops it without publishing (exit status 130 / 143), keeping every "
                    "entry solved so far staged.",
        epilog="Example: python -m precompute --speeds 0.15:0.30:0.01 --max-jump 0.05 --v-f 0.30 --steps 3 "
               "--out lib --workers 2")
    p.add_argument("--out", type=Path, required=True, metavar="PATH",
                   help="library directory (created if missing; readers open PATH)")
    p.add_argument("--speeds", type=parse_speeds, default=parse_speeds(DEFAULT_SPEEDS), metavar="SPEEDS",
                   help=f"grid [m/s]: START:STOP:STEP (STOP included) or a comma list (default {DEFAULT_SPEEDS})")
    p.add_argument("--max-jump", type=_max_jump, default=0.05, metavar="M/S",
                   help="store connecting surfaces (30) for grid pairs at most this far apart (default 0.05)")
    p.add_argument("--v-f", type=_speed, default=V_F, metavar="M/S",
                   help=f"the grid speed whose surface carries the same-surface profiles (29) (default {V_F:.2f})")
    p.add_argument("--steps", type=_int_in(*STEPS_LIMITS), default=3, metavar="N",
                   help=f"N of the same-surface profiles (29) and optimal transitions, in [{STEPS_LIMITS[0]}, "
                        f"{STEPS_LIMITS[1]}] (default 3)")
    p.add_argument("--optimal", action="store_true",
                   help="also solve the optimal N-step transition for every ordered pair of grid speeds (in the "
                        "envelope of the grid's range; each pair continued from the optima of the two pairs before it "
                        "on its line, the grid's two end pairs from both end orbits; a few seconds a pair)")
    p.add_argument("--jit", action="store_true",
                   help="solve the gaits (26) on compiled C derivatives (SolverOptions(graph='mx', jit=True)): "
                        "about 2x faster per IPOPT iteration, after a one-off compile of 2-7 min per machine that "
                        "is cached (needs gcc or $CC); recorded in the library's spec")
    p.add_argument("--params", type=_params, default=None, metavar="FILE",
                   help="robot parameters as BipedParams JSON (default: the robot of docs/design.md)")
    p.add_argument("--robot", type=_robot, default=None, metavar="FILE",
                   help="the robot as MJCF (checked against MuJoCo first) or BipedParams JSON; instead of --params")
    p.add_argument("--workers", type=_int_in(1, None), default=None, metavar="N",
                   help="worker processes on a local Dask cluster; 1 runs serially without Dask "
                        f"(default: the number of CPUs, {os.cpu_count()})")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="use the existing Dask cluster at ADDRESS (e.g. tcp://host:8786) instead of a local one")
    p.add_argument("--worker-timeout", type=_seconds, default=None, metavar="SECONDS",
                   help="on Dask: give up (exit status 1, nothing published, the staged entries kept for the resume) "
                        "once no worker has been connected for SECONDS; without it the job waits, warning every "
                        "10 s")
    p.add_argument("--rebuild", action="store_true",
                   help="solve and publish even if the current version was made from this spec with this code "
                        "(otherwise such a run solves nothing and adds no version)")
    p.add_argument("--keep", type=_int_in(1, None), default=None, metavar="N",
                   help="after the job keep only the newest N versions (never removing current; default: all)")
    p.add_argument("--validate", action="store_true",
                   help="after the solves, replay every plan the library answers at its N in MuJoCo (the gaits, "
                        "ramp and same-surface plans between grid speeds, connecting plans through equally spaced "
                        "stored chains) and publish the verdicts with the library (needs the [mujoco] extra); on "
                        "a current library without verdicts it only replays")
    p.add_argument("--validate-steps", type=_int_in(0, MAX_EXTRA_STEPS), default=None, metavar="K",
                   help=f"with --validate: steps of the final orbit walked after each plan's N + 2, in [0, "
                        f"{MAX_EXTRA_STEPS}] (default {DEFAULT_EXTRA_STEPS})")
    p.add_argument("--robustness", action="store_true",
                   help="with --validate: also replay each plan off its model (every link's mass and inertia off by "
                        "1, 2, 5, 10%%, the hip speed by 5, 10%% at one impact) and store the largest errors it "
                        "survives (about 10 more replays a plan)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or progress lines")
    p.add_argument("--log-level", default="INFO", choices=LOG_LEVELS, type=str.upper,
                   help="logging to stderr (default INFO)")
    return p


def _config(p: argparse.ArgumentParser, args: argparse.Namespace) -> JobConfig:
    """Cross-checks of the arguments, then the job's configuration (p.error exits with 2)."""
    if args.scheduler is not None and args.workers is not None:
        p.error(f"argument --workers: not allowed with --scheduler (the cluster at {args.scheduler} has its own "
                f"workers), got --workers {args.workers}")
    if args.worker_timeout is not None and args.scheduler is None and args.workers == 1:
        p.error(f"argument --worker-timeout: only on Dask (--scheduler, or --workers 2 or more), got "
                f"--worker-timeout {args.worker_timeout:g} with --workers 1")
    if args.v_f not in args.speeds:
        p.error(f"argument --v-f: must be one of the grid speeds of --speeds {list(args.speeds)}, got {args.v_f:g}")
    if args.out.exists() and not args.out.is_dir():
        p.error(f"argument --out: must be a directory (or not exist yet), got the file {str(args.out)!r}")
    if args.validate_steps is not None and not args.validate:
        p.error(f"argument --validate-steps: only with --validate, got --validate-steps {args.validate_steps}")
    if args.robustness and not args.validate:
        p.error("argument --robustness: only with --validate")
    validation = None
    if args.validate:
        try:
            validation = ValidationSpec.default(DEFAULT_EXTRA_STEPS if args.validate_steps is None
                                                else args.validate_steps, robustness=args.robustness)
        except ImportError as exc:
            p.error(f"argument --validate: needs MuJoCo, the [mujoco] extra (pip install -e '.[mujoco]'): {exc}")
    try:
        chosen: dict[str, Any] = {}
        if args.params is not None and args.robot is not None:
            p.error("argument --robot: give --robot or --params, not both")
        if args.params is not None or args.robot is not None:
            chosen["params"] = args.robot if args.robot is not None else args.params
        if args.jit:
            chosen["options"] = SolverOptions(graph="mx", jit=True)
        spec = LibrarySpec(speeds=args.speeds, max_jump=args.max_jump, v_f=args.v_f, steps=args.steps,
                           optimal=args.optimal, **chosen)
    except InvalidInputError as exc:  # the checks above should have caught it; say it in the spec's words
        p.error(str(exc))
    return JobConfig(spec=spec, out=args.out, workers=args.workers, scheduler=args.scheduler,
                     rebuild=args.rebuild, keep=args.keep, validation=validation,
                     worker_timeout=args.worker_timeout)


#: gaitlib's loggers whose INFO lines are the job's progress (one line per gait of the sweep (26), from the start:
#: the sweep is one task of a minute or more); shown at INFO unless --no-progress
PROGRESS_LOGGERS = ("gaitlib.optimization.sweep",)


def _setup_logging(level: str, console: Any | None, progress: bool = True) -> None:
    handler: logging.Handler
    if console is not None:
        from rich.logging import RichHandler

        handler = RichHandler(console=console, show_path=False, log_time_format="%H:%M:%S")
        handler.setFormatter(logging.Formatter("%(message)s"))
    else:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s", "%H:%M:%S"))
    handler.set_name("precompute")
    root = logging.getLogger()
    for h in list(root.handlers):  # a second main() in one process replaces its own handler, no other
        if h.get_name() == "precompute":
            root.removeHandler(h)
    root.addHandler(handler)
    root.setLevel(min(root.level or logging.WARNING, logging.WARNING))
    numeric = getattr(logging, level)
    logging.getLogger("precompute").setLevel(numeric)
    # gaitlib logs every solve at INFO: the job's detail level is DEBUG
    logging.getLogger("gaitlib").setLevel(numeric if numeric <= logging.DEBUG else max(numeric, logging.WARNING))
    for name in PROGRESS_LOGGERS:
        logging.getLogger(name).setLevel(numeric if progress else max(numeric, logging.WARNING))
    # distributed sets its loggers' levels from the Dask config when it is imported (here and in every worker)
    distributed_level = "debug" if numeric <= logging.DEBUG else "warning"
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", distributed_level)
    logging.getLogger("distributed").setLevel(distributed_level.upper())


#: What the summary table's columns count: how each entry ended (found + failed + skipped + errors = total) and where
#: it came from (reused + solved = found + failed).
SUMMARY_LEGEND = (
    "how each entry ended: found = stored as good (a gait or connection found, a plan ok); failed = stored with its "
    "solver status;\n  skipped = not solved (an input gait failed); errors = the task raised (nothing published)\n"
    "where it came from: reused = taken from an earlier run (staged, or the published version), not solved again; "
    "solved = by this run")


def summary(result: JobResult) -> str:
    """The table printed at the end of a job."""
    lines = []
    if result.up_to_date and result.version is not None:
        lines.append(f"orbit library {result.spec.key()} at {result.out} is up to date (current -> "
                     f"{result.version.relative_to(result.out)}, made from this spec with this code): nothing "
                     f"solved, no new version; --rebuild solves it again")
    elif result.version is not None:
        lines.append(f"orbit library {result.spec.key()} published at {result.out} "
                     f"(current -> {result.version.relative_to(result.out)})")
    else:
        lines.append(f"orbit library {result.spec.key()} NOT published at {result.out}: {len(result.failures)} "
                     f"entries raised; staged entries kept, run the same command again to retry the rest")
        for f in result.failures[:5]:
            lines.append(f"  {f.kind} {f.key}: {f.message}")
    lines.append(f"{'kind':<14}{'total':>7}{'found':>7}{'failed':>8}{'skipped':>9}{'errors':>8}{'reused':>8}"
                 f"{'solved':>8}{'median solve [s]':>18}")
    for kind in KINDS:
        c = result.counts[kind]
        times = [t for t in c.solve_times if math.isfinite(t)]
        med = f"{statistics.median(times):.3f}" if times else "-"
        lines.append(f"{kind:<14}{c.total:>7}{c.found:>7}{c.failed:>8}{c.skipped:>9}{c.errors:>8}{c.reused:>8}"
                     f"{c.solved:>8}{med:>18}")
    lines.append(SUMMARY_LEGEND)
    if result.grown is not None and result.grown.total:
        solved = sum(c.solved for k, c in result.counts.items() if not k.startswith(VERDICTS))
        lines.append(f"grown from the published version {result.grown.version}: {result.grown.total} entries reused "
                     f"(same content key: {', '.join(f'{k} {n}' for k, n in result.grown.staged.items())}), "
                     f"{solved} solved")
    if result.task_times is not None and not result.failures:
        lines += _schedule_lines(result)
    if result.validation is not None and not result.up_to_date:
        lines += _verdict_table(result)
    for old in result.removed:
        lines.append(f"removed old version {old.relative_to(result.out)} (--keep)")
    lines.append(f"wall time {result.wall_time:.1f} s on {result.executor}")
    return "\n".join(lines)


def _fmt_node(node: tuple[Any, ...]) -> str:
    return "sweep" if node == SWEEP else f"{node[0]} {node[1]:g}->{node[2]:g}"


def _schedule_lines(result: JobResult) -> list[str]:
    """The task graph's critical path and the wall times a list-scheduling simulation of it predicts on more
    workers, from this job's task times (gaitlib.library.schedule)."""
    assert result.task_times is not None
    times = dict(result.task_times)
    graph = spec_graph(result.spec, {n: times.get(n, 0.0) for n in spec_graph_nodes(result.spec)})
    length, path = critical_path(graph)
    shown = [_fmt_node(n) for n in path]  # type: ignore[arg-type]
    if len(shown) > 8:
        shown = [*shown[:4], f"... {len(shown) - 7} more ...", *shown[-3:]]
    sweep = "measured" if result.sweep_measured else "the gaits' solve times: a lower bound"
    lines = [f"task graph: {graph.work:.1f} s of solves; critical path {length:.1f} s over {len(path)} tasks "
             f"(sweep {times.get(SWEEP, 0.0):.1f} s, {sweep}): {', '.join(shown)}"]
    predicted = []
    for p in PREDICTED_WORKERS:
        makespan = simulate(graph, p).makespan
        predicted.append(f"{p} workers {makespan:.1f} s ({graph.work / makespan if makespan else 1.0:.1f}x)")
    lines.append("predicted wall time (list scheduling of these task times, no start-up or transfer cost): "
                 + "; ".join(predicted))
    return lines


def _verdict_table(result: JobResult) -> list[str]:
    """The MuJoCo replays of the job (--validate): counts by method, then the first failures."""
    extra = result.validation.extra_steps if result.validation is not None else 0
    lines = [f"MuJoCo verdicts (each plan's N + 2 steps, then {extra} of its final orbit; a gait N + 2 + {extra})",
             f"{'method':<14}{'plans':>7}{'passed':>8}{'failed':>8}{'raised':>8}{'reused':>8}{'replayed':>10}"
             f"{'fidelity ok':>13}{'median replay [s]':>19}",
             "  (passed: the physical part; fidelity ok: every step's effort, duration and post-impact speed within "
             "their tolerances)"]
    for kind, c in result.counts.items():
        if not kind.startswith(VERDICTS):
            continue
        method = kind.removeprefix(VERDICTS)
        raised = sum(1 for r in result.verdicts if r["method"] == method and r["error"])
        times = [t for t in c.solve_times if math.isfinite(t)]
        med = f"{statistics.median(times):.3f}" if times else "-"
        fidelity = sum(1 for r in result.verdicts if r["method"] == method and r.get("fidelity_within"))
        lines.append(f"{method:<14}{c.total:>7}{c.found:>8}{c.failed:>8}{raised:>8}{c.reused:>8}{c.solved:>10}"
                     f"{fidelity:>13}{med:>19}")
    failed = [r for r in result.verdicts if not r["passed"]]
    for r in failed[:SHOWN_FAILURES]:
        lines.append(f"  not passed: {r['method']} {r['v1']:g} -> {r['v2']:g} m/s: {'; '.join(r['failures'])}")
    if len(failed) > SHOWN_FAILURES:
        lines.append(f"  ... and {len(failed) - SHOWN_FAILURES} more (OrbitLibrary.validation_summary())")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Run the precompute job; returns the exit code (0 published, 1 not published, 2 usage, 130 / 143
    interrupted by SIGINT / SIGTERM)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        config = _config(parser, args)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    console = None
    reporter: Reporter = NullReporter()
    if not args.no_progress:
        if sys.stderr.isatty():
            from rich.console import Console

            console = Console(stderr=True)
            reporter = RichReporter(console)
        else:
            reporter = LogReporter()
    _setup_logging(args.log_level, console, progress=not args.no_progress)
    interruption = Interruption()
    try:
        # the handlers stay until the summary is out: a signal after the publish is only logged (exit status 0)
        with interruption.installed():
            result = run_job(config, reporter=reporter, interruption=interruption)
            print(summary(result), flush=True)
            if interruption.version is not None and interruption.signum is not None:
                log.warning("%s came during or after the publish of %s: the library was published; exit status 0",
                            signal.Signals(interruption.signum).name, interruption.version)
            return EXIT_OK if result.published else EXIT_FAILED
    except KeyboardInterrupt as exc:  # JobInterrupted, or a KeyboardInterrupt from outside the handlers
        if interruption.version is not None:  # e.g. a KeyboardInterrupt raised before the handler could note it
            log.warning("%s after the publish of %s: the library was published; exit status 0", exc or "interrupted",
                        interruption.version)
            return EXIT_OK
        code = exc.exit_code if isinstance(exc, JobInterrupted) else interruption.exit_code
        log.error("%s: nothing published; the entries solved so far stay staged under %s; run the same command "
                  "again to resume", exc or "interrupted", LibraryRoot(config.out).staging_dir)
        return code
    except JobError as exc:
        log.error("%s", exc)
        return EXIT_FAILED
