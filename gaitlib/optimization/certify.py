"""Certified between the nodes: the exchange loop that turns the fine-grid judge's violations into constraint points.

The NLPs (26), (29), (30) and the optimal transition impose their path constraints at finitely many time nodes
(Chebyshev-Lobatto, :func:`~gaitlib.optimization.nlp.clenshaw_curtis`); the fine-grid judge
(:mod:`gaitlib.constraints`) re-checks every path margin at ``Tolerances.fine_grid`` equally spaced times of each
step. Between two nodes a margin may dip below zero, most of all where a step runs fast (the middle steps of a wide
envelope, about 0.40 m/s: the ZMP at the heel).

The loop (:func:`refine`): after a solve, every path margin the judge finds violated is located on that step's fine
grid (:func:`violation_phases`: the least value of each run of violated samples, and its two neighbours), those
phases s = t / t_end become extra constraint points of that step, imposed like the nodes (all path rows at once),
and the problem is re-solved warm from its last solution. Points accumulate over the rounds; the loop stops when the
judge passes, when the judge's violations are none it can locate (an impact or invariance margin: not between the
nodes), when a re-solve fails, or at :data:`MAX_ROUNDS`. Round 0 is the problem as built without extra points, so a
solution the judge passes at once is returned unchanged (bit for bit).

:class:`Refinement` records what happened (rounds, the phases added per step, whether the judge passed), for the
result objects and the plans' warnings.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from ..constraints import margin_kind
from ..settings import Tolerances

__all__ = ["WARM_IPOPT", "MAX_ROUNDS", "MAX_POINTS", "Refinement", "violation_phases", "merge_points", "refine"]

#: re-solves after round 0 at most (each adds the located phases of every violated margin)
MAX_ROUNDS = 4
#: extra constraint points per step at most (a step needing more is left to the cap's warning)
MAX_POINTS = 24

#: IPOPT settings of a start next to an optimum (a refinement round's re-solve, and the optimal transition's
#: continuation, :data:`gaitlib.transitions.optimal.WARM_IPOPT`): a small first barrier parameter and bound push
#: keep the start's active set instead of pushing it into the interior.
WARM_IPOPT: dict[str, Any] = {"mu_init": 1e-4, "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                              "warm_start_mult_bound_push": 1e-6, "bound_push": 1e-6, "bound_frac": 1e-6}

R = TypeVar("R")


@dataclass(frozen=True)
class Refinement:
    """What the exchange loop did to one solve.

    Attributes:
        rounds: re-solves after round 0 (0: the judge passed at once, or nothing could be located).
        points: the extra phases s = t / t_end imposed per step ("step1": (0.61, ...)), in the result's step names.
        passed: the judge passes the returned result (no violation left).
        reason: why the loop stopped with violations left ("" when it passed or never ran): the cap, a re-solve's
            IPOPT status, or violations that are not between the nodes.
        history: per round, the violations the judge found before it ("step1.zmp_back=-0.0146").
    """

    rounds: int = 0
    points: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    passed: bool = True
    reason: str = ""
    history: tuple[str, ...] = ()

    @property
    def n_points(self) -> int:
        """Extra constraint points added in all."""
        return sum(len(v) for v in self.points.values())

    @property
    def warning(self) -> str | None:
        """A line for ``plan.warnings`` (None if the loop never re-solved)."""
        if self.rounds == 0 and not self.reason:
            return None
        added = ", ".join(f"{k}: {len(v)}" for k, v in self.points.items())
        head = (f"certified between the nodes: {self.rounds} refinement round(s), {self.n_points} constraint point(s) "
                f"added ({added})")
        return head if self.passed else f"{head}; not certified: {self.reason}"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Refinement:
        return cls(rounds=int(d["rounds"]), points={k: tuple(float(s) for s in v) for k, v in d["points"].items()},
                   passed=bool(d["passed"]), reason=str(d.get("reason", "")), history=tuple(d.get("history", ())))

    def to_dict(self) -> dict[str, Any]:
        return {"rounds": self.rounds, "points": {k: list(v) for k, v in self.points.items()},
                "n_points": self.n_points, "passed": self.passed, "reason": self.reason, "history": list(self.history)}


def violation_phases(rows: Mapping[str, np.ndarray], tol: Tolerances, *, neighbours: int = 1) -> list[float]:
    """Where a step's path margins are violated on its fine grid: for each margin (``rows``: name -> its values at the
    fine grid's equally spaced samples, first at s = 0, last at s = 1), each run of samples below minus its
    tolerance contributes the phase of its least value and of ``neighbours`` samples on each side. The ends
    (s = 0, 1) are left out: they are nodes already, and the impacts' margins judge them. Sorted, unique."""
    out: set[int] = set()
    for name, values in rows.items():
        v = np.asarray(values, dtype=float)
        n = len(v)
        bad = v < -tol.for_kind(margin_kind(name))
        if not bad.any():
            continue
        # runs of consecutive violated samples
        edges = np.flatnonzero(np.diff(np.r_[0, bad.astype(int), 0]))
        for a, b in zip(edges[0::2], edges[1::2], strict=True):
            i = a + int(np.argmin(v[a:b]))
            out.update(j for j in range(i - neighbours, i + neighbours + 1) if 0 < j < n - 1)
    if not out:
        return []
    n = len(next(iter(rows.values())))
    return [j / (n - 1) for j in sorted(out)]


