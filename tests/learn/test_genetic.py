"""The strength rule's zones, death and slots (torchnav.learn.rules.strength) and the genetic operators
(torchnav.learn.genetic), with hand-made noise; learner config errors."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import LearnConfig
from torchnav.learn.genetic import crossover_alpha, mutate_alpha
from torchnav.learn.rules.strength import StrengthRule, apply_death, select_zones
from torchnav.learn.state import GeneStats, LearnerState
from torchnav.policy.genes import empty_pool

SPEC = {"preset": "t", "n": 4, "H": 1, "W": 1, "radius": 5}


def test_zones_by_hand():
    w = torch.tensor([[5.0, 4.0, 3.0, 9.0, 2.0, 2.0]])
    age = torch.tensor([[10, 10, 10, 1, 10, 10]])
    alive = torch.tensor([[True, True, True, True, False, True]])
    z = select_zones(w, age, alive, N=3, min_life=5)
    # g3 is too young, g4 is dead: top 3 of {g0 5, g1 4, g2 3, g5 2} = g0, g1, g2
    assert z.tolist() == [[True, True, True, False, False, False]]
    # a tie at the boundary goes to the lower slot
    z = select_zones(torch.tensor([[1.0, 2.0, 2.0]]), torch.tensor([[9, 9, 9]]), torch.ones(1, 3, dtype=torch.bool), N=1, min_life=0)
    assert z.tolist() == [[False, True, False]]


def test_death_at_w_min():
    pool = empty_pool(1, 3, SPEC)
    pool = replace(pool, alpha=torch.ones(1, 3, 4), alive=torch.ones(1, 3, dtype=torch.bool),
                   active=torch.ones(1, 3, dtype=torch.bool), weight=torch.tensor([[0.5, 0.1, -0.2]]))
    out, w = apply_death(pool, pool.weight, w_min=0.1)
    assert torch.equal(w, pool.weight)  # the dead keep their strength; the slot is free
    assert out.alive.tolist() == [[True, False, False]] and out.active.tolist() == [[True, False, False]]
    assert float(out.alpha[0, 1:].abs().sum()) == 0


def test_operators_with_hand_made_noise():
    alpha = torch.tensor([[2.0, 0.0, -1.0, 0.0]])
    # scale = mean nonzero |alpha| = 1.5; noise (1, 5, -2, 0) touches only nonzero terms: 2 + 1.5, -1 - 3
    noise = torch.tensor([[1.0, 5.0, -2.0, 0.0]])
    add = torch.tensor([[0.0, 0.0, 0.0, 2.0]])  # a new term on slot 3: 2 * 1.5
    out = mutate_alpha(alpha, noise, add)
    assert torch.allclose(out, torch.tensor([[3.5, 0.0, -4.0, 3.0]]))
    # a mutation that would zero the gene keeps the parent
    assert torch.equal(mutate_alpha(alpha, torch.tensor([[-2 / 1.5, 0, 1 / 1.5, 0]]), torch.zeros(1, 4)), alpha)
    a = torch.tensor([[1.0, 2.0, 3.0, 4.0]])
    b = torch.tensor([[-1.0, 0.0, 0.0, 0.0]])
    m = torch.tensor([[True, False, True, False]])
    assert crossover_alpha(a, b, m).tolist() == [[1.0, 0.0, 3.0, 0.0]]
    assert crossover_alpha(torch.tensor([[0.0, 1.0]]), torch.tensor([[1.0, 0.0]]), torch.tensor([[True, False]])).tolist() == [[0.0, 1.0]]


def test_free_slots_prefer_dead_then_weakest_incubating():
    pool = empty_pool(1, 5, SPEC)
    pool = replace(pool, alive=torch.tensor([[True, False, True, True, True]]),
                   active=torch.tensor([[True, False, False, False, True]]),
                   weight=torch.tensor([[1.0, 0.0, 0.7, 0.3, 2.0]]))
    learner = LearnerState(pool, GeneStats.of_pool(pool))
    assert StrengthRule(LearnConfig()).free_slots(learner, 0, 3).tolist() == [1, 3, 2]


@pytest.mark.parametrize(
    "kwargs, field",
    [({"active_size": 100, "capacity": 10}, "active_size"), ({"beta": -1.0}, "beta"), ({"min_life": -1}, "min_life"),
     ({"fusion": "sum"}, "fusion"), ({"capacity": 2, "active_size": 2}, "capacity"), ({"n_new": -3}, "n_new")],
)
def test_bad_learn_config(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        LearnConfig(**kwargs)


def test_kept_seeds_are_always_active_and_never_die():
    w = torch.tensor([[0.001, 5.0, 4.0, 9.0, 8.0]])
    age = torch.tensor([[0, 10, 10, 10, 10]])
    alive = torch.ones(1, 5, dtype=torch.bool)
    keep = torch.tensor([[True, True, True, False, False]])
    # N = 4: the 3 kept genes (even the young, light one) plus the best other gene
    z = select_zones(w, age, alive, N=4, min_life=5, keep=keep)
    assert z.tolist() == [[True, True, True, True, False]]
    pool = empty_pool(1, 5, SPEC)
    pool = replace(pool, alpha=torch.ones(1, 5, 4), alive=alive, active=z, weight=torch.tensor([[-3.0, 1.0, 1.0, -1.0, 1.0]]))
    out, w = apply_death(pool, pool.weight, w_min=0.01, keep=keep)
    assert out.alive.tolist() == [[True, True, True, False, True]]
    assert torch.isclose(w[0, 0], torch.tensor(0.01))  # held at w_min


def test_unknown_gene_family_is_an_error():
    from torchnav.policy.predicates import predicate_set

    pset = predicate_set("paper", 5, 5)
    assert bool(pset.family_mask(("obstacle",))[pset.index("obstacle[left]")])
    with pytest.raises(ConfigError, match="obstacles"):
        pset.family_mask(("naive", "obstacles"))
