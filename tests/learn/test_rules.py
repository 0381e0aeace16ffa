"""The learning rules (torchnav/learn/rules) and the learner's state (torchnav/learn/state.py): the
strength rule's step and GA hooks against numbers worked out by hand, the statistics' round trip and
the version-2 checkpoint upgrade, and a toy rule registered from a test, which proves that a new rule is
a class and a registry entry (docs/design.md, "Add a learning rule")."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import LearnConfig, PoolSpec, from_dict, to_dict
from torchnav.learn.rules import RULES, LearningRule, StrengthRule, make_rule
from torchnav.learn.state import STAT_DTYPES, GeneStats, LearnerState, upgrade_checkpoint_v2
from torchnav.learn.train import Trainer
from torchnav.policy.genes import GenePool

from test_train import tiny


def _pool(weight, alive, active=None, action=None):
    """One pool of ``G = len(weight)`` one-term genes (alpha on predicate ``g``)."""
    G = len(weight)
    alive = torch.tensor([alive])
    return GenePool(alpha=torch.eye(G)[None] * alive[..., None], action=torch.tensor([action or [0] * G]),
                    weight=torch.tensor([weight]), alive=alive,
                    active=torch.tensor([active]) if active is not None else alive.clone(), spec={})


def _learner(pool, age):
    return LearnerState(pool, GeneStats.of_pool(pool, torch.tensor([age])))


def test_the_strength_step_by_hand():
    """Strengths 1.0, 0.5, 0.2 (+ a dead slot) get dw = +0.25, -0.45, 0.0, 0.7: the second falls to
    0.05 <= w_min = 0.1 and dies; the dead slot stays dead (no strength to it is read); ages count only
    where the pool acted and the gene lives; the zone is the top N = 1 of age >= min_life = 2."""
    cfg = LearnConfig(w_min=0.1, active_size=1, min_life=2, keep_seeds=False)
    rule = make_rule(cfg)
    assert isinstance(rule, StrengthRule)
    pool = _pool([1.0, 0.5, 0.2, 0.0], [True, True, True, False])
    learner = _learner(pool, [1, 5, 3, 0])
    dw = torch.tensor([[0.25, -0.45, 0.0, 0.7]], dtype=torch.float64)
    out = rule.update(learner, dw, torch.tensor([True]), keep=None)
    assert out.pool.alive.tolist() == [[True, False, True, False]]
    assert out.stats.strength[0, :3].tolist() == pytest.approx([1.25, 0.05, 0.2])
    assert torch.equal(out.pool.weight, out.stats.strength)  # the vote weight is the strength
    assert out.stats.age.tolist() == [[2, 6, 4, 0]]
    # gene 0 (age 2, 1.25) and gene 2 (age 4, 0.2) are eligible; the zone of 1 is the stronger
    assert out.pool.active.tolist() == [[True, False, False, False]]
    assert out.pool.alpha[0, 1].abs().sum() == 0  # a dead gene's alpha is cleared
    # a pool with no running robot ages nothing
    idle = rule.update(learner, torch.zeros_like(dw), torch.tensor([False]), keep=None)
    assert idle.stats.age.tolist() == [[1, 5, 3, 0]]


def test_a_kept_seed_is_held_at_w_min_not_killed():
    rule = make_rule(LearnConfig(w_min=0.1, active_size=2, min_life=0, keep_seeds=False))
    learner = _learner(_pool([0.3, 0.3], [True, True]), [0, 0])
    keep = torch.tensor([[True, False]])
    out = rule.update(learner, torch.tensor([[-1.0, -1.0]], dtype=torch.float64), torch.tensor([True]), keep)
    assert out.pool.alive.tolist() == [[True, False]]
    assert out.stats.strength[0, 0].item() == pytest.approx(0.1)


def test_the_voters_payoff_by_hand():
    """Two settled steps of two robots, three genes: beta * dC of the action taken, times each share."""
    rule = make_rule(LearnConfig(beta=2.0))
    share = torch.tensor([[[0.5, 0.5, 0.0], [0.0, 0.0, 1.0]],
                          [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])   # [E=2, R=2, S=3]
    dc = torch.tensor([[[0.1, -0.2, 0.3], [0.0, 0.4, -0.5]],
                       [[-0.3, 0.0, 0.0], [0.2, 0.2, 0.2]]], dtype=torch.float64)  # [E, R, 3]
    taken = torch.tensor([[0, 1], [0, 2]])
    got = rule.payoff(share, dc, taken, action=torch.tensor([0, 0, 1]))
    # gene 0: 2*(0.5*0.1 + 1.0*-0.3) = -0.5; gene 1: 2*0.5*0.1 = 0.1; gene 2: 2*1.0*0.4 = 0.8
    assert got.tolist() == pytest.approx([-0.5, 0.1, 0.8])


def test_the_ga_hooks_by_hand():
    """Parents in proportion to strength; children into dead slots first, then the weakest
    incubating genes; a child starts at strength and vote weight w0, age 0."""
    rule = make_rule(LearnConfig(w0=0.2))
    pool = _pool([1.0, 0.3, 0.7, 0.0, 0.4], [True, True, True, False, True],
                 active=[True, False, False, False, False])
    learner = _learner(pool, [9, 9, 9, 0, 9])
    assert rule.parent_weight(learner, 0).tolist() == pytest.approx([1.0, 0.3, 0.7, 0.0, 0.4])
    assert rule.free_slots(learner, 0, 1).tolist() == [3]
    assert rule.free_slots(learner, 0, 3).tolist() == [3, 1, 4]  # then 0.3 before 0.4 (0.7 stays)
    slots = torch.tensor([[False, True, False, True, False]])
    born = rule.newborn(learner, slots)
    assert born.pool.weight[0].tolist() == pytest.approx([1.0, 0.2, 0.7, 0.2, 0.4])
    assert born.stats.age[0].tolist() == [9, 0, 9, 0, 9]
    assert born.stats.strength[0].tolist() == pytest.approx([1.0, 0.2, 0.7, 0.2, 0.4])


def test_gene_stats_round_trip_and_shape_check():
    pool = _pool([1.0, 0.5], [True, False])
    st = GeneStats.of_pool(pool, 7)
    assert st.age.tolist() == [[7, 0]] and st.numerosity.tolist() == [[1, 1]] and st.G == 2
    back = GeneStats.from_state_dict(st.state_dict(), pool)
    for name in STAT_DTYPES:
        assert torch.equal(getattr(back, name), getattr(st, name)) and getattr(back, name).dtype == STAT_DTYPES[name]
    bad = st.state_dict() | {"age": torch.zeros(1, 3, dtype=torch.int64)}
    with pytest.raises(ConfigError, match=r"gene_stats\.age.*expected shape \(1, 2\)"):
        GeneStats.from_state_dict(bad, pool, source="x.pt")
    with pytest.raises(ConfigError, match="gene_stats.fitness.*missing"):
        GeneStats.from_state_dict({k: v for k, v in st.state_dict().items() if k != "fitness"}, pool)


def test_a_version_2_checkpoint_is_upgraded():
    """Version 2 kept the ages in the pool: they become the statistics' ages, strengths the weights."""
    pool = _pool([1.0, 0.5], [True, True])
    sd = pool.state_dict() | {"age": torch.tensor([[200, 3]])}
    ck = upgrade_checkpoint_v2({"version": 2, "pool": sd, "best_pool": None})
    assert ck["version"] == 3 and ck["best_stats"] is None
    st = GeneStats.from_state_dict(ck["gene_stats"], pool)
    assert st.age.tolist() == [[200, 3]] and st.strength.tolist() == [[1.0, 0.5]]


