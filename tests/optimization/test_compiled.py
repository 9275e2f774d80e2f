"""IPOPT on compiled derivatives (gaitlib.optimization.compiled): the same optimum as CasADi's virtual machine,
compiled once and then loaded from the cache, a new key for a changed problem, and clear errors."""

from __future__ import annotations

import logging
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gaitlib import InvalidInputError, SolverFailedError, SolverOptions
from gaitlib.optimization.compiled import CACHE_ENV, cache_dir, compiled_nlpsol, nlp_key
from gaitlib.optimization.nlp import ipopt_options, ipopt_solver

OPTS = ipopt_options(SolverOptions())


def rosenbrock(a: float = 1.0) -> dict[str, ca.MX]:
    """A small constrained NLP with a known optimum, in MX: min (a - x)^2 + 100 (y - x^2)^2 + p z^2, x + y + z = 2."""
    x, p = ca.MX.sym("x", 3), ca.MX.sym("p")
    f = (a - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2 + p * x[2] ** 2
    return {"x": x, "p": p, "f": f, "g": x[0] + x[1] + x[2]}


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    return tmp_path / "nlp"


def solve(solver: ca.Function) -> np.ndarray:
    return np.array(solver(x0=[0.5, 0.5, 0.5], p=3.0, lbg=2.0, ubg=2.0)["x"]).ravel()


def test_compiled_solver_finds_the_same_optimum_as_the_virtual_machine(cache: Path) -> None:
    nlp = rosenbrock()
    compiled = compiled_nlpsol("rosen", nlp, OPTS, {})
    reference = ca.nlpsol("rosen", "ipopt", nlp, OPTS)
    x_c, x_r = solve(compiled), solve(reference)
    assert compiled.stats()["success"]
    np.testing.assert_allclose(x_c, x_r, rtol=0, atol=1e-12)
    assert compiled.stats()["iter_count"] == reference.stats()["iter_count"]
    assert cache_dir() == cache
    assert [p.suffix for p in cache.glob("rosen-*.so")] == [".so"]


def test_second_build_loads_the_cache_without_compiling(cache: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="gaitlib.optimization.compiled"):
        compiled_nlpsol("rosen", rosenbrock(), OPTS, {})
        assert sum("compiling rosen" in r.getMessage() for r in caplog.records) == 1
        caplog.clear()
        solver = compiled_nlpsol("rosen", rosenbrock(), OPTS, {})
        assert not any("compiling" in r.getMessage() for r in caplog.records)
    np.testing.assert_allclose(solve(solver)[:2], solve(ca.nlpsol("r", "ipopt", rosenbrock(), OPTS))[:2], atol=1e-12)
    assert len(list(cache.glob("*.so"))) == 1
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]  # no temporary directory left behind


def test_a_changed_problem_has_another_key(cache: Path) -> None:
    k1, k2 = nlp_key("rosen", rosenbrock(1.0), {}), nlp_key("rosen", rosenbrock(1.5), {})
    assert k1 != k2
    assert k1 == nlp_key("rosen", rosenbrock(1.0), {})  # the same graph built again: the same key
    compiled_nlpsol("rosen", rosenbrock(1.0), OPTS, {})
    compiled = compiled_nlpsol("rosen", rosenbrock(1.5), OPTS, {})
    assert len(list(cache.glob("rosen-*.so"))) == 2
    assert solve(compiled)[0] == pytest.approx(ca.nlpsol("r", "ipopt", rosenbrock(1.5), OPTS)(
        x0=[0.5, 0.5, 0.5], p=3.0, lbg=2.0, ubg=2.0)["x"][0], abs=1e-10)


def test_ipopt_solver_compiles_when_asked(cache: Path) -> None:
    solver = ipopt_solver("rosen_jit", rosenbrock(), SolverOptions(graph="mx", jit=True))
    assert solve(solver)[0] == pytest.approx(solve(ca.nlpsol("r", "ipopt", rosenbrock(), OPTS))[0], abs=1e-12)
    assert len(list(cache.glob("rosen_jit-*.so"))) == 1


def test_jit_needs_the_mx_graph() -> None:
    with pytest.raises(InvalidInputError, match="graph='mx'.*got graph='sx'"):
        SolverOptions(jit=True)
    with pytest.raises(InvalidInputError, match="jit must be true or false, got 1"):
        SolverOptions(graph="mx", jit=1)  # type: ignore[arg-type]
    x = ca.SX.sym("x")
    with pytest.raises(InvalidInputError, match="MX graph"):
        compiled_nlpsol("sx", {"x": x, "p": ca.SX.sym("p"), "f": x**2, "g": x}, OPTS, {})


def test_a_missing_compiler_is_named(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(InvalidInputError, match="'no-such-cc'.*install gcc or set jit=False"):
        compiled_nlpsol("rosen", rosenbrock(), OPTS, {})


def test_a_failing_compiler_is_reported_with_its_exit_status(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", "false")  # a compiler that exits 1
    with pytest.raises(SolverFailedError, match="compiling rosen with .*false failed.*compiler exit 1"):
        compiled_nlpsol("rosen", rosenbrock(), OPTS, {})
    assert not list(cache.glob("*.so")) and not [p for p in cache.iterdir() if p.name.startswith(".")]


_WORKER = """
import logging, sys
import casadi as ca
sys.path.insert(0, sys.argv[1])
from test_compiled import OPTS, rosenbrock, solve
from gaitlib.optimization.compiled import compiled_nlpsol
logging.basicConfig(level=logging.INFO, stream=sys.stdout)
print("x0 =", solve(compiled_nlpsol("rosen", rosenbrock(), OPTS, {}))[0])
"""


def test_concurrent_processes_compile_the_library_once(cache: Path, tmp_path: Path) -> None:
    """Two processes that need the same library while another holds its lock: both wait, one compiles, the other
    loads what it wrote."""
    import subprocess
    import sys

    from gaitlib.optimization.compiled import _locked

    cache.mkdir(parents=True)
    target = cache / f"rosen-{nlp_key('rosen', rosenbrock(), {})[:24]}.so"
    here = str(Path(__file__).parent)
    with _locked(target.with_suffix(".lock")):
        procs = [subprocess.Popen([sys.executable, "-c", _WORKER, here], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True) for _ in range(2)]
        for p in procs:  # both wait on the lock (or are still starting): neither can finish, none has compiled
            with pytest.raises(subprocess.TimeoutExpired):
                p.wait(timeout=3.0)
        assert not target.exists()
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    assert sum(o.count("compiling rosen") for o in outs) == 1, outs
    assert all("x0 = " in o for o in outs) and target.exists()
