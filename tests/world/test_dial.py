"""The learned planner pi_L (torchnav/world/dial.py): Dial's weighted search against plain Python, the
view's schedule, the twins that share one computation, and the "skill" trust by hand.

The occupancy models here are the learned network (:class:`~torchnav.policy.occupancy.OccupancyPrior`,
seeded) and stand-ins that have only ``occupancy`` (the planner needs nothing else of a model)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import random_domain
from reference import py_cheapest_action
from torchnav.errors import ConfigError
from torchnav.policy.occupancy import OccupancyPrior
from torchnav.policy.planner import prior_rollout
from torchnav.world import kernels
from torchnav.world.dial import FULL_SKILL, PriorPlanner, PriorView, Twins
from torchnav.world.domain import make_domain
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.world.office import office
from torchnav.world.planning import MemoryField


def _model(seed=0, channels=8):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return OccupancyPrior(channels).eval()


# ------------------------------------------------------------------------------------ the search
def _py_weighted_action(mem, cost, goal, r, c, h):
    """Plain-Python reference of pi_L's search: integer costs, a turn and a known free cell UNIT, an
    unknown cell ``cost[r][c]`` (:func:`reference.py_cheapest_action`)."""
    U = kernels.UNIT
    return py_cheapest_action(mem, goal, r, c, h,
                              lambda rr, cc: U if (mem[rr][cc] == -1 or (rr, cc) == tuple(goal)) else cost[rr][cc], turn=U)


def test_weighted_field_with_unit_costs_is_unit_times_the_bfs_field(rng):
    doms = [random_domain(rng, 12, 14, 0.25, name=f"r{i}") for i in range(4)]
    world = make_world(doms, EnvConfig())
    state, _ = reset(world)
    mem = np.ascontiguousarray(state.memory.numpy())
    n = 12 * 14 * 4
    for b in range(4):
        g = world.goal[b].tolist()
        dist = np.empty((12, 14, 4), np.int32)
        cost = np.full((12, 14), kernels.UNIT, np.int32)
        kernels.weighted_field(mem[b], cost, kernels.UNIT, g[0], g[1], dist, np.empty(kernels.UNIT + 1, np.int32),
                               np.empty(3 * n + 8, np.int32), np.empty(3 * n + 8, np.int32))
        ref = MemoryField(make_world([doms[b]], EnvConfig()), reset(make_world([doms[b]], EnvConfig()))[0]).dist[0]
        fin = ref < kernels.INF
        assert np.array_equal(dist[fin], ref[fin] * kernels.UNIT) and bool((dist[~fin] == kernels.INF).all())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_weighted_actions_match_a_plain_dijkstra(seed):
    rng = np.random.default_rng(seed)
    doms = [random_domain(rng, 9, 11, 0.25, name=f"r{i}") for i in range(3)]
    world = make_world(doms, EnvConfig(radius=2))
    state, _ = reset(world)
    for _ in range(6):  # a few steps of a random walk, so the memories differ
        state, _ = step(world, state, torch.from_numpy(rng.integers(0, 3, 3)))
    cost = (kernels.UNIT + rng.integers(0, 9 * kernels.UNIT, size=(3, 9, 11))).astype(np.int32)
    out = np.zeros(3, np.int64)
    kernels.weighted_actions(np.ascontiguousarray(state.memory.numpy()), cost, cost.reshape(3, -1).max(1),
                             state.pos.numpy(), state.heading.numpy(),
                             world.goal.numpy(), np.ones(3, bool), 2, out)
    for b in range(3):
        r, c = state.pos[b].tolist()
        want = _py_weighted_action(state.memory[b].tolist(), cost[b].tolist(), world.goal[b].tolist(), r, c,
                                   int(state.heading[b]))
        assert out[b] == want

# ---------------------------------------------------------------------------------- the planner
def test_planner_view_is_once_per_state_and_refreshes_on_schedule():
    world = make_world(office(2, seed=5, height=40, width=40), EnvConfig())
    state, _ = reset(world)
    calls = []
    model = _model()
    orig = model.occupancy
    model.occupancy = lambda *a: calls.append(1) or orig(*a)
    pl = PriorPlanner(model, world, 10.0, refresh=3)
    v1 = pl.view(state)
    assert pl.view(state) is v1 and pl.t == 1  # the same state: the same view
    for _ in range(6):  # the first view here is the cached one; then the states of steps 1..5
        state, _ = step(world, state, pl.view(state).action)
    assert pl.t == 6 and len(calls) == 2  # the network ran at steps 0 and 3
    pl.view(state)
    assert pl.t == 7 and len(calls) == 3  # and at step 6


def test_twins_are_computed_once_and_give_the_views_of_computing_each():
    """Three floors run twice (pool-major, as two pools): one group per floor until the second copy
    leaves pi_L's path; every step's view (action and q) equals the planner's without sharing."""
    floors = office(3, seed=9, height=40, width=40)
    world = make_world(floors + floors, EnvConfig())
    model = _model(5)
    shared, each = PriorPlanner(model, world, 10.0, refresh=3), PriorPlanner(model, world, 10.0, refresh=3, share=False)
    state, _ = reset(world)
    g = torch.Generator().manual_seed(0)
    groups = []
    for t in range(40):
        if bool(state.done.all()):
            break
        a, b = shared.view(state), each.view(state)
        assert torch.equal(a.action, b.action) and torch.equal(a.q, b.q), f"step {t}"
        groups.append(int(shared.twins.is_rep.sum()))
        actions = a.action.clone()
        if t >= 4:  # the second copy of floor 0 wanders off
            actions[3] = int(torch.randint(0, 3, (1,), generator=g))
        state, _ = step(world, state, actions)
    assert groups[0] == 3 and int(each.twins.is_rep.sum()) == 6
    assert max(groups) > 3 and shared.twins.rep[3] == 3  # robot 3 left its group, the other copies stayed
    assert list(shared.twins.rep[[0, 1, 2, 4, 5]]) == [0, 1, 2, 1, 2]


