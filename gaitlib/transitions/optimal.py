"""The optimal N-step transition: one NLP over the whole transition (method ``"optimal"``).

The seed's methods each optimise a part: (29) the speed profile on one fixed surface, (30) one step at a
time between fixed intermediate orbits. Here every transition step k = 1..N has its own surface
(alpha^k, z1+_k, z1-_k) and its own v_d profile, the intermediate speeds are whatever the optimum makes
them, and the cost is J2 (31) over the N + 2 steps as they run.

Decision variables per transition step k (the layout of (26), step by step):

- the pre-impact configuration q-_k (nq: 5, or 6 with a torso) for k < N; for k = N it is q- of
  O(v2, alpha(v2)), fixed;
- the interior Bezier columns alpha^k_2..alpha^k_5 (4 (nq - 1)) for k < N; alpha^N_2..alpha^N_4 (3 (nq - 1))
  for k = N;
- the step time T_k, and the v_d profile's two interior Bezier coefficients; the N - 1 junction values of
  v_d between steps (v_d is continuous at the impacts and equals v1 entering, v2 leaving, (T3)).

and, lifted, the post-impact velocity dq+_k (nq) entering each step k >= 2, with the impact map (4) as an
equality: step k's constraints then depend on step k - 1 only through q+_k = R q-_{k-1}, so the second
derivatives stay within a step (the exact Hessian ~1.4x cheaper than with dq+_k substituted, measured on
0.15 -> 0.30; the same optima).

Everything else follows, so that the generalised (TR1) holds by construction at every impact:

- q+_k = R q-_{k-1} and dq+_k = Delta(q-_{k-1}) dq-_{k-1} (3)-(5) (the lifted equality), starting from
  O(v1, alpha(v1))'s pre-impact state; z1+_k = z1(q+_k), z2+_k = z1'(q+_k) dq+_k;
- alpha^k_0 = ya(q+_k), alpha^k_1 = alpha^k_0 + D_k J_ya dq+_k / (M z2+_k) (position and velocity level
  of (N1)/(TR1) into surface k), alpha^k_6 = ya(q-_k), z1-_k = z1(q-_k), D_k = z1-_k - z1+_k;
- on the last step, alpha^N_5 copies the end direction of alpha(v2) rescaled to D_N, so that the impact
  lands on PZ_alpha(v2) at position and velocity level; one equality puts its z2+ on O(v2, alpha(v2)).

Each step runs (T1) in closed form with its profile; the step ends where z1(T_k) = z1-_k. Every
constraint of the default problem (docs/design.md section 4) is imposed on every step as in (26), with
the same margin Functions, knee bounds certified by subdivision and the dense clearance; optionally
(``zmp_margin``) the ZMP (D5) and the impulse's centre of pressure are kept a fraction of the half-sole inside
the sole's ends (default 0: the design's bound; the fine-grid judge checks the ends themselves). An optional
speed envelope [lo, hi] bounds each step's mean hip speed D_k / T_k and its v_d coefficients (which
bound v_d through the Bezier hull). The plan is then re-run and re-judged on the fine grid by
:func:`gaitlib.plans.run_plan`, independently of the NLP's nodes.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError
from ..gait import Gait
from ..hzd.orbits import Orbit, gait_orbit
from ..hzd.profiles import SpeedProfile
from ..hzd.surface import Surface, pz_functions
from ..limits import check_steps
from ..optimization.certify import MAX_ROUNDS, refine
from ..optimization.nlp import (
    BuiltNLP,
)
from ..parameters import BipedParams
from ..settings import GaitSettings, SolverOptions
from .optimal_nlp import (
    OPTIMAL_OPTIONS,
    UNBOUNDED,
    VD_PIECES,
    ZMP_MARGIN,
    K,
    OptimalLayout,
    build_refined_solver,
    build_solver,
)
from .plans import J2_of, TransitionPlan
from .running import plan_violation_phases, run_plan

__all__ = ["OptimalTransitionProblem", "Envelope", "OptimalLayout", "VD_PIECES", "ZMP_MARGIN", "OPTIMAL_OPTIONS",
           "StartReport",
           "optimal_plan"]

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class Envelope:
    """Speed envelope of the transition steps: mean hip speed D_k / T_k and v_d within [lo, hi] [m/s]."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and 0.0 < self.lo < self.hi):
            raise InvalidInputError(f"envelope must be two finite speeds [lo, hi] with 0 < lo < hi m/s, got "
                                    f"[{self.lo}, {self.hi}]")

    @classmethod
    def unbounded(cls) -> Envelope:
        return cls(*UNBOUNDED)

    def contains(self, v: float) -> bool:
        return self.lo - 1e-12 <= v <= self.hi + 1e-12

    def check(self, name: str, v: float) -> None:
        """Raise InvalidInputError if the speed ``name`` = v is outside the envelope."""
        if not self.contains(v):
            raise InvalidInputError(f"{name} = {v:g} m/s is outside the speed envelope [{self.lo:g}, {self.hi:g}] m/s")

    def mean_speed_bounds(self, *orbits: Orbit) -> tuple[float, float]:
        """Bounds of a transition step's mean hip speed D_k / T_k [m/s]: [lo, hi], widened to the mean
        speeds of the end orbits. An orbit's mean speed d / T is below its v (z2 drops at every impact and
        recovers towards v), so O(lo) itself walks slower than lo: a step into it may walk as slowly."""
        means = [o.surface.step_length / o.period for o in orbits]
        return min(self.lo, *means), max(self.hi, *means)


