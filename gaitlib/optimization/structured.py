"""The exact Hessian of an NLP's Lagrangian, and its constraint Jacobian, by the chain rule through its node
Functions.

The optimal transition evaluates the same two Functions at hundreds of nodes: the torques (17) and path margins
at the Chebyshev nodes of every step (33 inputs: z1, z2, dz2, alpha, z1+, z1-), and the swing-foot clearance at
the dense phases (31 inputs). CasADi's symbolic Hessian of the whole Lagrangian inlines the second derivatives of
every node, and those are almost all of its cost (for N = 3: 13.9 M instructions, 123 nodes x 115 k for the
dynamics node's 33 x 33 Hessian).

Here the Lagrangian is written L(x) = Phi(x, O(x)), where O stacks the node outputs o_n = h(z_n), z_n = Y_n(x)
the node's inputs, and Phi is linear in O (an integrand or a margin enters the cost and the constraints
linearly). With c = dPhi/dO (a function of x and the multipliers only), the second-order chain rule is

    d2L/dx2 = d2Psi/dx2 + sum_n J_n^T H_n J_n + S + S^T,     Psi = Phi + W . Y(x),

where J_n = dY_n/dx, H_n = d2(c_n . h)/dz2 at z_n, W stacks w_n = d(c_n . h)/dz, and S = sum_n J_n^T G_n^T
dc_n/dx with G_n the Jacobian of the outputs whose c depends on x (the effort integrand: its weight
T / (m g d) moves with the step time and the step lengths). The node Hessians H_n, w_n and G_n come from one
small Function per kind of node, mapped over the nodes and compiled as C (cached per machine,
:func:`gaitlib.optimization.compiled.compiled_function`; CasADi's virtual machine without a C compiler);
Psi's Hessian is a cheap SX Function (the node Functions are not in it); the products are numpy's.

A node's inputs are split into the ``dv`` that vary from node to node (z1, z2, dz2) and the shared ones that are
the same expressions at every node of a block (one step's alpha, z1+, z1-): J_n^T H_n J_n is then summed with
the shared Jacobian factored out, so that the sum costs about as much as one node per block.

The constraint Jacobian is the first-order rule, dg/dx = dg~/dx + dg~/dO D(z) dY/dx, with D the node Functions'
Jacobians from a second compiled Function per kind of node (:class:`StructuredJacobian`).

Measured on the N = 3 optimal transition (an AMD EPYC): the Hessian about 8 ms per evaluation instead of 113 ms,
the Jacobian about 3 ms instead of 18 ms; the solver builds in about 10 s instead of 25-40 s (CasADi no longer
differentiates the inlined NLP).
"""

from __future__ import annotations

import functools
import inspect
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse

from ..environment import COMPILE_ENV, environment
from ..errors import GaitlibError, InvalidInputError
from .compiled import compiled_function

__all__ = ["COMPILE_ENV", "NodeGroup", "NodeGraph", "StructuredHessian", "StructuredJacobian"]

log = logging.getLogger(__name__)

#: Set to 0 to evaluate the node Functions in CasADi's virtual machine instead of compiled C (the same numbers,
#: about 10x slower node Hessians).


@dataclass(frozen=True)
class NodeGroup:
    """One kind of node: an SX Function h: z -> o evaluated at many nodes of an NLP.

    Attributes:
        name: a C identifier (the compiled node Function's name starts with it).
        h: one input z (d: the first ``dv`` vary from node to node, the rest are shared within a block), one
            output o (r).
        dv: how many of z's entries vary from node to node.
    """

    name: str
    h: ca.Function
    dv: int

    @property
    def d(self) -> int:
        return int(self.h.nnz_in(0))

    @property
    def r(self) -> int:
        return int(self.h.nnz_out(0))

    def node_derivatives(self, coupled: tuple[int, ...] = ()) -> ca.Function:
        """(z, c) -> (o, w, H, G): o = h(z), w = d(c . h)/dz, H = d2(c . h)/dz2, G = d o[coupled] / dz (the rows
        of o whose weight in the Lagrangian depends on x, e.g. an integrand times the step time)."""
        z = ca.SX.sym("z", self.d)
        c = ca.SX.sym("c", self.r)
        o = self.h(z)
        H, w = ca.hessian(ca.dot(c, o), z)
        G = ca.jacobian(o[list(coupled)], z) if coupled else ca.SX(0, self.d)
        return ca.Function(f"{self.name}_node_derivatives", [z, c], [o, w, ca.densify(H), ca.densify(G)],
                           ["z", "c"], ["o", "w", "H", "G"], {"cse": True})

    def node_jacobian(self) -> ca.Function:
        """z -> (o, D): o = h(z), D = do/dz (r x d)."""
        z = ca.SX.sym("z", self.d)
        o = self.h(z)
        return ca.Function(f"{self.name}_node_jacobian", [z], [o, ca.densify(ca.jacobian(o, z))], ["z"], ["o", "D"],
                           {"cse": True})


