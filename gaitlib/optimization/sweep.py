"""Speed sweeps of (26): the optimal gait alpha(v) at every speed of a grid, each speed from cold
starts and from its neighbours' optima, polished until no neighbour improves it.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Iterable

import numpy as np

from ..limits import V_F, check_speeds
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .gait import GaitProblem, GaitSolution, StartReport, rescaled_start

__all__ = ["check_speeds", "solve_sweep"]

log = logging.getLogger(__name__)


SWEEP_COLD_STEP_LENGTHS = (0.25, 0.30)  # [m] cold starts per speed in a sweep (neighbours add the rest)
MAX_POLISH_ROUNDS = 6  # polishing rounds of a sweep at most
IMPROVEMENT = 1e-9  # relative decrease of J1 that counts as better when polishing
#: Called after each speed of a sweep with (number done, number in total, the solution kept).
ProgressCallback = Callable[[int, int, GaitSolution], None]


def solve_sweep(
    speeds: Iterable[float],
    *,
    params: BipedParams | None = None,
    settings: GaitSettings | None = None,
    options: SolverOptions | None = None,
    progress: ProgressCallback | None = None,
    start: float = V_F,
    max_rounds: int = MAX_POLISH_ROUNDS,
) -> list[GaitSolution]:
    """Solve (26) at each speed from several starts, and polish the grid until it is smooth.

    First pass: the chain starts at the speed nearest ``start`` and goes outward, up then down; each
    speed is solved by :meth:`GaitProblem.solve_global` from two cold starts and from the last found
    solution towards the start (rescaled to the new speed). Polishing rounds: every speed is re-solved
    from each grid neighbour's current optimum, rescaled, and keeps the result where it is lower; rounds
    repeat until none improves (at most ``max_rounds``). On return no neighbour's optimum, rescaled and
    re-solved, gives a lower J1 than the one returned (unless the
    round limit was hit, which is logged as a warning).

    Args:
        speeds: walking speeds [m/s], each in the range (26) accepts, no repeats (any order).
        params, settings, options: the problem (defaults as in :class:`GaitProblem`).
        progress: called after each speed of the first pass with (done, total, solution).
        start: the speed [m/s] the chain starts nearest to.
        max_rounds: polishing rounds at most.

    Returns:
        One :class:`GaitSolution` per speed, sorted by speed, each reporting every start it tried
        (:attr:`GaitSolution.starts`); failures have ``found=False``.
    """
    v = check_speeds("speeds", speeds)
    problem = GaitProblem(params, settings, options)
    i0 = int(np.argmin(np.abs(v - float(start))))
    order = [i0, *range(i0 + 1, v.size), *range(i0 - 1, -1, -1)]
    out: dict[int, GaitSolution] = {}
    tried: set[tuple[int, int, float]] = set()  # (speed, neighbour, neighbour's J1) started from
    for done, i in enumerate(order, start=1):
        speed = float(v[i])
        step = 1 if i < i0 else -1  # towards the start
        neighbour = next((out[j] for j in range(i + step, i0 + step, step) if j in out and out[j].found), None)
        sol = problem.solve_global(speed, neighbours=[neighbour] if neighbour is not None else [],
                                   cold_step_lengths=SWEEP_COLD_STEP_LENGTHS, n_perturbed=0)
        if neighbour is not None and i + step in out and out[i + step] is neighbour:
            tried.add((i, i + step, neighbour.J1))  # the polish would repeat this start
        log.info("v=%.4g m/s: %s, J1=%.6g (%d of %d starts converged, J1 spread %.3g)", speed,
                 "found" if sol.found else "FAILED", sol.J1, sol.n_converged, len(sol.starts), sol.J1_spread)
        if not sol.found:
            log.warning("v=%.4g m/s: no gait found: %s", speed, sol.reason)
        out[i] = sol
        if progress is not None:
            progress(done, v.size, sol)
    _polish(problem, v, out, max_rounds, tried)
    return [out[i] for i in range(v.size)]


def _polish(problem: GaitProblem, v: np.ndarray, out: dict[int, GaitSolution], max_rounds: int,
            tried: set[tuple[int, int, float]]) -> None:
    """Re-solve every speed from its grid neighbours' optima until no neighbour gives a lower J1.

    ``tried`` holds the (speed index, neighbour index, neighbour's J1) already started from; it grows.
    """
    for rnd in range(1, max_rounds + 1):
        improved = 0
        for i in range(v.size):
            for j in (i - 1, i + 1):
                nb = out.get(j)
                if nb is None or not nb.found or (i, j, nb.J1) in tried:
                    continue
                tried.add((i, j, nb.J1))
                label = f"warm from {nb.speed:g} m/s (polish {rnd})"
                cand = problem.solve_from(float(v[i]), rescaled_start(nb, float(v[i])), label)
                cur = out[i]
                better = cand.found and (not cur.found or cand.J1 < cur.J1 * (1.0 - IMPROVEMENT))
                if better:
                    log.info("v=%.4g m/s: polish %d from %.4g m/s lowers J1 %.6g -> %.6g", v[i], rnd, nb.speed,
                             cur.J1, cand.J1)
                    improved += 1
                out[i] = dataclasses.replace(cand if better else cur, starts=(*cur.starts, StartReport.of(label, cand)))
        if not improved:
            return
    log.warning("sweep polishing stopped after %d rounds with J1 still improving", max_rounds)
