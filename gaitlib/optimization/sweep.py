"""Speed sweeps of (26): the optimal gait alpha(v) at every speed of a grid, each speed from cold
starts and from its neighbours' optima, polished until no neighbour improves it.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Iterable

import numpy as np

from ..dynamics.model import symbolic_model
from ..hzd.outputs import actual_outputs_matrix
from ..limits import V_F, check_speeds
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .gait import GaitProblem, GaitSolution, StartReport, merge_starts, rescaled_start
from .layout import GaitLayout, initial_guess

__all__ = ["check_speeds", "solve_sweep", "extend_sweep", "decision_vector"]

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
    t0 = time.perf_counter()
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
        # one progress line per gait as it finishes (the precompute job forwards these from its workers)
        log.info("sweep (26): gait %d of %d, v=%.4g m/s: %s, J1=%.6g (%d of %d starts converged, J1 spread %.3g); "
                 "%.0f s", done, v.size, speed, "found" if sol.found else "FAILED", sol.J1, sol.n_converged,
                 len(sol.starts), sol.J1_spread, time.perf_counter() - t0)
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
        log.info("sweep (26): polish round %d: every speed from its grid neighbours' optima", rnd)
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


def decision_vector(params: BipedParams, speed: float, alpha: np.ndarray, z1_minus: float, period: float,
                    z2_plus: float) -> np.ndarray | None:
    """The decision vector of (26) (:class:`~gaitlib.optimization.gait.GaitLayout`) of a stored gait: its surface's
    Bezier columns alpha_2..alpha_5, its period and z2+, and the pre-impact configuration q- that the outputs (14)
    at the end of the step (alpha_6 = H0 q-) and the hip position z1- (10) fix. None if no q- meets both to 1e-10
    (a start built from it would not be that gait). Used as a warm start, like :func:`rescaled_start`."""
    L = GaitLayout(params.nq)
    alpha = np.asarray(alpha, dtype=float)
    H0 = actual_outputs_matrix(params.nq)
    q = np.linalg.lstsq(H0, alpha[:, -1], rcond=None)[0]  # H0 q = alpha_6, up to the null direction of H0
    null = np.linalg.svd(H0)[2][-1]
    model = symbolic_model(params)
    for _ in range(50):  # Newton on z1(q + t null) = z1-
        r = float(model.z1(q)) - z1_minus
        if abs(r) < 1e-13:
            break
        slope = float(np.asarray(model.Jz1(q)).ravel() @ null)
        if abs(slope) < 1e-12:
            return None
        q = q - (r / slope) * null
    if abs(float(model.z1(q)) - z1_minus) > 1e-10 or np.max(np.abs(H0 @ q - alpha[:, -1])) > 1e-10:
        return None
    x = np.zeros(L.size)
    x[L.q_minus] = q
    x[L.alpha_mid] = alpha[:, 2:6].ravel(order="F")
    x[L.T], x[L.z2_plus] = period, z2_plus
    return x


def extend_sweep(speeds: Iterable[float], known: dict[float, np.ndarray], *, params: BipedParams | None = None,
                 settings: GaitSettings | None = None, options: SolverOptions | None = None,
                 max_rounds: int = MAX_POLISH_ROUNDS) -> dict[float, GaitSolution]:
    """(26) at the speeds of a grid that are not in ``known`` (speed -> decision vector of a gait already solved,
    :func:`decision_vector`), as :func:`solve_sweep` would solve them next to those gaits: each from two cold starts
    and from its nearest grid neighbour already solved or known (rescaled), outwards from the known speeds; then
    polished from its grid neighbours until none lowers its J1. The known gaits are not solved again.

    Returns:
        The new speeds' solutions, by speed.
    """
    v = np.sort(check_speeds("speeds", speeds))
    problem = GaitProblem(params, settings, options)
    p = problem.params
    L = GaitLayout(p.nq)
    x_of: dict[int, np.ndarray] = {}  # grid index -> decision vector (known, or a found new solution)
    speed_of = {i: float(s) for i, s in enumerate(v)}
    for i, s in speed_of.items():
        if s in known:
            x_of[i] = known[s]
    new = [i for i in speed_of if i not in x_of]
    out: dict[int, GaitSolution] = {}
    tried: set[tuple[int, int, bytes]] = set()  # (speed, neighbour, neighbour's vector) started from

    def start_from(j: int, i: int) -> np.ndarray:  # neighbour j's vector rescaled to speed i (rescaled_start)
        x0 = x_of[j].copy()
        x0[L.T] *= speed_of[j] / speed_of[i]
        x0[L.z2_plus] *= speed_of[i] / speed_of[j]
        return x0

    todo = list(new)
    while todo:  # outwards from what is known: the new speed nearest to a solved one first
        def gap(i: int) -> int:
            return min((abs(i - j) for j in x_of), default=v.size)

        i = min(todo, key=lambda k: (gap(k), k))
        todo.remove(i)
        starts = [(f"cold d={d:g}", problem.solve_from(speed_of[i], initial_guess(p, speed_of[i], step_length=d)))
                  for d in SWEEP_COLD_STEP_LENGTHS]
        near = sorted(x_of, key=lambda j: (abs(i - j), j))[:1]
        for j in near:
            tried.add((i, j, x_of[j].tobytes()))
            label = f"warm from {speed_of[j]:g} m/s"
            starts.append((label, problem.solve_from(speed_of[i], start_from(j, i), label)))
        sol = merge_starts(starts)
        log.info("sweep (26): new gait %d of %d, v=%.4g m/s: %s, J1=%.6g", len(out) + 1, len(new), speed_of[i],
                 "found" if sol.found else "FAILED", sol.J1)
        out[i] = sol
        if sol.found:
            x_of[i] = sol.x
    for rnd in range(1, max_rounds + 1):  # polish the new speeds from their neighbours
        improved = 0
        for i in new:
            for j in (i - 1, i + 1):
                if j not in x_of or (i, j, x_of[j].tobytes()) in tried:
                    continue
                tried.add((i, j, x_of[j].tobytes()))
                label = f"warm from {speed_of[j]:g} m/s (polish {rnd})"
                cand = problem.solve_from(speed_of[i], start_from(j, i), label)
                cur = out[i]
                better = cand.found and (not cur.found or cand.J1 < cur.J1 * (1.0 - IMPROVEMENT))
                if better:
                    improved += 1
                    x_of[i] = cand.x
                out[i] = dataclasses.replace(cand if better else cur, starts=(*cur.starts, StartReport.of(label, cand)))
        if not improved:
            break
    return {speed_of[i]: out[i] for i in new}