@dataclass
class _Block:
    group: NodeGroup
    varying: Any  # dv x m, in x and p
    shared: Any  # ds x 1, in x and p
    o: Any  # r x m symbols

    @property
    def m(self) -> int:
        return int(self.varying.shape[1])


@dataclass
class NodeGraph:
    """The node blocks of an NLP while it is built: the NLP's expressions see each block's outputs as symbols
    (:meth:`evaluate`); :meth:`substitute` gives the plain expressions, :meth:`hessian` and :meth:`jacobian` the
    structured derivatives."""

    sym: Any = ca.SX
    blocks: list[_Block] = field(default_factory=list)
    _layouts: dict[int, tuple[Any, _Layout]] = field(default_factory=dict, repr=False)

    def layout(self, x: Any) -> _Layout:
        """Where the blocks sit in O and Y, and Y's Jacobian in x: computed once per x, shared by the Hessian and
        the Jacobian (one copy of dY/dx's expression graph)."""
        held = self._layouts.get(id(x))
        if held is None or held[0] is not x or held[1].n_blocks != len(self.blocks):
            held = (x, _Layout(self, x))
            self._layouts[id(x)] = held
        return held[1]

    def evaluate(self, group: NodeGroup, varying: Any, shared: Any) -> Any:
        """h at the m nodes whose inputs are [varying[:, i]; shared]: an r x m symbol standing for the outputs."""
        varying, shared = self.sym(varying), self.sym(shared)
        if varying.shape[0] != group.dv or varying.shape[0] + shared.numel() != group.d:
            raise InvalidInputError(f"node group {group.name}: {varying.shape[0]} varying and {shared.numel()} "
                                    f"shared inputs, the Function takes {group.dv} and {group.d - group.dv}")
        o = self.sym.sym(f"{group.name}{len(self.blocks)}", group.r, varying.shape[1])
        self.blocks.append(_Block(group, varying, ca.vec(shared), o))
        return o

    def _outputs(self) -> tuple[list[Any], list[Any]]:
        symbols, values = [], []
        for b in self.blocks:
            z = ca.vertcat(b.varying, ca.repmat(b.shared, 1, b.m))
            symbols.append(b.o)
            values.append(b.group.h.map(b.m)(z))
        return symbols, values

    def substitute(self, exprs: Sequence[Any]) -> list[Any]:
        """``exprs`` with every block's output symbols replaced by h at its nodes (the NLP as written plainly)."""
        symbols, values = self._outputs()
        return list(ca.substitute(list(exprs), symbols, values))

    def mx_function(self, name: str, x: Any, p: Any, exprs: Sequence[Any], names_out: Sequence[str] | None = None
                    ) -> ca.Function:
        """``exprs`` (written in x, p and the blocks' symbols) as an MX Function (x, p) -> exprs that calls each
        block's node Function, mapped over its nodes, instead of inlining it as :meth:`substitute` does: the NLP's
        values without a copy of every node's expression graph (an SX Function holds its graph, about 125 bytes an
        instruction; the inlined optimal transition is about 0.3 million instructions a step)."""
        xm, pm = ca.MX.sym("x", x.sparsity()), ca.MX.sym("p", p.sparsity())
        inputs = ca.Function(f"{name}_node_inputs", [x, p],
                             [ca.vertcat(b.varying, ca.repmat(b.shared, 1, b.m)) for b in self.blocks])
        z: Any = inputs(xm, pm)
        z = [z] if not isinstance(z, (list, tuple)) else z
        values = [b.group.h.map(b.m)(zb) for b, zb in zip(self.blocks, z, strict=True)]
        outer = _cse_function(f"{name}_outer", [x, p, *[b.o for b in self.blocks]], list(exprs))
        called: Any = outer(xm, pm, *values)
        out: list[Any] = list(called) if isinstance(called, (list, tuple)) else [called]
        return ca.Function(name, [xm, pm], out, ["x", "p"], list(names_out) if names_out else
                           [f"o{i}" for i in range(len(out))])

    def hessian(self, name: str, x: Any, p: Any, f: Any, g: Any) -> StructuredHessian:
        """The structured exact Hessian of lam_f f + lam_g . g (f, g written in x, p and the blocks' symbols)."""
        return StructuredHessian(name, self, x, p, f, g)

    def jacobian(self, name: str, x: Any, p: Any, g: Any, f: Any = None) -> StructuredJacobian:
        """The structured Jacobian of g (written in x, p and the blocks' symbols), and the gradient of f if given."""
        return StructuredJacobian(name, self, x, p, g, f)


