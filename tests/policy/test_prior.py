"""The learned occupancy prior, its planner pi_L and the ``prior`` predicate family (docs/model.md, section 4b)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import random_domain
from world.reference import py_cheapest_action
from torchnav.errors import ConfigError
from torchnav.policy.observation import make_observation
from torchnav.policy.predicates import Prior, predicate_set
from torchnav.policy.prior import FULL_SKILL, TRUSTS, OccupancyPrior, PriorPlanner, Twins, prior_features, prior_rollout
from torchnav.world import kernels
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.world.office import office
from torchnav.world.planning import MemoryField, naive_rollout

DR, DC = (-1, 0, 1, 0), (0, 1, 0, -1)


def _model(seed=0, channels=8):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return OccupancyPrior(channels).eval()


def _py_weighted_action(mem, cost, goal, r, c, h):
    """Plain-Python reference of pi_L's search: integer costs, a turn and a known free cell UNIT, an
    unknown cell ``cost[r][c]`` (:func:`reference.py_cheapest_action`)."""
    U = kernels.UNIT
    return py_cheapest_action(mem, goal, r, c, h,
                              lambda rr, cc: U if (mem[rr][cc] == -1 or (rr, cc) == tuple(goal)) else cost[rr][cc], turn=U)


# ------------------------------------------------------------------------------------------ kernel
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


# -------------------------------------------------------------------------------------- the model
def test_prior_features_shapes_and_values():
    mem = torch.tensor([[[-1, 0], [1, 0]]], dtype=torch.int8)
    x = prior_features(mem, torch.tensor([[1, 1]]), torch.tensor([[2, 2]]))
    assert x.shape == (1, 6, 2, 2)
    assert torch.equal(x[0, 0], torch.tensor([[1.0, 0], [0, 0]]))  # free
    assert torch.equal(x[0, 1], torch.tensor([[0.0, 0], [1, 0]]))  # occupied
    assert torch.equal(x[0, 2], torch.tensor([[0.0, 1], [0, 1]]))  # unknown
    assert torch.equal(x[0, 3], torch.tensor([[0.0, 0], [0.5, 0.5]]))  # row / H
    assert torch.equal(x[0, 4], torch.tensor([[0.5, 0.5], [0, 0]]))  # (goal row - row) / H
    assert torch.equal(x[0, 5], torch.tensor([[0.5, 0], [0.5, 0]]))  # (goal col - col) / W


def test_occupancy_is_exact_on_known_cells_and_in_unit_range():
    world = make_world(office(2, seed=3, height=40, width=48), EnvConfig())
    state, _ = reset(world)
    q = _model().occupancy(state.memory, world.goal, world.size)
    assert q.shape == state.memory.shape and q.dtype == torch.float32
    assert bool(((q >= 0) & (q <= 1)).all())
    assert bool((q[state.memory == 1] == 1).all()) and bool((q[state.memory == -1] == 0).all())


def test_prior_rejects_bad_settings():
    with pytest.raises(ConfigError, match="channels"):
        OccupancyPrior(0)
    with pytest.raises(ConfigError, match="lam"):
        Prior(lam=-1.0)
    with pytest.raises(ConfigError, match="refresh"):
        Prior(refresh=0)
    with pytest.raises(ConfigError, match="reach"):
        Prior(reach=0)
    with pytest.raises(ConfigError, match="prior.trust"):
        Prior(trust="sometimes")


# ------------------------------------------------------------------------------------ the planner
def test_planner_with_lam_zero_is_pi0_step_for_step():
    world = make_world(office(4, seed=2, height=40, width=40), EnvConfig())
    s1, t1 = naive_rollout(world, record=True)
    s2, t2 = prior_rollout(world, _model(), lam=0.0, refresh=3, record=True)
    assert torch.equal(t1, t2) and torch.equal(s1.steps, s2.steps)


def test_planner_arrives_wherever_pi0_does_with_any_weights():
    """Every unknown cell keeps a finite price, so a path exists on the memory wherever pi_0 has one;
    random networks and a large lam still arrive on every floor (and on a floor edited to block the
    naive path)."""
    doms = office(3, seed=4, height=50, width=50)
    world = make_world(doms, EnvConfig())
    s0, t0 = naive_rollout(world, record=True)
    assert bool(s0.success.all())
    # an edited floor: block a corridor cell of pi_0's path that keeps the goal reachable
    from torchnav.errors import MapFormatError
    from torchnav.world.domain import make_domain

    d = doms[0]
    edited = None
    for r, c, _ in t0[len(t0) // 2 :, 0].tolist():
        occ = d.occupied.copy()
        occ[r, c] = True
        if (r, c) in (d.start, d.goal):
            continue
        try:
            edited = make_domain(occ, d.start, d.goal, name="edited")
            break
        except MapFormatError:
            continue
    assert edited is not None
    world = make_world(doms + [edited], EnvConfig())
    for seed in range(3):
        for lam in (1.0, 10.0, 100.0):
            for trust in TRUSTS:
                state, _ = prior_rollout(world, _model(seed), lam=lam, refresh=4, trust=trust)
                assert bool(state.success.all()), (seed, lam, trust)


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


# --------------------------------------------------------------------------------- the family
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 12))
def test_prior_family_values_are_predicates(seed, steps):
    rng = np.random.default_rng(seed)
    doms = [random_domain(rng, 10, 12, 0.2, name=f"r{i}") for i in range(2)]
    world = make_world(doms, EnvConfig())
    pset = predicate_set("transfer", 10, 12, prior={"channels": 4, "lam": 10.0, "refresh": 2, "reach": 3})
    state, seen = reset(world)
    lower = MemoryField(world, state)
    planner = pset.prior_planner(world)
    for _ in range(steps):
        state, seen = step(world, state, torch.from_numpy(rng.integers(0, 3, 2)))
        lower.update(seen)
    obs = make_observation(world, state, lower, prior_planner=planner)
    b = pset(obs)
    sl = pset.slices["prior"]
    fam = b[:, sl]
    assert fam.shape == (2, 6)
    assert bool(((b >= -1) & (b <= 1)).all())
    assert torch.equal((fam[:, :3] == 1).sum(1), torch.ones(2, dtype=torch.int64))  # one action is pi_L's
    assert torch.equal(fam[:, :3].argmax(1), obs.prior.action)
    # the occupancy predicates by hand: the mean q over the reach cells ahead (off the grid: 1)
    q = obs.prior.q
    for i in range(2):
        r, c = obs.pos[i].tolist()
        h = int(obs.heading[i])
        vals = [float(q[i, r + DR[h] * k, c + DC[h] * k]) if 0 <= r + DR[h] * k < 10 and 0 <= c + DC[h] * k < 12 else 1.0
                for k in range(1, 4)]
        assert fam[i, 3].item() == pytest.approx(2 * np.mean(vals) - 1, abs=1e-6)


def test_prior_family_weights_are_in_the_state_dict_and_resize_keeps_them():
    pset = predicate_set("transfer", 20, 20, prior={"channels": 4, "lam": 5.0, "refresh": 2, "reach": 3})
    keys = [k for k in pset.state_dict() if k.startswith("families.prior.model.")]
    assert keys
    with torch.no_grad():
        for p in pset.family("prior").parameters():
            p.add_(0.5)
    big = pset.resized(30, 40)
    assert (big.H, big.W) == (30, 40) and big.spec()["families"] == [
        f if f["family"] != "distance" else f for f in big.spec()["families"]]
    for k, v in pset.family("prior").state_dict().items():
        assert torch.equal(big.family("prior").state_dict()[k], v)
    assert big.family("prior").lam == 5.0 and big.family("prior").refresh == 2


def test_transfer_preset_has_no_floor_specific_predicates():
    pset = predicate_set("transfer", 100, 100, prior={"channels": 4, "lam": 10.0, "refresh": 4, "reach": 5})
    assert list(pset.slices) == ["heading", "naive", "prior", "deadend", "distance", "obstacle"]
    assert pset.n == 4 + 3 + 6 + 1 + 1 + 3


def test_a_padded_domain_gets_the_same_prior_and_path_as_alone():
    """A domain's q inside its own grid, and pi_L's path, do not depend on the batch it is padded into
    (odd sizes included: the network upsamples by exactly 2 and crops)."""
    model = _model(3)
    small = office(1, seed=6, height=37, width=45)[0]
    big = office(1, seed=6, height=60, width=64, start=1)[0]
    alone = make_world([small], EnvConfig())
    batch = make_world([small, big], EnvConfig())
    s1, _ = reset(alone)
    s2, _ = reset(batch)
    q1 = model.occupancy(s1.memory, alone.goal, alone.size)[0]
    q2 = model.occupancy(s2.memory, batch.goal, batch.size)[0, :37, :45]
    assert torch.allclose(q1, q2, atol=1e-5)
    _, t1 = prior_rollout(alone, model, lam=10.0, refresh=4, record=True)
    _, t2 = prior_rollout(batch, model, lam=10.0, refresh=4, record=True)
    n = t1.shape[0]
    assert torch.equal(t1[:, 0], t2[:n, 0]) and bool((t2[n:, 0] == t2[n - 1, 0]).all())


def test_a_maps_occupancy_is_the_same_in_any_batch():
    """Exactly, for maps of one size: alone (a batch of one), and in batches of 2 to 40 with other
    companions (the CPU convolutions alone give a single map, and 16 or more, another last bit)."""
    model = _model(4)
    world = make_world(office(40, seed=8, height=40, width=40), EnvConfig())
    state, _ = reset(world)
    mem, goal, size = state.memory, world.goal, world.size
    alone = torch.cat([model.occupancy(mem[i : i + 1], goal[i : i + 1], size[i : i + 1]) for i in range(40)])
    for n in (2, 5, 8, 9, 16, 17, 40):
        assert torch.equal(model.occupancy(mem[:n], goal[:n], size[:n]), alone[:n]), n
    order = torch.randperm(40, generator=torch.Generator().manual_seed(0))
    assert torch.equal(model.occupancy(mem[order], goal[order], size[order]), alone[order])
    assert torch.equal(model.occupancy(mem[:7], goal[:7]), alone[:7])  # size given or implied: the same here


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


def test_the_prior_pool_is_the_learned_planner_alone_and_shares_its_planner():
    """``genes.prior_pool`` run as a gene pool (beside another pool, one batch, the planner shared by
    the twins) takes exactly pi_L's guarded path: ``torchnav eval`` runs the planner-alone row so."""
    from torchnav.policy.genes import cat_pools, naive_pool, prior_pool
    from torchnav.policy.rollout import evaluate_pools

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(6)
        pset = predicate_set("transfer", 40, 40, prior={"channels": 4, "lam": 10.0, "refresh": 3, "reach": 3})
    fam = pset.family("prior")
    doms = office(4, seed=11, height=40, width=40)
    stats: dict = {}
    alone, traj = prior_rollout(make_world(doms, EnvConfig()), fam.model, fam.lam, fam.refresh, record=True, stats=stats)
    naive = naive_pool(pset, G=6)
    res = evaluate_pools(pset, cat_pools([naive, prior_pool(pset, 6)]), doms, EnvConfig(), record=True)
    planner = res[1]
    assert [d["length"] for d in planner["domains"]] == alone.steps.tolist()
    assert [d["deviations"] for d in planner["domains"]] == stats["deviations"].tolist()
    assert [d["fallbacks"] for d in planner["domains"]] == stats["fallbacks"].tolist()
    T = traj.shape[0]
    assert torch.equal(planner["trajectory"][:T], traj)
    assert sum(stats["deviations"].tolist()) > 0  # pi_L is not pi_0 here
    assert [d["deviations"] for d in res[0]["domains"]] == [0] * 4  # the naive pool beside it is pi_0
    with pytest.raises(ConfigError, match="same slots"):
        cat_pools([naive_pool(pset, G=3), prior_pool(pset, 6)])


# ------------------------------------------------------------------------------ trust = "skill"
class _Fixed:
    """A stand-in prior for the trust tests: exact on known cells, ``unknown(b, r, c)`` elsewhere."""

    training = False

    def __init__(self, unknown):
        self.unknown = unknown

    def eval(self):
        return self

    def train(self, mode=True):
        return self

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
