"""The planner: composes transition plans from an orbit library (no solving for grid speeds) or, without
one, from solves made on demand and cached per process. :func:`plan_transition` is its one entry point.

With a library (plans it answers are composed in milliseconds, without the CasADi model: read where it stores
them whole, otherwise run on its tabulated surfaces, :mod:`gaitlib.transitions.tables`; ``recompute=True`` runs
every step on the exact model instead, the reference the tests compare with):
- "ramp" works for any speeds in the library's range (the orbits on PZ_alpha(v_f) are evaluated, not solved); it is
  read for grid pairs with the library's N and v_f, run on the tables for other grid speeds, N or v_f;
- "same_surface" is read from the library for grid speeds with the library's N and v_f, and solved on demand
  ((29), ~0.1 s) otherwise;
- "connecting" needs grid speeds: off the grid it is refused with the nearest grid speeds named. Its
  intermediate speeds are equally spaced when those lie on the grid and every hop is stored ("equal"),
  otherwise the grid chain of least J2 is used ("best", with a warning); ``chain="best"`` asks for the
  latter directly. A hop may also stay on an orbit for a step (a -> a: one step of O(a, alpha(a))).
  Candidates are ranked by the stored per-step costs (an exact shortest-path recursion over (speed, steps
  taken): every chain of stored steps is considered) and the best few are re-run as they chain, so the J2
  returned is the chained one, not a sum of stored numbers;
- "optimal" is read from a library built with optimal transitions for grid pairs with its N and envelope (a
  library written before those plans were stored whole re-runs the entry's stored steps), and solved on demand
  (tens of seconds) otherwise.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

from .errors import EntryNotFoundError, InvalidInputError
from .library.format import speed_key
from .library.reader import OrbitLibrary
from .limits import (
    CHAINS,
    DEFAULT_SPEED_RANGE,
    MAX_STEPS,
    METHODS,
    SPEED_MATCH,
    V_F,
    Chain,
    MeasuredState,
    Method,
    PlanRequest,
    check_choice,
    check_speed,
    check_steps,
    parse_state,
)
from .parameters import BipedParams
from .routing import MethodSupport, Route, Source, equal_chain, method_support, route, stores_equal_chain
from .settings import GaitSettings
from .transitions.connecting import (
    ChainLink,
    OrbitStep,
    chain_plan,
    chain_plans,
    checked_chain,
    connection,
    optimal_gait,
)
from .transitions.optimal import Envelope, OptimalTransitionProblem, optimal_plan
from .transitions.plans import TransitionPlan
from .transitions.ramp import ramp_plan
from .transitions.replan import check_plan_robot, check_replannable, replan
from .transitions.same_surface import SameSurfaceProblem, same_surface_plan

__all__ = ["Planner", "plan_transition", "METHODS", "CHAINS", "MethodSupport", "method_support", "library_plans",
           "equal_chain", "stores_equal_chain"]

log = logging.getLogger(__name__)

N_EXACT = 3  # best-chain candidates re-run exactly
#: best breaks ties of J2 within this fraction towards the more robust plan (stored robustness figures) [-]
NEAR_TIE = 0.01


class Planner:
    """Composes plans from ``library`` (an :class:`~gaitlib.library.OrbitLibrary`) or from on-demand solves.

    Args:
        library: the orbit library (or a path to one, opened and verified), or None to solve on demand.
        params, settings: robot and problem; with a library they must match it (default: the library's).
        speed_range: accepted speeds without a library [m/s] (with one: the library's grid range).
        recompute: with a library, compose every plan the reference way: its stored plans re-run and every step
            evaluated on the exact CasADi model instead of the library's tables and stored plans (the same plans
            to round-off, 10-100 times slower; the tests compare the two).
    """

    def __init__(self, library: Any = None, *, params: BipedParams | None = None,
                 settings: GaitSettings | None = None,
                 speed_range: tuple[float, float] = DEFAULT_SPEED_RANGE, recompute: bool = False) -> None:
        if library is not None:
            from pathlib import Path

            from .errors import LibraryMismatchError

            if isinstance(library, (str, Path)):
                library = OrbitLibrary.open(library)
            elif not isinstance(library, OrbitLibrary):
                raise InvalidInputError(f"library must be an OrbitLibrary, a path to one, or None; "
                                        f"got {type(library).__name__}")
        self.library = library
        self.recompute = bool(recompute)
        self._link_cache: dict[float, list[tuple[float, float]]] | None = None
        if library is not None:
            for name, given, stored in (("params", params, library.params), ("settings", settings, library.settings)):
                if given is not None and given != stored:
                    raise LibraryMismatchError(f"{name} differ from the library's; omit them to use the library's")
            self.params, self.settings = library.params, library.settings
            self.speed_range = library.speed_range
        else:
            self.params, self.settings = params or BipedParams(), settings or GaitSettings()
            self.speed_range = (float(speed_range[0]), float(speed_range[1]))

    # sources
    def gait(self, v: float) -> Any:
        if self.library is not None:
            g = self.library.gait(v)
            return dataclasses.replace(g, table=None) if self.recompute else g
        return optimal_gait(v, self.params, self.settings)

    def connection(self, a: float, b: float) -> Any:
        if self.library is not None:
            c = self.library.connection(a, b)
            return dataclasses.replace(c, table=None) if self.recompute else c
        return connection(a, b, self.params, self.settings)

    def _speed(self, name: str, value: Any, tol: float = SPEED_MATCH) -> float:
        """A requested speed inside the planner's range (widened by ``tol``), as a key."""
        where = " (the library's speed range)" if self.library is not None else " (the speeds the surfaces support)"
        return speed_key(check_speed(name, value, self.speed_range, where=where, tol=tol))

    # planning
    def request(self, v1: Any, v2: Any, *, steps: Any = 3, method: Any = "same_surface", v_f: Any = None,
                chain: Any = "equal", envelope: Any = None, max_steps: int = MAX_STEPS,
                steps_where: str = "", speed_tol: float = SPEED_MATCH, from_state: Any = None) -> PlanRequest:
        """The request parsed once into a value: speeds inside the planner's range as grid keys, the step count in
        [1, ``max_steps``] (``steps_where`` says where a lower cap comes from; speeds may lie ``speed_tol`` outside
        the range, e.g. 0.1 + 0.2 for 0.3; the service, whose schema publishes the bounds, takes 0), method and
        chain as their enums,
        v_f (default: the library's, or 0.30) and the envelope resolved (:meth:`request_envelope`). The chain is
        kept only where it matters (connecting, best), so requests of the same plan are equal values.
        ``from_state`` (a dict ``{"step", "z2_plus"}`` or ``{"step", "q", "dq"}``, :func:`~gaitlib.limits.parse_state`)
        asks for the plan's rest re-planned from a state measured at the start of that step (:meth:`replan`).

        Raises:
            InvalidInputError: a field out of range, naming the field, the range and the value given.
        """
        m = check_choice("method", method, Method)
        c = check_choice("chain", chain, Chain)
        a, b = self._speed("v1", v1, speed_tol), self._speed("v2", v2, speed_tol)
        env = self.request_envelope(m, envelope, a, b)
        default_vf = self.library.spec.v_f if self.library is not None else V_F
        n = check_steps(steps, max_steps, where=steps_where)
        return PlanRequest(v1=a, v2=b, steps=n, method=m,
                           chain=c if m in (Method.CONNECTING, Method.BEST) else Chain.EQUAL,
                           v_f=self._speed("v_f", default_vf if v_f is None else v_f),
                           envelope=None if env is None else (env.lo, env.hi),
                           from_state=None if from_state is None else parse_state(from_state, n, nq=self.params.nq))

    def route(self, request: PlanRequest) -> Route:
        """Where ``request``'s plan comes from: stored, tables, on demand or refused (:func:`gaitlib.routing.route`,
        the one routing decision)."""
        return route(self.library, request, recompute=self.recompute)

    def plan(self, v1: float, v2: float, *, steps: int = 3, method: str = "same_surface", v_f: float | None = None,
             chain: str = "equal", envelope: tuple[float, float] | None = None) -> TransitionPlan:
        """A transition plan; see :func:`plan_transition`."""
        return self.answer(self.request(v1, v2, steps=steps, method=method, v_f=v_f, chain=chain, envelope=envelope))

    def answer(self, request: PlanRequest) -> TransitionPlan:
        """The plan of a parsed request, from where :meth:`route` sends it.

        Raises:
            InvalidInputError: the route refuses it (its reason is the message).
        """
        r = self.route(request)
        if r.refused:
            raise InvalidInputError(r.reason)
        if request.from_state is not None:
            return self.replan(self.answer(dataclasses.replace(request, from_state=None)), request.from_state.step,
                               request.from_state)
        v1, v2, n = request.v1, request.v2, request.steps
        if request.method == Method.RAMP:
            return self._ramp(request, r.source)
        if request.method == Method.SAME_SURFACE:
            return self._same_surface(request, r.source)
        if request.method == Method.CONNECTING:
            return self._connecting(v1, v2, n, request.chain)
        if request.method == Method.OPTIMAL:
            assert request.envelope is not None
            return self._optimal(v1, v2, n, Envelope(*request.envelope), r.source)
        return self._best(request)

    def replan(self, plan: TransitionPlan, step: int, state: Any) -> TransitionPlan:
        """The rest of ``plan`` from step ``step`` on, planned again from the state measured at the impact that
        begins it (:func:`gaitlib.transitions.replan.replan`): ``state`` the post-impact hip speed z2+ [m/s] (a
        number or ``{"z2_plus": x}``) or the post-impact pinned state ``{"q": [...], "dq": [...]}`` (nq each, the
        new stance leg's coordinates), projected onto the step's surface. ``step`` counts as
        :attr:`gaitlib.control.ControllerState.step` does: 1..N, a transition step.

        Raises:
            InvalidInputError: a plan for another robot, of a method not re-planned, a step outside [1, N], a state
                off the surface beyond what the projection absorbs, naming the field and the limit.
        """
        check_plan_robot(plan, self.params)
        check_replannable(plan)
        if isinstance(state, MeasuredState):
            fields = {k: v for k, v in dataclasses.asdict(state).items() if v is not None and k != "step"}
        else:
            fields = state if isinstance(state, dict) else {"z2_plus": state}
        if plan.v_f is None:
            raise InvalidInputError(f"plan of method {plan.method!r} names no v_f: not a plan this planner made")
        return replan(plan, {**fields, "step": step}, self.gait(plan.v_f))

    def _best(self, request: PlanRequest) -> TransitionPlan:
        """The least J2 of ramp, same_surface and connecting, and of the optimal transition where the library stores
        it (never solved on demand here), preferring plans whose constraints hold and, among those, plans whose
        stored MuJoCo verdict did not fail."""
        candidates: dict[str, TransitionPlan] = {}
        refused: list[str] = []
        considered = [Method.CONNECTING, Method.RAMP, Method.SAME_SURFACE]  # connecting first: it may be refused
        stored_optimal = dataclasses.replace(request, method=Method.OPTIMAL, chain=Chain.EQUAL, envelope=(
            tuple(self.library.spec.envelope) if self.library is not None else None))
        if self.library is not None and self.library.lookup(stored_optimal) is not None:
            considered.append(Method.OPTIMAL)  # read from the library; never solved on demand inside best
        for m in considered:
            part = stored_optimal if m == Method.OPTIMAL else dataclasses.replace(
                request, method=m, chain=request.chain if m == Method.CONNECTING else Chain.EQUAL)
            try:
                candidates[m] = self.answer(part)
            except InvalidInputError as exc:
                if m != Method.CONNECTING:
                    raise
                refused.append(f"connecting not possible: {exc}")
        feasible = {m: c for m, c in candidates.items() if c.ok}
        # a plan whose stored MuJoCo verdict failed is chosen only if every walkable candidate's failed too; the
        # verdicts are looked up cheapest first, until one did not fail
        failed_replay: dict[str, str] = {}
        replayed = None
        for name in sorted(feasible, key=lambda k: feasible[k].J2):
            why = self._failed_replay(feasible[name])
            if why is None:
                replayed = name
                break
            failed_replay[name] = why
        robust_note = ""
        if replayed is not None:
            replayed, robust_note = self._more_robust(feasible, replayed)
        pool = feasible or candidates
        chosen = replayed or min(pool, key=lambda m: pool[m].J2)
        summary = ", ".join(f"{m}: J2={c.J2:.5g}{'' if c.ok else ' (constraints violated)'}"
                            f"{' (failed in MuJoCo: ' + failed_replay[m] + ')' if m in failed_replay else ''}"
                            for m, c in candidates.items())
        warning = f"best of {summary}: chose {chosen}{robust_note}"
        if not feasible:
            warning += "; no candidate satisfies every constraint"
        elif replayed is None:
            warning += "; every walkable candidate failed its MuJoCo replay"
        best = candidates[chosen]
        return dataclasses.replace(best, warnings=best.warnings + tuple(refused) + (warning,))

    def _more_robust(self, feasible: dict[str, TransitionPlan], chosen: str) -> tuple[str, str]:
        """``chosen`` (the least-J2 walkable candidate whose stored verdict did not fail), or a candidate of J2 within
        :data:`NEAR_TIE` of it whose stored verdict passed and whose robustness figures (the mass error, then the hip
        speed error it survives in MuJoCo, :mod:`gaitlib.mujoco.robustness`) are larger; with a note for the
        warning. Without measured figures (the shipped library's) ``chosen`` stands."""
        lib = self.library
        if lib is None or lib.validation is None:
            return chosen, ""

        def figures(m: str) -> tuple[float, float] | None:
            v = lib.stored_verdict(feasible[m])
            return v.robustness if v is not None and v.passed else None

        base = figures(chosen)
        if base is None:
            return chosen, ""
        limit = feasible[chosen].J2 * (1.0 + NEAR_TIE)
        best, best_fig = chosen, base
        for m in sorted(feasible, key=lambda m: feasible[m].J2):
            fig = figures(m) if m != chosen and feasible[m].J2 <= limit else None
            if fig is not None and fig > best_fig:
                best, best_fig = m, fig
        if best == chosen:
            return chosen, ""
        return best, (f" (over {chosen}, J2 within {NEAR_TIE:.0%}: it survives mass errors of {best_fig[0]:.0%} and "
                      f"hip speed errors of {best_fig[1]:.0%} in MuJoCo, {chosen} {base[0]:.0%} and {base[1]:.0%})")

    def _failed_replay(self, plan: TransitionPlan) -> str | None:
        """Why ``plan``'s stored MuJoCo verdict (a library built with ``--validate``) failed, or None if it passed
        or there is none (not validated, or solved on demand)."""
        lib = self.library
        if lib is None or lib.validation is None:
            return None
        verdict = lib.stored_verdict(plan)
        if verdict is None or verdict.passed:
            return None
        return "; ".join(verdict.failures) or verdict.reason or "did not pass"

    def _ramp(self, request: PlanRequest, source: Source) -> TransitionPlan:
        """u1: read if the library stores it (grid pairs of its N and v_f), else run on the library's tables (or
        evaluated on the exact model without a library, off the grid, or with ``recompute``)."""
        v1, v2 = request.v1, request.v2
        if source == Source.STORED:
            return self.library.stored_plan("ramp", v1, v2)
        return ramp_plan(self.gait(request.v_f), v1, v2, steps=request.steps)

    def _same_surface(self, request: PlanRequest, source: Source) -> TransitionPlan:
        lib, v1, v2 = self.library, request.v1, request.v2
        if source == Source.STORED:
            return lib.stored_plan("same_surface", v1, v2)
        if source == Source.TABLES:
            profiles, status = lib.same_surface_profiles(v1, v2)
            return same_surface_plan(self.gait(request.v_f), v1, v2, profiles, {"same_surface_29": status})
        return SameSurfaceProblem(self.gait(request.v_f), steps=request.steps).solve(v1, v2)

    def _optimal(self, v1: float, v2: float, n: int, env: Envelope, source: Source) -> TransitionPlan:
        """The whole transition optimised as one NLP (:mod:`gaitlib.transitions.optimal`): from the library where
        it stores it (``source`` stored or tables: :meth:`~gaitlib.library.OrbitLibrary.lookup`), else solved on
        demand from the u3 chain (the equally spaced or least-J2 grid chain, where one exists) and from both end
        orbits.

        Without a stored optimum of the pair the first start is the faster end orbit with IPOPT's warm-start settings
        (:meth:`~gaitlib.transitions.optimal.OptimalTransitionProblem.solve_quick`): answered if walkable and no
        dearer than the u3 chain, otherwise the u3 chain and both end orbits are solved too.

        A grid pair the library stores at its N, asked in another envelope, continues from the stored optimum first
        (:meth:`~gaitlib.transitions.optimal.OptimalTransitionProblem.solve_near` without its orbit stage: a few
        seconds). That plan is answered if it is walkable and no dearer than the u3 chain; otherwise the u3 chain
        and both end orbits are solved too and the least-J2 walkable plan of all is answered, so the answer is
        never dearer than the u3 start.

        From the library the plan is read whole (:meth:`~gaitlib.library.OrbitLibrary.stored_plan`, ~0.1 ms). With
        ``recompute``, or from a library written before optimal plans were stored whole (its optimal entries hold
        the transition steps only: :data:`~gaitlib.library.format.LATER_PLANS`), the stored steps are re-run between
        the end orbits on the exact model and judged on the fine grid (tens of ms): the same plan to round-off."""
        lib = self.library
        if source == Source.STORED:
            return lib.stored_plan("optimal", v1, v2)
        if source == Source.TABLES:
            transition, info = lib.optimal_steps(v1, v2)
            plan = optimal_plan(self.gait(v1), self.gait(v2), transition, env, info["status"], params=self.params,
                                settings=self.settings)
            return dataclasses.replace(plan, chain=info["start"])
        starts = []
        if v1 != v2:
            try:
                starts.append(self._connecting(v1, v2, n, "equal"))
            except InvalidInputError as exc:  # no stored chain in n steps: the end orbits still start it
                log.info("optimal %.3f -> %.3f: no u3 start (%s)", v1, v2, exc)
        problem = OptimalTransitionProblem(self.params, self.settings, steps=n)
        a, b = self.gait(v1), self.gait(v2)
        if lib is not None and n == lib.spec.steps and lib.has_optimal(v1, v2):
            # another envelope than the library's: continue from the pair's stored optimum (seconds); it stands if
            # it is walkable and no dearer than the u3 chain, else the u3 chain and both end orbits start it too
            stored, _ = lib.optimal_steps(v1, v2)
            near = problem.solve_near(a, b, [(S, prof, prof.duration) for S, prof in stored], label="stored optimum",
                                      envelope=env, orbits=False)
            u3 = starts[0] if starts and starts[0].ok else None
            if near.ok and (u3 is None or near.J2 <= u3.J2):
                return near
            fallback = problem.solve(a, b, starts=starts, envelope=env)
            tried = (near, fallback)
            kept = min([p for p in tried if p.ok] or tried, key=lambda p: p.J2)
            # the answer accounts for every start: the stored optimum's and the three of the fallback
            other = fallback if kept is near else near
            also = tuple(f"also tried: {w}" for w in other.warnings if w.startswith(("starts ", "certified ")))
            return dataclasses.replace(kept, warnings=kept.warnings + also) if also else kept
        return problem.solve_quick(a, b, starts=starts, envelope=env)

    def request_envelope(self, method: str, envelope: Any, v1: float, v2: float) -> Envelope | None:
        """The speed envelope a request plans in: for "optimal" the one given, by default the planner's speed
        range (the library's grid range), holding both speeds; None for every other method, which takes none.

        Raises:
            InvalidInputError: an envelope for another method, one that is not two speeds 0 < lo < hi, or one
                that does not hold v1 and v2.
        """
        if method != "optimal":
            if envelope is not None:
                raise InvalidInputError(f"envelope applies to method 'optimal' only, got method {str(method)!r}")
            return None
        if envelope is None:
            env = Envelope(*self.speed_range)
        else:
            try:
                lo, hi = (float(x) for x in envelope)
            except (TypeError, ValueError):
                raise InvalidInputError(f"envelope must be two speeds [lo, hi] in m/s, got {envelope!r}") from None
            if math.isfinite(lo) and math.isfinite(hi):  # speeds are keys: a micrometre per second, as the grid's
                lo, hi = speed_key(lo), speed_key(hi)
            env = Envelope(lo, hi)
        env.check("v1", v1)
        env.check("v2", v2)
        return env

    def _connecting(self, v1: float, v2: float, n: int, chain: str) -> TransitionPlan:
        lib = self.library
        equal = equal_chain(v1, v2, n)
        if lib is None:  # chain="best" needs a library's grid: refused by the route
            return self._chain(equal, "equal")
        if chain == "equal" and stores_equal_chain(lib, equal):
            return self._chain(equal, "equal")
        plan = self._best_chain(v1, v2, n)
        if chain == "equal":
            plan = dataclasses.replace(plan, warnings=plan.warnings + (
                f"equally spaced intermediate speeds {equal[1:-1]} are not all connected on the library's grid "
                f"(max jump {lib.spec.max_jump} m/s); used the least-J2 grid chain {list(plan.intermediate_speeds)}",))
        return plan

    def _hop(self, a: float, b: float) -> ChainLink:
        """The step from the orbit at a towards b: beta(a, b), or for a == b one step of O(a, alpha(a))."""
        return self.connection(a, b) if a != b else OrbitStep.of(self.gait(a))

    def _chain(self, speeds: list[float] | tuple[float, ...], label: str, *, check: bool = True) -> TransitionPlan:
        gaits, conns = self._chain_parts(speeds)
        return dataclasses.replace(chain_plan(gaits, conns, check=check), chain=label)

    def _chain_parts(self, speeds: list[float] | tuple[float, ...]) -> tuple[list[Any], list[ChainLink]]:
        """The gaits at ``speeds`` and the steps between them."""
        return [self.gait(v) for v in speeds], [self._hop(a, b) for a, b in zip(speeds[:-1], speeds[1:], strict=True)]

    def _links(self) -> dict[float, list[tuple[float, float]]]:
        """Every step the library can chain, by the speed it leaves: a -> [(b, effort of the step)], with the
        stored connections beta(a, b) and, for a == b, one step of the orbit O(a, alpha(a)) itself. Computed
        once per planner (the library is read-only)."""
        if self._link_cache is None and not self.recompute:
            self._link_cache = self.library.step_efforts()  # the same numbers, read from the stored arrays
        if self._link_cache is None:
            lib = self.library
            mg = self.params.total_mass * self.params.g
            links: dict[float, list[tuple[float, float]]] = {}
            for a in lib.speeds:
                try:
                    self.gait(a)
                except EntryNotFoundError:  # its (26) failed when the library was made: no step leaves it
                    continue
                for b in lib.speeds:
                    if a == b or lib.has_connection(a, b):
                        c = self._hop(a, b)
                        links.setdefault(a, []).append((b, c.J1 * mg * c.step_length))  # the step's effort
            self._link_cache = links
        return self._link_cache

    def _fewest_links(self, v1: float, v2: float) -> int | None:
        """The fewest stored steps from v1 to v2 (breadth first), or None if no chain joins them at all."""
        links = self._links()
        seen, frontier, k = {v1}, {v1}, 0
        while frontier:
            if v2 in frontier:
                return k
            frontier = {b for a in frontier for b, _ in links.get(a, ())} - seen
            seen |= frontier
            k += 1
        return None

    def chain_candidates(self, v1: float, v2: float, steps: int) -> list[tuple[float, tuple[float, ...]]]:
        """The ``N_EXACT`` grid chains of exactly ``steps`` stored steps from v1 to v2 whose summed stored step
        efforts are least, cheapest first: [(summed effort, (v1, ..., v2)), ...]; [] if no chain of stored
        steps joins them in that many steps. A step is a stored connection beta(a, b) or one step of an
        orbit O(a, alpha(a)) (a -> a).

        Exact: a shortest-path recursion over (speed, steps taken) keeps, for every speed and number of
        steps, the N_EXACT cheapest partial chains reaching it, ranked by (summed effort, speeds). Each of
        the N_EXACT cheapest full chains extends one of those, so every chain that exists is considered.
        """
        if self.library is None:
            raise InvalidInputError("chain candidates are chains of an orbit library's stored steps: pass library=...")
        v1, v2, n = self._speed("v1", v1), self._speed("v2", v2), check_steps(steps)
        links = self._links()
        into: dict[float, list[tuple[float, float]]] = {}  # b -> [(a, effort of the step a -> b)]
        for a, out in links.items():
            for b, effort in out:
                into.setdefault(b, []).append((a, effort))
        # fewest steps from each speed to v2 (breadth first, backwards): a partial chain that cannot reach v2 in the
        # steps left is no part of any full chain
        fewest, frontier = {v2: 0}, [v2]
        while frontier:
            reachable = []
            for b in frontier:
                for a, _ in into.get(b, ()):
                    if a not in fewest:
                        fewest[a] = fewest[b] + 1
                        reachable.append(a)
            frontier = reachable
        layer: dict[float, list[tuple[float, tuple[float, ...]]]] = {v1: [(0.0, (v1,))]} if v1 in links else {}
        for k in range(n):
            left = n - k - 1
            reached: dict[float, list[tuple[float, tuple[float, ...]]]] = {}
            for b, sources in into.items():
                if fewest.get(b, n + 1) > left:
                    continue
                # every candidate ends with b: ranking them by (summed effort, speeds so far) ranks the extended
                # chains, so b is appended to the N_EXACT kept only
                ranked = sorted([(cost + effort, path) for a, effort in sources
                                 for cost, path in layer.get(a, ())])[:N_EXACT]
                if ranked:
                    reached[b] = [(cost, path + (b,)) for cost, path in ranked]
            layer = reached
        return layer.get(v2, [])

    def _best_chain(self, v1: float, v2: float, n: int) -> TransitionPlan:
        """Of the :meth:`chain_candidates`, the one of least J2 when re-run as it chains (the J2 returned is the
        chained one, not a sum of stored numbers)."""
        lib = self.library
        done = self.chain_candidates(v1, v2, n)
        if not done:
            fewest = self._fewest_links(v1, v2)
            where = f"on the library's grid (max jump {lib.spec.max_jump} m/s)"
            if fewest is None:
                raise InvalidInputError(f"no chain of stored connections joins {v1} and {v2} m/s {where} in any "
                                        "number of steps (connections that failed when the library was made are "
                                        "not stored); use method ramp or same_surface")
            raise InvalidInputError(f"steps must be at least {fewest} for a connecting plan {v1} -> {v2} m/s: the "
                                    f"fewest stored connections that join them {where}; got {n}")
        # J2 does not depend on the fine-grid check: rank the candidates without it (all run at once), then
        # check the chosen one
        parts = [self._chain_parts(p) for _, p in done]
        plans = chain_plans(parts, check=False)
        k = min(range(len(plans)), key=lambda i: plans[i].J2)  # the first of least J2
        return dataclasses.replace(checked_chain(plans[k], *parts[k]), chain="best")


def plan_transition(v1: float, v2: float, *, steps: int = 3, method: str = "same_surface", v_f: float | None = None,
                    library: Any = None, chain: str = "equal", params: BipedParams | None = None,
                    settings: GaitSettings | None = None,
                    speed_range: tuple[float, float] = DEFAULT_SPEED_RANGE,
                    envelope: tuple[float, float] | None = None) -> TransitionPlan:
    """Plan a transition from O(v1) to O(v2) in ``steps`` steps.

    Args:
        v1, v2: initial and final speeds [m/s], inside ``speed_range`` (or the library's grid range).
        steps: N, the number of transition steps, 1..10.
        method: "ramp" (u1), "same_surface" (u2, (29)), "connecting" (u3, chained (30)), "best" (the least
            J2 of those three and of the optimal transition where the library stores it, preferring plans whose
            constraints hold and, among those, plans whose stored MuJoCo verdict did not fail) or "optimal" (the
            whole transition as one NLP, :mod:`gaitlib.transitions.optimal`;
            read from a library built with optimal transitions, else solved on demand, tens of seconds).
        v_f: the speed whose optimal surface carries "ramp" and "same_surface" [m/s] (default 0.30, or the
            library's v_f).
        library: an :class:`~gaitlib.library.OrbitLibrary` to compose from; None solves on demand.
        chain: for "connecting": "equal" (equally spaced intermediate speeds, as in the seed) or "best" (the
            grid chain of least J2; needs a library). The plan's ``chain`` says which was used.
        params, settings: robot and problem (default: docs/design.md's, or the library's).
        speed_range: speeds accepted without a library [m/s].
        envelope: for "optimal": [lo, hi] bounding each transition step's v_d and mean speed [m/s] (default
            the planner's speed range: the library's grid range, or ``speed_range``).

    Returns:
        The plan. ``plan.ok`` says whether every solve converged and every constraint holds on the fine grid;
        ``plan.violations`` names what does not; ``plan.warnings`` what the user should know.
    """
    return Planner(library, params=params, settings=settings, speed_range=speed_range).plan(
        v1, v2, steps=steps, method=method, v_f=v_f, chain=chain, envelope=envelope)


# ---------------------------------------------------------------------------- what the library answers
def library_plans(library: OrbitLibrary) -> list[tuple[str, float, float]]:
    """Every plan the library answers without solving at its own N and v_f, as (method, v1, v2) requests of
    :meth:`Planner.plan` (what ``python -m precompute --validate`` replays in MuJoCo), and its gaits:

    - ("gait", v, v): the optimal orbit O(v, alpha(v)) at every grid speed whose (26) was found;
    - ("ramp", v1, v2) and ("same_surface", v1, v2): every ordered pair of distinct grid speeds on
      PZ_alpha(v_f) (same_surface: those whose (29) profiles are stored);
    - ("connecting", v1, v2): every ordered pair joined by a chain of N stored steps, as ``connecting`` answers
      it (and ``best`` considers it): the seed's equally spaced chain where it is stored (``chain="equal"``),
      else the least-J2 grid chain (``chain="best"``);
    - ("optimal", v1, v2): every stored optimal transition (a library built with optimal transitions).
    """
    speeds, n, v_f = library.speeds, library.spec.steps, library.spec.v_f
    found = [v for v in speeds if _gait_found(library, v)]
    out: list[tuple[str, float, float]] = [("gait", v, v) for v in found]
    pairs = [(a, b) for a in speeds for b in speeds if a != b and a in found and b in found]
    if v_f in found:
        out += [("ramp", a, b) for a, b in pairs]
        out += [("same_surface", a, b) for a, b in pairs if _stores_profiles(library, a, b)]
    planner = Planner(library)  # an equally spaced chain of stored steps is one of the candidates too
    out += [("connecting", a, b) for a, b in pairs if planner.chain_candidates(a, b, n)]
    out += [("optimal", a, b) for a, b in pairs if library.has_optimal(a, b)]
    return out


def _gait_found(library: OrbitLibrary, v: float) -> bool:
    try:
        library.gait(v)
    except EntryNotFoundError:
        return False
    return True


def _stores_profiles(library: OrbitLibrary, v1: float, v2: float) -> bool:
    try:
        library.same_surface_profiles(v1, v2)
    except EntryNotFoundError:
        return False
    return True
