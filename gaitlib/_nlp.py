"""Plumbing shared by the three optimisation problems (26), (29) and (30): constraint lists, scaling of the
constraint margins, IPOPT options and the built-solver record."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .constraints import IMPACT_KIND
from .parameters import BipedParams
from .settings import GaitSettings, SolverOptions

__all__ = ["Constraints", "BuiltNLP", "ipopt_options", "path_scale", "impact_scale"]


@dataclass
class Constraints:
    """lbg <= g <= ubg, assembled one block at a time."""

    g: list[Any] = field(default_factory=list)
    lbg: list[float] = field(default_factory=list)
    ubg: list[float] = field(default_factory=list)
    blocks: list[tuple[str, int, int]] = field(default_factory=list)  # (name, first row, end row)

    def add(self, expr: Any, lo: float, hi: float, name: str = "") -> None:
        start = len(self.lbg)
        self.g.append(ca.vec(expr))
        self.lbg.extend([lo] * expr.numel())
        self.ubg.extend([hi] * expr.numel())
        self.blocks.append((name or f"block{len(self.blocks)}", start, len(self.lbg)))

    def __len__(self) -> int:
        return len(self.lbg)

    @property
    def expr(self) -> Any:
        return ca.vertcat(*self.g)


@dataclass(frozen=True)
class BuiltNLP:
    """A solver built once, its unpacking Function and the bounds it is called with."""

    solver: ca.Function
    unpack: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    build_time: float  # [s]
    blocks: tuple[tuple[str, int, int], ...] = ()  # named row ranges of g (Constraints.blocks)
    # one IPOPT instance is not safe to call from two threads at once (NaNs, then a crash): serialise calls
    lock: threading.Lock = field(default_factory=threading.Lock, compare=False, repr=False)

    def __call__(self, x0: np.ndarray, p: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """Solve from ``x0`` with parameters ``p``; returns (result, IPOPT statistics). Thread-safe."""
        with self.lock:
            res = self.solver(x0=x0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
            return res, dict(self.solver.stats())


class Problem:
    """Base of the problems (26) and (30): one robot, one set of settings, one set of solver options."""

    def __init__(self, params: BipedParams | None = None, settings: GaitSettings | None = None,
                 options: SolverOptions | None = None) -> None:
        self.params = params or BipedParams()
        self.settings = settings or GaitSettings()
        self.options = options or SolverOptions()


def ipopt_options(options: SolverOptions, **ipopt: Any) -> dict[str, Any]:
    """nlpsol options for IPOPT from :class:`SolverOptions` (plus problem-specific IPOPT options)."""
    return {
        "ipopt": {
            "tol": options.tol, "constr_viol_tol": options.constr_viol_tol, "max_iter": options.max_iter,
            "max_cpu_time": options.max_cpu_time, "linear_solver": options.linear_solver,
            "print_level": options.print_level, "sb": "yes", **ipopt,
        },
        "print_time": False,
    }


def path_scale(params: BipedParams, settings: GaitSettings) -> dict[str, float]:
    """Scale of each kind of path margin, so that the NLP's constraint rows are O(1)."""
    mg = params.total_mass * params.g
    return {"force": mg, "moment": mg * 0.5 * params.foot_length, "height": settings.clearance, "angle": 1.0}


def impact_scale(params: BipedParams) -> ca.DM:
    """Scale of the impact margins (impulses of a robot at ~0.3 m/s, speeds of ~0.1 m/s), in order."""
    p0 = params.total_mass * 0.3
    scale = {"impulse": p0, "angular_impulse": p0 * 0.1, "speed": 0.1}
    return ca.DM([scale[k] for k in IMPACT_KIND])
