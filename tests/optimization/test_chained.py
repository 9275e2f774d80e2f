"""The chained NLP's derivatives (gaitlib.optimization.chained) against CasADi's on the expanded NLP, and (29) built
on them against (29) expanded."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gaitlib.errors import GaitlibError
from gaitlib.library import open_default_library
from gaitlib.optimization import structured
from gaitlib.optimization.chained import ChainStep, StepChain
from gaitlib.optimization.compiled import CACHE_ENV
from gaitlib.settings import SolverOptions
from gaitlib.transitions import same_surface

REL = 1e-12  # of the largest entry: both are exact, they differ by rounding only


def _toy_step() -> ca.Function:
    a, s, p = ca.SX.sym("a", 3), ca.SX.sym("s", 2), ca.SX.sym("p", 2)
    g = ca.vertcat(ca.sin(a[0] * s[0]) + a[1] ** 2 * p[0], a[2] * s[1] - ca.exp(0.2 * a[0]), s[0] * s[1] * a[1])
    e = a[0] ** 2 * s[0] + ca.cos(a[2]) * p[1]
    t = ca.vertcat(s[0] * ca.cos(a[1]) + a[2], s[1] + 0.3 * a[0] * s[0] ** 2)
    return ca.Function("toy_step", [a, s, p], [g, e, t], ["a", "s", "p"], ["g", "e", "t"])


def _toy_chain(n: int, sym):
    """n steps over x = [a_0 shared sigma-like entry, per step 2 entries]: a_k = (x[0], x[1 + 2k], x[2 + 2k]) but the
    first step's first input from p; the objective and the final rows linear in x, E and the last state."""
    step = _toy_step()
    x, p = sym.sym("x", 1 + 2 * n), sym.sym("p", 2)
    a = ca.horzcat(*[ca.vertcat(p[1] if k == 0 else x[0], x[1 + 2 * k], x[2 + 2 * k]) for k in range(n)])
    s0 = ca.vertcat(p[0], 0.5)
    xs, ps, Es, ts = ca.SX.sym("x", 1 + 2 * n), ca.SX.sym("p", 2), ca.SX.sym("E", n), ca.SX.sym("t", 2)
    h = ca.vertcat(ts[0] - ps[1], ts[1] + xs[1] + 0.5 * Es[0])  # the second final row reads a cost too
    outer = ca.Function("toy_outer", [xs, ps, Es, ts], [ca.sum1(Es) * ps[0] + 3 * xs[0], h])
    return step, x, p, (a, s0), outer


def _expanded(n: int):
    """The same NLP written out in SX, and CasADi's derivatives of it."""
    step, x, p, (a, s0), outer = _toy_chain(n, ca.SX)
    s, rows, E = s0, [], []
    for k in range(n):
        g_k, e_k, s = step(a[:, k], s, p)
        rows.append(g_k)
        E.append(e_k)
    f, h = outer(x, p, ca.vertcat(*E), s)
    g = ca.vertcat(*rows, h)
    lf, lg = ca.SX.sym("lf"), ca.SX.sym("lg", g.numel())
    return ca.Function("ref", [x, p, lf, lg], [f, g, ca.gradient(f, x), ca.densify(ca.jacobian(g, x)),
                                               ca.densify(ca.hessian(lf * f + ca.dot(lg, g), x)[0])])


@pytest.mark.parametrize("compile_steps", ["1", "0"])
def test_chained_derivatives_equal_casadi_on_the_expanded_nlp(monkeypatch, tmp_path, compile_steps):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    monkeypatch.setenv(structured.COMPILE_ENV, compile_steps)
    n = 4
    step, x, p, inputs, outer = _toy_chain(n, ca.MX)
    chain = StepChain("toy", ChainStep.of(step), x, p, inputs, outer)
    assert len(list((tmp_path / "nlp").glob("*.so")) if (tmp_path / "nlp").exists() else []) == (
        2 if compile_steps == "1" else 0)
    values = ca.Function("values", [x, p], [chain.f, chain.g])
    ref = _expanded(n)
    rng = np.random.default_rng(5)
    for _ in range(5):
        xv, pv = rng.normal(size=1 + 2 * n), rng.normal(size=2)
        lf, lg = rng.normal(), rng.normal(size=chain.ng)
        f_w, g_w, grad_w, J_w, H_w = (np.array(v) for v in ref(xv, pv, lf, lg))
        f_v, g_v = (np.array(v) for v in values(xv, pv))
        assert np.array_equal(f_v, f_w) and np.array_equal(g_v, g_w)  # the same expressions, evaluated alike
        f_g, grad = (np.array(ca.densify(v)) for v in chain.grad_f(xv, pv))
        assert f_g.item() == pytest.approx(f_w.item(), rel=REL)
        assert np.abs(grad - grad_w).max() <= REL * np.abs(grad_w).max()
        g_j, J = (np.array(ca.densify(v)) for v in chain.jac_g(xv, pv))
        assert np.abs(g_j - g_w).max() <= REL * np.abs(g_w).max()
        assert np.abs(J - J_w).max() <= REL * np.abs(J_w).max()
        H = np.array(ca.densify(chain.hess_lag(xv, pv, lf, lg)))
        assert np.abs(H - np.triu(H_w)).max() <= REL * np.abs(H_w).max()


def test_a_nonlinear_objective_is_refused():
    step, x, p, inputs, _ = _toy_chain(2, ca.MX)
    xs, ps, Es, ts = ca.SX.sym("x", 5), ca.SX.sym("p", 2), ca.SX.sym("E", 2), ca.SX.sym("t", 2)
    outer = ca.Function("bad", [xs, ps, Es, ts], [Es[0] * Es[1], ts[0]])
    with pytest.raises(GaitlibError, match="linear"):
        StepChain("bad", ChainStep.of(step), x, p, inputs, outer)


def test_same_surface_on_the_chain_solves_as_the_expanded_nlp():
    """(29) on the chained step Function: the same derivatives as CasADi's on the expanded graph (to rounding),
    the same bounds and row names, and the same optimum."""
    g = open_default_library().gait(0.30)
    n = 2
    chained = same_surface._build29(g.params, g.settings, SolverOptions(), n)
    expanded = same_surface._build29_expanded(g.params, g.settings, SolverOptions(), n)
    assert chained.blocks == expanded.blocks
    assert np.array_equal(chained.lbg, expanded.lbg) and np.array_equal(chained.ubg, expanded.ubg)
    assert np.array_equal(chained.lbx, expanded.lbx) and np.array_equal(chained.ubx, expanded.ubx)
    problem = same_surface.SameSurfaceProblem(g, steps=n)
    plan = problem.solve(0.285, 0.20)
    original = same_surface._build29
    try:
        same_surface._build29 = lambda *args: expanded  # type: ignore[assignment]
        reference = same_surface.SameSurfaceProblem(g, steps=n).solve(0.285, 0.20)
    finally:
        same_surface._build29 = original
    assert plan.status == reference.status == {"same_surface_29": "Solve_Succeeded"}
    assert plan.J2 == pytest.approx(reference.J2, rel=1e-9)