class _Layout:
    """Where every block's outputs sit in O, its inputs in Y (block by block: [vec(V); S]), and which nodes of
    each group's mapped Function are its."""

    def __init__(self, graph: NodeGraph, x: Any) -> None:
        if not isinstance(x, ca.SX):
            raise InvalidInputError("the structured derivatives are built on SX graphs")
        self.blocks: list[dict[str, Any]] = []
        self.groups: dict[str, dict[str, Any]] = {}
        Y_parts, o_at, y_at = [], 0, 0
        for b in graph.blocks:
            gr, m = b.group, b.m
            ds = gr.d - gr.dv
            entry = self.groups.setdefault(gr.name, {"group": gr, "blocks": [], "m": 0})
            info = {"group": gr, "m": m, "node0": entry["m"],
                    "o": o_at + np.arange(gr.r * m).reshape(m, gr.r),  # [node, row] -> index in O
                    "v": y_at + np.arange(gr.dv * m).reshape(m, gr.dv),  # [node, varying input] -> index in Y
                    "s": y_at + gr.dv * m + np.arange(ds)}  # [shared input] -> index in Y
            self.blocks.append(info)
            entry["blocks"].append(info)
            entry["m"] += m
            Y_parts += [ca.vec(b.varying), b.shared]
            o_at += gr.r * m
            y_at += gr.dv * m + ds
        self.n_blocks = len(graph.blocks)
        self.O = ca.vertcat(*[ca.vec(b.o) for b in graph.blocks])
        self.Y = ca.vertcat(*Y_parts)
        self.JY = ca.jacobian(self.Y, x)
        self.nx, self.nO, self.nY = x.numel(), self.O.numel(), self.Y.numel()
        JY_sp = pattern_of(self.JY.sparsity())
        for info in self.blocks:
            info["varies"] = bool(JY_sp[info["v"].ravel()].any())  # False: the varying inputs are constants
            info["input_cols"] = JY_sp[np.r_[info["v"].ravel(), info["s"]]].any(axis=0)
        for entry in self.groups.values():  # where each node's z and c sit in Y and O: [input, node] gathers
            entry["z_idx"] = np.hstack([np.vstack([info["v"].T, np.repeat(info["s"][:, None], info["m"], axis=1)])
                                        for info in entry["blocks"]])
            entry["o_idx"] = np.hstack([info["o"].T for info in entry["blocks"]])

    def node_jacobians(self, info: dict[str, Any], Jv: Any, Js: np.ndarray, D: np.ndarray) -> np.ndarray:
        """[node, output, x column] of d o_n / dx on the block's columns: D_n (r x d) [Jv_n; Js]."""
        dv = info["group"].dv
        out = D[:, :, dv:] @ Js
        if info["varies"]:
            out += np.matmul(D[:, :, :dv], Jv)
        return np.asarray(out)


