"""The loop guard (torchnav/policy/guard.py): a guarded policy arrives wherever pi_0 arrives, within the
bound of the module docstring, and the guard never changes pi_0 itself."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import random_domain
from torchnav.learn.covering import seed_margin_alpha
from torchnav.policy.genes import GenePool, empty_keyed, empty_pool, naive_alpha, naive_pool, sample_alpha, seed_naive
from torchnav.policy.guard import LoopGuard
from torchnav.policy.keys import codes_at, origin_fingerprint, view_hash_map
from torchnav.policy.predicates import keyed_columns, predicate_set
from torchnav.policy.rollout import Rollout, evaluate_pools, pool_major, rollout_pool
from torchnav.world.domain import make_domain
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.world.maps.ascii import parse_ascii
from torchnav.world.office import office
from torchnav.world.planning import MemoryField, naive_rollout, shortest_path

LEFT, RIGHT = 1, 2

ROOMS = """\
S....#.....
.###.#.###.
.#.....#...
.#.###.#.#.
...#...#.#.
.###.###.#G
"""


# ------------------------------------------------------------------------------------------ helpers
def constant_pool(pset, *actions: int) -> GenePool:
    """One pool per action of ``actions``, each of one gene that always fires (``c = 1/3``: minus the sum of
    the naive predicates, exactly one of which is +1) with that action: the policy takes it at every step
    (left or right: a spin in place)."""
    P = len(actions)
    pool = empty_pool(P, 1, pset.spec())
    alpha = pool.alpha.clone()
    alpha[:, 0] = -naive_alpha(pset.names).sum(0)
    one = torch.ones(P, 1, dtype=torch.bool)
    return replace(pool, alpha=alpha, action=torch.tensor(actions)[:, None], weight=torch.ones(P, 1), alive=one,
                   active=one)


def random_pool(pset, P: int, G: int, seed: int, seeds: bool, heuristic: bool = False) -> GenePool:
    """``P`` pools of ``G`` random genes (2 terms each, random actions and weights; over the heuristic
    families only with ``heuristic``, not vision, position or goal); with ``seeds`` the 3 naive genes in
    slots 0..2 (a GA pool), else a purely random stateless policy."""
    gen = torch.Generator().manual_seed(seed)
    pool = empty_pool(P, G, pset.spec())
    one = torch.ones(P, G, dtype=torch.bool)
    allowed = None
    if heuristic:
        allowed = torch.zeros(pset.n, dtype=torch.bool)
        for family, sl in pset.slices.items():
            allowed[sl] = family not in ("vision", "position", "goal")
    pool = replace(pool, alpha=sample_alpha(gen, P * G, pset.n, n_terms=2, allowed=allowed).view(P, G, -1),
                   action=torch.randint(0, 3, (P, G), generator=gen), weight=torch.rand(P, G, generator=gen) + 0.1,
                   alive=one, active=one)
    return seed_naive(pool, pset.names) if seeds else pool


def pstar_keyed_pool(pset, domain) -> GenePool:
    """A perfect frozen pool of ``domain``: the seeds (with the tie-break margin) and one covering gene per
    state of a shortest path ``p*``, keyed as the learner keys them, with ``p*``'s action (cost 1.0 there)."""
    world = make_world([domain])
    path = shortest_path(world, 0)
    state, _ = reset(world)
    n = len(path) - 1
    pos, heading = torch.from_numpy(path[:-1, :2]), torch.from_numpy(path[:-1, 2])
    views = view_hash_map(world)
    codes = codes_at(world.offsets, None, pos, heading, origin_fingerprint(world, state).expand(n),
                     views.expand(n, *views.shape[1:]))
    acts = [0 if h2 == h else (LEFT if h2 == (h + 3) % 4 else RIGHT) for h, h2 in zip(path[:-1, 2], path[1:, 2])]
    pool = seed_naive(empty_pool(1, 3, pset.spec()), pset.names)
    pool = replace(pool, alpha=seed_margin_alpha(pool.alpha, pset.names, 0.05))
    one = torch.ones(1, n, dtype=torch.bool)
    kg = replace(empty_keyed(1, n, keyed_columns(pset)), key=codes[None].clone(), key_alpha=torch.ones(1, n),
                 action=torch.tensor([acts]), weight=torch.ones(1, n), alive=one, active=one)
    return replace(pool, keyed=kg)


