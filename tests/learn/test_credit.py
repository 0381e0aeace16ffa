"""Potentials and credit (torchnav.learn.credit), by hand."""

from __future__ import annotations

import torch

from dataclasses import dataclass

from torchnav.learn.credit import StepBuffer, action_delta_cost, credit, delta_cost, max_shares, vote_shares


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


@dataclass(frozen=True)
class _Step:
    t: int
    valid: torch.Tensor


def test_step_buffer_delays_by_M_and_drains_at_episode_end():
    buf = StepBuffer(2)
    both = torch.tensor([True, True])
    assert buf.push(_Step(0, both)) is None
    assert buf.push(_Step(1, both)) is None
    due = buf.push(_Step(2, both))  # step 0 settles at t = 2
    assert due.t == 0
    # robot 1's episode ends: its pending steps 1 and 2 come back restricted to it; robot 0 keeps its own
    left = buf.drain(torch.tensor([False, True]))
    assert sorted(e.t for e in left) == [1, 2] and all(e.valid.tolist() == [False, True] for e in left)
    assert buf.drain(torch.tensor([False, True])) == []
    assert buf.push(_Step(3, both)).valid.tolist() == [True, False]  # step 1, robot 0 only now
    assert StepBuffer(0).push(_Step(5, both)).t == 5  # M = 0 settles at once


def test_a_blocked_forward_is_charged_cost_over_rho0():
    # rho(s) = 10 for three states; successors forward/left/right; the first state's forward is blocked
    rho_s = torch.tensor([10, 10, 10])
    rho3 = torch.tensor([[10, 11, 11], [9, 11, 11], [10, 11, 11]])
    blocked = torch.tensor([True, False, True])
    d = action_delta_cost(rho_s, rho3, torch.tensor([50, 50, 50]), blocked, 1.0)
    # forward: 0 - 1/50 where blocked, +1/50 for the move; turns -1/50, never charged
    assert torch.allclose(d, torch.tensor([[-0.02, -0.02, -0.02], [0.02, -0.02, -0.02], [-0.02, -0.02, -0.02]], dtype=torch.float64))
    assert torch.allclose(action_delta_cost(rho_s, rho3, torch.tensor([50, 50, 50]), blocked, 0.0)[:, 0],
                          torch.tensor([0.0, 0.02, 0.0], dtype=torch.float64))
