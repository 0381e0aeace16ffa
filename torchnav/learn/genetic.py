"""The genetic operators (docs/model.md, section 6): once per generation, new random genes, alpha
mutation, action mutation and crossover. Which genes breed and which slots the children take is the
learning rule's (:meth:`~torchnav.learn.rules.LearningRule.parent_weight`, ``free_slots``,
``newborn``); the per-step rules (zones, death) are the rule's too (:mod:`torchnav.learn.rules`).

Randomness is drawn from an explicit ``torch.Generator`` (``pick_parents``, the draws in
:func:`evolve`) and applied by pure transforms (:func:`mutate_alpha`, :func:`crossover_alpha`, from
:mod:`torchnav.learn.operators`), so
tests and notebooks can pass hand-made noise. Tested in tests/learn/test_genetic.py.
"""

from __future__ import annotations

from dataclasses import replace

import torch

from torchnav.learn.config import LearnConfig
from torchnav.learn.operators import crossover_alpha, mutate_alpha
from torchnav.learn.rules import LearningRule, make_rule
from torchnav.learn.state import LearnerState
from torchnav.policy.genes import sample_alpha


def pick_parents(generator: torch.Generator, weight: torch.Tensor, alive: torch.Tensor, k: int) -> torch.Tensor:
    """``[k]`` slots of one pool drawn with probability proportional to weight (alive genes only)."""
    w = torch.where(alive, weight.clamp(min=0), torch.zeros_like(weight)).double().cpu()
    if float(w.sum()) <= 0:
        w = alive.double().cpu()
    return torch.multinomial(w, k, replacement=True, generator=generator).to(weight.device)


def evolve(learner: LearnerState, cfg: LearnConfig, generator: torch.Generator, allowed: torch.Tensor | None,
           rule: LearningRule | None = None) -> tuple[LearnerState, dict]:
    """One generation of genetic operators on every pool: new random genes, alpha mutation, action
    mutation and crossover, parents drawn by ``rule`` (default: the one ``cfg.rule`` names), children in
    its free slots, with its newborn statistics. ``allowed [n] bool``: the predicates new terms may use.
    Returns ``(learner, counts)``."""
    rule = make_rule(cfg) if rule is None else rule
    pool = learner.pool
    P, G, n = pool.shape
    alpha, action = pool.alpha.clone(), pool.action.clone()
    alive, active = pool.alive.clone(), pool.active.clone()
    born = torch.zeros(P, G, dtype=torch.bool, device=pool.device)
    for p in range(P):
        children_a, children_act = [], []
        weight = rule.parent_weight(learner, p)
        if cfg.n_new:
            children_a.append(sample_alpha(generator, cfg.n_new, n, cfg.n_terms, allowed, pool.device))
            children_act.append(torch.randint(0, 3, (cfg.n_new,), generator=generator).to(pool.device))
        if cfg.n_mutate:
            par = pick_parents(generator, weight, alive[p], cfg.n_mutate)
            noise = torch.randn(cfg.n_mutate, n, generator=generator).to(pool.device) * cfg.sigma
            add = sample_alpha(generator, cfg.n_mutate, n, 1, allowed, pool.device)
            add = add * (torch.rand(cfg.n_mutate, 1, generator=generator).to(pool.device) < cfg.p_add_term)
            children_a.append(mutate_alpha(alpha[p, par], noise, add))
            children_act.append(action[p, par])
        if cfg.n_action_mutate:
            par = pick_parents(generator, weight, alive[p], cfg.n_action_mutate)
            shift = torch.randint(1, 3, (cfg.n_action_mutate,), generator=generator).to(pool.device)
            children_a.append(alpha[p, par])
            children_act.append((action[p, par] + shift) % 3)
        if cfg.n_crossover:
            pa = pick_parents(generator, weight, alive[p], cfg.n_crossover)
            pb = pick_parents(generator, weight, alive[p], cfg.n_crossover)
            mask = torch.rand(cfg.n_crossover, n, generator=generator).to(pool.device) < 0.5
            children_a.append(crossover_alpha(alpha[p, pa], alpha[p, pb], mask))
            children_act.append(action[p, pa])
        if not children_a:
            continue
        ca, cact = torch.cat(children_a), torch.cat(children_act)
        slots = rule.free_slots(learner, p, len(ca))
        k = len(slots)
        alpha[p, slots], action[p, slots] = ca[:k], cact[:k]
        alive[p, slots] = True
        active[p, slots] = False
        born[p, slots] = True
    if not bool(born.any()):
        return learner, {"born": 0}
    learner = learner.replace(pool=replace(pool, alpha=alpha, action=action, alive=alive, active=active))
    return rule.newborn(learner, born), {"born": int(born.sum())}


__all__ = ["crossover_alpha", "evolve", "mutate_alpha", "pick_parents"]