def blocked(domain, cell, name=None):
    """``domain`` with ``cell`` made an obstacle (make_domain checks the goal is still reachable)."""
    occ = domain.occupied.copy()
    occ[cell] = True
    return make_domain(occ, domain.start, domain.goal, name=name or f"{domain.name}-blocked",
                       start_heading=domain.start_heading)


class Segments:
    """Checks the bound as a run goes, so that a broken guard fails fast instead of running to a huge cap:
    a stretch with unchanged memory from state ``s_t0`` lasts at most ``L(s_t0) + 16 F`` steps (``F``: the
    robot's free cells). Call :meth:`step` once per step with the state's ``L [B]``, then :meth:`changed`."""

    def __init__(self, world):
        self.F = (~world.occupied).sum((1, 2))
        self.t0 = torch.zeros(world.batch_size, dtype=torch.int64)
        self.L0 = torch.zeros(world.batch_size, dtype=torch.int64)
        self.new = torch.ones(world.batch_size, dtype=torch.bool)
        self.t = 0

    def step(self, L: torch.Tensor, running: torch.Tensor) -> None:
        self.t0 = torch.where(self.new, self.t, self.t0)
        self.L0 = torch.where(self.new, L, self.L0)
        over = running & (self.t + 1 - self.t0 > self.L0 + 16 * self.F)
        assert not bool(over.any()), f"robots {over.nonzero().flatten().tolist()} overran the bound at step {self.t}"
        self.t += 1

    def changed(self, changed: torch.Tensor) -> None:
        self.new = changed.clone()


def guarded_run(world, pset, pool, fusion="vote"):
    """Drive a guarded :class:`Rollout` to the end, recording per robot and step: the state, ``L`` there,
    whether the guard fell back and whether the step changed the memory. Returns ``(state, log)``, ``log``
    a list of ``[B]`` tensors ``(pos, heading, L, fell_back, running, changed)`` per step."""
    ro = Rollout(world, pset, pool, fusion, guard=True)
    log, seg = [], Segments(world)
    while not bool(ro.state.done.all()):
        s = ro.state
        L = ro.lower.at(s.pos, s.heading)
        seg.step(L, ~s.done)
        obs, _, actions, _ = ro.decide()
        fell, running = ro.fell_back.clone(), ~s.done
        ro.advance(actions)
        changed = (ro.seen.new_occupied | ro.seen.new_free).any(-1)
        seg.changed(changed)
        log.append((s.pos, s.heading, L, fell, running, changed))
    return ro.state, log


def check_bound(state, log, b: int) -> None:
    """The module docstring's bound for robot ``b``: between two memory changes (and from the last one to
    the goal) the steps are at most ``L(s_t0) + 4 a``, ``a`` the pool's own steps there, each at a state
    not visited since the change; the robot arrives."""
    T = int(state.steps[b])
    assert bool(state.success[b])
    starts = [0] + [t + 1 for t in range(T) if bool(log[t][5][b])]
    starts = sorted(set(s for s in starts if s < T))
    for k, t0 in enumerate(starts):
        t1 = starts[k + 1] if k + 1 < len(starts) else T
        own = [t for t in range(t0, t1) if not bool(log[t][3][b])]
        states = [(*log[t][0][b].tolist(), int(log[t][1][b])) for t in own]
        assert len(set(states)) == len(states)  # the pool acts at most once per state between changes
        L0 = int(log[t0][2][b])
        assert t1 - t0 <= L0 + 4 * len(own), (b, t0, t1, L0, len(own))


def reference_guard_run(world, pset, pool, fusion="vote"):
    """The guard by hand: an unguarded Rollout, and per robot a Python set of ``(row, col, heading)``
    cleared when the memory changes. Returns the per-step ``(actions, fell_back)`` lists."""
    ro = Rollout(world, pset, pool, fusion)
    visited = [set() for _ in range(world.batch_size)]
    out = []
    while not bool(ro.state.done.all()):
        s = ro.state
        obs, _, actions, _ = ro.decide()
        acts, fell = actions.tolist(), [False] * world.batch_size
        for b in range(world.batch_size):
            if bool(s.done[b]):
                continue
            key = (int(s.pos[b, 0]), int(s.pos[b, 1]), int(s.heading[b]))
            if key in visited[b]:
                acts[b], fell[b] = int(obs.naive[b]), True
            visited[b].add(key)
        ro.advance(torch.tensor(acts))
        for b in range(world.batch_size):
            if bool((ro.seen.new_occupied[b] | ro.seen.new_free[b]).any()):
                visited[b].clear()
        out.append((acts, fell))
    return out


