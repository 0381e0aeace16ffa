"""The potentials, by name: what a step is worth, and when it is settled (docs/model.md, section 6).

A pool's ``potential`` names one of :data:`POTENTIALS`:

* ``supervised``: the true-map distance; a step is settled at once, and a supervised covering pool
  covers a bad action before it is taken (``covers_now``);
* ``classical``: the distance on the robot's memory map (unknown cells free), settled at once;
* ``retrospective``: the same, but the step taken at ``t`` is settled at ``t + M`` on the field of then
  (``M = M0 + dM * generation``, a :class:`~torchnav.learn.credit.StepBuffer`);
* ``forked`` (the accuracy rule's only, with ``supervised``): an action is worth what it costs given what
  follows it, the steps to the goal of a branch of the robot forked at that state with that action and
  driven on by the learned planner on the true floor (:mod:`torchnav.learn.forks`). It is measured on
  samples, not settled within a learning episode.

A potential turns a step into ``(share [E, R, S], dC [E, R, 3], taken [E, R])`` for the ``E`` steps of
one pool's ``R`` robots due now; the learning rule (:mod:`torchnav.learn.rules`) turns that into a
payoff. Tested through the pinned histories (tests/learn/test_pinned.py) and tests/learn/test_credit.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from torchnav.errors import ConfigError
from torchnav.learn.credit import StepBuffer, action_delta_cost, field_at, field_at3



@dataclass(frozen=True)
class SettleStep:
    """A classical or retrospective pool's step waiting to be settled (``[R, ...]``, the pool's robots):
    the state ``pos, heading``, its successors ``pos3 [R, 3, 2], head3 [R, 3]``, ``blocked``, the credit
    ``share [R, S]``, ``taken [R]``, ``valid [R] bool`` (robots that were running), ``codes [R]`` (if the
    pool covers) and ``keys [K]`` (who held each keyed slot then: a slot reused since gets nothing)."""

    pos: torch.Tensor
    heading: torch.Tensor
    pos3: torch.Tensor
    head3: torch.Tensor
    blocked: torch.Tensor
    share: torch.Tensor
    taken: torch.Tensor
    valid: torch.Tensor
    codes: torch.Tensor | None
    keys: torch.Tensor | None


class Potential:
    """A potential. ``true_field``: it needs the true-map distance at each state and its successors
    (:class:`~torchnav.learn.episode.Successors` ``rho, rho3``); ``covers_now``: its covering pools cover
    before the action is taken (else in hindsight, when a step is settled)."""

    name: ClassVar[str] = ""
    true_field: ClassVar[bool] = False
    covers_now: ClassVar[bool] = False

    def buffer(self, delay: int) -> StepBuffer | None:
        """The delay line of a pool with this potential (``delay``: its ``M`` this generation), or None."""
        return None

    def settle(self, ep, learner, p: int, step, succ, share: torch.Tensor, taken: torch.Tensor):
        """Pool ``p``'s steps due now: ``(share [E, R, S], dC [E, R, 3] float64, taken [E, R])`` or None.
        ``ep`` is the :class:`~torchnav.learn.episode.LearningEpisode` that drives the potentials (its
        world, rollout and buffers; not imported here, the episode imports this module), ``learner`` its
        :class:`~torchnav.learn.state.LearnerState`, ``step`` and ``succ`` the step's ``Decision`` and
        ``Successors``; ``share [R, S]`` and ``taken [R]`` are this step's."""
        raise NotImplementedError


class Supervised(Potential):
    name, true_field, covers_now = "supervised", True, True

    def settle(self, ep, learner, p, step, succ, share, taken):
        sl, lc = ep.pool_slice(p), ep.cfg.learn
        dc3 = action_delta_cost(succ.rho[sl], succ.rho3[sl], ep.world.pstar[sl].to(succ.rho3.device), succ.blocked[sl],
                                lc.blocked_cost)
        return share[None], (dc3.to(share.device) * step.running[sl, None])[None], taken[None]


