"""A domain's results never depend on the other domains of its batch (padding acts as off-grid).

Maps of different sizes share one ``H x W`` per batch; the cells outside a domain's own grid must act
exactly like off-grid cells everywhere: vision, memory, planner fields, predicates, potentials.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import SHARED_MAPS, random_domain
from torchnav.world.env import EnvConfig, make_world, reset
from torchnav.policy.genes import empty_pool, seed_naive, transfer_pool
from torchnav.world.planning import MemoryField, naive_rollout
from torchnav.policy.rollout import rollout_pool
from torchnav.policy.observation import make_observation
from torchnav.policy.predicates import predicate_set

needs_maps = pytest.mark.skipif(not SHARED_MAPS.is_dir(), reason="../shared/maps (the benchmark maps) is not present")


def _trajectories(world, engine="fused"):
    state, traj = naive_rollout(world, record=True, engine=engine)
    steps = state.steps.cpu().numpy()
    return [traj[: int(steps[b]) + 1, b].cpu().numpy() for b in range(world.batch_size)], state


def _shared_domains():
    from torchnav.world.maps import load_many

    return load_many([SHARED_MAPS / "office", SHARED_MAPS / "movingai", SHARED_MAPS / "movingai_crops"])


@needs_maps
def test_every_shared_map_has_the_same_naive_path_alone_and_in_a_mixed_batch():
    domains = _shared_domains()
    assert len(domains) == 13
    # a larger random map makes every shared map padded, in both dimensions
    big = random_domain(np.random.default_rng(3), 211, 203, 0.2, name="big")
    mixed, _ = _trajectories(make_world(domains + [big]))
    for i, d in enumerate(domains):
        alone, state = _trajectories(make_world([d]))
        assert np.array_equal(alone[0], mixed[i]), d.name


@needs_maps
def test_willow_garage_costs_what_it_costs_alone():
    """The case that exposed the bug: willow_garage alone 865 actions, with a small map 987."""
    from torchnav.world.maps import load

    willow = load(SHARED_MAPS / "office" / "willow_garage.map")
    small = load(SHARED_MAPS / "movingai_crops" / "64room_000_crop193.map")
    assert willow.shape != small.shape
    for world in (make_world([willow]), make_world([small, willow])):
        state, _ = naive_rollout(world)
        assert int(state.steps[-1]) == 865


def _random_pool(pset, rng, G=12):
    """Naive seeds plus random genes over every family, with dyadic alphas (exact float sums)."""
    pool = seed_naive(empty_pool(1, G, pset.spec()), pset.names)
    alpha = pool.alpha.clone()
    n = pset.n
    for g in range(3, G):
        idx = rng.choice(n, size=4, replace=False)
        alpha[0, g, idx] = torch.tensor(rng.integers(-8, 9, size=4) / 8.0, dtype=torch.float32)
        alpha[0, g, pset.index("naive[forward]")] += 1.0  # keep most genes near the naive camp
    action = torch.tensor([[0, 1, 2] + list(rng.integers(0, 3, size=G - 3))])
    weight = torch.tensor([[1.0] * 3 + list(rng.integers(1, 8, size=G - 3) / 8.0)], dtype=torch.float32)
    ones = torch.ones(1, G, dtype=torch.bool)
    alive = ones & (alpha.abs().sum(-1) > 0)
    from dataclasses import replace

    return replace(pool, alpha=alpha, action=action, weight=weight, alive=alive, active=alive)


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    h=st.integers(5, 12), w=st.integers(5, 12),
    extra_h=st.integers(0, 9), extra_w=st.integers(0, 9),
    vision=st.sampled_from(["paper", "disk"]),
)
def test_padding_changes_nothing_property(seed, h, w, extra_h, extra_w, vision):
    """A random small map alone, and padded to a random larger size: the same naive path (both
    engines), the same predicate values along the way, and the same path for a random gene pool over
    every predicate family (re-expressed by name over the larger set)."""
    rng = np.random.default_rng(seed)
    d = random_domain(rng, h, w, 0.25)
    H, W = h + extra_h, w + extra_w
    cfg = EnvConfig(radius=3, vision=vision)
    alone = make_world([d], cfg)
    padded = make_world([d], cfg, shape=(H, W))
    for engine in ("fused", "step"):
        a, _ = _trajectories(alone, engine)
        b, _ = _trajectories(padded, engine)
        assert np.array_equal(a[0], b[0]), engine

    # predicates along the naive path, compared by name (the padded set has more vision cells)
    ps_a = predicate_set("paper+predictive", h, w, radius=3)
    ps_b = predicate_set("paper+predictive", H, W, radius=3)
    cols_b = [ps_b.index(nm) for nm in ps_a.names]
    fields = []
    for world in (alone, padded):
        state, _ = reset(world)
        fields.append((world, state, MemoryField(world, state, "free"), MemoryField(world, state, "occupied")))
    path = a[0]
    for t in range(len(path)):
        ba = ps_a(make_observation(*[fields[0][i] for i in (0, 1, 2, 3)]))
        bb = ps_b(make_observation(*[fields[1][i] for i in (0, 1, 2, 3)]))
        assert torch.equal(ba, bb[:, cols_b]), f"step {t}"
        if t + 1 == len(path):
            break
        from torchnav.world.env import step

        new = []
        for world, state, lo, up in fields:
            act = lo.naive_actions(state)
            state, seen = step(world, state, act)
            lo.update(seen)
            up.update(seen)
            new.append((world, state, lo, up))
        fields = new

    pool_a = _random_pool(ps_a, rng)
    pool_b = transfer_pool(pool_a, ps_a.names, ps_b)
    sa, ta = rollout_pool(alone, ps_a, pool_a, record=True)
    sb, tb = rollout_pool(padded, ps_b, pool_b, record=True)
    assert int(sa.steps[0]) == int(sb.steps[0])
    assert torch.equal(ta[:, 0], tb[:, 0])


def test_padding_is_known_occupied_from_the_start():
    rng = np.random.default_rng(0)
    d = random_domain(rng, 6, 7, 0.2)
    world = make_world([d], shape=(9, 10))
    state, seen = reset(world)
    mem = state.memory[0]
    assert bool((mem[6:, :] == 1).all()) and bool((mem[:, 7:] == 1).all())
    assert not bool(seen.new_occupied[0][(seen.cells[0, :, 0] >= 6) | (seen.cells[0, :, 1] >= 7)].any())
    assert world.size.tolist() == [[6, 7]]


@pytest.mark.parametrize("potential", ["supervised", "classical", "retrospective"])
def test_learning_credit_is_the_same_alone_and_padded(potential):
    """The potentials: one learning episode of a pool on a small map, alone and padded, moves the
    gene weights identically."""
    from dataclasses import replace

    from torchnav.learn.config import PoolSpec, TrainConfig
    from torchnav.learn.config import LearnConfig
    from torchnav.learn.episode import learner_of, learning_episode
    from torchnav.learn.rules import make_rule

    rng = np.random.default_rng(7)
    d = random_domain(rng, 9, 8, 0.25)
    learn = LearnConfig(min_life=0, beta=10.0, capacity=64, active_size=32, keep_seeds=False, cover=None)
    cfg = TrainConfig(predicates="heuristic", learn=learn,
                      pools=(PoolSpec(name="p", potential=potential, M0=3),))
    out = []
    for shape in ((9, 8), (14, 17)):
        world = make_world([d], EnvConfig(radius=3), shape=shape)
        pset = predicate_set("heuristic", *shape, radius=3)
        pool = _random_pool(pset, np.random.default_rng(1))
        learner = learner_of(pool, make_rule(cfg.learn), age=1000)
        ep = learning_episode(world, pset, learner, cfg, generation=0)
        new_pool, state = ep.pool, ep.state
        out.append((new_pool.weight, int(state.steps[0])))
    assert out[0][1] == out[1][1]
    assert torch.equal(out[0][0], out[1][0])