def test_twins_need_the_same_floor_start_and_goal():
    a = office(1, seed=10, height=30, width=30)[0]
    b = office(1, seed=10, height=30, width=30, start=1)[0]
    world = make_world([a, b, a, b, a], EnvConfig())
    assert list(Twins(world).rep) == [0, 1, 0, 1, 0]
    assert list(Twins(world, share=False).rep) == [0, 1, 2, 3, 4]

def test_a_view_selects_robots_as_an_observation_does():
    view = PriorView(action=torch.tensor([0, 2, 1]), q=torch.arange(12, dtype=torch.float32).reshape(3, 2, 2))
    for idx, rows in ((1, [1]), (slice(1, 3), [1, 2]), (torch.tensor([2, 0]), [2, 0]),
                      (torch.tensor([True, False, True]), [0, 2])):
        got = view.take(idx)
        assert got.action.tolist() == [[0, 2, 1][r] for r in rows]
        assert torch.equal(got.q, torch.stack([view.q[r] for r in rows]))


# ------------------------------------------------------------------------------ trust = "skill"
class _Fixed:
    """A stand-in prior for the trust tests: exact on known cells, ``unknown(b, r, c)`` elsewhere."""

    def __init__(self, unknown):
        self.unknown = unknown

    def occupancy(self, memory, goal, size=None):
        B, H, W = memory.shape
        q = torch.tensor([[[self.unknown(b, r, c) for c in range(W)] for r in range(H)] for b in range(B)],
                         dtype=torch.float32)
        return torch.where(memory == 0, q, (memory > 0).to(torch.float32))


def test_the_skill_is_the_brier_score_of_the_revealed_cells_by_hand():
    """A plain loop over the refreshes: the cells revealed between two refreshes, scored with the q of
    the first against the robot's obstacle rate over its known cells then; skill = 1 - S_q / S_0."""
    world = make_world(office(2, seed=12, height=30, width=30), EnvConfig())
    pl = PriorPlanner(_model(7), world, 10.0, refresh=2, trust="skill", share=False)
    state, _ = reset(world)
    refreshes = []  # (memory, q) at each refresh, q as computed there
    for t in range(14):
        v = pl.view(state)
        if t % 2 == 0:
            refreshes.append((state.memory.clone(), v.q.clone()))
        state, _ = step(world, state, v.action)
    pl.view(state)  # the refresh at step 14 scores the cells revealed since step 12
    refreshes.append((state.memory.clone(), None))
    for b in range(2):
        sq = s0 = 0.0
        for (m0, q0), (m1, _) in zip(refreshes, refreshes[1:]):
            known = [(r, c) for r in range(30) for c in range(30) if m0[b, r, c] != 0]
            rate = sum(int(m0[b, r, c]) == 1 for r, c in known) / len(known)
            for r in range(30):
                for c in range(30):
                    if m0[b, r, c] == 0 and m1[b, r, c] != 0:
                        y = 1.0 if m1[b, r, c] == 1 else 0.0
                        sq += (float(q0[b, r, c]) - y) ** 2
                        s0 += (rate - y) ** 2
        assert s0 > 0
        skill = 1 - sq / s0
        assert float(pl.skill()[b]) == pytest.approx(skill, rel=1e-5, abs=1e-6)
        assert float(pl.trust[b]) == pytest.approx(min(1.0, max(0.0, skill / FULL_SKILL)), abs=1e-5)