class StructuredHessian:
    """The hess_lag Function of nlpsol (x, p, lam_f, lam_g) -> triu(d2L/dx2), evaluated by the chain rule of the
    module docstring. Keep this object alive as long as a solver uses :attr:`function` (a CasADi Callback)."""

    def __init__(self, name: str, graph: NodeGraph, x: Any, p: Any, f: Any, g: Any) -> None:
        t0 = time.perf_counter()
        L = self._layout = graph.layout(x)
        self.nx, self.np_, self.ng = x.numel(), p.numel(), g.numel()
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self.ng)
        Phi = lam_f * f + ca.dot(lam_g, g)
        c = ca.gradient(Phi, L.O)
        if ca.depends_on(c, L.O):
            raise GaitlibError("the structured Hessian needs the node outputs to enter the Lagrangian linearly")
        # the rows of each group whose weight c depends on x (coupled): their Jacobians G enter S
        depends: np.ndarray = np.asarray(pattern_of(ca.jacobian(c, x).sparsity()).any(axis=1))
        coupled: dict[str, set[int]] = {gname: set() for gname in L.groups}
        for info in L.blocks:
            rows = depends[info["o"]].any(axis=0)
            coupled[info["group"].name].update(int(j) for j in np.flatnonzero(rows))
        self.coupled = {gname: tuple(sorted(rows_)) for gname, rows_ in coupled.items()}
        coupled_rows: list[int] = []
        for info in L.blocks:
            cg = self.coupled[info["group"].name]
            info["coupled"] = len(coupled_rows) + np.arange(info["m"] * len(cg)).reshape(info["m"], len(cg))
            coupled_rows += [int(k) for k in info["o"][:, list(cg)].ravel()]
        W = ca.SX.sym("W", L.nY)
        JC = ca.jacobian(c[coupled_rows] if coupled_rows else ca.SX(0, 1), x)
        H1 = ca.hessian(Phi + ca.dot(W, L.Y), x)[0]
        self._first = _Buffered(_cse_function(f"{name}_chain", [x, p, lam_f, lam_g],
                                                 [L.Y, ca.densify(L.JY), c, ca.densify(JC)]))
        self._second = _Buffered(_cse_function(f"{name}_outer_hessian", [x, p, lam_f, lam_g, L.O, W],
                                                  [ca.densify(H1)]))
        self._maps = {gname: _Buffered(_node_function(entry["group"], self.coupled[gname]).map(entry["m"], "serial"))
                      for gname, entry in L.groups.items()}
        # the declared sparsity: Psi's, and each block's columns (its inputs' and its coupled weights')
        pattern = pattern_of(H1.sparsity())
        JC_sp = pattern_of(JC.sparsity())
        for info in L.blocks:
            cols = info["input_cols"].copy()
            if info["coupled"].size:
                cols |= JC_sp[info["coupled"].ravel()].any(axis=0)
            pattern |= np.outer(cols, cols)
            info["cols"] = np.flatnonzero(cols)  # the block's columns of x: its products are computed on these only
        rows, cols_ = np.nonzero(np.triu(pattern))
        self.sparsity = ca.Sparsity.triplet(self.nx, self.nx, [int(i) for i in rows], [int(j) for j in cols_])
        nz_rows, nz_cols = self.sparsity.get_triplet()  # the order of a DM's nonzeros on this sparsity
        self._nz = np.array(nz_rows, dtype=int) * self.nx + np.array(nz_cols, dtype=int)  # into H's C-order flat
        self._callback = _Callback(f"{name}_structured_hessian", self.triu_nonzeros,
                                   ("x", "p", "lam_f", "lam_g"), (self.nx, self.np_, 1, self.ng),
                                   ("triu_hess_gamma_x_x",), (self.sparsity,))
        self.function = self._callback.function("nlp_hess_l")
        self.build_time = time.perf_counter() - t0
        log.info("structured Hessian %s: %d node groups, %d blocks, %d nonzeros, built in %.1f s", name,
                 len(L.groups), len(L.blocks), self.sparsity.nnz(), self.build_time)

    def dense(self, x: Any, p: Any, lam_f: Any, lam_g: Any) -> np.ndarray:
        """The full Hessian d2L/dx2 (nx x nx) at (x, p, lam_f, lam_g), by the chain rule."""
        L = self._layout
        Y, JYt, c, JCt = self._first(x, p, lam_f, lam_g)  # J^T: dense outputs are column-major
        JY, JC = JYt.reshape(self.nx, -1).T.copy(), JCt.reshape(self.nx, -1).T.copy()
        O, W = np.zeros(L.nO), np.zeros(L.nY)
        H = np.zeros((self.nx, self.nx))
        for gname, entry in L.groups.items():
            gr = entry["group"]
            M, d, dv, nc = entry["m"], gr.d, gr.dv, len(self.coupled[gname])
            o, w, Hn, G = self._maps[gname](Y[entry["z_idx"]].T, c[entry["o_idx"]].T)
            o, w, Hn, G = o.reshape(M, gr.r), w.reshape(M, d), Hn.reshape(M, d, d), G.reshape(M, d, nc)
            for info in entry["blocks"]:
                m, cols = info["m"], info["cols"]
                nodes = slice(info["node0"], info["node0"] + m)
                O[info["o"]] = o[nodes]
                W[info["v"]] = w[nodes, :dv]
                W[info["s"]] = w[nodes, dv:].sum(axis=0)
                Hb = Hn[nodes]  # symmetric: [node, i, j]
                Js = JY[np.ix_(info["s"], cols)]  # [shared input, x]
                local = Js.T @ Hb[:, dv:, dv:].sum(axis=0) @ Js
                Jv = None
                if info["varies"]:
                    Jv = JY[np.ix_(info["v"].ravel(), cols)].reshape(m, dv, cols.size)  # [node, varying input, x]
                    Jv2 = Jv.reshape(m * dv, cols.size)
                    local += Jv2.T @ np.matmul(Hb[:, :dv, :dv], Jv).reshape(m * dv, cols.size)
                    B = Jv2.T @ Hb[:, :dv, dv:].reshape(m * dv, d - dv) @ Js
                    local += B + B.T
                if nc:
                    JCb = JC[np.ix_(info["coupled"].ravel(), cols)].reshape(m, nc, cols.size)
                    E = np.matmul(G[nodes], JCb)  # [node, input, x]: G_n^T dc_n/dx
                    S = Js.T @ E[:, dv:].sum(axis=0)
                    if Jv is not None:
                        S += Jv.reshape(m * dv, cols.size).T @ E[:, :dv].reshape(m * dv, cols.size)
                    local += S + S.T
                H[np.ix_(cols, cols)] += local
        H += self._second(x, p, lam_f, lam_g, O, W)[0].reshape(self.nx, self.nx)
        return H

    def triu_nonzeros(self, x: Any, p: Any, lam_f: Any, lam_g: Any) -> list[np.ndarray]:
        """The nonzeros of triu(d2L/dx2) on :attr:`sparsity`, in CasADi's order."""
        return [self.dense(x, p, lam_f, lam_g).ravel().take(self._nz)]


