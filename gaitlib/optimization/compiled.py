"""IPOPT on compiled derivatives: an NLP's functions generated as C, compiled once per machine, cached on disk.

CasADi evaluates an NLP's exact Hessian of the Lagrangian in its virtual machine; that evaluation is most of an
IPOPT iteration of (26) (16 ms of 25 ms on this project's 2-core machine). Generated as C and compiled with
``gcc -O1`` the MX graph of (26) evaluates its Hessian in about 7.5 ms. Compiling takes minutes (the C file of
(26) is 23 MB), so the shared library is cached: the key is a SHA-256 of the problem's serialised graph (x, p,
f, g and, when given, the Hessian), CasADi's version, the compiler and its flags. A later process with the same
problem finds the library and loads it in milliseconds; a changed problem (other robot, settings, code) has
another key and compiles its own. Two processes that need the same library at once compile it once: the second
waits on a lock file and loads what the first wrote. A library is written under a temporary name and renamed
into place, so a reader never loads a half-written one.

The cache lives in ``$GAITLIB_CACHE`` (default ``$XDG_CACHE_HOME/gaitlib`` or ``~/.cache/gaitlib``), under
``nlp/``; deleting it is always safe.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import casadi as ca

from ..environment import CACHE_ENV, environment
from ..errors import InvalidInputError, SolverFailedError

__all__ = ["CACHE_ENV", "COMPILE_FLAGS", "cache_dir", "c_compiler", "compiled_function", "compiled_nlpsol", "nlp_key"]

log = logging.getLogger(__name__)

#: -O1: measured on (26), 103 s to compile and 7.5 ms per Hessian; -O0 compiles in 25 s but evaluates in 28 ms,
#: slower than CasADi's virtual machine (16 ms)
COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Where compiled NLPs are kept: ``$GAITLIB_CACHE/nlp`` (default ``~/.cache/gaitlib/nlp``)."""
    return environment().cache_root / "nlp"


def c_compiler() -> str:
    """The C compiler: ``$CC`` or gcc, as an absolute path.

    Raises:
        InvalidInputError: none is installed.
    """
    name = environment().cc
    path = shutil.which(name)
    if path is None:
        raise InvalidInputError(f"SolverOptions.jit needs a C compiler: {name!r} (from $CC, default gcc) was not "
                                "found on PATH; install gcc or set jit=False")
    return path


def nlp_key(name: str, nlp: dict[str, Any], extra: dict[str, Any]) -> str:
    """SHA-256 of everything the compiled library depends on: the serialised graph of (x, p) -> (f, g), the
    custom Hessian if any, CasADi's version, the compiler and its flags."""
    graph = ca.Function("key", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    h = hashlib.sha256()
    for part in (name, ca.CasadiMeta.version(), c_compiler(), " ".join(COMPILE_FLAGS), graph.serialize()):
        h.update(part.encode())
        h.update(b"\0")
    if "hess_lag" in extra:
        h.update(extra["hess_lag"].serialize().encode())
    return h.hexdigest()


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive advisory lock on ``path`` (created if missing), held for the block (POSIX: imported here so
    that gaitlib imports where fcntl does not exist)."""
    import fcntl

    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _compile(solver: ca.Function, name: str, target: Path) -> None:
    """Generate the C of ``solver``'s NLP functions and compile it to ``target``, atomically."""
    # the oracle "nlp" and the derivatives IPOPT calls (nlp_grad_f, nlp_jac_g, nlp_hess_l, ...)
    _compile_functions([solver.oracle(), *(solver.get_function(n) for n in solver.get_function())], name, target,
                       "once per machine: minutes; 23 MB took 2 min, 86 MB 14 min on 2 idle cores")


#: Whether this process has compiled a node Function yet: the first compile is logged at WARNING (a pause of
#: seconds to a minute that a new user would otherwise meet in silence), naming the cache and its duration.
_first_node_compile = {"done": False}


def _announce_first() -> bool:
    """True once per process: for the first node Function this process compiles."""
    first = not _first_node_compile["done"]
    _first_node_compile["done"] = True
    return first


def _compile_functions(functions: list[ca.Function], name: str, target: Path, note: str = "",
                       announce: bool = False) -> None:
    """Generate the C of ``functions`` as one file and compile it to the shared library ``target``: written under a
    temporary name beside it and renamed into place, so that a reader never loads a half-written library. Logged at
    INFO; at WARNING with ``announce``, saying where the cache is."""
    cc = c_compiler()
    level = logging.WARNING if announce else logging.INFO
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=f".{name}-") as tmp:
        t0 = time.perf_counter()
        cg = ca.CodeGenerator(f"{name}.c")
        for fn in functions:
            cg.add(fn)
        source = Path(cg.generate(tmp + os.sep))
        if announce:
            note = (f"{note}; " if note else "") + (f"the first compile of this process: once per machine, then "
                                                     f"loaded from the cache ({CACHE_ENV} moves it, deleting it is "
                                                     f"safe)")
        log.log(level, "compiling %s (%.1f MB of C%s) into %s", name, source.stat().st_size / 1e6,
                f", {note}" if note else "", target.parent)
        partial = Path(tmp) / target.name
        run = subprocess.run([cc, *COMPILE_FLAGS, str(source), "-o", str(partial)], capture_output=True, text=True)
        if run.returncode != 0:
            raise SolverFailedError(f"compiling {name} with {cc} failed: {run.stderr.strip()[-2000:]}",
                                    status=f"compiler exit {run.returncode}")
        os.replace(partial, target)
        log.log(level, "compiled %s in %.1f s, cached in %s", name, time.perf_counter() - t0, target.parent)


