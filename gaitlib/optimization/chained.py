"""An NLP made of N copies of one step, chained by a state: its value, gradient, constraint Jacobian and exact Hessian
of the Lagrangian from the step's own small derivative Functions, shared by every step and every N.

Problem (29) is such a chain: step k of the transition depends on its own decision variables a_k (its profile's
coefficients, its duration, the slack) and on the state s_k it starts from (z2+ after the previous impact), and it
hands the next step s_{k+1} = t_k(a_k, s_k) (the reset of z2 at its impact). Written out as one expression, every
step's rows depend on all the variables of the steps before it, so CasADi's symbolic Hessian of the whole
Lagrangian is dense and its expression graph grows like N^2: 7.9 million instructions for N = 10, about 800 MB
held by the built solver. Here the derivatives are assembled by the chain rule instead (Lagrange multipliers of
the recursion, the "adjoint"): with z_k = (a_k, s_k), Z_k = dz_k/dx and q_k the step's weighted outputs,

    q_k = lam_k . g_k(z_k) + w_k e_k(z_k) + nu_k . t_k(z_k),   nu_{N-1} = lam_h . dh/dt,   nu_{k-1} = dq_k/ds_k,
    d2L/dx2 = sum_k Z_k^T (d2 q_k / dz_k^2) Z_k,     Z_{k+1} = [A_{k+1}; (dt_k/dz_k) Z_k],

where g_k are the step's constraint rows, e_k its cost term, A_k selects a_k from x and h(x, p, t_{N-1}) are the
final rows (the same numbers as CasADi's derivatives of the expanded NLP, to rounding). The objective and the
final rows must be linear in x, the costs e_k and the last state (checked), so they add no curvature.

The step's derivative Functions (outputs and Jacobian; gradient and Hessian of a weighted sum of its outputs) are
SX Functions of the step's few inputs, built once per process and shared: the solver of any N holds only them, the
sparsity patterns and IPOPT's work space. The NLP IPOPT sees is an MX graph of N calls of the step Function (its
values); the gradient, the Jacobian and the Hessian are :class:`~gaitlib.optimization.structured` Callbacks that
evaluate the step Functions step by step.
"""

from __future__ import annotations

import inspect
import logging
import os
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import GaitlibError
from .compiled import compiled_function
from .structured import COMPILE_ENV, _Buffered, _Callback, pattern_of

