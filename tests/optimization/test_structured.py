"""The structured exact Hessian (gaitlib.optimization.structured) against CasADi's symbolic Hessian."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest

from gaitlib.environment import environment
from gaitlib.errors import GaitlibError, InvalidInputError
from gaitlib.optimization import compiled, structured
from gaitlib.optimization.compiled import CACHE_ENV, compiled_function
from gaitlib.optimization.structured import NodeGraph, NodeGroup

REL = 1e-12  # of the Hessian's largest entry: both are exact, they differ by rounding only (~1e-15 measured)


@pytest.fixture(autouse=True)
def private_cache(monkeypatch, tmp_path):
    """The toy node Functions are compiled here, not in (nor found in) this machine's cache."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))


def _groups() -> tuple[NodeGroup, NodeGroup]:
    z = ca.SX.sym("z", 4)  # two varying inputs, two shared
    h = ca.vertcat(z[0] ** 2 * z[2] + ca.sin(z[1] * z[3]), ca.exp(0.3 * z[0]) * z[2] * z[3] + z[1] ** 3)
    zc = ca.SX.sym("z", 3)  # one varying input (a constant at every node), two shared
    hc = ca.vertcat(ca.cos(zc[0] * zc[1]) * zc[2] ** 2, zc[1] * zc[2] * zc[0])
    return (NodeGroup("toy", ca.Function("toy", [z], [h]), dv=2),
            NodeGroup("dense", ca.Function("dense", [zc], [hc]), dv=1))


def _toy_nlp():
    """Two blocks of a coupled group (nonlinear inputs, shared inputs) and two of an uncoupled one whose varying
    input is a constant, in a ratio cost and nonlinear constraints beside the nodes."""
    toy, dense = _groups()
    x, p = ca.SX.sym("x", 7), ca.SX.sym("p", 2)
    graph = NodeGraph()
    f_num, g = p[0] * x[6] ** 2, []
    for k, (i, j) in enumerate(((0, 1), (2, 3))):
        t = ca.DM(np.linspace(0.1, 0.9, 5 + k)).T
        varying = ca.vertcat(x[i] * x[j] * t, ca.sin(x[i] + t) * x[4])
        shared = ca.vertcat(x[j] ** 2, x[4] * x[5] + p[1])
        o = graph.evaluate(toy, varying, shared)
        f_num += (1 + x[j] ** 2) * ca.sum2(o[0, :])  # the weight of row 0 depends on x: coupled
        g += [o[1, :].T * 2 + x[i], ca.vec(x[i] * x[5] * o[1, :])]
        oc = graph.evaluate(dense, ca.DM(np.linspace(0.0, 1.0, 4)).T, ca.vertcat(x[i] * x[6], x[j] - x[5]))
        g.append(ca.vec(oc))
    g.append(x[0] * x[3] * x[5])
    f = f_num / (1 + x[6] ** 2 + x[2] ** 2)
    return graph, x, p, f, ca.vertcat(*g)


def _reference(graph, x, p, f, g):
    f_plain, g_plain = graph.substitute([f, g])
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    H = ca.hessian(lam_f * f_plain + ca.dot(lam_g, g_plain), x)[0]
    return ca.Function("ref", [x, p, lam_f, lam_g], [ca.densify(H)])


@pytest.mark.parametrize("compile_nodes", ["1", "0"])
def test_structured_hessian_equals_casadi_hessian_at_random_points(monkeypatch, tmp_path, compile_nodes):
    monkeypatch.setenv(structured.COMPILE_ENV, compile_nodes)
    graph, x, p, f, g = _toy_nlp()
    hess = graph.hessian("toy_nlp", x, p, f, g)
    compiled = sorted(path.name for path in (tmp_path / "nlp").glob("*.so")) if (tmp_path / "nlp").exists() else []
    assert len(compiled) == (2 if compile_nodes == "1" else 0)  # one library per kind of node
    ref = _reference(graph, x, p, f, g)
    rng = np.random.default_rng(7)
    for _ in range(5):
        xv, pv = rng.normal(size=7), rng.normal(size=2)
        lf, lg = rng.normal(), rng.normal(size=g.numel())
        want = np.array(ref(xv, pv, lf, lg))
        got = hess.dense(xv, pv, lf, lg)
        assert np.abs(got - want).max() <= REL * np.abs(want).max()
        # the nlpsol form: the upper triangle on the declared sparsity, through the Callback
        triu = np.array(ca.densify(hess.function(xv, pv, lf, lg)))
        assert np.abs(triu - np.triu(want)).max() <= REL * np.abs(want).max()