@dataclass(frozen=True)
class StartReport:
    """How one start of :meth:`OptimalTransitionProblem.solve` went."""

    label: str
    status: str  # IPOPT's return status
    iterations: int
    wall: float  # [s]
    J2: float
    ok: bool  # walkable: converged and every constraint holds on the fine grid


def optimal_plan(a: Gait, b: Gait, transition: Sequence[tuple[Surface, SpeedProfile]], envelope: Envelope,
                 status: str, *, params: BipedParams, settings: GaitSettings) -> TransitionPlan:
    """The optimal plan whose N transition steps are ``transition`` ((surface, v_d profile) each, from a solve
    or from a library), between one step of O(a) and one of O(b): re-run from O(a)'s z2+ as the steps chain
    (T1) and judged on the fine grid, independently of the NLP's nodes."""
    oa, ob = gait_orbit(a), gait_orbit(b)
    entries: list[tuple[str, Surface, SpeedProfile]] = [
        ("initial_orbit", a.surface, SpeedProfile.constant(a.speed, oa.period))]
    entries += [("transition", S, prof) for S, prof in transition]
    entries.append(("final_orbit", b.surface, SpeedProfile.constant(b.speed, ob.period)))
    steps, bad = run_plan(entries, oa.z2_plus, epsilon=settings.epsilon, params=params, settings=settings)
    residual = abs(steps[-1].z2_plus - ob.z2_plus)
    return TransitionPlan(v1=a.speed, v2=b.speed, method="optimal", steps=tuple(steps), J2=J2_of(steps, params),
                          final_orbit_residual=residual,
                          intermediate_speeds=tuple(s.surface.step_length / s.duration for s in steps[1:-1]),
                          status={"optimal_transition": status}, violations=bad, params=params,
                          envelope=(envelope.lo, envelope.hi))