def cells_of(traj) -> list:
    """The cells of a ``[T, 3]`` trajectory, each run of equal cells once."""
    cells = [tuple(x) for x in traj[:, :2].tolist()]
    return [c for i, c in enumerate(cells) if i == 0 or c != cells[i - 1]]


def worst_case_cap(domain) -> float:
    """A ``cap_factor`` whose cap covers the whole-episode bound: at most ``1 + U`` memory segments (``U``:
    cells unknown after the first view; each change reveals one), each of at most ``L + 16 F`` steps
    (``L`` at most the largest finite true distance, ``F`` free cells)."""
    world = make_world([domain])
    state, _ = reset(world)
    U = int((state.memory == 0).sum())
    d = world.true_dist[0]
    Lmax = int(d[d < 2**30].max())
    F = int((~world.occupied[0]).sum())
    return (1 + U) * (Lmax + 16 * F) / int(world.pstar[0]) + 1


# ---------------------------------------------------------------------------- (a) the spin, by hand
@pytest.mark.parametrize("action", [LEFT, RIGHT])
def test_a_spinning_pool_fails_alone_and_arrives_guarded_with_the_derived_length(action):
    # A pool that always turns spins in place for ever: unguarded it hits the step cap. Guarded: turning
    # reveals nothing, so at every cell the robot enters (the start included) it spins through the 4
    # headings (4 own steps), is back at its entry state (a repeat), and from there every step at that
    # cell is pi_0's (each turn lands on a visited heading) until pi_0's forward into a new cell. Its
    # memory then is exactly pi_0's at that point, so it takes pi_0's path with 4 extra turns per cell
    # left: |p| = |pi_0| + 4 F0 (F0 = pi_0's forward moves), and every pi_0 step is a fall-back.
    d = parse_ascii(ROOMS, "rooms")
    world = make_world([d])
    pset = predicate_set("paper", *d.occupied.shape)
    ns, ntraj = naive_rollout(world, record=True)
    n0 = int(ns.steps[0])
    F0 = int((ntraj[1 : n0 + 1, 0, :2] != ntraj[:n0, 0, :2]).any(-1).sum())
    pool = constant_pool(pset, action)

    alone, _ = rollout_pool(world, pset, pool, guard=False)
    assert not bool(alone.success[0]) and int(alone.steps[0]) == int(world.cap[0])

    stats: dict = {}
    s, traj = rollout_pool(world, pset, pool, record=True, stats=stats)
    assert bool(s.success[0]) and int(s.steps[0]) == n0 + 4 * F0
    assert int(stats["fallbacks"][0]) == n0
    assert cells_of(traj[: int(s.steps[0]) + 1, 0]) == cells_of(ntraj[: n0 + 1, 0])  # pi_0's path, cell for cell

    guarded, log = guarded_run(world, pset, pool)
    assert int(guarded.steps[0]) == n0 + 4 * F0
    check_bound(guarded, log, 0)


def test_evaluate_pools_counts_the_fallbacks():
    d = parse_ascii(ROOMS, "rooms")
    pset = predicate_set("paper", *d.occupied.shape)
    ns, _ = naive_rollout(make_world([d]))
    on = evaluate_pools(pset, constant_pool(pset, LEFT), [d])[0]["domains"][0]
    off = evaluate_pools(pset, constant_pool(pset, LEFT), [d], guard=False)[0]["domains"][0]
    assert on["success"] and on["fallbacks"] == int(ns.steps[0])
    assert not off["success"] and off["fallbacks"] == 0
    naive = evaluate_pools(pset, naive_pool(pset), [d])[0]["domains"][0]
    assert naive["fallbacks"] == 0 and naive["deviations"] == 0


# ----------------------------------------------------------------------------- (b) edited floors
@pytest.fixture(scope="module")
def offices():
    return office(3, seed=0)


