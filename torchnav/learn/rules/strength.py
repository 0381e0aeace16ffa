"""The strength rule: the paper's learner (docs/model.md, section 6), ``[learn] rule = "strength"``.

Each gene has one number, its strength ``w`` (:attr:`GeneStats.strength`), which is also its vote
weight under pi_2. A step's reward ``beta * dC`` goes to the genes that share in it (``credit =
"voters"``: the genes that voted for the action taken, ``c_g / Z`` each, or pi_1's responsible gene;
``"counterfactual"``: every voter, the reward of its own action), strengths add up, and:

* a dense gene dies at ``w <= w_min`` (a seed kept by ``keep_seeds`` is held at ``w_min`` instead); a
  covering gene's strength is held at ``w_min`` (it dies by failing its length test);
* the active zone is the top ``active_size`` genes by strength among those of age ``>= min_life``
  (:func:`select_zones`; every live covering gene acts while learning);
* the GA draws parents in proportion to strength and puts children (strength ``w0``) into dead slots
  first, then into the weakest incubating ones.

Tested in tests/learn/test_rules.py and tests/learn/test_genetic.py.
"""

from __future__ import annotations

from dataclasses import replace

import torch

from torchnav.learn.credit import camp_shares, counterfactual_credit, credit, max_shares, vote_shares
from torchnav.learn.rules.base import LearningRule
from torchnav.learn.state import LearnerState
from torchnav.policy.genes import GenePool, joint


def select_zones(weight: torch.Tensor, age: torch.Tensor, alive: torch.Tensor, N: int, min_life: int,
                 keep: torch.Tensor | None = None) -> torch.Tensor:
    """``[P, G] bool`` active zone: the top ``N`` by weight among alive genes with ``age >= min_life``
    (ties: the lower slot). ``weight``, ``age``, ``alive`` are ``[P, G]``.

    ``keep [P, G] bool`` (optional, see :attr:`LearnConfig.keep_seeds`): genes that are always in the
    zone (when alive); they take their places among the ``N`` first and the rest of the zone is the top
    ``N - (kept genes)`` of the others.
    """
    eligible = alive & (age >= min_life)
    if keep is not None:
        keep = keep.to(alive.device) & alive
        eligible = eligible & ~keep
    score = torch.where(eligible, weight, torch.tensor(float("-inf"), device=weight.device))
    # stable descending sort so equal weights keep slot order
    order = torch.sort(score, dim=-1, descending=True, stable=True).indices
    rank = torch.empty_like(order)
    rank.scatter_(1, order, torch.arange(order.shape[1], device=order.device).expand_as(order))
    if keep is None:
        return eligible & (rank < N)
    room = (N - keep.sum(-1, keepdim=True)).clamp(min=0)
    return keep | (eligible & (rank < room))


def apply_death(pool: GenePool, strength: torch.Tensor, w_min: float,
                keep: torch.Tensor | None = None) -> tuple[GenePool, torch.Tensor]:
    """Dense genes with strength ``<= w_min`` die (slot freed, alpha zeroed): ``(pool, strength)``, both
    of the dense slots (``strength [P, G]``).

    ``keep [P, G] bool`` (optional, see :attr:`LearnConfig.keep_seeds`): genes that never die; their
    strength is held at ``w_min`` instead (so it stays positive, as ``pi_2`` needs).
    """
    low = pool.alive & (strength <= w_min)
    if keep is not None:
        keep = keep.to(low.device)
        held = low & keep
        low = low & ~keep
        if bool(held.any()):
            strength = torch.where(held, torch.full_like(strength, w_min), strength)
    if not bool(low.any()):
        return pool, strength
    alive = pool.alive & ~low
    return replace(pool, alive=alive, active=pool.active & alive, alpha=torch.where(low[..., None], 0.0, pool.alpha)), strength