@pytest.mark.parametrize("compile_nodes", ["1", "0"])
def test_structured_jacobian_equals_casadi_jacobian_at_random_points(monkeypatch, compile_nodes):
    monkeypatch.setenv(structured.COMPILE_ENV, compile_nodes)
    graph, x, p, f, g = _toy_nlp()
    jac = graph.jacobian("toy_nlp", x, p, g)
    (g_plain,) = graph.substitute([g])
    ref = ca.Function("ref", [x, p], [g_plain, ca.densify(ca.jacobian(g_plain, x))])
    rng = np.random.default_rng(11)
    for _ in range(5):
        xv, pv = rng.normal(size=7), rng.normal(size=2)
        g_want, J_want = (np.array(v) for v in ref(xv, pv))
        g_got, J_got = jac.dense(xv, pv)
        assert np.abs(g_got - g_want.ravel()).max() <= REL * np.abs(g_want).max()
        assert np.abs(J_got - J_want).max() <= REL * np.abs(J_want).max()
        # the nlpsol form: g and the Jacobian on the declared sparsity, through the Callback
        g_cb, J_cb = jac.function(xv, pv)
        assert np.abs(np.array(ca.densify(J_cb)) - J_want).max() <= REL * np.abs(J_want).max()
        assert np.abs(np.array(g_cb) - g_want).max() <= REL * np.abs(g_want).max()
    exact = np.array(ca.DM(ca.jacobian(g_plain, x).sparsity(), 1)) != 0
    assert not exact[np.array(ca.DM(jac.sparsity, 1)) == 0].any()


def test_declared_sparsity_holds_every_nonzero_of_the_hessian():
    graph, x, p, f, g = _toy_nlp()
    hess = graph.hessian("toy_nlp", x, p, f, g)
    f_plain, g_plain = graph.substitute([f, g])
    lam_g = ca.SX.sym("lam_g", g.numel())
    exact = ca.triu(ca.hessian(f_plain + ca.dot(lam_g, g_plain), x)[0]).sparsity()
    declared = np.array(ca.DM(hess.sparsity, 1)) != 0
    assert not (np.array(ca.DM(exact, 1)) != 0)[~declared].any()


def test_a_solve_with_the_structured_derivatives_matches_casadis():
    graph, x, p, f, g = _toy_nlp()
    f_plain, g_plain = graph.substitute([f, g])
    nlp = {"x": x, "p": p, "f": f_plain, "g": g_plain}
    opts = {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10}, "print_time": False}
    hess, jac = graph.hessian("toy_nlp", x, p, f, g), graph.jacobian("toy_nlp", x, p, g)
    own = ca.nlpsol("own", "ipopt", nlp, opts)
    chained = ca.nlpsol("chained", "ipopt", nlp, {**opts, "hess_lag": hess.function, "jac_g": jac.function})
    args = {"x0": np.full(7, 0.3), "p": [1.0, 0.2], "lbx": -2.0, "ubx": 2.0, "lbg": -1.0, "ubg": 1.0}
    a, b = own(**args), chained(**args)
    assert own.stats()["success"] and chained.stats()["success"]
    assert own.stats()["iter_count"] == chained.stats()["iter_count"]
    assert np.abs(np.array(a["x"]) - np.array(b["x"])).max() < 1e-8


def test_node_outputs_entering_nonlinearly_are_refused():
    toy, _ = _groups()
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 0)
    graph = NodeGraph()
    o = graph.evaluate(toy, ca.vertcat(x[0] * ca.DM([[1, 2]]), x[1] * ca.DM([[1, 1]])), ca.vertcat(x[2], x[0]))
    with pytest.raises(GaitlibError, match="linearly"):
        graph.hessian("bad", x, p, ca.sumsqr(o), x[0])


def test_inputs_of_the_wrong_size_are_refused():
    toy, _ = _groups()
    graph = NodeGraph()
    x = ca.SX.sym("x", 3)
    with pytest.raises(InvalidInputError, match="1 varying and 3 shared inputs, the Function takes 2 and 2"):
        graph.evaluate(toy, ca.repmat(x[0], 1, 4), ca.vertcat(x[1], x[2], x[0]))


def test_a_cached_node_library_is_loaded_without_building_its_function():
    z = ca.SX.sym("z", 2)
    built = []

    def make():
        built.append(1)
        return ca.Function("cached_node", [z], [ca.sin(z[0]) * z[1]])

    first = compiled_function("cached_node", "key-1", make)
    again = compiled_function("cached_node", "key-1", make)
    assert len(built) == 1  # compiled once, then found by its key
    assert float(first([0.3, 2.0])) == float(again([0.3, 2.0])) == pytest.approx(np.sin(0.3) * 2.0, rel=1e-15)
    compiled_function("cached_node", "key-2", make)  # another key (another node Function or code): built again
    assert len(built) == 2