class OnMemory(Potential):
    """The classical (``M = 0``) and retrospective potentials: the distance on the memory map of the time
    a step is settled. Where a settled step had hindsight regret of at least ``cover.min_regret``, a
    covering pool proposes genes (:meth:`~torchnav.learn.episode.LearningEpisode.propose_in_hindsight`)."""

    def __init__(self, name: str):
        self.name = name

    def buffer(self, delay: int) -> StepBuffer:
        return StepBuffer(delay)

    def settle(self, ep, learner, p, step, succ, share, taken):
        """``(share [E, R, S], dC [E, R, 3], taken [E, R])`` for the ``E`` steps due (the one this step
        displaces from the delay line, then those of robots that just finished, oldest first), settled
        together on the memory-map field of now, or None."""
        lc, G, dev = ep.cfg.learn, ep.G, share.device
        ro, sl, kg = ep.rollout, ep.pool_slice(p), learner.pool.keyed
        lower = ro.lower.dist_t[sl]
        entry = SettleStep(step.pos[sl], step.heading[sl], succ.pos[sl], succ.heading[sl], succ.blocked[sl], share,
                           taken, step.running[sl], step.codes[sl] if ep.covers[p] else None,
                           kg.key[p] if kg is not None else None)
        buffer = ep.buffers[p]
        due = buffer.push(entry)
        settled = ([due] if due is not None else []) + buffer.drain(ro.state.done[sl] & step.running[sl])
        if not settled:
            return None
        E, R = len(settled), ep.R
        one = E == 1

        def joined(name):  # the settled steps' field, entry-major: [E * R, ...]
            return getattr(settled[0], name) if one else torch.cat([getattr(en, name) for en in settled])

        pos, heading, valid, taken = joined("pos"), joined("heading"), joined("valid"), joined("taken")
        robots = None if one else torch.arange(R, device=lower.device).repeat(E)
        rho0 = field_at(lower, ep.world.start[sl], ep.world.start_heading[sl])
        r3 = field_at3(lower, joined("pos3"), joined("head3"), robots)
        dc3 = action_delta_cost(field_at(lower, pos, heading, robots), r3, rho0 if one else rho0.repeat(E),
                                joined("blocked"), lc.blocked_cost)
        dc3 = (dc3.to(dev) * valid.to(dev)[:, None]).view(E, R, 3)
        share = joined("share").view(E, R, -1)
        if kg is not None:  # a keyed slot reused since the step was taken: its new gene gets nothing
            keys = settled[0].keys[None] if one else torch.stack([en.keys for en in settled])
            same = torch.cat([torch.ones(E, G, dtype=torch.bool, device=dev), kg.key[p][None] == keys], 1)
            share = share * same[:, None, :].to(share.dtype)
        if ep.covers[p]:
            ep.propose_in_hindsight(learner, p, pos, heading, r3, taken, valid, joined("codes"), lower)
        return share, dc3, taken.view(E, R)


class Forked(Potential):
    """The forked continuation (see the module doc): the accuracy rule's payoff, measured on samples by
    :func:`torchnav.learn.forks.collect`; no learning episode settles it."""

    name, true_field = "forked", True

    def settle(self, ep, learner, p, step, succ, share, taken):
        raise ConfigError("pools.potential", "'forked' is measured on samples by the accuracy rule "
                          "(rule = 'accuracy'), not in a learning episode")


#: name -> potential (the ``potential`` of a ``[[pools]]`` entry)
POTENTIALS: dict[str, Potential] = {
    "supervised": Supervised(),
    "classical": OnMemory("classical"),
    "retrospective": OnMemory("retrospective"),
    "forked": Forked(),
}

#: the potentials a learning episode settles (the strength rule's, and the covering learner's)
IN_EPISODES = ("supervised", "classical", "retrospective")

#: the potentials the accuracy rule's pools may name (its payoffs, :meth:`torchnav.learn.forks.Samples.payoff`)
SAMPLED = ("forked", "supervised")

__all__ = ["Forked", "IN_EPISODES", "OnMemory", "POTENTIALS", "Potential", "SAMPLED", "SettleStep", "Supervised"]