class FrozenRule(StrengthRule):
    """A toy rule for the seam: no credit (strengths never move), parents drawn uniformly."""

    name = "frozen"

    def payoff(self, share, dc, taken, action):
        return torch.zeros(share.shape[-1], dtype=torch.float64, device=share.device)

    def parent_weight(self, learner, p):
        return learner.pool.alive[p].float()


def test_a_new_rule_is_a_class_and_a_registry_entry(monkeypatch):
    """Registered under a name, the rule is what ``[learn] rule`` picks, end to end through a training
    run: with no credit every seed keeps its seed weight, where the strength rule moves them."""
    with pytest.raises(ConfigError, match="learn.rule.*must be one of"):
        LearnConfig(rule="frozen")
    monkeypatch.setitem(RULES, "frozen", FrozenRule)
    one = (PoolSpec("supervised", "supervised"),)
    cfg = replace(tiny(generations=1, pools=one), eval_every=0, paths_every=0)
    cfg = from_dict(to_dict(cfg) | {"learn": to_dict(cfg)["learn"] | {"rule": "frozen"}})
    tr = Trainer(cfg, None, log=False)
    assert isinstance(tr.rule, FrozenRule)
    tr.train()
    seeds = tr.pool.alive[:, :3]
    assert seeds.all()
    assert torch.all(tr.pool.weight[:, :3] == cfg.learn.w_seed)
    assert torch.equal(tr.gene_stats.strength[:, :3], tr.pool.weight[:, :3])
    moved = Trainer(replace(cfg, learn=replace(cfg.learn, rule="strength")), None, log=False)
    moved.train()
    assert not torch.all(moved.pool.weight[:, :3] == cfg.learn.w_seed)


def test_every_registered_rule_is_a_learning_rule():
    for name, cls in RULES.items():
        assert issubclass(cls, LearningRule) and cls.name == name