def test_a_looping_pool_arrives_on_a_floor_edited_on_pi0s_path(offices):
    d = offices[0]
    pset = predicate_set("paper", *d.occupied.shape)
    _, ntraj = naive_rollout(make_world([d]), record=True)
    on_path = [tuple(x) for x in ntraj[:, 0, :2].tolist()]
    edited = blocked(d, on_path[len(on_path) // 2])  # a cell in the middle of pi_0's path
    ns, _ = naive_rollout(make_world([edited]))
    assert bool(ns.success[0])
    spin = constant_pool(pset, LEFT, RIGHT)  # two pools: they fail alone, and the guard makes them arrive
    world = make_world([edited, edited])
    alone, _ = rollout_pool(world, pset, spin, guard=False)
    assert not bool(alone.success.any())
    state, log = guarded_run(world, pset, spin)
    for b in range(2):
        check_bound(state, log, b)
        assert sum(int(x[3][b]) for x in log) > 0
    state, log = guarded_run(make_world([edited]), pset, pstar_keyed_pool(pset, d))  # a keyed pool, too
    check_bound(state, log, 0)


def test_a_perfect_frozen_pool_loops_on_an_edited_floor_and_the_guard_makes_it_arrive(offices):
    # the case: covering genes along p* (cost 1.0 on their floor) pull the robot back towards a
    # cell that is now blocked, pi_0 away from it, and the memory no longer changes: a cycle to the cap
    d = offices[2]
    pset = predicate_set("paper", *d.occupied.shape)
    pool = pstar_keyed_pool(pset, d)
    s, _ = rollout_pool(make_world([d]), pset, pool, guard=False)
    assert bool(s.success[0]) and int(s.steps[0]) == int(make_world([d]).pstar[0])
    path = {tuple(x) for x in shortest_path(make_world([d]), 0)[:, :2].tolist()}
    assert (51, 60) in path
    world = make_world([blocked(d, (51, 60))])
    ns, _ = naive_rollout(world)
    assert bool(ns.success[0])
    alone, _ = rollout_pool(world, pset, pool, guard=False)
    assert not bool(alone.success[0]) and int(alone.steps[0]) == int(world.cap[0])
    state, log = guarded_run(world, pset, pool)
    check_bound(state, log, 0)
    assert sum(int(x[3][0]) for x in log) > 0


# ----------------------------------------------------------------------- (c) random maps, property
@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.1, 0.35), st.booleans(), st.booleans())
def test_random_pools_arrive_guarded_within_the_bound(seed, p, seeds, heuristic):
    d = random_domain(np.random.default_rng(seed), 12, 12, p)
    world = make_world([d] * 4, EnvConfig(cap_factor=worst_case_cap(d)))
    pset = predicate_set("paper", 12, 12)
    ns, _ = naive_rollout(world)
    assert bool(ns.success.all())
    state, log = guarded_run(world, pset, random_pool(pset, 4, 5, seed, seeds, heuristic))
    for b in range(4):
        check_bound(state, log, b)


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.1, 0.35), st.floats(0.0, 1.0))
def test_a_random_action_sequence_arrives_guarded_within_the_bound(seed, p, turn_share):
    # the argument needs no stateless policy: any action source, guarded, arrives (LoopGuard.apply alone)
    d = random_domain(np.random.default_rng(seed), 12, 12, p)
    world = make_world([d] * 3, EnvConfig(cap_factor=worst_case_cap(d)))
    gen = np.random.default_rng(seed + 1)
    state, seen = reset(world)
    field = MemoryField(world, state, "free")
    guard = LoopGuard(*world.occupied.shape, world.device)
    seq = np.where(gen.random((int(world.cap.max()), 3)) < turn_share, gen.integers(1, 3, (int(world.cap.max()), 3)), 0)
    log, seg = [], Segments(world)
    while not bool(state.done.all()):
        L = field.at(state.pos, state.heading)
        seg.step(L, ~state.done)
        actions, fell = guard.apply(state, torch.from_numpy(seq[seg.t - 1]), field.naive_actions(state))
        prev = state
        state, seen = step(world, state, actions)
        field.update(seen)
        guard.update(seen)
        changed = (seen.new_occupied | seen.new_free).any(-1)
        seg.changed(changed)
        log.append((prev.pos, prev.heading, L, fell, ~prev.done, changed))
    for b in range(3):
        check_bound(state, log, b)


