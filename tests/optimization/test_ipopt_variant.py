"""ipopt_variant: a second IPOPT instance on a built NLP's own problem and derivative Functions solves exactly as
an instance built from scratch with the same options (how the optimal transition's warm-start solver is built)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from gaitlib.optimization.nlp import BuiltNLP, ipopt_solver, ipopt_variant
from gaitlib.settings import SolverOptions

OTHER = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}  # what the warm-start settings change


def _nlp() -> dict[str, ca.SX]:
    """A small nonconvex NLP: Rosenbrock's valley in 3 variables on a circle, with a parameter."""
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p")
    f = (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2 + p * (x[2] - x[1] ** 2) ** 2
    return {"x": x, "p": p, "f": f, "g": ca.vertcat(ca.sumsqr(x) - 1.0, x[0] * x[2])}


def _built(name: str, **ipopt: float) -> BuiltNLP:
    solver = ipopt_solver(name, _nlp(), SolverOptions(), **ipopt)
    return BuiltNLP(solver, ca.Function("unpack", [], []), np.array([0.0, -0.1]), np.array([0.0, 0.1]),
                    np.full(3, -2.0), np.full(3, 2.0), 0.0)


def test_a_variant_solves_bit_for_bit_as_a_solver_built_with_its_options() -> None:
    default = _built("default")
    variant = ipopt_variant("variant", default, SolverOptions(), **OTHER)
    scratch = _built("scratch", **OTHER)
    x0 = np.array([0.3, 0.5, -0.2])
    got, got_stats = variant(x0, 50.0)
    want, want_stats = scratch(x0, 50.0)
    base, base_stats = default(x0, 50.0)
    assert got_stats["return_status"] == want_stats["return_status"] == "Solve_Succeeded"
    assert got_stats["iter_count"] == want_stats["iter_count"]
    assert np.array_equal(np.array(got["x"]), np.array(want["x"]))
    assert float(got["f"]) == float(want["f"])
    # the options really differ from the default instance's: another iteration path
    assert (got_stats["iter_count"], np.array(got["x"]).tobytes()) != (base_stats["iter_count"],
                                                                         np.array(base["x"]).tobytes())


def test_a_variant_calls_the_derivatives_of_the_solver_it_comes_from_and_shares_its_lock() -> None:
    default = _built("default")
    variant = ipopt_variant("variant", default, SolverOptions(), **OTHER)
    scratch = _built("scratch", **OTHER)
    for name in ("nlp_hess_l", "nlp_jac_g", "nlp_grad_f"):
        # a CasADi Function hashes by the object it wraps: the variant's is the default's, not a new one
        assert hash(variant.solver.get_function(name)) == hash(default.solver.get_function(name))
        assert hash(scratch.solver.get_function(name)) != hash(default.solver.get_function(name))
    assert variant.lock is default.lock
    assert (variant.lbx is default.lbx, variant.unpack is default.unpack) == (True, True)