class StructuredJacobian:
    """The jac_g Function of nlpsol (x, p) -> (g, dg/dx): dg/dx = dg~/dx + dg~/dO D(z) dY/dx, with D the node
    Functions' Jacobians (compiled like the Hessian's); with an objective f, also nlpsol's grad_f (x, p) -> (f,
    df/dx) by the same rule (:attr:`gradient`; the two share the evaluation at the same point). Keep this object
    alive as long as a solver uses :attr:`function` or :attr:`gradient` (CasADi Callbacks)."""

    def __init__(self, name: str, graph: NodeGraph, x: Any, p: Any, g: Any, f: Any = None) -> None:
        t0 = time.perf_counter()
        L = self._layout = graph.layout(x)
        self.nx, self.np_, self.ng = x.numel(), p.numel(), g.numel()
        self.nf = 0 if f is None else 1
        rows = g if f is None else ca.vertcat(f, g)
        Jx, Jo = _jacobian_by_rows(rows, x), _jacobian_by_rows(rows, L.O)
        self._first = _Buffered(_cse_function(f"{name}_inputs", [x, p], [L.Y, ca.densify(L.JY)]))
        self._outer = _Buffered(_cse_function(f"{name}_outer_jacobian", [x, p, L.O], [rows, Jx, Jo]))
        self._maps = {gname: _Buffered(_node_jacobian_function(entry["group"]).map(entry["m"], "serial"))
                      for gname, entry in L.groups.items()}
        self._jx = tuple(np.array(v, dtype=int) for v in Jx.sparsity().get_triplet())
        jo_rows, jo_cols = (np.array(v, dtype=int) for v in Jo.sparsity().get_triplet())
        # d rows~/dO as CSR; CSR position i holds CasADi's nonzero _jo_order[i]
        self._jo = scipy.sparse.csr_matrix((np.arange(1, jo_rows.size + 1, dtype=float), (jo_rows, jo_cols)),
                                           shape=(self.nf + self.ng, L.nO))
        self._jo_order = self._jo.data.astype(int) - 1
        # declared sparsity: dg~/dx's, and every row that reads a block's output on the block's input columns
        pattern = pattern_of(Jx.sparsity())
        block_of = np.full(L.nO, -1)
        for b, info in enumerate(L.blocks):
            block_of[info["o"].ravel()] = b
            info["jac_cols"] = np.flatnonzero(info["input_cols"])
        for r, k in zip(jo_rows, jo_cols, strict=True):
            pattern[r, L.blocks[block_of[k]]["jac_cols"]] = True
        rows_, cols_ = np.nonzero(pattern[self.nf:])
        self.sparsity = ca.Sparsity.triplet(self.ng, self.nx, [int(i) for i in rows_], [int(j) for j in cols_])
        nz_rows, nz_cols = self.sparsity.get_triplet()  # the order of a DM's nonzeros on this sparsity
        self._nz = np.array(nz_rows, dtype=int) * self.nx + np.array(nz_cols, dtype=int)  # into J's C-order flat
        self._last: tuple[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
        self._callback = _Callback(f"{name}_structured_jacobian", self.values, ("x", "p"), (self.nx, self.np_),
                                   ("g", "jac_g_x"), (ca.Sparsity.dense(self.ng, 1), self.sparsity))
        self.function = self._callback.function("nlp_jac_g")
        self.gradient: ca.Function | None = None
        if f is not None:
            self._grad_callback = _Callback(f"{name}_structured_gradient", self.gradient_values, ("x", "p"),
                                            (self.nx, self.np_), ("f", "grad_f_x"),
                                            (ca.Sparsity.dense(1, 1), ca.Sparsity.dense(self.nx, 1)))
            self.gradient = self._grad_callback.function("nlp_grad_f")
        self.build_time = time.perf_counter() - t0
        log.info("structured Jacobian %s: %d nonzeros, built in %.1f s", name, self.sparsity.nnz(), self.build_time)

    def dense(self, x: Any, p: Any) -> tuple[np.ndarray, np.ndarray]:
        """(g, dg/dx as an ng x nx array) at (x, p), by the chain rule (with an objective f: [f; g] and its
        Jacobian, f first)."""
        L = self._layout
        Y, JYt = self._first(x, p)
        JY = JYt.reshape(self.nx, -1).T.copy()
        O = np.zeros(L.nO)
        dO = np.zeros((L.nO, self.nx))  # d O / dx
        for gname, entry in L.groups.items():
            gr = entry["group"]
            o, D = self._maps[gname](Y[entry["z_idx"]].T)
            o, D = o.reshape(entry["m"], gr.r), D.reshape(entry["m"], gr.d, gr.r).transpose(0, 2, 1)
            for info in entry["blocks"]:
                m, cols, dv = info["m"], info["jac_cols"], gr.dv
                nodes = slice(info["node0"], info["node0"] + m)
                O[info["o"]] = o[nodes]
                Jv = JY[np.ix_(info["v"].ravel(), cols)].reshape(m, dv, cols.size) if info["varies"] else None
                Js = JY[np.ix_(info["s"], cols)]
                dO[np.ix_(info["o"].ravel(), cols)] = L.node_jacobians(info, Jv, Js, D[nodes]).reshape(-1, cols.size)
        g, jx, jo = self._outer(x, p, O)
        self._jo.data[:] = jo[self._jo_order]
        J = np.asarray(self._jo @ dO)
        J[self._jx] += jx
        return g.copy(), J

    def _at(self, x: Any, p: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f and g, the nonzeros of dg/dx on :attr:`sparsity`, df/dx) at (x, p); the last point's are kept (IPOPT
        asks for the gradient and the Jacobian at the same x), not the dense Jacobian (17 MB for N = 10)."""
        x, p = np.asarray(x, dtype=float), np.asarray(p, dtype=float)
        key = x.tobytes() + p.tobytes()
        if self._last is None or self._last[0] != key:
            g, J = self.dense(x, p)
            grad = J[0].copy() if self.nf else np.zeros(0)
            self._last = (key, (g, J[self.nf:].ravel().take(self._nz), grad))
        return self._last[1]

    def values(self, x: Any, p: Any) -> list[np.ndarray]:
        """g and the nonzeros of dg/dx on :attr:`sparsity`, in CasADi's order."""
        g, nz, _ = self._at(x, p)
        return [g[self.nf:], nz]

    def gradient_values(self, x: Any, p: Any) -> list[np.ndarray]:
        """f and df/dx (with an objective)."""
        g, _, grad = self._at(x, p)
        return [g[:1], grad]