__all__ = ["ChainStep", "StepChain"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ChainStep:
    """One step of a chained NLP and its derivative Functions (build once, use for every N).

    Attributes:
        step: (a [na], s [ns], p [np]) -> (g [r], e [1], t [ns]): the step's constraint rows, its cost term and the
            state it hands the next step.
        jacobian: (a, s, p) -> (g, e, t, J), J the dense Jacobian of [g; e; t] in z = [a; s] ((r + 1 + ns) x (na + ns)).
        derivatives: (a, s, p, c) -> (w, H): the gradient and the dense Hessian in z of c . [g; e; t].
    """

    step: ca.Function
    jacobian: ca.Function
    derivatives: ca.Function

    @classmethod
    def of(cls, step: ca.Function) -> ChainStep:
        """The step and its derivative Functions, compiled as C (cached on disk, like the node Functions of
        :mod:`gaitlib.optimization.structured`) unless $GAITLIB_COMPILE_NODES=0 or no C compiler works."""
        return cls(step, _derived(step, "jacobian"), _derived(step, "derivatives"))

    @property
    def sizes(self) -> tuple[int, int, int]:
        """(na, ns, r)."""
        return int(self.step.nnz_in(0)), int(self.step.nnz_in(1)), int(self.step.nnz_out(0))


class StepChain:
    """The NLP min f(x, p, E) s.t. [g_0; ...; g_{N-1}; h(x, p, t_{N-1})] in bounds, with (g_k, e_k, t_k) =
    step(a_k, s_k, p), s_{k+1} = t_k, E = (e_0..e_{N-1}).

    Args:
        name: the solver's name (Callback names start with it).
        chain_step: the step and its derivatives (:class:`ChainStep`).
        x, p: MX symbols of the decision vector and the parameters.
        inputs: (a, s0): a as an na x N MX matrix of x and p (column k is a_k; each entry an entry of x or a
            function of p alone), s0 an ns x 1 MX of p.
        outer: Function (x, p, E [N], t_last [ns]) -> (f, h [nh]), linear in x, E and t_last.

    Attributes:
        f, g: the NLP's objective and constraints (MX, N calls of the step).
        grad_f, jac_g, hess_lag: nlpsol's ``grad_f``, ``jac_g`` and ``hess_lag`` Functions.
    """

    def __init__(self, name: str, chain_step: ChainStep, x: Any, p: Any, inputs: tuple[Any, Any],
                 outer: ca.Function) -> None:
        t0 = time.perf_counter()
        self.cs = chain_step
        na, ns, r = chain_step.sizes
        a, s0 = inputs
        self.n = n = int(a.shape[1])
        self.nx, self.np_ = int(x.numel()), int(p.numel())
        self.na, self.ns, self.r = na, ns, r
        if a.shape[0] != na or s0.numel() != ns:
            raise GaitlibError(f"{name}: the step takes {na} inputs and {ns} states, got {a.shape[0]} and {s0.numel()}")
        # the values, as IPOPT's NLP: N calls of the step
        s, rows, E = s0, [], []
        for k in range(n):
            g_k, e_k, t_k = chain_step.step(a[:, k], s, p)
            rows.append(g_k)
            E.append(e_k)
            s = t_k
        self.E = ca.vertcat(*E)
        self.f, h = outer(x, p, self.E, s)
        self.g = ca.vertcat(*rows, h)
        self.nh = int(h.numel())
        self.ng = n * r + self.nh
        # the outer Function's (constant) derivatives, and where a_k sits in x
        xs, Es, ts = ca.SX.sym("x", self.nx), ca.SX.sym("E", n), ca.SX.sym("t", ns)
        ps = ca.SX.sym("p", self.np_)
        fo, ho = outer(xs, ps, Es, ts)
        v = ca.vertcat(xs, Es, ts)
        if not (ca.is_linear(fo, v) and (self.nh == 0 or ca.is_linear(ho, v))):
            raise GaitlibError(f"{name}: the objective and the final rows must be linear in x, E and the last state")
        self._outer = _Buffered(ca.Function(f"{name}_outer", [ps], [ca.densify(ca.jacobian(fo, v)),
                                                                    ca.densify(ca.jacobian(ho, v))]))
        self._outer_values = _Buffered(ca.Function(f"{name}_outer_values", [xs, ps, Es, ts], [fo, ho]))
        sel = ca.Function(f"{name}_inputs", [x, p], [a, s0])
        self._inputs = _Buffered(sel)
        A = ca.jacobian(ca.vec(a), x)  # constant selection (checked)
        if ca.depends_on(A, ca.vertcat(x, p)):
            raise GaitlibError(f"{name}: each step input must be an entry of x or depend on p alone")
        A_dm = np.array(ca.Function("A", [], [ca.densify(A)])()["o0"])
        self._A = np.stack([A_dm[k * na:(k + 1) * na] for k in range(n)])  # [step, input, x]
        self._last: tuple[bytes, Any] | None = None
        self._step_jac = _Buffered(chain_step.jacobian)
        self._step_der = _Buffered(chain_step.derivatives)
        # declared sparsities: step k reads the columns of steps 0..k
        cols = np.zeros((n, self.nx), dtype=bool)
        seen = np.zeros(self.nx, dtype=bool)
        for k in range(n):
            seen |= self._A[k].any(axis=0)
            cols[k] = seen
        v_sp = ca.jacobian(ho, xs).sparsity() if self.nh else ca.Sparsity(0, self.nx)
        h_x = pattern_of(v_sp)
        # a final row that reads the costs or the last state reads every step's columns
        h_steps = np.asarray(pattern_of(ca.jacobian(ho, ca.vertcat(Es, ts)).sparsity()).any(axis=1) if self.nh
                             else np.zeros(0, dtype=bool))
        jp = np.zeros((self.ng, self.nx), dtype=bool)
        for k in range(n):
            jp[k * r:(k + 1) * r] = cols[k]
        for i in range(self.nh):
            jp[n * r + i] = h_x[i] | (cols[n - 1] if h_steps[i] else False)
        hp = np.zeros((self.nx, self.nx), dtype=bool)
        for k in range(n):
            hp |= np.outer(cols[k], cols[k])
        self.jac_sparsity = _sparsity(jp)
        self.hess_sparsity = _sparsity(np.triu(hp))
        self._jac_nz = _nz_order(self.jac_sparsity, self.nx)
        self._hess_nz = _nz_order(self.hess_sparsity, self.nx)
        self._callbacks = (
            _Callback(f"{name}_chain_grad_f", self._grad_values, ("x", "p"), (self.nx, self.np_), ("f", "grad_f_x"),
                      (ca.Sparsity.dense(1, 1), ca.Sparsity.dense(self.nx, 1))),
            _Callback(f"{name}_chain_jacobian", self._jac_values, ("x", "p"), (self.nx, self.np_), ("g", "jac_g_x"),
                      (ca.Sparsity.dense(self.ng, 1), self.jac_sparsity)),
            _Callback(f"{name}_chain_hessian", self._hess_values, ("x", "p", "lam_f", "lam_g"),
                      (self.nx, self.np_, 1, self.ng), ("triu_hess_gamma_x_x",), (self.hess_sparsity,)),
        )
        self.grad_f = self._callbacks[0].function("nlp_grad_f")
        self.jac_g = self._callbacks[1].function("nlp_jac_g")
        self.hess_lag = self._callbacks[2].function("nlp_hess_l")
        self.build_time = time.perf_counter() - t0

    # ------------------------------------------------------------------ evaluation, step by step
    def _forward(self, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], np.ndarray, np.ndarray,
                                                               list[np.ndarray], list[np.ndarray], np.ndarray]:
        """The steps' inputs, their Jacobians J_k, Z_k = dz_k/dx, and the values g, E, t_last; kept for the last
        (x, p): IPOPT asks for the gradient, the Jacobian and the Hessian at the same point."""
        key = x.tobytes() + p.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        out = self._forward_pass(x, p)
        self._last = (key, out)
        return out

    def _forward_pass(self, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], np.ndarray,
                                                                    np.ndarray, list[np.ndarray], list[np.ndarray],
                                                                    np.ndarray]:
        na, ns, r, n = self.na, self.ns, self.r, self.n
        a_all, s0 = (v.copy() for v in self._inputs(x, p))
        a_all = a_all.reshape(n, na)  # column-major na x n: row k is a_k
        s = s0
        S = np.zeros((ns, self.nx))
        Js, Zs, zs = [], [], []
        g = np.empty(n * r)
        E = np.empty(n)
        for k in range(n):
            gk, ek, tk, Jk = (v.copy() for v in self._step_jac(a_all[k], s, p))
            Jk = Jk.reshape(na + ns, r + 1 + ns).T
            Z = np.vstack([self._A[k], S])
            g[k * r:(k + 1) * r], E[k] = gk, ek[0]
            Js.append(Jk)
            Zs.append(Z)
            zs.append(np.r_[a_all[k], s])
            S = Jk[r + 1:] @ Z
            s = tk
        return a_all, Js, E, s, Zs, zs, g

    def _grad_values(self, x: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
        _, Js, E, t, Zs, _, _ = self._forward(x, p)
        Df, _ = (v.copy() for v in self._outer(p))
        f = self._outer_values(x, p, E, t)[0].copy()
        nx, n, r = self.nx, self.n, self.r
        grad = Df[:nx].copy()
        dE, dt = Df[nx:nx + n], Df[nx + n:]
        for k in range(n):
            grad += dE[k] * (Js[k][r] @ Zs[k])
        grad += dt @ (Js[-1][r + 1:] @ Zs[-1])
        return [f, grad]

    def _jac_values(self, x: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
        _, Js, E, t, Zs, _, g = self._forward(x, p)
        _, Dh = (v.copy() for v in self._outer(p))
        h = self._outer_values(x, p, E, t)[1].copy()
        nx, n, r, nh = self.nx, self.n, self.r, self.nh
        J = np.zeros((self.ng, nx))
        for k in range(n):
            J[k * r:(k + 1) * r] = Js[k][:r] @ Zs[k]
        if nh:
            Dh = Dh.reshape(nx + n + self.ns, nh).T
            J[n * r:] = Dh[:, :nx] + Dh[:, nx + n:] @ (Js[-1][r + 1:] @ Zs[-1])
            for k in range(n):
                J[n * r:] += np.outer(Dh[:, nx + k], Js[k][r] @ Zs[k])
        return [np.r_[g, h], J.ravel().take(self._jac_nz)]

    def _hess_values(self, x: np.ndarray, p: np.ndarray, lam_f: np.ndarray, lam_g: np.ndarray) -> list[np.ndarray]:
        _, _, _, _, Zs, zs, _ = self._forward(x, p)
        Df, Dh = (v.copy() for v in self._outer(p))
        nx, n, r, ns, nh, na = self.nx, self.n, self.r, self.ns, self.nh, self.na
        Dh = Dh.reshape(nx + n + ns, nh).T if nh else np.zeros((0, nx + n + ns))
        lam_h = lam_g[n * r:]
        wE = lam_f[0] * Df[nx:nx + n] + lam_h @ Dh[:, nx:nx + n]  # the weight of each step's cost term
        nu = lam_f[0] * Df[nx + n:] + lam_h @ Dh[:, nx + n:]  # the last state's weight
        H = np.zeros((nx, nx))
        for k in range(n - 1, -1, -1):
            c = np.r_[lam_g[k * r:(k + 1) * r], wE[k], nu]
            w, Hk = (v.copy() for v in self._step_der(zs[k][:na], zs[k][na:], p, c))
            Hk = Hk.reshape(na + ns, na + ns)
            H += Zs[k].T @ Hk @ Zs[k]
            nu = w[na:]  # dq_k/ds_k: the weight of step k - 1's handed state
        return [H.ravel().take(self._hess_nz)]


def _derive(step: ca.Function, kind: str) -> ca.Function:
    """The step's Jacobian Function (a, s, p) -> (g, e, t, J) or its derivatives (a, s, p, c) -> (w, H)."""
    a, s, p = (ca.SX.sym(step.name_in(i), step.sparsity_in(i)) for i in range(3))
    out = ca.vertcat(*step(a, s, p))
    z = ca.vertcat(a, s)
    if kind == "jacobian":
        return ca.Function(f"{step.name()}_jacobian", [a, s, p], [*step(a, s, p), ca.densify(ca.jacobian(out, z))],
                           {"cse": True})
    c = ca.SX.sym("c", out.numel())
    H, w = ca.hessian(ca.dot(c, out), z)
    return ca.Function(f"{step.name()}_derivatives", [a, s, p, c], [w, ca.densify(H)], {"cse": True})


def _derived(step: ca.Function, kind: str) -> ca.Function:
    """:func:`_derive`, compiled (cached on disk, keyed by the step and this code) where possible; measured on the
    (29) step: the derivatives about 10x faster than in CasADi's virtual machine, and the process holds no copy of
    their expression graph."""
    if os.environ.get(COMPILE_ENV, "1") != "0":
        try:
            key = f"{step.serialize()}|{kind}|{inspect.getsource(_derive)}"
            return compiled_function(f"{step.name()}_{kind}", key, lambda: _derive(step, kind))
        except (GaitlibError, OSError, RuntimeError) as exc:  # no compiler, an unwritable cache, a library not loaded
            log.warning("the %s of %s run in CasADi's virtual machine (%s): the same numbers, slower", kind,
                        step.name(), exc)
    return _derive(step, kind)


def _sparsity(pattern: np.ndarray) -> ca.Sparsity:
    rows, cols = np.nonzero(pattern)
    return ca.Sparsity.triplet(pattern.shape[0], pattern.shape[1], [int(i) for i in rows], [int(j) for j in cols])


def _nz_order(sp: ca.Sparsity, ncol: int) -> np.ndarray:
    """Indices into a C-order flattened dense matrix of ``sp``'s nonzeros, in CasADi's order."""
    rows, cols = sp.get_triplet()
    return np.array(rows, dtype=int) * ncol + np.array(cols, dtype=int)
