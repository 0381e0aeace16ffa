"""Potentials and credit (torchnav.learn.credit), by hand."""

from __future__ import annotations

import torch

from torchnav.learn.credit import RetroBuffer, blocked_charge, credit, delta_cost, max_shares, vote_shares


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


def test_blocked_forward_is_charged_cost_over_rho0():
    # blocked forward: charged cost / rho(s0); a move or a turn is not
    pos = torch.tensor([[3, 3], [3, 3], [3, 3]])
    head = torch.tensor([0, 0, 0])
    pos2 = torch.tensor([[3, 3], [2, 3], [3, 3]])
    head2 = torch.tensor([0, 0, 1])
    ch = blocked_charge(pos, head, pos2, head2, torch.tensor([50, 50, 50]), 1.0)
    assert torch.allclose(ch, torch.tensor([0.02, 0.0, 0.0], dtype=torch.float64))
    assert not bool(blocked_charge(pos, head, pos2, head2, torch.tensor([50, 50, 50]), 0.0).any())
