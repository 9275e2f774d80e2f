"""Connecting plans from the shipped orbit library: every (grid pair, N) joined by a chain of stored steps gets a
plan, the candidate chains are exactly the cheapest by summed stored effort, and a pair with no chain in N steps
is refused naming the steps needed.

Nothing here hard-codes a J2 or an effort: the shipped library is rebuilt whenever the problem changes, so the
expectations are computed from what it stores (its connections and orbits).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterator

import pytest

from gaitlib.errors import InvalidInputError
from gaitlib.library.reader import OrbitLibrary, open_default_library
from gaitlib.limits import MAX_STEPS
from gaitlib.planner import N_EXACT, Planner

EFFORT_REL_TOL = 1e-12  # summed efforts: the same sums in another order


@pytest.fixture(scope="module")
def library() -> OrbitLibrary:
    return open_default_library()


@pytest.fixture(scope="module")
def planner(library: OrbitLibrary) -> Planner:
    return Planner(library)


@functools.cache
def links(library: OrbitLibrary) -> dict[float, set[float]]:
    """The steps a chain may take, from the library's own accessors: stored connections, and a -> a."""
    return {a: {b for b in library.speeds if a == b or library.has_connection(a, b)} for a in library.speeds}


@functools.cache
def fewest_steps(library: OrbitLibrary, v1: float, v2: float) -> int | None:
    """Breadth-first: the fewest stored steps from v1 to v2 (None: never)."""
    out, frontier, seen, k = links(library), {v1}, {v1}, 0
    while frontier:
        if v2 in frontier:
            return k
        frontier = set().union(*(out[a] for a in frontier)) - seen
        seen |= frontier
        k += 1
    return None


@functools.cache
def step_effort(library: OrbitLibrary, a: float, b: float) -> float:
    """The ranking cost of one step: effort = J1 m g d of the stored connection (or of the orbit, a == b)."""
    p = library.params
    if a == b:
        o = library.gait(a).orbit
        return o.J1 * p.total_mass * p.g * o.reset.step_length
    c = library.connection(a, b)
    return c.J1 * p.total_mass * p.g * c.step_length


def all_chains(library: OrbitLibrary, v1: float, v2: float, n: int) -> Iterator[tuple[float, ...]]:
    """Every chain of exactly n stored steps from v1 to v2 (depth first, pruned where v2 is out of reach)."""
    out = links(library)
    to_v2 = {a: fewest_steps(library, a, v2) for a in library.speeds}

    def extend(path: tuple[float, ...]) -> Iterator[tuple[float, ...]]:
        left = n + 1 - len(path)
        if left == 0:
            yield path
            return
        for b in sorted(out[path[-1]]):
            d = to_v2[b]
            if d is not None and d <= left - 1:
                yield from extend(path + (b,))

    d = to_v2[v1]
    if d is not None and d <= n:
        yield from extend((v1,))


def pairs(library: OrbitLibrary) -> list[tuple[float, float]]:
    return [(a, b) for a, b in itertools.product(library.speeds, repeat=2) if a != b]