@pytest.mark.parametrize("skill_range", [(0.0, 0.05), (-0.5, 0.5), (0.1, 0.25), (-0.2, -0.1)])
def test_the_trust_is_the_skill_on_its_ramp(skill_range):
    """trust = clamp((skill - lo) / (hi - lo), 0, 1) for each robot. With lam = 0 the plan is pi_0's whatever
    the trust, so every ramp sees the same episodes and the same skill."""
    lo, hi = skill_range
    world = make_world(office(3, seed=12, height=30, width=30), EnvConfig())
    pl = PriorPlanner(_model(7), world, 0.0, refresh=2, trust="skill", share=False, skill_range=skill_range)
    state, _ = reset(world)
    for _ in range(15):
        state, _ = step(world, state, pl.view(state).action)
    skill = pl.skill()
    assert bool(torch.isfinite(skill).all())
    want = ((skill - lo) / (hi - lo)).clamp(0, 1)
    assert torch.allclose(pl.trust, want, atol=1e-6)


@pytest.mark.parametrize("cells", [0.0, 40.0, 400.0])
def test_earned_trust_reads_the_skill_shrunk_by_the_evidence(cells):
    """With ``skill_cells = k`` the trust after ``n`` scored cells is the ramp at ``skill * n / (n + k)``,
    ``n`` counted by hand from the memories at the refreshes; before any cell is scored it is the ramp at
    0. lam = 0: every setting drives pi_0's episodes, so they see the same cells."""
    lo, hi = -3.0, 0.5  # an untrained network's skill is about -1.5: inside this ramp, so nothing is clamped
    world = make_world(office(3, seed=12, height=30, width=30), EnvConfig())
    pl = PriorPlanner(_model(7), world, 0.0, refresh=2, trust="skill", share=False, skill_range=(lo, hi),
                      skill_cells=cells)
    state, _ = reset(world)
    refreshes = []  # the memory at each refresh (every second view, the first included)
    for t in range(14):
        v = pl.view(state)
        if t == 0:
            start = 3 / 3.5 if cells else 1.0  # the ramp at skill 0, (0 - lo) / (hi - lo); full without earning
            assert pl.trust.tolist() == pytest.approx([start] * 3)
        if t % 2 == 0:
            refreshes.append(state.memory.clone())
        state, _ = step(world, state, v.action)
    pl.view(state)  # the refresh at step 14 scores the cells revealed since step 12
    refreshes.append(state.memory.clone())
    inside = ~world.outside()
    for b in range(3):
        n = sum(int(((m0[b] == 0) & (m1[b] != 0) & inside[b]).sum()) for m0, m1 in zip(refreshes, refreshes[1:]))
        assert n > 0
        skill = float(pl.skill()[b]) * n / (n + cells)
        assert 0 < (skill - lo) / (hi - lo) < 1
        assert float(pl.trust[b]) == pytest.approx((skill - lo) / (hi - lo), abs=1e-5)


def test_no_earned_trust_is_the_trust_as_before():
    """``skill_cells = 0`` (the default): at every step the trust is the formula as it was before the
    setting, the ramp at the raw skill and 1 where nothing has been scored (on an empty floor too, where
    the base rate predicts every revealed cell and ``S_0`` stays 0); the same actions as with
    ``skill_cells = 0`` given."""
    empty = make_domain(np.zeros((20, 20), dtype=bool), (0, 10), (19, 10), name="empty")
    world = make_world(office(3, seed=12, height=30, width=30) + [empty], EnvConfig())
    lo, hi = -3.0, 0.5
    a, b = (PriorPlanner(_model(7), world, 10.0, refresh=2, trust="skill", skill_range=(lo, hi), **kw)
            for kw in ({}, {"skill_cells": 0}))
    state, _ = reset(world)
    for _ in range(20):
        va, vb = a.view(state), b.view(state)
        assert torch.equal(va.action, vb.action) and torch.equal(a.trust, b.trust)
        skill = a.skill()
        old = torch.where(torch.isnan(skill), 1.0, ((skill - lo) / (hi - lo)).clamp(0, 1))
        assert torch.allclose(a.trust, old, atol=1e-6)
        state, _ = step(world, state, va.action)
    assert bool(torch.isnan(a.skill()[3])) and float(a.trust[3]) == 1.0  # the empty floor: nothing to score against


