"""Input-output linearising controller (17)-(18) on the full-order state.

Outputs: y1 = z2 - v_d (11), relative degree one, and y2 = ya(q) - yd(tau(q), alpha) (13), relative
degree two. With H(q) = d(z1, y2)/dq (nq x nq) the outputs' derivatives are
dz2 = Jz1 ddq + dq^T Hess(z1) dq and ddy2 = Jy2 ddq + dq^T Hess(y2) dq, and ddq = M^-1 (u - C dq - G).
Asking for (O1)-(O2), dz2 = -eps (z2 - v_d) and ddy2 = -2 eps dy2 - eps^2 y2, gives

    u = A^-1 (desired - L_f),  A = H M^-1 (the decoupling matrix (18)),

which is (17) with the sign the seed drops (docs/design.md section 7). Since A^-1 = M H^-1, this is computed as
u = M ddq* + C dq + G with ddq* = H^-1 (desired - dH dq): no explicit inverse of M is formed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca

from .._casadi import sx_function
from ..dynamics.model import SymbolicModel
from .bezier import bezier
from .outputs import actual_outputs, phase
from .reduced import dz2
from .surface import alpha_shape

__all__ = ["ControllerFunctions", "controller_functions"]


@dataclass(frozen=True)
class ControllerFunctions:
    """``control(q, dq, alpha, z1p, z1m, v_d, eps) -> (u, y1, y2, dy2, tau, A)`` and the closed loop
    ``closed_loop(...) -> (ddq, u)`` of (21) (forward dynamics of (9) under u of (17)); ``runtime`` is ``control``
    without the decoupling matrix A (the same expressions, so the same numbers, in about three quarters of the
    instructions): what the runtime controller and its C export evaluate."""

    control: ca.Function
    closed_loop: ca.Function
    outputs: ca.Function  # (q, dq, alpha, z1p, z1m) -> (y2, dy2, tau)
    runtime: ca.Function  # (q, dq, alpha, z1p, z1m, v_d, eps) -> (u, y1, y2, dy2, tau)


@functools.lru_cache(maxsize=16)
def controller_functions(model: SymbolicModel) -> ControllerFunctions:
    """Build the controller (17) of one robot as CasADi Functions."""
    nq = model.nq
    q, dq = ca.SX.sym("q", nq), ca.SX.sym("dq", nq)
    alpha = ca.SX.sym("alpha", *alpha_shape(nq))
    z1p, z1m = ca.SX.sym("z1_plus"), ca.SX.sym("z1_minus")
    v_d, eps = ca.SX.sym("v_d"), ca.SX.sym("epsilon")
    z1 = model.z1(q)
    tau = phase(z1, z1p, z1m)
    y2 = actual_outputs(q) - bezier(alpha, tau)
    out = ca.vertcat(z1, y2)
    H = ca.jacobian(out, q)  # rows: dz1/dq (so z2 = H[0] dq), dy2/dq
    rates = H @ dq  # (z2, dy2)
    drift = ca.jtimes(rates, q, dq)  # dH/dt dq
    z2, dy2 = rates[0], rates[1:]
    desired = ca.vertcat(dz2(z2, v_d, eps), -2.0 * eps * dy2 - eps**2 * y2)
    ddq_star = ca.solve(H, desired - drift)
    u = model.inverse_dynamics(q, dq, ddq_star)
    M = model.M(q)
    A = H @ ca.solve(M, ca.SX.eye(nq))  # decoupling matrix (18), for inspection only
    args = [q, dq, alpha, z1p, z1m, v_d, eps]
    names = ["q", "dq", "alpha", "z1_plus", "z1_minus", "v_d", "epsilon"]
    control = sx_function("control", args, [u, z2 - v_d, y2, dy2, tau, A], names,
                          ["u", "y1", "y2", "dy2", "tau", "A"])
    runtime = sx_function("runtime", args, [u, z2 - v_d, y2, dy2, tau], names, ["u", "y1", "y2", "dy2", "tau"])
    ddq = model.forward_dynamics(q, dq, u)
    closed_loop = sx_function("closed_loop", args, [ddq, u], names, ["ddq", "u"])
    outputs = sx_function("outputs", [q, dq, alpha, z1p, z1m], [y2, dy2, tau],
                          names[:5], ["y2", "dy2", "tau"])
    return ControllerFunctions(control=control, closed_loop=closed_loop, outputs=outputs, runtime=runtime)