# ------------------------------------------------------------------- (d) against a plain reference
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_batched_guard_matches_a_python_reference(seed):
    rng = np.random.default_rng(seed)
    doms = [random_domain(rng, 10, 12, 0.25, name=f"r{i}") for i in range(3)] + [parse_ascii(ROOMS, "rooms")]
    pset = predicate_set("paper", 10, 12)
    P = 3
    pool = random_pool(pset, P, 4, seed, seeds=False, heuristic=seed % 2 == 0)
    world = make_world(pool_major(doms, P), EnvConfig(cap_factor=30), shape=(10, 12))
    ref = reference_guard_run(world, pset, pool)
    ro = Rollout(world, pset, pool, guard=True)
    t = 0
    while not bool(ro.state.done.all()):
        _, _, actions, _ = ro.decide()
        assert actions.tolist() == ref[t][0] and ro.fell_back.tolist() == ref[t][1], t
        ro.advance(actions)
        t += 1
    assert t == len(ref) and any(any(f) for _, f in ref)  # the guard had work to do


def test_reset_rows_forgets_only_those_robots():
    g = LoopGuard(3, 4, 5)
    at = SimpleNamespace(pos=torch.tensor([[1, 2]] * 3), heading=torch.tensor([3, 3, 3]), done=torch.zeros(3, dtype=torch.bool))
    g.mark(at)
    assert g.check(at).tolist() == [True, True, True] and int(g.visited.sum()) == 3
    g.reset_rows(torch.tensor([1]))
    assert g.visited[:, 1, 2, 3].tolist() == [True, False, True] and g.check(at).tolist() == [True, False, True]
    g.reset_rows(torch.tensor([True, False, False]))
    assert g.check(at).tolist() == [False, False, True]
    g.mark(at)
    assert g.check(at).tolist() == [True, True, True]
    g.reset()
    assert not bool(g.visited.any()) and not bool(g.check(at).any())


def test_a_memory_change_forgets_the_visits_for_good():
    """A visit before a change of the robot's memory never counts again (the stamps are versioned); one
    after it does; robots whose memory did not change keep theirs; finished robots never fall back."""
    g = LoopGuard(2, 3, 3)
    a = SimpleNamespace(pos=torch.tensor([[0, 0], [2, 1]]), heading=torch.tensor([0, 2]), done=torch.zeros(2, dtype=torch.bool))
    b = SimpleNamespace(pos=torch.tensor([[1, 1], [1, 1]]), heading=torch.tensor([1, 1]), done=torch.zeros(2, dtype=torch.bool))
    g.mark(a)
    g.update(SimpleNamespace(new_occupied=torch.tensor([[False, True], [False, False]]), new_free=torch.zeros(2, 2, dtype=torch.bool)))
    assert g.check(a).tolist() == [False, True]
    g.mark(b)
    for _ in range(3):  # more changes of robot 0 only
        g.update(SimpleNamespace(new_occupied=torch.zeros(2, 2, dtype=torch.bool), new_free=torch.tensor([[True, False], [False, False]])))
    assert g.check(a).tolist() == [False, True] and g.check(b).tolist() == [False, True]
    g.mark(a)
    assert g.check(a).tolist() == [True, True]
    assert g.visited.sum((1, 2, 3)).tolist() == [1, 2]
    assert g.check(SimpleNamespace(pos=a.pos, heading=a.heading, done=torch.tensor([True, False]))).tolist() == [False, True]


# --------------------------------------------------------------------- (e) pi_0 is left unchanged
@pytest.mark.parametrize("fusion", ["vote", "max"])
def test_the_guard_never_changes_pi0(offices, fusion):
    rng = np.random.default_rng(7)
    small = [random_domain(rng, 12, 12, 0.3, name=f"r{i}") for i in range(4)]
    for doms in (offices, small):
        world = make_world(doms)
        pset = predicate_set("paper", *world.occupied.shape[1:])
        ns, ntraj = naive_rollout(world, record=True)
        stats: dict = {}
        s, traj = rollout_pool(world, pset, naive_pool(pset), fusion, record=True, stats=stats)
        assert torch.equal(s.steps, ns.steps) and torch.equal(traj, ntraj)
        assert int(stats["fallbacks"].sum()) == 0 and int(stats["deviations"].sum()) == 0


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    d = parse_ascii(ROOMS, "rooms")
    pset = predicate_set("paper", *d.occupied.shape)
    pool = constant_pool(pset, LEFT)
    a, ta = rollout_pool(make_world([d]), pset, pool, record=True)
    b, tb = rollout_pool(make_world([d], device="cuda"), pset, pool.to("cuda"), record=True)
    assert torch.equal(ta, tb.cpu()) and bool(b.success[0])
