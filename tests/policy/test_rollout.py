"""Rollouts of fixed pools (:mod:`torchnav.policy.rollout`): the pool-major batch by hand, the naive
pool as pi_0 on corridors whose paths are worked out by hand and on generated floors, its records
(no deviation, no fallback), the recorded trajectory, a map larger than the predicate set, the step
driver's ``stop`` and a batch that does not split into its pools."""

from __future__ import annotations

import pytest
import torch

from torchnav.policy.genes import naive_pool
from torchnav.policy.predicates import predicate_set
from torchnav.policy.rollout import Rollout, evaluate_pools, pool_major, rollout_pool
from torchnav.world.env import EnvConfig, make_world
from torchnav.world.maps import parse_ascii
from torchnav.world.metrics import domain_results
from torchnav.world.office import office
from torchnav.world.planning import naive_rollout


def test_the_batch_is_pool_major():
    assert pool_major(["a", "b"], 3) == ["a", "b", "a", "b", "a", "b"]
    assert pool_major([], 2) == [] and pool_major(["a"], 1) == ["a"]


def _corridors():
    """``S...G`` and ``S.G``, started heading south: one left turn, then 4 (or 2) forwards."""
    return [parse_ascii("S...G", name="long"), parse_ascii("S.G", name="short")]


def test_the_naive_pool_walks_the_corridors_as_worked_out_by_hand():
    pset = predicate_set("paper", 1, 5, radius=2)
    res = evaluate_pools(pset, naive_pool(pset, P=2), _corridors(), EnvConfig(radius=2), record=True)
    assert len(res) == 2  # one per pool, the same pool twice: the same records
    for r in res:
        assert [(d["name"], d["pstar"], d["length"], d["cost"], d["success"], d["deviations"], d["fallbacks"])
                for d in r["domains"]] == [("long", 5, 5, 1.0, True, 0, 0), ("short", 3, 3, 1.0, True, 0, 0)]
        assert r["summary"]["mean_cost"] == 1.0 and r["deviation_rate"] == 0.0
        traj = r["trajectory"]  # [T + 1, D, 3]: (row, col, heading), T the longest episode
        assert traj.shape == (6, 2, 3)
        assert traj[:, 0].tolist() == [[0, 0, 2], [0, 0, 1], [0, 1, 1], [0, 2, 1], [0, 3, 1], [0, 4, 1]]
        assert traj[:, 1].tolist() == [[0, 0, 2], [0, 0, 1], [0, 1, 1], [0, 2, 1], [0, 2, 1], [0, 2, 1]]  # done: stays


def test_the_naive_pool_is_pi0_on_generated_floors_and_on_a_map_larger_than_its_set():
    floors = office(n=3, seed=4, height=40, width=40)
    world = make_world(floors, EnvConfig())
    want = [(r["length"], r["success"]) for r in domain_results(world, naive_rollout(world)[0])]
    pset = predicate_set("paper", 40, 40)
    stats = {}
    state, _ = rollout_pool(world, pset, naive_pool(pset), stats=stats)
    assert [(r["length"], r["success"]) for r in domain_results(world, state)] == want
    assert stats["deviations"].tolist() == [0, 0, 0] and stats["fallbacks"].tolist() == [0, 0, 0]
    big = office(n=1, seed=4, height=50, width=50)  # larger than the set: the pool re-expressed by name
    bw = make_world(big, EnvConfig())
    (got,) = evaluate_pools(pset, naive_pool(pset), big)
    assert got["domains"][0]["length"] == domain_results(bw, naive_rollout(bw)[0])[0]["length"]


def test_the_step_driver_stops_robots_as_failures_and_refuses_a_batch_that_does_not_split():
    pset = predicate_set("paper", 1, 5, radius=2)
    world = make_world(_corridors(), EnvConfig(radius=2))
    ro = Rollout(world, pset, naive_pool(pset))
    _, _, actions, _ = ro.decide()
    assert actions.tolist() == [1, 1]  # both turn left, towards the east
    ro.advance(actions)
    state = ro.stop(torch.tensor([True, False]))
    assert state.done.tolist() == [True, False] and state.success.tolist() == [False, False]
    assert [r["cost"] for r in domain_results(world, state)][0] == world.cap[0].item() / 5  # a failure: the cap
    with pytest.raises(ValueError, match="batch of 3 robots does not split into 2 pools"):
        Rollout(make_world(_corridors() + _corridors()[:1], EnvConfig(radius=2)), pset, naive_pool(pset, P=2))
