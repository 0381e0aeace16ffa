"""Fast (incremental, factored) conditions against the dense reference; the naive pool is pi_0."""

from __future__ import annotations

from dataclasses import replace

import torch

from conftest import random_domain
from torchnav.policy.conditions import dense_conditions
from torchnav.world.env import make_world
from torchnav.policy.genes import empty_pool, naive_pool, sample_alpha
from torchnav.world.planning import naive_rollout
from torchnav.policy.rollout import Rollout, rollout_pool
from torchnav.policy.predicates import predicate_set


def _random_pool(pset, P, G, seed, n_terms=6):
    gen = torch.Generator().manual_seed(seed)
    pool = empty_pool(P, G, pset.spec())
    alpha = sample_alpha(gen, P * G, pset.n, n_terms).view(P, G, pset.n)
    # make sure every family is exercised: add one vision, position and goal term per gene
    for fam in ("vision", "position", "goal"):
        sl = pset.slices[fam]
        idx = torch.randint(sl.start, sl.stop, (P, G), generator=gen)
        alpha.scatter_(2, idx[..., None], torch.randn(P, G, 1, generator=gen))
    return replace(pool, alpha=alpha, action=torch.randint(0, 3, (P, G), generator=gen),
                   weight=torch.rand(P, G, generator=gen) + 0.1,
                   alive=torch.ones(P, G, dtype=torch.bool), active=torch.ones(P, G, dtype=torch.bool))


def test_fast_conditions_equal_dense_reference_along_rollouts(rng):
    P, R = 2, 3
    doms = [random_domain(rng, 16, 14, 0.25, name=f"r{i}") for i in range(R)]
    world = make_world(doms * P)
    H, W = world.occupied.shape[1:]
    for preset in ("paper", "B0", "paper+predictive"):
        pset = predicate_set(preset, H, W, radius=5)
        pool = _random_pool(pset, P, 12, seed=1)
        ro = Rollout(world, pset, pool, "vote")
        for _ in range(60):
            obs = ro.observation()
            fast = ro.cond(obs)
            dense = dense_conditions(pset, pool, obs)
            assert torch.allclose(fast, dense, atol=1e-5), preset
            assert bool(((fast >= -1 - 1e-5) & (fast <= 1 + 1e-5)).all())
            _, _, actions, _ = ro.decide()
            if bool(ro.state.done.all()):
                break
            ro.advance(actions)


def test_fast_and_dense_rollouts_take_the_same_paths(rng):
    doms = [random_domain(rng, 14, 14, 0.25, name=f"r{i}") for i in range(4)]
    world = make_world(doms)
    pset = predicate_set("paper", 14, 14)
    pool = replace(_random_pool(pset, 1, 8, seed=4), action=torch.tensor([[0, 1, 2, 0, 1, 2, 0, 0]]))
    s1, t1 = rollout_pool(world, pset, pool, "vote", record=True)
    s2, t2 = rollout_pool(world, pset, pool, "vote", record=True, dense=True)
    assert torch.equal(t1, t2)


def test_naive_pool_reproduces_pi0_on_the_default_office_maps():
    from torchnav.world.office import office

    doms = office(n=20, seed=0)
    world = make_world(doms)
    pset = predicate_set("paper", 100, 100)
    _, ref = naive_rollout(world, record=True)
    for fusion in ("vote", "max"):
        state, traj = rollout_pool(world, pset, naive_pool(pset), fusion, record=True)
        T = min(len(traj), len(ref))
        assert torch.equal(traj[:T], ref[:T]) and len(traj) == len(ref)


def test_conditions_cache_is_independent_per_pool(rng):
    """Two pools over the same robots: each pool's conditions equal a one-pool computation."""
    doms = [random_domain(rng, 12, 12, 0.25, name=f"r{i}") for i in range(2)]
    pset = predicate_set("paper", 12, 12)
    pool = _random_pool(pset, 2, 5, seed=9)
    world = make_world(doms * 2)
    ro = Rollout(world, pset, pool)
    c_both = ro.cond(ro.observation())
    for p in range(2):
        single = replace(pool, **{k: getattr(pool, k)[p : p + 1] for k in ("alpha", "action", "weight", "alive", "active")})
        w1 = make_world(doms)
        ro1 = Rollout(w1, pset, single)
        assert torch.allclose(ro1.cond(ro1.observation())[0], c_both[p], atol=1e-6)