def test_a_bad_skill_cells_is_refused():
    world = make_world(office(1, seed=12, height=30, width=30), EnvConfig())
    for bad in (-1.0, "many", True):
        with pytest.raises(ConfigError, match="skill_cells"):
            PriorPlanner(_model(7), world, 10.0, trust="skill", skill_cells=bad)


def test_a_bad_skill_range_is_refused():
    world = make_world(office(1, seed=12, height=30, width=30), EnvConfig())
    for bad in ((0.2, 0.1), (0.1, 1.5), (0.1,), ("a", 0.2)):
        with pytest.raises(ConfigError, match="skill_range"):
            PriorPlanner(_model(7), world, 10.0, trust="skill", skill_range=bad)


def test_a_prior_worse_than_the_base_rate_makes_the_planner_pi0():
    """A prior that calls every unknown cell a wall predicts the revealed (mostly free) cells worse than
    the robot's own obstacle rate: once a refresh has scored a revealed cell the trust is 0 and every
    action is pi_0's (before any evidence the planner prices with the full lam)."""
    world = make_world(office(3, seed=14, height=40, width=40), EnvConfig())
    walls = _Fixed(lambda b, r, c: 1.0)
    pl = PriorPlanner(walls, world, 10.0, refresh=3, trust="skill")
    state, seen = reset(world)
    lower = MemoryField(world, state, "free")
    t = 0
    while not bool(state.done.all()):
        a = pl.view(state).action
        scored = ~torch.isnan(pl.skill())
        assert bool((pl.trust[scored] == 0).all()) and bool((pl.trust[~scored] == 1).all())
        live = ~state.done & scored
        assert torch.equal(a[live], lower.naive_actions(state)[live]), t
        state, seen = step(world, state, a)
        lower.update(seen)
        t += 1
    assert bool(state.success.all()) and bool((pl.skill() < 0).all())
    assert t > 20  # the episodes are long enough to test something


def test_twins_share_the_trust():
    """The skill and trust of robots computed once per group equal those computed robot by robot, also
    after a copy leaves its group and after robots finish (scored on their representative, copied)."""
    floors = office(2, seed=15, height=40, width=40)
    world = make_world(floors + floors, EnvConfig())
    model = _model(8)
    shared = PriorPlanner(model, world, 10.0, refresh=3, trust="skill")
    each = PriorPlanner(model, world, 10.0, refresh=3, trust="skill", share=False)
    state, _ = reset(world)
    g = torch.Generator().manual_seed(1)
    same = lambda x, y: torch.equal(torch.nan_to_num(x, nan=-7.0), torch.nan_to_num(y, nan=-7.0))  # noqa: E731
    t = 0
    while not bool(state.done.all()) and t < 400:
        a, b = shared.view(state), each.view(state)
        assert torch.equal(a.action, b.action) and torch.equal(shared.trust, each.trust), t
        assert same(shared.skill(), each.skill()), t
        actions = a.action.clone()
        if 4 <= t < 12:  # the second copy of floor 0 wanders off for a while
            actions[2] = int(torch.randint(0, 3, (1,), generator=g))
        state, _ = step(world, state, actions)
        t += 1
    assert shared.twins.rep[2] == 2 and shared.twins.rep[3] == 1 and bool(state.done.all())


def test_a_prior_that_knows_the_floor_is_trusted_fully():
    """An oracle q (the true map, a stand-in that no policy gets) has skill 1 and trust 1: the planner
    takes the same path as with trust="always"."""
    doms = office(3, seed=13, height=40, width=40)
    world = make_world(doms, EnvConfig())
    oracle = _Fixed(lambda b, r, c: float(doms[b].occupied[r, c]))
    st: dict = {}
    _, t1 = prior_rollout(world, oracle, lam=10.0, refresh=3, record=True, trust="skill", stats=st)
    _, t2 = prior_rollout(world, oracle, lam=10.0, refresh=3, record=True)
    assert torch.equal(t1, t2) and torch.equal(st["trust"], torch.ones(3))