def pattern_of(sp: ca.Sparsity) -> np.ndarray:
    """A sparsity as a dense boolean array, from its triplets (``np.asarray(ca.DM(sp, 1))`` goes through Python
    floats: 95 MB for the 7,443 x 285 Jacobian of the N = 10 optimal transition)."""
    out = np.zeros(sp.shape, dtype=bool)
    rows, cols = sp.get_triplet()
    out[np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)] = True
    return out


#: rows of an SX expression given to CasADi's common-subexpression elimination at once (:func:`_cse_function`)
CSE_ROWS = 64


def _cse_function(name: str, inputs: list[Any], outputs: list[Any], rows: int | None = None) -> ca.Function:
    """``ca.Function(name, inputs, outputs, {"cse": True})`` with the elimination done ``rows`` rows at a time
    (all outputs together when they have the same rows, else each alone): the same numbers to the bit and about
    as many instructions, without the elimination's temporary memory (for the N = 6 optimal transition's outer
    Jacobian 380 MB at once, 50 MB by 256 rows; the N = 10 solver's build peaks 40 MB lower by 64 rows than by
    256)."""
    rows = rows or CSE_ROWS
    heights = {int(o.shape[0]) for o in outputs}
    if max(heights) <= rows:
        return ca.Function(name, inputs, outputs, {"cse": True})
    if len(heights) == 1:
        n = heights.pop()
        parts: list[list[Any]] = [[] for _ in outputs]
        for i in range(0, n, rows):
            for part, o in zip(parts, ca.cse([o[i:min(i + rows, n), :] for o in outputs]), strict=True):
                part.append(o)
        return ca.Function(name, inputs, [ca.vertcat(*part) for part in parts])
    out = []
    for o in outputs:
        n = int(o.shape[0])
        out.append(ca.vertcat(*[ca.cse(o[i:min(i + rows, n), :]) for i in range(0, n, rows)]) if n > rows
                   else ca.cse(o))
    return ca.Function(name, inputs, out)