class OptimalTransitionProblem:
    """The optimal N-step transition between two optimal gaits; the solver is built once per (robot,
    settings, N) and reused for every pair."""

    def __init__(self, params: BipedParams | None = None, settings: GaitSettings | None = None,
                 options: SolverOptions | None = None, *, steps: int = 3,
                 zmp_margin: float = ZMP_MARGIN, certify: bool = True, touchdown_speed: float | None = None) -> None:
        self.params = params or BipedParams()
        self.certify = bool(certify)  # the exchange loop when no start is walkable (:meth:`refine`)
        self.settings = settings or GaitSettings()
        self.options = options or OPTIMAL_OPTIONS
        self.steps = check_steps(steps)
        if isinstance(zmp_margin, bool) or not isinstance(zmp_margin, (int, float)) or not 0.0 <= zmp_margin < 1.0:
            raise InvalidInputError(f"zmp_margin must be a fraction of the half-sole in [0, 1), got {zmp_margin!r}")
        self.zmp_margin = float(zmp_margin)
        if touchdown_speed is not None and (isinstance(touchdown_speed, bool) or not isinstance(
                touchdown_speed, (int, float)) or not (math.isfinite(touchdown_speed) and touchdown_speed > 0.0)):
            raise InvalidInputError(
                f"touchdown_speed must be a finite speed > 0 [m/s] or None, got {touchdown_speed!r}")
        #: the bound on the landing toe's and heel's downward speed at the impacts between transition steps [m/s]
        #: (None: no bound, the default; docs/developer-notes.md, "The touch-down sample")
        self.touchdown_speed = None if touchdown_speed is None else float(touchdown_speed)
        self.layout = OptimalLayout(self.steps, self.params.nq)

    @property
    def built(self) -> BuiltNLP:
        return build_solver(self.params, self.settings, self.options, self.steps, self.zmp_margin, False,
                            self.touchdown_speed)[0]

    @property
    def built_warm(self) -> BuiltNLP:
        """The same NLP with IPOPT's warm-start settings :data:`WARM_IPOPT` (a second solver instance)."""
        return build_solver(self.params, self.settings, self.options, self.steps, self.zmp_margin, True,
                            self.touchdown_speed)[0]

    def lift(self, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
        """x0 with its lifted dq+_k set to what the impact map (4) gives from the step before (step by step),
        so that a start built from surfaces alone satisfies the lifted impact equalities."""
        relift = build_solver(self.params, self.settings, self.options, self.steps, self.zmp_margin, False,
                              self.touchdown_speed)[1]
        x = np.array(x0, dtype=float)
        for _ in range(self.steps - 1):
            x[self.layout.lifted] = np.array(relift(x, p)).ravel()
        return x

    def parameters(self, a: Gait, b: Gait, envelope: Envelope) -> np.ndarray:
        oa, ob = gait_orbit(a), gait_orbit(b)
        ra, rb = oa.reset, ob.reset
        mean_lo, mean_hi = envelope.mean_speed_bounds(oa, ob)
        return np.r_[ra.q_minus, ra.psi_minus * oa.z2_minus, b.surface.alpha.ravel(order="F"), rb.q_minus,
                     a.speed, b.speed, oa.effort + ob.effort, oa.step_length + ob.step_length, envelope.lo,
                     envelope.hi, ob.z2_plus, mean_lo, mean_hi]

    def start_from_plan(self, plan: TransitionPlan) -> np.ndarray:
        """x0 from the transition steps of any plan with N steps (e.g. the u3 chain): its surfaces' interior
        columns and pre-impact configurations, its step times and its profiles as they are.

        A (30) link's v_d may leave the envelope (e.g. dip to 0.139 m/s in 0.30 -> 0.21 with [0.15, 0.30]); the
        start is not clipped into it: clipping the profile's coefficients breaks the steps' walking (its ZMP
        leaves the sole by up to 6.7 scaled units on that row, against 0.011 for the envelope left alone), and
        IPOPT then spent most of its iterations regaining feasibility or hit its limit (2 of 3 Table I rows
        measured)."""
        steps = [s for s in plan.steps if s.role == "transition"]
        if len(steps) != self.steps:
            raise InvalidInputError(f"the start plan has {len(steps)} transition steps, the problem {self.steps}")
        return self.start_from_steps([(s.surface, s.profile, s.duration) for s in steps])

    def start_from_steps(self, transition: Sequence[tuple[Surface, SpeedProfile, float]]) -> np.ndarray:
        """x0 from N transition steps given as (surface, v_d profile, step time) each (:meth:`start_from_plan`)."""
        L, n = self.layout, self.steps
        if len(transition) != n:
            raise InvalidInputError(f"the start has {len(transition)} transition steps, the problem {n}")
        fns = pz_functions(symbolic_model(self.params))
        x0 = np.zeros(L.size)
        for k, (S, profile, T) in enumerate(transition):
            if k < n - 1:
                q, _, _ = fns.reconstruct(S.z1_minus, S.alpha, S.z1_plus, S.z1_minus)
                x0[L.q_minus(k)] = np.array(q).ravel()
                x0[L.mid(k)] = S.alpha[:, 2:6].ravel(order="F")
                x0[L.junction(k)] = profile.coefficients[-1]
            else:
                x0[L.mid(k)] = S.alpha[:, 2:5].ravel(order="F")
            x0[L.T(k)] = T
            x0[L.profile_interior(k)] = profile.coefficients[1:K]
        return np.clip(x0, self.built.lbx, self.built.ubx)

    def start_secant(self, near: Sequence[tuple[Surface, SpeedProfile, float]],
                     before: Sequence[tuple[Surface, SpeedProfile, float]]) -> np.ndarray:
        """x0 = 2 x(near) - x(before) (in the box): the secant predictor of a continuation along equally spaced
        pairs, ``before`` being one step further back than ``near`` (:meth:`solve_near`)."""
        return self._secant(self.start_from_steps(near), self.start_from_steps(before))

    def _secant(self, x_near: np.ndarray, x_before: np.ndarray) -> np.ndarray:
        return np.clip(2.0 * x_near - x_before, self.built.lbx, self.built.ubx)

    def start_quadratic(self, near: Sequence[tuple[Surface, SpeedProfile, float]],
                        before: Sequence[tuple[Surface, SpeedProfile, float]],
                        before2: Sequence[tuple[Surface, SpeedProfile, float]]) -> np.ndarray:
        """x0 = 3 x(near) - 3 x(before) + x(before2) (in the box): the quadratic predictor through the last three
        optima of a continuation along equally spaced pairs, each one step further back (:meth:`solve_near`)."""
        return self._quadratic(self.start_from_steps(near), self.start_from_steps(before),
                               self.start_from_steps(before2))

    def _quadratic(self, x_near: np.ndarray, x_before: np.ndarray, x_before2: np.ndarray) -> np.ndarray:
        return np.clip(3.0 * x_near - 3.0 * x_before + x_before2, self.built.lbx, self.built.ubx)

    def solve_from(self, a: Gait, b: Gait, x0: np.ndarray, envelope: Envelope, *, warm: bool = False
                   ) -> tuple[np.ndarray, dict[str, Any], float]:
        """IPOPT from x0 (lifted first): the solution, IPOPT's statistics and the wall time; ``warm`` solves with
        :data:`WARM_IPOPT`."""
        p = self.parameters(a, b, envelope)
        t0 = time.perf_counter()
        res, stats = (self.built_warm if warm else self.built)(self.lift(x0, p), p)
        return np.array(res["x"]).ravel(), stats, time.perf_counter() - t0

    def plan(self, a: Gait, b: Gait, x: np.ndarray, envelope: Envelope, status: str) -> TransitionPlan:
        """The plan of a solution x, re-run from O(v1, alpha(v1)) and judged on the fine grid."""
        p = self.parameters(a, b, envelope)
        out = self.built.unpack(x, p)
        transition = []
        for k in range(self.steps):
            alpha, z1p, z1m, coeffs, T = out[5 * k:5 * k + 5]
            transition.append((Surface(alpha=np.array(alpha), z1_plus=float(z1p), z1_minus=float(z1m)),
                               SpeedProfile(np.array(coeffs).ravel(), float(T))))
        return optimal_plan(a, b, transition, envelope, status, params=self.params, settings=self.settings)

    def start_from_orbit(self, g: Gait) -> np.ndarray:
        """x0 that walks every transition step on O(g.speed, alpha(g)): a start that needs no other solve."""
        L, n = self.layout, self.steps
        o = gait_orbit(g)
        x0 = np.zeros(L.size)
        for k in range(n):
            if k < n - 1:
                x0[L.q_minus(k)] = o.reset.q_minus
                x0[L.mid(k)] = g.surface.alpha[:, 2:6].ravel(order="F")
                x0[L.junction(k)] = g.speed
            else:
                x0[L.mid(k)] = g.surface.alpha[:, 2:5].ravel(order="F")
            x0[L.T(k)] = o.period
            x0[L.profile_interior(k)] = g.speed
        return np.clip(x0, self.built.lbx, self.built.ubx)

    def solve(self, a: Gait, b: Gait, *, starts: Sequence[TransitionPlan] = (),
              envelope: Envelope | None = None, report: list[StartReport] | None = None) -> TransitionPlan:
        """The optimal transition from O(a) to O(b): the best of the solves from ``starts`` (plans with N
        transition steps, e.g. u3, as they are) and from both end orbits.

        The best is the walkable plan (IPOPT converged, every constraint holds on the fine grid) of least
        J2. If none is walkable, the least-J2 start is continued from its end point (:meth:`_restart`); if that is
        not walkable either, the least-J2 plan is returned with ``ok`` False and its violations named.
        ``plan.status`` has one entry per start; ``report``, if given, receives one :class:`StartReport` each.
        """
        env = self._envelope(a, b, envelope)
        x0s = [(f"{p.method}{'/' + p.chain if p.chain else ''}", self.start_from_plan(p)) for p in starts]
        x0s += [("orbit_v1", self.start_from_orbit(a)), ("orbit_v2", self.start_from_orbit(b))]
        ends: list[np.ndarray] = []
        tried = [self._attempt(a, b, label, x0, env, report, end=ends) for label, x0 in x0s]
        return self._best(self._certify(a, b, env, report, self._restart(a, b, env, report, tried, ends), ends))

    def solve_quick(self, a: Gait, b: Gait, *, starts: Sequence[TransitionPlan] = (),
                    envelope: Envelope | None = None, report: list[StartReport] | None = None) -> TransitionPlan:
        """A cold solve (no stored optimum to continue from) in one start where it can: every transition step on the
        faster end orbit, with IPOPT's warm-start settings :data:`WARM_IPOPT`. Its plan is answered if it is walkable
        and no dearer than the walkable ``starts`` (e.g. the u3 chain) as they are; otherwise :meth:`solve` runs
        (``starts`` and both end orbits with the default settings) and the least-J2 walkable plan of all is answered.

        Measured on the twelve Table I rows (shipped library, N = 3, its envelope; ``benchmarks/bench_cold.py``): the
        faster orbit's warm start was walkable in all twelve, in 47-123 iterations (median 89, against 407 for the
        three starts of :meth:`solve`), at the stored optimum's J2 to +0.04%, and 2.4% below it in 0.30 -> 0.15
        (1.15553 against 1.18378); in 0.30 -> 0.25 it is dearer than u3 (whose links leave the envelope), so the
        full solve runs too. The slower orbit's warm start and the u3 chain's stop in dearer optima (up to +3.7%)
        or at the iteration cap."""
        env = self._envelope(a, b, envelope)
        faster = 1 if a.speed >= b.speed else 2
        ends: list[np.ndarray] = []
        label, first = self._attempt(a, b, f"orbit_v{faster} (warm)", self.start_from_orbit(a if faster == 1 else b),
                                     env, report, warm=True, end=ends)
        bound = min((p.J2 for p in starts if p.ok), default=math.inf)
        if first.ok and first.J2 <= bound:
            return self._best([(label, first)])
        full = self.solve(a, b, starts=starts, envelope=env, report=report)
        quick = self._best([(label, first)])
        kept, other = (quick, full) if first.ok and (not full.ok or first.J2 < full.J2) else (full, quick)
        return dataclasses.replace(kept, warnings=kept.warnings + tuple(
            f"also tried: {w}" for w in other.warnings if w.startswith(("starts ", "certified "))))

    def solve_near(self, a: Gait, b: Gait, near: Sequence[tuple[Surface, SpeedProfile, float]], *,
                   before: Sequence[tuple[Surface, SpeedProfile, float]] | None = None,
                   before2: Sequence[tuple[Surface, SpeedProfile, float]] | None = None, label: str = "near",
                   envelope: Envelope | None = None, report: list[StartReport] | None = None,
                   orbits: bool = True) -> TransitionPlan:
        """Continuation: the optimal transition from O(a) to O(b) solved from ``near``, N transition steps
        (surface, v_d profile, step time) next to its optimum, e.g. the optimum of a neighbouring pair of
        speeds. With ``before``, the optimum one grid step further back on the same line of pairs (near's own
        near, at the same spacing), the first start is the secant predictor 2 x(near) - x(before): the line
        through the last two optima, one step on. With ``before2`` too (before's own near), the first start is the
        quadratic predictor 3 x(near) - 3 x(before) + x(before2) through the last three. The stages, each run
        only if none before it ended walkable, all but the last two with IPOPT's warm-start settings
        :data:`WARM_IPOPT`:

        1. with ``before2``: the quadratic predictor;
        2. with ``before``: the secant predictor;
        3. ``near`` itself;
        4. ``near`` with the default settings;
        5. both end orbits, as in :meth:`solve` (not with ``orbits=False``: the caller has its own fallback);
        6. if none of these ended walkable (and not with ``orbits=False``), the least-J2 one continued from its end
           point with the warm-start settings (:meth:`_restart`).

        The best walkable plan of the starts tried is kept.

        The quadratic predictor is an option, not the job's: started from the shipped library's optima (10 random
        pairs at least 0.04 m/s apart) it took a median of 24.5 iterations against 32.5 for the secant, but in a
        build of the default grid that continued from its own quadratic-predicted optima, the pairs four or more
        apart took a median of 45 iterations against 33 (8,988 against 8,980 in all), and 16 of the 240 optima
        moved to other local optima: 6 cheaper (by up to 3.2%), 10 dearer (by up to 2.6%). The precompute job
        passes no ``before2``.

        Measured on 10 pairs of the default grid drawn at random (speeds at least 0.03 m/s apart), each from the
        optima of the two pairs 0.01 and 0.02 m/s closer to v1: from ``near`` alone 7 ended walkable (22-180
        iterations), 3 hit the 200-iteration cap; from the predictor all 10 ended walkable in 24-163 iterations
        (578 against 1,167 in all), at the J2 of the library's stored optima or below (0.19 -> 0.15: 1.3653
        against 1.4242) except 0.29 -> 0.15 (1.1982 against 1.1817)."""
        env = self._envelope(a, b, envelope)
        x_near = self.start_from_steps(near)
        stages: list[list[tuple[str, np.ndarray, bool]]] = []
        if before is not None:
            x_before = self.start_from_steps(before)
            if before2 is not None:
                x_quadratic = self._quadratic(x_near, x_before, self.start_from_steps(before2))
                stages.append([(f"{label} (quadratic)", x_quadratic, True)])
            stages.append([(f"{label} (secant)", self._secant(x_near, x_before), True)])
        stages += [[(label, x_near, True)], [(f"{label} (default settings)", x_near, False)]]
        if orbits:
            stages.append([("orbit_v1", self.start_from_orbit(a), False),
                           ("orbit_v2", self.start_from_orbit(b), False)])
        return self._first_walkable(a, b, env, report, stages, restart=orbits)

    def solve_from_orbits(self, a: Gait, b: Gait, *, envelope: Envelope | None = None,
                          report: list[StartReport] | None = None) -> TransitionPlan:
        """The optimal transition from both end orbits with IPOPT's warm-start settings :data:`WARM_IPOPT`; if
        neither ends walkable, from both with the default settings (:meth:`solve`'s starts), then the least-J2 of
        them continued (:meth:`_restart`). The best walkable plan of the starts tried is kept.

        Measured on the 30 pairs of neighbouring speeds of the default grid: 26 of the 27 warm starts measured
        ended walkable, in 52-157 iterations (about 5-18 s), at the J2 of the default starts or up to 2.2%
        below; the default settings took 146-338 iterations for both starts together."""
        env = self._envelope(a, b, envelope)
        o1, o2 = self.start_from_orbit(a), self.start_from_orbit(b)
        return self._first_walkable(a, b, env, report, [
            [("orbit_v1 (warm)", o1, True), ("orbit_v2 (warm)", o2, True)],
            [("orbit_v1", o1, False), ("orbit_v2", o2, False)]])

    @staticmethod
    def _envelope(a: Gait, b: Gait, envelope: Envelope | None) -> Envelope:
        env = envelope or Envelope.unbounded()
        env.check("v1", a.speed)
        env.check("v2", b.speed)
        return env

    def _first_walkable(self, a: Gait, b: Gait, env: Envelope, report: list[StartReport] | None,
                        stages: list[list[tuple[str, np.ndarray, bool]]], restart: bool = True) -> TransitionPlan:
        """Run the stages of (label, x0, warm) starts in order until one has given a walkable plan; the best.

        If none has (and ``restart``), the least-J2 start is solved once more from where it stopped, with IPOPT's
        warm-start settings (:meth:`_restart`)."""
        tried: list[tuple[str, TransitionPlan]] = []
        ends: list[np.ndarray] = []
        for stage in stages:
            tried += [self._attempt(a, b, label, x0, env, report, warm=warm, end=ends) for label, x0, warm in stage]
            if any(p.ok for _, p in tried):
                break
        if restart:
            tried = self._restart(a, b, env, report, tried, ends)
        return self._best(self._certify(a, b, env, report, tried, ends))

    def _restart(self, a: Gait, b: Gait, env: Envelope, report: list[StartReport] | None,
                 tried: list[tuple[str, TransitionPlan]], ends: list[np.ndarray]) -> list[tuple[str, TransitionPlan]]:
        """``tried`` and, if none of its plans is walkable, one more: the least-J2 start continued from its end point
        with the warm-start settings. A start that stops at the iteration cap is often a few steps from a walkable
        optimum that its IPOPT run was crawling towards: in a rebuild of the default grid, 0.26 -> 0.29 stopped at
        the cap from all five starts (J2 0.8828, invariance violated by 1.3e-5 at two impacts) and, continued from
        the secant start's end point, converged in 50 iterations to a walkable 0.8776."""
        if not tried or any(p.ok for _, p in tried):
            return tried
        k = min(range(len(tried)), key=lambda i: tried[i][1].J2)
        return tried + [self._attempt(a, b, f"{tried[k][0]} (restarted)", ends[k], env, report, warm=True, end=ends)]

    def _certify(self, a: Gait, b: Gait, env: Envelope, report: list[StartReport] | None,
                 tried: list[tuple[str, TransitionPlan]], ends: list[np.ndarray]) -> list[tuple[str, TransitionPlan]]:
        """``tried`` and, if none of its plans is walkable, the least-J2 converged one certified between the nodes
        (:meth:`refine`), appended as "<label> (certified)". A walkable start leaves ``tried`` as it is, so a plan
        the judge passes at once is answered unchanged."""
        if not self.certify or not tried or any(p.ok for _, p in tried):
            return tried
        converged = [i for i, (_, p) in enumerate(tried) if p.status["optimal_transition"] == "Solve_Succeeded"]
        if not converged:
            return tried
        k = min(converged, key=lambda i: tried[i][1].J2)
        label, plan = tried[k]
        return tried + [(f"{label} (certified)", self.refine(a, b, plan, ends[k], env, label=label, report=report))]

    def refine(self, a: Gait, b: Gait, plan: TransitionPlan, x: np.ndarray, envelope: Envelope, *,
               label: str = "", report: list[StartReport] | None = None,
               max_rounds: int = MAX_ROUNDS) -> TransitionPlan:
        """The exchange loop (:func:`gaitlib.optimization.certify.refine`) on the solution ``x`` whose plan is
        ``plan``: the transition steps' violated path margins located on the fine grid become extra constraint
        points (phases of T_k), re-solved warm (:func:`build_refined_solver`) until the judge passes or ``max_rounds``.
        The plan returned carries the :class:`~gaitlib.optimization.certify.Refinement` (``plan.refinement``) and
        its line in ``plan.warnings``."""
        env, n = envelope, self.steps
        p = self.parameters(a, b, env)

        def locate(pl: TransitionPlan, bad: Any) -> dict[str, list[float]]:
            found = plan_violation_phases(pl, self.settings, dict(bad))
            return {k: v for k, v in found.items() if 1 <= int(k[4:]) <= n}  # transition steps only

        def resolve(points: dict[str, tuple[float, ...]], x0: np.ndarray) -> tuple[TransitionPlan, np.ndarray, str]:
            extra = tuple(points.get(f"step{k + 1}", ()) for k in range(n))
            built = build_refined_solver(self.params, self.settings, self.options, n, self.zmp_margin, extra,
                                         self.touchdown_speed)
            t0 = time.perf_counter()
            res, stats = built(self.lift(x0, p), p)
            wall = time.perf_counter() - t0
            x_new = np.array(res["x"]).ravel()
            status = str(stats.get("return_status", "unknown"))
            new = self.plan(a, b, x_new, env, status)
            log.info("optimal %.3f -> %.3f certified from %s with %d extra points: %s in %d iterations, %.2f s, "
                     "J2 = %.5f%s", a.speed, b.speed, label, sum(map(len, extra)), status, stats.get("iter_count", -1),
                     wall, new.J2, "" if new.ok else " (not ok)")
            if report is not None:
                report.append(StartReport(f"{label} (certified)", status, int(stats.get("iter_count", -1)), wall,
                                          new.J2, new.ok))
            return new, x_new, status

        out, info = refine(plan, x, violations=lambda pl: pl.violations, locate=locate, resolve=resolve,
                           max_rounds=max_rounds)
        line = info.warning
        return dataclasses.replace(out, refinement=info, warnings=out.warnings + ((line,) if line else ()))

    def _attempt(self, a: Gait, b: Gait, label: str, x0: np.ndarray, env: Envelope,
                 report: list[StartReport] | None, *, warm: bool = False,
                 end: list[np.ndarray] | None = None) -> tuple[str, TransitionPlan]:
        """One start: solve, re-run and judge; logged and reported; its end point appended to ``end`` if given."""
        x, stats, wall = self.solve_from(a, b, x0, env, warm=warm)
        if end is not None:
            end.append(x)
        status = str(stats.get("return_status", "unknown"))
        plan = self.plan(a, b, x, env, status)
        log.info("optimal %.3f -> %.3f from %s: %s in %d iterations, %.2f s, J2 = %.5f%s", a.speed, b.speed,
                 label, status, stats.get("iter_count", -1), wall, plan.J2, "" if plan.ok else " (not ok)")
        if report is not None:
            report.append(StartReport(label, status, int(stats.get("iter_count", -1)), wall, plan.J2, plan.ok))
        return label, plan

    @staticmethod
    def _best(tried: list[tuple[str, TransitionPlan]]) -> TransitionPlan:
        """The walkable plan of least J2 (else the least-J2 plan), its warnings accounting for every start."""
        walkable = [(lab, p) for lab, p in tried if p.ok]
        label, best = min(walkable or tried, key=lambda t: t[1].J2)
        summary = ", ".join(f"{lab}: {p.status['optimal_transition']}, J2={p.J2:.5g}"
                            f"{'' if p.ok else ' (not walkable)'}" for lab, p in tried)
        return dataclasses.replace(best, warnings=best.warnings + (f"starts {summary}; kept {label}",),
                                   chain=label)
