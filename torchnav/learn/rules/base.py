"""The interface of a learning rule: how the outcome of a step becomes credit, statistics and vote
weights, and which genes the genetic algorithm breeds from and replaces.

A rule is a class with the methods of :class:`LearningRule`, registered by name in
:data:`torchnav.learn.rules.RULES` and chosen by ``[learn] rule`` in a run file. The learning episode
(:mod:`torchnav.learn.episode`) and the trainer call only these methods, so a new rule touches its own
module, the registry and its tests (docs/design.md, "Add a learning rule", walks through one).

What a rule sees, per step of a batch of ``B = P * R`` robots (pool-major):

* :meth:`shares`: each gene's part in the step just decided (``[P, R, S]``, ``S = G + K`` joint slots);
* :meth:`payoff`: a pool's weight change from the steps a potential settles now, given their shares and
  each action's potential-based reward ``dC [E, R, 3]`` (:mod:`torchnav.learn.potentials`);
* :meth:`update`: the new statistics, vote weights, deaths and active zone after the step.

and once per generation, for the genetic operators (:func:`torchnav.learn.genetic.evolve`):
:meth:`parent_weight` (selection), :meth:`free_slots` (replacement) and :meth:`newborn` (the children's
statistics and vote weight). Tested in tests/learn/test_rules.py.
"""

from __future__ import annotations

from typing import ClassVar

import torch

from torchnav.learn.state import GeneStats, LearnerState
from torchnav.policy.genes import GenePool


class LearningRule:
    """Base class of the learning rules. ``cfg`` is the run's ``[learn]`` table (a
    :class:`~torchnav.learn.config.LearnConfig`, which names the rule and so is not imported here);
    ``keep [P, G] bool`` (or None) marks the seed genes that never die (``LearnConfig.keep_seeds``)."""

    name: ClassVar[str] = ""
    #: False for a rule that learns from samples (``learn_each``, the accuracy rule's) rather than in
    #: learning episodes; the trainer dispatches on it
    learns_in_episodes: ClassVar[bool] = True

    def __init__(self, cfg):
        self.cfg = cfg

    # ------------------------------------------------------------------------------- statistics
    def init_stats(self, pool: GenePool, age: torch.Tensor | int = 0) -> GeneStats:
        """Statistics for a pool that starts learning (seeded by the trainer, read from a file, or made by
        hand): by default its vote weights as strengths and ``age`` on the live slots."""
        return GeneStats.of_pool(pool, age)

    def zones(self, learner: LearnerState, keep: torch.Tensor | None) -> LearnerState:
        """The active zone of the learner's pool (which genes act), from its statistics."""
        raise NotImplementedError

    # ---------------------------------------------------------------------------------- a step
    def shares(self, c: torch.Tensor, info, pool: GenePool, taken: torch.Tensor) -> torch.Tensor:
        """``[P, R, S]`` each gene's share of the step decided with conditions ``c [P, R, S]``, the fusion
        rule's extra output ``info`` and the actions ``taken [P, R]``."""
        raise NotImplementedError

    def payoff(self, share: torch.Tensor, dc: torch.Tensor, taken: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``[S] float64`` one pool's change from the ``E`` steps settled now, in order: ``share [E, R, S]``,
        ``dc [E, R, 3] float64`` each action's reward, ``taken [E, R]``, ``action [S]`` the genes' actions."""
        raise NotImplementedError

    def update(self, learner: LearnerState, dw: torch.Tensor, acted: torch.Tensor,
               keep: torch.Tensor | None) -> LearnerState:
        """The learner after a step: ``dw [P, S] float64`` the pools' payoffs, ``acted [P] bool`` the pools
        that had a running robot."""
        raise NotImplementedError

    # ------------------------------------------------------------------------------------- the GA
    def parent_weight(self, learner: LearnerState, p: int) -> torch.Tensor:
        """``[G]`` pool ``p``'s dense genes' propensity to be drawn as parents (alive ones, >= 0)."""
        raise NotImplementedError

    def free_slots(self, learner: LearnerState, p: int, k: int) -> torch.Tensor:
        """Up to ``k`` dense slots of pool ``p`` for children, in the order they are filled."""
        raise NotImplementedError

    def newborn(self, learner: LearnerState, slots: torch.Tensor) -> LearnerState:
        """The learner with new dense genes in ``slots [P, G] bool`` (their alpha and action already in the
        pool): their statistics and vote weight."""
        raise NotImplementedError


__all__ = ["LearningRule"]