def test_every_pair_and_step_count_with_a_stored_chain_has_candidate_chains(library, planner):
    """All 240 grid pairs x N = 1..10: candidates exist exactly when a chain of stored steps does, and each is
    such a chain (N steps, from v1 to v2, every step stored), cheapest first."""
    for (v1, v2), n in itertools.product(pairs(library), range(1, MAX_STEPS + 1)):
        fewest = fewest_steps(library, v1, v2)
        candidates = planner.chain_candidates(v1, v2, n)
        exists = fewest is not None and fewest <= n  # shorter chains are padded with orbit steps
        assert bool(candidates) == exists, (v1, v2, n, fewest)
        assert len(candidates) == (min(N_EXACT, sum(1 for _ in itertools.islice(all_chains(library, v1, v2, n),
                                                                                   N_EXACT))) if exists else 0)
        for cost, chain in candidates:
            assert len(chain) == n + 1 and chain[0] == v1 and chain[-1] == v2
            assert all(b in links(library)[a] for a, b in itertools.pairwise(chain)), chain
            assert cost == pytest.approx(sum(step_effort(library, a, b) for a, b in itertools.pairwise(chain)),
                                         rel=EFFORT_REL_TOL)
        assert [c for c, _ in candidates] == sorted(c for c, _ in candidates)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_candidates_are_the_cheapest_of_every_chain(library, planner, n):
    """Against brute force (every chain of n stored steps enumerated): the same cheapest efforts."""
    for v1, v2 in pairs(library):
        brute = sorted(sum(step_effort(library, a, b) for a, b in itertools.pairwise(p))
                       for p in all_chains(library, v1, v2, n))[:N_EXACT]
        got = [c for c, _ in planner.chain_candidates(v1, v2, n)]
        assert got == pytest.approx(brute, rel=EFFORT_REL_TOL), (v1, v2, n)


def test_the_refused_chain_of_the_issue_is_planned(library, planner):
    """0.20 -> 0.16 m/s in 4 steps: refused (422) by the old search, although 0.20 -> 0.19 -> 0.18 -> 0.17 ->
    0.16 is stored."""
    assert all(library.has_connection(a, b) for a, b in itertools.pairwise([0.20, 0.19, 0.18, 0.17, 0.16]))
    plan = planner.plan(0.20, 0.16, steps=4, method="connecting", chain="best")
    assert plan.chain == "best" and plan.n_transition_steps == 4
    chain = [0.20, *plan.intermediate_speeds, 0.16]
    assert all(b in links(library)[a] for a, b in itertools.pairwise(chain)), chain
    assert tuple(chain) in {p for _, p in planner.chain_candidates(0.20, 0.16, 4)}


@pytest.mark.parametrize("n", range(1, MAX_STEPS + 1))
def test_connecting_plan_with_equal_spacing_falls_back_to_a_stored_chain(library, planner, n):
    """chain='equal' with off-grid or unconnected equal spacing uses the best chain; it exists for N >= 1
    between neighbours, so every N gets a plan."""
    plan = planner.plan(0.20, 0.19, steps=n, method="connecting", chain="equal")
    assert plan.n_transition_steps == n
    chain = [0.20, *plan.intermediate_speeds, 0.19]
    assert all(b in links(library)[a] for a, b in itertools.pairwise(chain)), chain


def test_pair_without_a_chain_in_n_steps_is_refused_naming_the_steps_needed(library, planner):
    v1, v2 = library.speeds[0], library.speeds[-1]
    fewest = fewest_steps(library, v1, v2)
    assert fewest is not None and fewest > 1
    with pytest.raises(InvalidInputError) as exc:
        planner.plan(v1, v2, steps=fewest - 1, method="connecting", chain="best")
    msg = str(exc.value)
    assert msg.startswith("steps") and f"at least {fewest}" in msg and f"got {fewest - 1}" in msg, msg
    assert f"{v1} -> {v2} m/s" in msg and str(library.spec.max_jump) in msg
    assert planner.plan(v1, v2, steps=fewest, method="connecting", chain="best").n_transition_steps == fewest


@pytest.mark.slow
def test_every_pair_gets_a_plan_at_its_fewest_steps_and_at_four(library, planner):
    """Plans (each candidate re-run as it chains) for every grid pair, at the fewest steps that join it and
    at N = 4 where the old search refused most."""
    for v1, v2 in pairs(library):
        fewest = fewest_steps(library, v1, v2)
        assert fewest is not None
        for n in sorted({fewest, max(fewest, 4)}):
            plan = planner.plan(v1, v2, steps=n, method="connecting", chain="best")
            chain = [v1, *plan.intermediate_speeds, v2]
            assert len(chain) == n + 1
            assert all(b in links(library)[a] for a, b in itertools.pairwise(chain)), chain
