"""The learner's pieces against hand-computed numbers (SPEC section 6)."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.policy.genes import empty_pool
from torchnav.learn.genetic import (
    LearnConfig, RetroBuffer, apply_death, credit, crossover_alpha, delta_cost, free_slots, max_shares,
    mutate_alpha, select_zones, vote_shares,
)

SPEC = {"preset": "t", "n": 4, "H": 1, "W": 1, "radius": 5}


def test_vote_credit_by_hand_on_a_three_gene_pool():
    # genes: g0 forward c = 0.6, g1 forward c = 0.2, g2 left c = 0.9; performed action forward.
    # Z = 0.6 + 0.2 = 0.8, shares 0.75 and 0.25; g2 voted for another action: 0.
    # R = beta * dC = 2 * 0.05 = 0.1 -> dw = (0.075, 0.025, 0)
    c = torch.tensor([[[0.6, 0.2, 0.9]]])
    action = torch.tensor([[0, 0, 1]])
    alive = torch.ones(1, 3, dtype=torch.bool)
    sh = vote_shares(c, action, alive, torch.tensor([[0]]))
    assert torch.allclose(sh, torch.tensor([[[0.75, 0.25, 0.0]]]))
    dw = credit(sh, 2 * torch.tensor([[0.05]]))
    assert torch.allclose(dw, torch.tensor([[0.075, 0.025, 0.0]]))
    # a gene with c <= 0 gets nothing, an incubating (alive, inactive) gene does get its share,
    # a dead gene does not
    c2 = torch.tensor([[[0.6, -0.2, 0.2]]])
    sh2 = vote_shares(c2, torch.tensor([[0, 0, 0]]), torch.tensor([[True, True, False]]), torch.tensor([[0]]))
    assert torch.allclose(sh2, torch.tensor([[[1.0, 0.0, 0.0]]]))


def test_max_credit_goes_to_the_responsible_gene():
    sh = max_shares(torch.tensor([[2, -1]]), 3)
    assert sh.tolist() == [[[0, 0, 1], [0, 0, 0]]]
    # summed over the batch: two robots, both rewarded via gene 1
    dw = credit(max_shares(torch.tensor([[1, 1]]), 3), torch.tensor([[0.5, -0.2]]))
    assert torch.allclose(dw, torch.tensor([[0.0, 0.3, 0.0]]))


def test_delta_cost_by_hand():
    # rho(s) = 10, rho(s') = 9, rho(s0) = 50 -> dC = 1/50; a step away: -1/50; unreachable start: 0
    d = delta_cost(torch.tensor([10, 9, 5]), torch.tensor([9, 10, 4]), torch.tensor([50, 50, 0]))
    assert torch.allclose(d, torch.tensor([0.02, -0.02, 0.0], dtype=torch.float64))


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
    out = apply_death(pool, w_min=0.1)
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
    assert free_slots(pool, 0, 3).tolist() == [1, 3, 2]


def test_retro_buffer_delays_by_M_and_drains_at_episode_end():
    buf = RetroBuffer(2, B=1, G=1, device="cpu")
    def entry(t):
        return (torch.tensor([[t, 0]]), torch.tensor([0]), torch.tensor([[t + 1, 0]]), torch.tensor([0]),
                torch.ones(1, 1), torch.tensor([True]))
    assert buf.push(*entry(0)) is None
    assert buf.push(*entry(1)) is None
    due = buf.push(*entry(2))  # step 0 settles at t = 2
    assert due[0].tolist() == [[0, 0]]
    left = buf.drain(torch.tensor([True]))
    assert sorted(e[0][0, 0].item() for e in left) == [1, 2]
    assert buf.drain(torch.tensor([True])) == []
    zero = RetroBuffer(0, B=1, G=1, device="cpu")
    assert zero.push(*entry(5))[0].tolist() == [[5, 0]]  # M = 0 settles at once


@pytest.mark.parametrize(
    "kwargs, field",
    [({"active_size": 100, "capacity": 10}, "active_size"), ({"beta": -1.0}, "beta"), ({"min_life": -1}, "min_life"),
     ({"fusion": "sum"}, "fusion"), ({"capacity": 2, "active_size": 2}, "capacity"), ({"n_new": -3}, "n_new")],
)
def test_bad_learn_config(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        LearnConfig(**kwargs)


def test_kept_seeds_are_always_active_and_never_die():
    from torchnav.learn.genetic import blocked_charge

    w = torch.tensor([[0.001, 5.0, 4.0, 9.0, 8.0]])
    age = torch.tensor([[0, 10, 10, 10, 10]])
    alive = torch.ones(1, 5, dtype=torch.bool)
    keep = torch.tensor([[True, True, True, False, False]])
    # N = 4: the 3 kept genes (even the young, light one) plus the best other gene
    z = select_zones(w, age, alive, N=4, min_life=5, keep=keep)
    assert z.tolist() == [[True, True, True, True, False]]
    pool = empty_pool(1, 5, SPEC)
    pool = replace(pool, alpha=torch.ones(1, 5, 4), alive=alive, active=z, weight=torch.tensor([[-3.0, 1.0, 1.0, -1.0, 1.0]]))
    out = apply_death(pool, w_min=0.01, keep=keep)
    assert out.alive.tolist() == [[True, True, True, False, True]]
    assert torch.isclose(out.weight[0, 0], torch.tensor(0.01))  # held at w_min
    # blocked forward: charged cost / rho(s0); a move or a turn is not
    pos = torch.tensor([[3, 3], [3, 3], [3, 3]])
    head = torch.tensor([0, 0, 0])
    pos2 = torch.tensor([[3, 3], [2, 3], [3, 3]])
    head2 = torch.tensor([0, 0, 1])
    ch = blocked_charge(pos, head, pos2, head2, torch.tensor([50, 50, 50]), 1.0)
    assert torch.allclose(ch, torch.tensor([0.02, 0.0, 0.0], dtype=torch.float64))
    assert not bool(blocked_charge(pos, head, pos2, head2, torch.tensor([50, 50, 50]), 0.0).any())


def test_unknown_gene_family_is_an_error():
    from torchnav.policy.predicates import predicate_set
    from torchnav.learn.train import allowed_mask

    pset = predicate_set("paper", 5, 5)
    assert bool(allowed_mask(pset, ("obstacle",))[pset.index("obstacle[left]")])
    with pytest.raises(ConfigError, match="obstacles"):
        allowed_mask(pset, ("naive", "obstacles"))