def merge_points(old: Mapping[str, tuple[float, ...]], new: Mapping[str, Sequence[float]]
                 ) -> dict[str, tuple[float, ...]]:
    """The union of two sets of extra points per step (sorted, duplicates to 1e-12 merged), :data:`MAX_POINTS` per
    step at most (the earliest rounds' points kept first)."""
    out: dict[str, tuple[float, ...]] = {}
    for step in sorted(set(old) | set(new)):
        kept = list(old.get(step, ()))
        for s in sorted(new.get(step, ())):
            if len(kept) >= MAX_POINTS:
                break
            if all(abs(s - t) > 1e-12 for t in kept):
                kept.append(float(s))
        out[step] = tuple(sorted(kept))
    return out


def refine(result: R, x: np.ndarray, *, violations: Callable[[R], Mapping[str, float]],
           locate: Callable[[R, Mapping[str, float]], dict[str, list[float]]],
           resolve: Callable[[dict[str, tuple[float, ...]], np.ndarray], tuple[R, np.ndarray, str]],
           max_rounds: int = MAX_ROUNDS) -> tuple[R, Refinement]:
    """The exchange loop on one solve (see the module's text).

    Args:
        result, x: round 0's result and its decision vector.
        violations: the judge's violations of a result ("step1.zmp_back" -> margin), empty when it passes; those
            that are not solver or path failures are left to ``locate``, which returns no phase for them.
        locate: the phases of a result's violated path margins per step (:func:`violation_phases` on each step's
            fine grid), ``{"step1": [0.60, 0.61, 0.62]}``; empty when none is between the nodes.
        resolve: re-solve warm from x with the extra points per step; returns (result, x, IPOPT status).
        max_rounds: re-solves at most.

    Returns:
        The last result (the first one the judge passes, or the last one tried) and the :class:`Refinement`.
    """
    bad = dict(violations(result))
    if not bad:
        return result, Refinement()
    points: dict[str, tuple[float, ...]] = {}
    history: list[str] = []
    rounds = 0
    reason = ""
    while bad:
        history.append(", ".join(f"{k}={v:.3g}" for k, v in bad.items()))
        phases = locate(result, bad)
        grown = merge_points(points, phases)
        if not phases or grown == points:
            reason = ("violations not between the nodes: " + ", ".join(bad)) if not phases else \
                f"no new point to add ({MAX_POINTS} per step at most); left: {history[-1]}"
            break
        if rounds >= max_rounds:
            reason = f"stopped at the cap of {max_rounds} refinement rounds; left: {history[-1]}"
            break
        points = grown
        rounds += 1
        new, x_new, status = resolve(points, x)
        if status != "Solve_Succeeded":
            reason = f"refinement round {rounds} did not converge: {status}; left: {history[-1]}"
            break
        result, x = new, x_new
        bad = dict(violations(result))
    return result, Refinement(rounds=rounds, points=points, passed=not bad, reason="" if not bad else reason,
                              history=tuple(history))