def compiled_nlpsol(name: str, nlp: dict[str, Any], opts: dict[str, Any], extra: dict[str, Any]) -> ca.Function:
    """``ca.nlpsol(name, "ipopt", ...)`` on the compiled functions of ``nlp`` (an MX graph), compiled now if this
    machine's cache does not hold them yet (see the module docstring).

    Args:
        name: the solver's name (a C identifier).
        nlp: x, p, f, g as MX.
        opts: nlpsol options (IPOPT's among them).
        extra: nlpsol options that change the functions, e.g. a custom ``hess_lag``; they are part of the key.

    Raises:
        InvalidInputError: ``nlp`` is not an MX graph, or no C compiler is installed.
        SolverFailedError: the compiler failed.
    """
    if not isinstance(nlp["x"], ca.MX):
        raise InvalidInputError("SolverOptions.jit compiles the MX graph of the NLP: set graph='mx' (the expanded "
                                "SX graph of this problem is too large to compile)")
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}-{nlp_key(name, nlp, extra)[:24]}.so"
    if not target.exists():
        with _locked(target.with_suffix(".lock")):
            if not target.exists():  # another process may have compiled it while this one waited
                _compile(ca.nlpsol(name, "ipopt", nlp, {**extra, **opts}), name, target)
    return ca.nlpsol(name, "ipopt", str(target), opts)


def compiled_function(name: str, key: str, make: Callable[[], ca.Function]) -> ca.Function:
    """The Function ``make()`` as compiled C, loaded with ``ca.external``: compiled once per machine and cached like
    :func:`compiled_nlpsol`. ``key`` must name everything the Function depends on (e.g. the serialised Function it
    is derived from and the code deriving it); with CasADi's version, the compiler and its flags it keys the cache,
    so that a cached library is loaded without calling ``make`` (building a large derived Function takes seconds).
    Used for the node Functions of :mod:`gaitlib.optimization.structured` (their Hessians evaluate about 10x
    faster compiled than in CasADi's virtual machine, to the same bits on the node Functions measured).

    Raises:
        InvalidInputError: no C compiler is installed.
        SolverFailedError: the compiler failed.
    """
    cc = c_compiler()
    h = hashlib.sha256()
    for part in (name, ca.CasadiMeta.version(), cc, " ".join(COMPILE_FLAGS), key):
        h.update(part.encode())
        h.update(b"\0")
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}-{h.hexdigest()[:24]}.so"
    if not target.exists():
        with _locked(target.with_suffix(".lock")):
            if not target.exists():
                fn = make()
                if fn.name() != name:
                    raise InvalidInputError(f"compiled_function: make() built {fn.name()!r}, expected {name!r}")
                _compile_functions([fn], name, target, announce=_announce_first())
    return ca.external(name, str(target))