def test_without_a_c_compiler_the_node_functions_run_in_the_virtual_machine(monkeypatch, caplog):
    monkeypatch.setenv("CC", "no-such-compiler-here")
    graph, x, p, f, g = _toy_nlp()
    with caplog.at_level("WARNING", logger="gaitlib.optimization.structured"):
        hess = graph.hessian("toy_nlp_vm", x, p, f, g)
    assert "virtual machine" in caplog.text and "no-such-compiler-here" in caplog.text
    ref = _reference(graph, x, p, f, g)
    xv, pv, lg = np.full(7, 0.4), np.array([0.5, -0.2]), np.linspace(-1.0, 1.0, g.numel())
    want = np.array(ref(xv, pv, 1.0, lg))
    assert np.abs(hess.dense(xv, pv, 1.0, lg) - want).max() <= REL * np.abs(want).max()


def test_an_unwritable_cache_leaves_the_node_functions_in_the_virtual_machine(monkeypatch, tmp_path, caplog):
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    monkeypatch.setenv(CACHE_ENV, str(blocked))  # the cache would be a folder under a file: cannot be created
    graph, x, p, f, g = _toy_nlp()
    with caplog.at_level("WARNING", logger="gaitlib.optimization.structured"):
        hess = graph.hessian("toy_nlp_unwritable", x, p, f, g)
    assert "virtual machine" in caplog.text
    ref = _reference(graph, x, p, f, g)
    xv, pv, lg = np.full(7, -0.3), np.array([0.7, 0.1]), np.linspace(1.0, -1.0, g.numel())
    want = np.array(ref(xv, pv, 0.5, lg))
    assert np.abs(hess.dense(xv, pv, 0.5, lg) - want).max() <= REL * np.abs(want).max()


def test_the_first_node_compile_of_a_process_says_where_its_cache_is_and_how_long_it_took(
        monkeypatch, tmp_path, caplog):
    """At WARNING, so that it shows without any logging set up; later compiles at INFO."""
    monkeypatch.setitem(compiled._first_node_compile, "done", False)  # as in a new process
    z = ca.SX.sym("z", 2)
    with caplog.at_level("INFO", logger="gaitlib.optimization.compiled"):
        compiled_function("first_node", "key-a", lambda: ca.Function("first_node", [z], [z[0] * z[1]]))
        compiled_function("first_node", "key-b", lambda: ca.Function("first_node", [z], [z[0] + z[1]]))
    cache = environment().cache_root / "nlp"
    assert cache == tmp_path / "nlp"
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warned) == 2, warned  # the first compile only: its start and its end
    assert f"into {cache}" in warned[0] and "first compile" in warned[0] and CACHE_ENV in warned[0], warned
    assert re.fullmatch(rf"compiled first_node in \d+\.\d s, cached in {re.escape(str(cache))}", warned[1]), warned
    later = [r.getMessage() for r in caplog.records if r.levelname == "INFO"]
    assert len(later) == 2 and "first compile" not in later[0], later  # the second compile: at INFO


def test_objective_gradient_and_mx_values_equal_the_inlined_nlp():
    """The optimal transition's solver without the inlined NLP: f's gradient from the structured Jacobian, and f, g
    as an MX Function calling the mapped node Functions (the same values as the substituted SX graph)."""
    graph, x, p, f, g = _toy_nlp()
    jac = graph.jacobian("toy_nlp", x, p, g, f)
    fg = graph.mx_function("toy_fg", x, p, [f, g], ["f", "g"])
    f_plain, g_plain = graph.substitute([f, g])
    ref = ca.Function("ref", [x, p], [f_plain, g_plain, ca.gradient(f_plain, x), ca.densify(ca.jacobian(g_plain, x))])
    rng = np.random.default_rng(3)
    for _ in range(5):
        xv, pv = rng.normal(size=7), rng.normal(size=2)
        f_want, g_want, grad_want, J_want = (np.array(v) for v in ref(xv, pv))
        f_got, grad_got = (np.array(ca.densify(v)) for v in jac.gradient(xv, pv))
        assert abs(f_got.item() - f_want.item()) <= REL * abs(f_want.item())
        assert np.abs(grad_got - grad_want).max() <= REL * np.abs(grad_want).max()
        _, J_got = jac.function(xv, pv)  # the Jacobian is unchanged by the objective's extra row
        assert np.abs(np.array(ca.densify(J_got)) - J_want).max() <= REL * np.abs(J_want).max()
        out = fg(x=xv, p=pv)
        assert abs(np.array(out["f"]).item() - f_want.item()) <= REL * abs(f_want.item())
        assert np.abs(np.array(out["g"]) - g_want).max() <= REL * np.abs(g_want).max()