#: rows of an SX Jacobian differentiated at once (:func:`_jacobian_by_rows`)
JACOBIAN_ROWS = 256


def _jacobian_by_rows(expr: Any, v: Any, rows: int = JACOBIAN_ROWS) -> Any:
    """``ca.jacobian(expr, v)`` computed ``rows`` rows at a time: the same expressions and numbers, without the
    temporary graph of a Jacobian of all rows at once (for the N = 6 optimal transition's constraints, 4,400 rows,
    that took 440 MB while it was built)."""
    n = int(expr.numel())
    if n <= rows:
        return ca.jacobian(expr, v)
    return ca.vertcat(*[ca.jacobian(expr[i:min(i + rows, n)], v) for i in range(0, n, rows)])


class _Buffered:
    """A Function called on numpy arrays without copies (CasADi's buffer interface); each output returned as the
    flat array of its nonzeros in CasADi's (column-major) order, overwritten by the next call."""

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._buf, self._eval = fn.buffer()
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))  # type: ignore[call-arg, arg-type]

    def __call__(self, *args: Any) -> list[np.ndarray]:
        keep = [np.ascontiguousarray(a, dtype=float).ravel() for a in args]
        for i, a in enumerate(keep):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        self._eval()
        return self._res


class _Callback(ca.Callback):
    """A CasADi Callback on dense vector inputs whose outputs ``evaluate(*inputs)`` fills (nonzeros, in order)."""

    def __init__(self, name: str, evaluate: Any, names_in: tuple[str, ...], sizes_in: tuple[int, ...],
                 names_out: tuple[str, ...], sparsity_out: tuple[ca.Sparsity, ...]) -> None:
        ca.Callback.__init__(self)
        self._evaluate = evaluate
        self._names_in, self._sizes_in = names_in, sizes_in
        self._names_out, self._sparsity_out = names_out, sparsity_out
        self.construct(name, {})

    def function(self, name: str) -> ca.Function:
        """This callback as a Function with nlpsol's names (MX symbols around the call)."""
        args = [ca.MX.sym(n, k) for n, k in zip(self._names_in, self._sizes_in, strict=True)]
        out = self(*args)
        outs = list(out) if isinstance(out, (list, tuple)) else [out]
        return ca.Function(name, args, outs, list(self._names_in), list(self._names_out))

    def get_n_in(self) -> int:
        return len(self._names_in)

    def get_n_out(self) -> int:
        return len(self._names_out)

    def get_name_in(self, i: int) -> str:
        return self._names_in[i]

    def get_name_out(self, i: int) -> str:
        return self._names_out[i]

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes_in[i], 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._sparsity_out[i]

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: Any, res: Any) -> int:
        values = self._evaluate(*(np.frombuffer(a, dtype=np.float64) for a in arg))
        for r, v in zip(res, values, strict=True):
            np.frombuffer(r, dtype=np.float64)[:] = v
        return 0


