"""The exact Hessian of an NLP's Lagrangian by the chain rule through its node Functions.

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
"""

from __future__ import annotations

import functools
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..errors import GaitlibError, InvalidInputError
from .compiled import compiled_function

__all__ = ["COMPILE_ENV", "NodeGroup", "NodeGraph", "StructuredHessian"]

log = logging.getLogger(__name__)

#: Set to 0 to evaluate the node Functions in CasADi's virtual machine instead of compiled C (the same numbers,
#: about 10x slower node Hessians).
COMPILE_ENV = "GAITLIB_COMPILE_NODES"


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
    (:meth:`evaluate`); :meth:`substitute` gives the plain expressions, :meth:`hessian` the structured Hessian."""

    sym: Any = ca.SX
    blocks: list[_Block] = field(default_factory=list)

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

    def hessian(self, name: str, x: Any, p: Any, f: Any, g: Any) -> StructuredHessian:
        """The structured exact Hessian of lam_f f + lam_g . g (f, g written in x, p and the blocks' symbols)."""
        return StructuredHessian(name, self, x, p, f, g)


class StructuredHessian:
    """The hess_lag Function of nlpsol (x, p, lam_f, lam_g) -> triu(d2L/dx2), evaluated by the chain rule of the
    module docstring. Keep this object alive as long as a solver uses :attr:`function` (a CasADi Callback)."""

    def __init__(self, name: str, graph: NodeGraph, x: Any, p: Any, f: Any, g: Any) -> None:
        t0 = time.perf_counter()
        if not isinstance(x, ca.SX):
            raise InvalidInputError("the structured Hessian is built on SX graphs")
        self.nx, self.np_, self.ng = x.numel(), p.numel(), g.numel()
        blocks = graph.blocks
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self.ng)
        O = ca.vertcat(*[ca.vec(b.o) for b in blocks])
        Phi = lam_f * f + ca.dot(lam_g, g)
        c = ca.gradient(Phi, O)
        if ca.depends_on(c, O):
            raise GaitlibError("the structured Hessian needs the node outputs to enter the Lagrangian linearly")
        # the rows of each group whose weight c depends on x (coupled): their Jacobians G enter S
        depends = np.asarray(np.asarray(ca.DM(ca.jacobian(c, x).sparsity(), 1), dtype=float).any(axis=1))
        coupled: dict[str, set[int]] = {}
        o_at = 0
        for b in blocks:
            dep_rows = depends[o_at:o_at + b.group.r * b.m].reshape(b.m, b.group.r).any(axis=0)
            coupled.setdefault(b.group.name, set()).update(int(j) for j in np.flatnonzero(dep_rows))
            o_at += b.group.r * b.m
        self.coupled = {name_: tuple(sorted(rows_)) for name_, rows_ in coupled.items()}
        # index maps: O and c are block by block, node by node (column-major r x m); Y likewise with [vec(V), S]
        Y_parts, o_at, y_at = [], 0, 0
        self._blocks: list[dict[str, Any]] = []
        coupled_rows: list[int] = []
        for b in blocks:
            gr, m = b.group, b.m
            ds, cg = gr.d - gr.dv, self.coupled[gr.name]
            o_idx = o_at + np.arange(gr.r * m).reshape(m, gr.r)  # [node, row] -> index in O
            v_idx = y_at + np.arange(gr.dv * m).reshape(m, gr.dv)  # [node, varying input] -> in Y
            s_idx = y_at + gr.dv * m + np.arange(ds)
            c_rows = len(coupled_rows) + np.arange(m * len(cg)).reshape(m, len(cg))  # [node, coupled] -> in JC
            coupled_rows += [int(o_idx[n, j]) for n in range(m) for j in cg]
            self._blocks.append({"group": gr, "m": m, "o": o_idx, "v": v_idx, "s": s_idx, "coupled": c_rows})
            Y_parts += [ca.vec(b.varying), b.shared]
            o_at += gr.r * m
            y_at += gr.dv * m + ds
        Y = ca.vertcat(*Y_parts)
        W = ca.SX.sym("W", Y.numel())
        c_coupled = c[coupled_rows] if coupled_rows else ca.SX(0, 1)
        JY, JC = ca.jacobian(Y, x), ca.jacobian(c_coupled, x)
        first = ca.Function(f"{name}_chain", [x, p, lam_f, lam_g], [Y, ca.densify(JY), c, ca.densify(JC)],
                            {"cse": True})
        H1 = ca.hessian(Phi + ca.dot(W, Y), x)[0]
        self.nO, self.nY = O.numel(), Y.numel()
        # one mapped node Function per group, over every node of its blocks
        self._groups: dict[str, dict[str, Any]] = {}
        for info in self._blocks:
            gr = info["group"]
            entry = self._groups.setdefault(gr.name, {"group": gr, "blocks": [], "m": 0})
            info["node0"] = entry["m"]
            entry["blocks"].append(info)
            entry["m"] += info["m"]
        for entry in self._groups.values():
            gr = entry["group"]
            entry["fn"] = _Buffered(_node_function(gr, self.coupled[gr.name]).map(entry["m"], "serial"))
            # where each node's z and c sit in Y and c: [input, node] gathers
            z_idx, c_idx = [], []
            for info in entry["blocks"]:
                m = info["m"]
                z_idx.append(np.vstack([info["v"].T, np.repeat(info["s"][:, None], m, axis=1)]))
                c_idx.append(info["o"].T)
            entry["z_idx"], entry["c_idx"] = np.hstack(z_idx), np.hstack(c_idx)
        # the declared sparsity: Psi's, and each block's columns (its inputs' and its coupled weights')
        pattern = np.array(ca.DM(H1.sparsity(), 1).full()) != 0
        self._first, self._second = _Buffered(first), _Buffered(ca.Function(
            f"{name}_outer_hessian", [x, p, lam_f, lam_g, O, W], [ca.densify(H1)], {"cse": True}))
        JY_sp = np.array(ca.DM(JY.sparsity(), 1).full()) != 0
        JC_sp = np.array(ca.DM(JC.sparsity(), 1).full()) != 0 if coupled_rows else np.zeros((0, self.nx), bool)
        for info in self._blocks:
            cols = JY_sp[np.r_[info["v"].ravel(), info["s"]]].any(axis=0)
            if info["coupled"].size:
                cols |= JC_sp[info["coupled"].ravel()].any(axis=0)
            pattern |= np.outer(cols, cols)
            info["cols"] = np.flatnonzero(cols)  # the block's columns of x: its products are computed on these only
            info["varies"] = bool(JY_sp[info["v"].ravel()].any())  # False: the varying inputs are constants
        rows, cols_ = np.nonzero(np.triu(pattern))
        self.sparsity = ca.Sparsity.triplet(self.nx, self.nx, [int(i) for i in rows], [int(j) for j in cols_])
        nz_rows, nz_cols = self.sparsity.get_triplet()  # the order of a DM's nonzeros on this sparsity
        self._nz_rows, self._nz_cols = np.array(nz_rows, dtype=int), np.array(nz_cols, dtype=int)
        self._callback = _HessianCallback(f"{name}_structured_hessian", self)
        xs, ps = ca.MX.sym("x", self.nx), ca.MX.sym("p", self.np_)
        lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        self.function = ca.Function("nlp_hess_l", [xs, ps, lf, lg], [self._callback(xs, ps, lf, lg)],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        self.build_time = time.perf_counter() - t0
        log.info("structured Hessian %s: %d node groups, %d blocks, %d nonzeros, built in %.1f s", name,
                 len(self._groups), len(self._blocks), self.sparsity.nnz(), self.build_time)

    def dense(self, x: Any, p: Any, lam_f: Any, lam_g: Any) -> np.ndarray:
        """The full Hessian d2L/dx2 (nx x nx) at (x, p, lam_f, lam_g), by the chain rule."""
        Y, JYt, c, JCt = self._first(x, p, lam_f, lam_g)  # J^T: dense outputs are column-major
        JY, JC = JYt.reshape(self.nx, -1).T.copy(), JCt.reshape(self.nx, -1).T.copy()
        O, W = np.zeros(self.nO), np.zeros(self.nY)
        H = np.zeros((self.nx, self.nx))
        for entry in self._groups.values():
            gr = entry["group"]
            M, d, dv, nc = entry["m"], gr.d, gr.dv, len(self.coupled[gr.name])
            o, w, Hn, G = entry["fn"](Y[entry["z_idx"]].T, c[entry["c_idx"]].T)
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
                    if info["varies"]:
                        S += Jv.reshape(m * dv, cols.size).T @ E[:, :dv].reshape(m * dv, cols.size)
                    local += S + S.T
                H[np.ix_(cols, cols)] += local
        H += self._second(x, p, lam_f, lam_g, O, W)[0].reshape(self.nx, self.nx)
        return H

    def triu_nonzeros(self, x: Any, p: Any, lam_f: Any, lam_g: Any) -> np.ndarray:
        """The nonzeros of triu(d2L/dx2) on :attr:`sparsity`, in CasADi's order."""
        return self.dense(x, p, lam_f, lam_g)[self._nz_rows, self._nz_cols]


class _Buffered:
    """A Function called on numpy arrays without copies (CasADi's buffer interface); every output dense, returned
    as the flat array of its column-major nonzeros (overwritten by the next call)."""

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


class _HessianCallback(ca.Callback):  # type: ignore[misc]
    def __init__(self, name: str, owner: StructuredHessian) -> None:
        ca.Callback.__init__(self)
        self._owner = owner
        self.construct(name, {})

    def get_n_in(self) -> int:
        return 4

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ("x", "p", "lam_f", "lam_g")[i]

    def get_name_out(self, i: int) -> str:
        return "triu_hess_gamma_x_x"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        o = self._owner
        return ca.Sparsity.dense((o.nx, o.np_, 1, o.ng)[i], 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._owner.sparsity

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: Any, res: Any) -> int:
        x, p, lam_f, lam_g = (np.frombuffer(a, dtype=np.float64) for a in arg)
        np.frombuffer(res[0], dtype=np.float64)[:] = self._owner.triu_nonzeros(x, p, lam_f, lam_g)
        return 0


def _node_function(group: NodeGroup, coupled: tuple[int, ...]) -> ca.Function:
    """The group's node derivative Function, compiled (cached on disk) unless $GAITLIB_COMPILE_NODES=0 or no C
    compiler works; the virtual machine's otherwise (the same numbers, slower)."""
    return _node_function_of(group, coupled, os.environ.get(COMPILE_ENV, "1") != "0")


@functools.lru_cache(maxsize=16)
def _node_function_of(group: NodeGroup, coupled: tuple[int, ...], compile_nodes: bool) -> ca.Function:
    fn = group.node_derivatives(coupled)  # seconds for the dynamics node: once per process
    if compile_nodes:
        try:
            return compiled_function(fn)
        except GaitlibError as exc:
            log.warning("node Function %s runs in CasADi's virtual machine (%s): the same numbers, slower", fn.name(),
                        exc)
    return fn