class StrengthRule(LearningRule):
    """The paper's strength-based rule (the module docstring gives it)."""

    name = "strength"

    def __init__(self, cfg):
        super().__init__(cfg)
        self._counterfactual = cfg.credit == "counterfactual"
        self._vote = cfg.fusion == "vote"

    # ------------------------------------------------------------------------------- statistics
    def zones(self, learner: LearnerState, keep: torch.Tensor | None) -> LearnerState:
        pool, st = learner.pool, learner.stats
        active = select_zones(st.dense("strength"), st.dense("age"), pool.alive, self.cfg.active_size, self.cfg.min_life, keep)
        pool = replace(pool, active=active)
        if pool.keyed is not None:
            pool = replace(pool, keyed=replace(pool.keyed, active=pool.keyed.alive.clone()))
        return learner.replace(pool=pool)

    # ---------------------------------------------------------------------------------- a step
    def shares(self, c: torch.Tensor, info, pool: GenePool, taken: torch.Tensor) -> torch.Tensor:
        _, action, alive, _ = joint(pool)
        if self._counterfactual:
            return camp_shares(c, action, alive)
        if self._vote:
            return vote_shares(c, action, alive, taken)
        return max_shares(info, action.shape[1])

    def payoff(self, share: torch.Tensor, dc: torch.Tensor, taken: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        beta = self.cfg.beta
        acc = torch.zeros(share.shape[-1], dtype=torch.float64, device=share.device)
        if self._counterfactual:
            for e in range(share.shape[0]):  # the steps in order: the float sums are pinned
                acc += beta * counterfactual_credit(share[e : e + 1].double(), action[None], dc[e : e + 1])[0]
            return acc
        r = beta * dc.gather(2, taken.to(dc.device)[..., None])[..., 0]  # [E, R] the reward of the action taken
        for e in range(share.shape[0]):
            acc += credit(share[e : e + 1].double(), r[e : e + 1])[0]
        return acc

    def update(self, learner: LearnerState, dw: torch.Tensor, acted: torch.Tensor,
               keep: torch.Tensor | None) -> LearnerState:
        """Strengths ``+= dw``, ages of the pools with a running robot, death at ``w_min`` (dense genes;
        covering genes are held at ``w_min``), the vote weights and the zones."""
        lc, pool, st = self.cfg, learner.pool, learner.stats
        G = st.G
        alive = joint(pool)[2]
        age = st.age + (alive & acted[:, None]).to(torch.int64)
        pool, strength = apply_death(pool, st.dense("strength") + dw[:, :G].to(torch.float32), lc.w_min, keep)
        pool = replace(pool, weight=strength)
        if pool.keyed is not None:
            kg = pool.keyed
            wk = st.keyed("strength") + dw[:, G:].to(torch.float32)
            wk = torch.where(kg.alive, wk.clamp(min=lc.w_min), wk)
            pool = replace(pool, keyed=replace(kg, weight=wk))
            strength = torch.cat([strength, wk], 1)
        return self.zones(LearnerState(pool, replace(st, strength=strength, age=age), learner.ledger), keep)

    # ------------------------------------------------------------------------------------- the GA
    def parent_weight(self, learner: LearnerState, p: int) -> torch.Tensor:
        return learner.stats.dense("strength")[p]

    def free_slots(self, learner: LearnerState, p: int, k: int) -> torch.Tensor:
        """Dead slots first, then the weakest incubating genes (ties: the lower slot)."""
        pool = learner.pool
        dead = torch.nonzero(~pool.alive[p]).flatten()
        if len(dead) >= k:
            return dead[:k]
        inc = torch.nonzero(pool.alive[p] & ~pool.active[p]).flatten()
        inc = inc[torch.argsort(learner.stats.dense("strength")[p, inc], stable=True)]
        return torch.cat([dead, inc])[:k]

    def newborn(self, learner: LearnerState, slots: torch.Tensor) -> LearnerState:
        """Children start at strength (and vote weight) ``w0``, age 0."""
        pool, st = learner.pool, learner.stats
        w0 = self.cfg.w0
        joint_slots = torch.cat([slots, torch.zeros(slots.shape[0], st.K, dtype=torch.bool, device=slots.device)], 1)
        pool = replace(pool, weight=torch.where(slots, torch.full_like(pool.weight, w0), pool.weight))
        return learner.replace(pool=pool, stats=st.born(joint_slots, w0))


__all__ = ["StrengthRule", "apply_death", "select_zones"]
