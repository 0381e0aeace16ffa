"""Batched fusion rules against plain loops over genes, including ties and no-vote cases."""

from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchnav.policy.fusion import fuse_max, fuse_vote


def loop_max(c, w, a, active):
    """pi_1 by hand for one robot: lists of floats/ints/bools over genes."""
    best, gene = -math.inf, -1
    for g in range(len(c)):
        if active[g] and w[g] * c[g] > best:  # strict: the first maximum wins
            best, gene = w[g] * c[g], g
    return (a[gene] if gene >= 0 else 0), gene


def loop_vote(c, w, a, active):
    """pi_2 by hand for one robot."""
    best, act = -math.inf, None
    for action in range(3):
        num = sum(w[g] * c[g] for g in range(len(c)) if active[g] and a[g] == action and c[g] > 0)
        den = sum(w[g] for g in range(len(c)) if active[g] and a[g] == action and c[g] > 0)
        if den > 0 and num / den > best:
            best, act = num / den, action
    return 0 if act is None else act


def test_vote_by_hand():
    # genes: (c, w, action): (0.5, 2, F), (0.2, 1, F), (0.6, 1, L), (-0.9, 5, R)
    # F: (2*0.5 + 1*0.2) / 3 = 0.4 ; L: 0.6 ; R: no positive vote -> L wins
    c = torch.tensor([[[0.5, 0.2, 0.6, -0.9]]])
    w = torch.tensor([[2.0, 1.0, 1.0, 5.0]])
    a = torch.tensor([[0, 0, 1, 2]])
    act, score = fuse_vote(c, w, a, torch.ones(1, 4, dtype=torch.bool))
    assert int(act) == 1
    assert torch.allclose(score[0, 0, :2], torch.tensor([0.4, 0.6]))
    assert score[0, 0, 2] == -math.inf
    # pi_1: w*c = 1.0, 0.2, 0.6, -4.5 -> gene 0, forward
    act, gene = fuse_max(c, w, a, torch.ones(1, 4, dtype=torch.bool))
    assert int(act) == 0 and int(gene) == 0


def test_ties_and_no_vote():
    a = torch.tensor([[0, 1, 2]])
    w = torch.ones(1, 3)
    act = torch.ones(1, 3, dtype=torch.bool)
    tie = torch.tensor([[[0.5, 0.5, 0.5]]])
    assert int(fuse_vote(tie, w, a, act)[0]) == 0  # all tied: lowest action
    tie2 = torch.tensor([[[0.1, 0.5, 0.5]]])
    assert int(fuse_vote(tie2, w, a, act)[0]) == 1  # left and right tied: left
    none = torch.tensor([[[-0.5, 0.0, -0.1]]])
    assert int(fuse_vote(none, w, a, act)[0]) == 0  # no positive vote: forward
    # pi_1 tie: first gene slot
    act1, gene = fuse_max(torch.tensor([[[0.3, 0.3, 0.1]]]), w, torch.tensor([[2, 1, 0]]), act)
    assert int(gene) == 0 and int(act1) == 2
    # no active gene at all
    act1, gene = fuse_max(tie, w, a, torch.zeros(1, 3, dtype=torch.bool))
    assert int(act1) == 0 and int(gene) == -1


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3), st.integers(1, 4), st.integers(1, 9), st.integers(0, 2**31 - 1), st.booleans())
def test_batched_fusion_equals_loops(P, R, G, seed, quantize):
    gen = torch.Generator().manual_seed(seed)
    c = torch.rand(P, R, G, generator=gen) * 2 - 1
    if quantize:  # force many exact ties
        c = (c * 2).round() / 2
    w = torch.rand(P, G, generator=gen) + 0.1
    if quantize:
        w = w.round() + 1
    a = torch.randint(0, 3, (P, G), generator=gen)
    active = torch.rand(P, G, generator=gen) < 0.7
    act_m, gene = fuse_max(c, w, a, active)
    act_v, _ = fuse_vote(c, w, a, active)
    for p in range(P):
        for r in range(R):
            args = (c[p, r].tolist(), w[p].tolist(), a[p].tolist(), active[p].tolist())
            ea, eg = loop_max(*args)
            assert int(act_m[p, r]) == ea and int(gene[p, r]) == eg
            assert int(act_v[p, r]) == loop_vote(*args)