def _node_function(group: NodeGroup, coupled: tuple[int, ...]) -> ca.Function:
    """The group's node derivative Function (:meth:`NodeGroup.node_derivatives`), compiled (cached on disk) unless
    $GAITLIB_COMPILE_NODES=0 or no C compiler works; the virtual machine's otherwise (the same numbers, slower)."""
    return _node_function_of(group, coupled, "derivatives", environment().compile_nodes)


def _node_jacobian_function(group: NodeGroup) -> ca.Function:
    """z -> (o, do/dz) of the group's node Function (:meth:`NodeGroup.node_jacobian`), compiled likewise."""
    return _node_function_of(group, (), "jacobian", environment().compile_nodes)


@functools.lru_cache(maxsize=16)
def _node_function_of(group: NodeGroup, coupled: tuple[int, ...], kind: str, compile_nodes: bool) -> ca.Function:
    method: Any = NodeGroup.node_derivatives if kind == "derivatives" else NodeGroup.node_jacobian
    name = f"{group.name}_node_{kind}"
    make: Any = (lambda: group.node_derivatives(coupled)) if kind == "derivatives" else group.node_jacobian
    if compile_nodes:
        try:  # keyed by the node Function and the code deriving it: a cached library loads without building make()
            return compiled_function(name, f"{group.h.serialize()}|{coupled}|{inspect.getsource(method)}", make)
        except (GaitlibError, OSError, RuntimeError) as exc:  # no compiler, an unwritable cache, a library not loaded
            log.warning("node Function %s runs in CasADi's virtual machine (%s): the same numbers, slower", name, exc)
    return make()
