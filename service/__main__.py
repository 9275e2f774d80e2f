"""``python -m service`` (or ``gaitlib-service``): serve an orbit library over HTTP.

Settings come from the flags below, else from GAITLIB_* environment variables, else the defaults of
:class:`service.config.ServiceSettings`. The library is opened and verified before the server starts; a
missing, corrupted or mismatched library stops the start with a message on stderr and exit status 1
(exit status 2: invalid flags or settings, a missing or unreadable --params-file/--settings-file; exit status
3: the address cannot be listened on, e.g. the port is in use, found before anything else is started).

SIGTERM or SIGINT (Ctrl-C) shut the server down gracefully: new connections are refused at once, requests in
flight are answered within --shutdown-timeout seconds, worker processes stopped, and the exit status is 0, with
one worker process or several (``--workers N`` runs under :mod:`service.supervisor`). SIGHUP re-opens the
library (:mod:`service.served`).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import socket
import sys
import time
from collections.abc import Sequence
from types import FrameType
from typing import Any

EXIT_OK, EXIT_LIBRARY, EXIT_USAGE, EXIT_LISTEN = 0, 1, 2, 3
PROG = "gaitlib-service"

log = logging.getLogger("service")


class _Removed(argparse.Action):
    """A flag removed in 0.3.0: a usage error that says so (not argparse's bare "unrecognized arguments")."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        parser.error(f"{option_string} was removed in 0.3.0: it had no effect since the start-up warm-up was removed "
                     "(library plans are composed on request in milliseconds); drop it")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Serve gaitlib transition plans from an orbit library "
                                                       "(API under /v1, docs at /docs).")
    a = p.add_argument
    a("--library", dest="library_path", metavar="PATH", action="append",
      help="orbit library directory (env GAITLIB_LIBRARY_PATH; default: the library shipped in gaitlib); give it "
           "more than once, or a folder of libraries, to serve several robots (a request names its robot)")
    a("--params-file", metavar="JSON",
      help="robot parameters the library must match (default: the robot of docs/design.md)")
    a("--settings-file", metavar="JSON",
      help="problem settings the library must match (default: those of docs/design.md)")
    a("--host", help="address to listen on (default 127.0.0.1)")
    a("--port", type=int, help="port (default 8000)")
    a("--workers", type=int, help="uvicorn worker processes (default 1)")
    a("--max-concurrent-solves", type=int, help="on-demand solves at once per worker; beyond it 503 (default 2)")
    a("--solve-timeout", type=float, metavar="SECONDS", help="time limit of a plan; beyond it 504 (default 5)")
    a("--solver-cache", type=int, metavar="K",
      help="built solvers of each kind, (29) and optimal (one per N), kept per solver process, least recently "
           "used evicted before another is built (default 1)")
    a("--build-timeout", type=float, metavar="SECONDS",
      help="added to the time limit while a solver for the request's N may still be built (default 60)")
    a("--max-body-bytes", type=int, help="largest request body; beyond it 413 (default 16384)")
    a("--request-timeout", type=float, metavar="SECONDS",
      help="time a client has to send a request's head, then its body; beyond it 408 (default 10)")
    a("--max-steps", type=int, help="most transition steps a request may ask for (default 10)")
    a("--cache-size", type=int, help="plans kept in each worker's LRU cache (default 4096)")
    a("--shutdown-timeout", type=int, metavar="SECONDS",
      help="on SIGTERM/SIGINT, the time requests in flight have to finish before they are cancelled (default 20)")
    a("--no-warm-cache", nargs=0, action=_Removed, help=argparse.SUPPRESS)
    a("--warm-budget", nargs="?", action=_Removed, help=argparse.SUPPRESS)
    a("--log-level", choices=["critical", "error", "warning", "info", "debug"], help="default info")
    return p


def _can_listen(host: str, port: int) -> str | None:
    """None if ``host:port`` can be bound now (as uvicorn will bind it), else why not."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            return exc.strerror or str(exc)
    return None


def _exit_cleanly(signum: int, frame: FrameType | None) -> None:
    """SIGTERM/SIGINT outside uvicorn's own handling: before it starts, or re-raised by it once the server has
    shut down gracefully (uvicorn >= 0.29 re-raises the signal it handled, which would end a one-worker
    server with 143 where the multi-worker supervisor exits 0): either way a clean exit."""
    raise SystemExit(EXIT_OK)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse flags, verify the library, run uvicorn; return the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    overrides: dict[str, Any] = {k: v for k, v in vars(args).items() if v is not None}
    if "library_path" in overrides:  # --library given once or more: the first, and the others beside it
        first, *rest = overrides.pop("library_path")
        overrides["library_path"] = first
        if rest:
            overrides["extra_libraries"] = tuple(rest)

    from pydantic import ValidationError

    from gaitlib.errors import GaitlibError

    from .config import REMOVED, ServiceSettings

    try:
        settings = ServiceSettings(**overrides)
    except ValidationError as exc:
        flags = {a.dest: "/".join(a.option_strings) for a in parser._actions if a.option_strings}
        lines = []
        for e in exc.errors():
            name = ".".join(str(p) for p in e["loc"])
            where = f"{name} ({flags[name]} or GAITLIB_{name.upper()})" if name in flags else name
            message = str(e["msg"]).removeprefix("Value error, ")
            lines.append(f"  {where}: {message} (got {e.get('input')!r})")
        print(f"{PROG}: invalid settings:\n" + "\n".join(lines), file=sys.stderr)
        return EXIT_USAGE
    from .supervisor import LOG_FORMAT

    logging.basicConfig(level=settings.log_level.upper(), format=LOG_FORMAT)
    for name in settings.removed_set(os.environ):  # an environment outlives upgrades: ignored, not a refusal
        log.warning("%s is set, but it was removed in 0.3.0 (with %s) and is ignored: it had no effect since the "
                    "start-up warm-up was removed; unset it", name, REMOVED[name])
    why = _can_listen(settings.host, settings.port)
    if why is not None:
        print(f"{PROG}: cannot listen on {settings.host}:{settings.port}: {why} (choose another with --port or "
              f"GAITLIB_PORT, or stop what uses it)", file=sys.stderr)
        return EXIT_LISTEN

    from .app import create_app
    from .loading import library_hint, load_library

    t0 = time.perf_counter()
    log.info("opening and verifying the orbit library at %s (checksums, manifest, digest, parameters)",
             settings.library_path)
    try:
        library = load_library(settings)
    except (GaitlibError, OSError, ValueError) as exc:
        print(f"{PROG}: cannot start: the orbit library at {settings.library_path} cannot be served: {exc}\n"
              f"{PROG}: {library_hint(exc)}", file=sys.stderr)
        return EXIT_LIBRARY
    log.info("library %s verified in %.1f s: %d speeds %g..%g m/s", library.path.name, time.perf_counter() - t0,
             len(library.speeds), *library.speed_range)

    import uvicorn

    from .protocol import TimedH11Protocol

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, _exit_cleanly)
    os.environ.update(settings.to_env())  # GAITLIB_REQUEST_TIMEOUT for the protocol; the workers' settings
    log.info("starting uvicorn on http://%s:%d (%s)", settings.host, settings.port,
             "in this process" if settings.workers == 1 else f"{settings.workers} worker processes")
    if settings.workers == 1:
        uvicorn.run(create_app(settings, library=library), host=settings.host, port=settings.port,
                    log_level=settings.log_level, http=TimedH11Protocol,
                    timeout_graceful_shutdown=settings.shutdown_timeout)
        return EXIT_OK
    # each worker process builds its own app from the environment, under this process's supervisor (which, unlike
    # uvicorn's, stops accepting connections the moment it is signalled: service.supervisor)
    from .supervisor import serve_workers

    del library  # each worker opens and verifies its own
    config = uvicorn.Config("service.app:create_app", factory=True, host=settings.host, port=settings.port,
                            log_level=settings.log_level, http=TimedH11Protocol,
                            timeout_graceful_shutdown=settings.shutdown_timeout)
    status = serve_workers(config, settings.workers, shutdown_timeout=settings.shutdown_timeout,
                           log_level=settings.log_level)
    return EXIT_OK if status == 0 else EXIT_LIBRARY


if __name__ == "__main__":
    sys.exit(main())
