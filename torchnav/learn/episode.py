"""One learning episode: every robot of a batch runs its pool's policy to the end while the pool learns.

The order of one step is the loop of :func:`learning_episode`. Each phase is a method of
:class:`LearningEpisode` that takes and returns records: the learner (:class:`LearnerState`: the pool,
its statistics and the covering ledger), :class:`Decision`, :class:`Successors`; the episode itself
keeps only what outlives a step and is not learned (the rollout, the potentials' delay lines, counts):

1. **decide**: observe, evaluate every gene's condition, fuse them into each robot's action;
2. **guard cycles** (covering learner): a robot back at a state with its memory unchanged since the
   last visit would repeat itself forever, so its episode ends there as a failure;
3. **successors**: the states forward, left and right lead to (and the true field there, for a
   potential that needs it);
4. **cover now** (supervised pools): where the action about to be taken wastes steps on the true map,
   add a covering gene for the best action and decide again;
5. **credit shares**: which genes the step pays, and how much of it each (the learning rule);
6. **advance**: the world moves; an episode that ran longer than its domain's best accepted one stops;
7. **settle**: the potentials hand over the steps that are due (supervised: this one; classical: this
   one on the memory map; retrospective: the step ``M`` steps back) and the rule turns them into each
   gene's payoff; where a settled step had regret in hindsight, the covering learner proposes a chain of
   genes, tested after the episode;
8. **update genes**: the learning rule's update (strengths, ages, death, vote weights, the active zone).

What is learned and how is the rule's (:mod:`torchnav.learn.rules`, ``[learn] rule``); what a step is
worth is the potential's (:mod:`torchnav.learn.potentials`). A batch holds ``B = P * R`` robots,
pool-major (robots ``p*R .. p*R + R - 1`` run pool ``p``; the glossary is in :mod:`torchnav`).
docs/model.md, sections 6 and 6b, gives the rules. Tested in tests/learn/test_train.py,
tests/learn/test_covering.py and the pinned histories (tests/learn/test_pinned.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from torchnav.learn.config import TrainConfig
from torchnav.learn.covering import CoverLedger, Proposal, add_covers, frozen_zone, hindsight_chain, proposable_in
from torchnav.learn.credit import field_at, field_at3, regret_and_best
from torchnav.learn.potentials import POTENTIALS, SettleStep
from torchnav.learn.rules import LearningRule, make_rule
from torchnav.learn.state import GeneStats, LearnerState
from torchnav.policy.genes import GenePool, joint, seed_slots
from torchnav.policy.guard import LoopGuard
from torchnav.policy.rollout import Rollout
from torchnav.world.env import World, next_states


# ------------------------------------------------------------------------------------------- records
@dataclass
class EpisodeStats:
    """Per-pool counts of a learning episode (or of a generation, :meth:`add`), all ``[P]``:
    ``credit_pos``, ``credit_neg`` float64 (the credit handed out, by sign), ``deviations`` int64 (steps on
    which the pool's action differed from pi_0's), ``covered`` (covering genes added), ``cover_skipped``
    (skipped for want of a slot), ``cover_looped`` (robots stopped by the cycle guard), ``cover_accepted``,
    ``cover_rejected`` (covering genes that passed or failed the length test; the trainer's)."""

    credit_pos: torch.Tensor
    credit_neg: torch.Tensor
    deviations: torch.Tensor
    covered: torch.Tensor
    cover_skipped: torch.Tensor
    cover_looped: torch.Tensor
    cover_accepted: torch.Tensor
    cover_rejected: torch.Tensor

    @classmethod
    def zeros(cls, P: int, device="cpu") -> "EpisodeStats":
        """All zero: the credit and deviation totals on ``device`` (where the pool is), the covering
        counts on the CPU (they are added to from Python)."""
        on = lambda dtype, dev: torch.zeros(P, dtype=dtype, device=dev)  # noqa: E731
        return cls(on(torch.float64, device), on(torch.float64, device), on(torch.int64, device),
                   *(on(torch.int64, "cpu") for _ in range(5)))

    def add(self, other: "EpisodeStats") -> None:
        for name in self.__dataclass_fields__:
            getattr(self, name).add_(getattr(other, name).to(getattr(self, name).device))


@dataclass(frozen=True)
class Decision:
    """One step's decision for every robot: ``obs`` (the observation), ``c [P, R, G + K]`` the genes'
    conditions, ``actions [B]``, ``info`` (the fusion rule's extra output), ``running [B] bool`` (robots
    whose episode had not ended), the state ``pos [B, 2]``, ``heading [B]`` it was taken in, and
    ``codes [B]`` (state codes, where some pool covers; else None)."""

    obs: object
    c: torch.Tensor
    actions: torch.Tensor
    info: object
    running: torch.Tensor
    pos: torch.Tensor
    heading: torch.Tensor
    codes: torch.Tensor | None


@dataclass(frozen=True)
class Successors:
    """Where each action leads on the true map: ``pos [B, 3, 2]``, ``heading [B, 3]`` (forward, left,
    right), ``blocked [B] bool`` (forward stays put); ``rho [B]``, ``rho3 [B, 3]`` the true distance at the
    state and its successors (where a pool is supervised; else None)."""

    pos: torch.Tensor
    heading: torch.Tensor
    blocked: torch.Tensor
    rho: torch.Tensor | None
    rho3: torch.Tensor | None


@dataclass(frozen=True)
class EpisodeResult:
    """What :func:`learning_episode` returns: the ``learner`` after the episode (:class:`LearnerState`;
    ``pool``, ``gene_stats`` and ``ledger`` are its parts), the final ``state``, ``stats``
    (:class:`EpisodeStats`), ``proposals`` (the covering genes proposed by classical and retrospective
    pools, to be added once the episode's length test passed), ``steps`` (batch steps) and ``path0``
    (each pool's first robot's path, ``[(row, col, heading), ...]``)."""

    learner: LearnerState
    state: object
    stats: EpisodeStats
    proposals: list[Proposal]
    steps: int
    path0: list

    @property
    def pool(self) -> GenePool:
        return self.learner.pool

    @property
    def gene_stats(self) -> GeneStats:
        return self.learner.stats

    @property
    def ledger(self) -> CoverLedger | None:
        return self.learner.ledger


# --------------------------------------------------------------------------------------------- seeds
def seed_mask(cfg: TrainConfig, device="cpu", G: int | None = None) -> torch.Tensor:
    """``[P, G] bool`` the slots of the seed genes of the run's pools (:func:`~torchnav.policy.genes.seed_slots`:
    the naive seeds of every pool that is seeded, the learned-planner seeds of every pool with ``seed_prior``)."""
    G = cfg.learn.capacity if G is None else G
    return seed_slots(G, [p.seed_naive for p in cfg.pools], [p.seed_prior for p in cfg.pools], device)


def learner_of(pool: GenePool, rule: LearningRule, ledger: CoverLedger | None = None, age=0) -> LearnerState:
    """A learner for ``pool`` (a pool fresh from a file, a test or a notebook): the rule's statistics
    for it (``age``: ``[P, G + K]`` or one number, on the live slots) and the ledger (an empty one for a
    keyed pool without one)."""
    if pool.keyed is not None and ledger is None:
        ledger = CoverLedger.empty(pool.shape[0], pool.K, pool.device)
    return LearnerState(pool, rule.init_stats(pool, age), ledger)


# ---------------------------------------------------------------------------------------- the episode
def learning_episode(world: World, pset, learner: LearnerState | GenePool, cfg: TrainConfig, generation: int,
                     domains: torch.Tensor | None = None, max_len: torch.Tensor | None = None,
                     views: torch.Tensor | None = None) -> EpisodeResult:
    """One learning episode for every robot of ``world`` (``B = P * R``, pool-major), learning by the
    rule of ``cfg.learn.rule``.

    ``learner``: the :class:`LearnerState` to learn from (a bare :class:`GenePool` is taken as
    :func:`learner_of` gives it: statistics from its weights, age 0). ``domains [R] int64``: the
    training-domain index of each of a pool's robots (default ``0 .. R-1``), recorded with the covering
    proposals. ``max_len [B] float64`` (optional): a robot still running after this many steps stops
    there as a failure (the trainer passes each domain's best accepted length: a longer test episode can
    no longer pass). ``views [B, H, W] int64`` (optional): the world's
    :func:`~torchnav.policy.keys.view_hash_map`, for a caller that runs many episodes on one world.
    """
    episode = LearningEpisode(world, pset, learner, cfg, generation, domains, max_len, views)
    learner = episode.start
    while not episode.finished():
        step = episode.decide(learner)
        episode.guard_cycles(step)
        succ = episode.successors(step)
        learner, step = episode.cover_now(learner, step, succ)
        learner, shares = episode.credit_shares(learner, step)
        episode.advance(step)
        dw = episode.settle(learner, step, succ, shares)
        learner = episode.update_genes(learner, dw, step)
    return episode.result(learner)


class LearningEpisode:
    """The phases of one learning episode (see the module docstring) and what outlives a step without
    being learned. Built by :func:`learning_episode`; ``start`` is the learner it begins with (its zones
    set).

    Attributes: ``rule`` (:class:`~torchnav.learn.rules.LearningRule`), ``potentials`` (one
    :class:`~torchnav.learn.potentials.Potential` per pool), ``covers [P] bool`` (pools whose covering
    learner runs), ``buffers {p: StepBuffer}`` (the delay lines of memory-map potentials), ``rollout``,
    ``keep [P, G] bool`` (the seed genes that never die, or None), ``stats`` (:class:`EpisodeStats`),
    ``proposals`` (covering proposals made in hindsight) and ``steps``."""

    def __init__(self, world: World, pset, learner: LearnerState | GenePool, cfg: TrainConfig, generation: int,
                 domains: torch.Tensor | None = None, max_len: torch.Tensor | None = None,
                 views: torch.Tensor | None = None):
        self.world, self.pset, self.cfg, self.generation = world, pset, cfg, generation
        self.max_len = max_len
        lc = cfg.learn
        self.rule = make_rule(lc)
        if isinstance(learner, GenePool):
            learner = learner_of(learner, self.rule)
        pool = learner.pool
        dev = pool.device
        P, G, _ = pool.shape
        self.P, self.G = P, G
        self.keep = seed_mask(cfg, dev, G) if lc.keep_seeds else None
        if pool.keyed is not None and learner.ledger is None:  # a keyed pool fresh from a file or a test
            learner = learner.replace(ledger=CoverLedger.empty(P, pool.K, dev))
        self.start = self.rule.zones(learner, self.keep)
        self.rollout = Rollout(world, pset, self.start.pool, lc.fusion, views=views, guard=lc.loop_guard)
        self.R = R = self.rollout.R
        self.potentials = [POTENTIALS[s.potential] for s in cfg.pools]
        self.covers = [lc.covers(s.potential) and pool.keyed is not None for s in cfg.pools]
        self.buffers = {p: b for p, s in enumerate(cfg.pools)
                        if (b := self.potentials[p].buffer(s.delay(generation))) is not None}
        self.true_field = any(pt.true_field for pt in self.potentials)
        self.stats = EpisodeStats.zeros(P, dev)
        self.proposals: list[Proposal] = []
        self.n_proposed = torch.zeros(P * R, dtype=torch.int64)  # proposals per robot this episode
        self.domain_of = torch.arange(R) if domains is None else domains.cpu()
        self.first = torch.arange(P, device=dev) * R  # each pool's first robot: its path is kept for the figures
        state = self.rollout.state
        self.path0 = [torch.cat([state.pos[self.first], state.heading[self.first, None]], 1)]
        # the covering learner's cycle guard: a repeated state with unchanged memory fails the episode
        self.cycles = LoopGuard(*world.occupied.shape, dev) if pool.keyed is not None else None
        self._looped = None
        self.steps = 0

    # ------------------------------------------------------------------------------------ phases
    def finished(self) -> bool:
        return bool(self.rollout.state.done.all())

    def decide(self, learner: LearnerState, obs=None) -> Decision:
        """Phase 1: every robot's action under the learner's pool (``obs``: reuse this observation)."""
        if self.rollout.pool is not learner.pool:
            self.rollout.set_pool(learner.pool)
        state = self.rollout.state
        obs, c, actions, info = self.rollout.decide(obs)
        codes = self.rollout.codes() if any(self.covers) else None
        return Decision(obs, c, actions, info, ~state.done, state.pos, state.heading, codes)

    def guard_cycles(self, step: Decision) -> None:
        """Phase 2: robots back at a state with unchanged memory will fail at the end of this step."""
        if self.cycles is None:
            return
        state = self.rollout.state
        looped = self.cycles.check(state)
        self.cycles.mark(state)
        if bool(looped.any()):
            self._looped = looped
        self.stats.cover_looped += looped.view(self.P, self.R).sum(-1).cpu()

    def successors(self, step: Decision) -> Successors:
        """Phase 3: the successors of forward, left and right, and the true field there if needed."""
        pos3, head3 = next_states(self.world, step.pos, step.heading)
        rho = rho3 = None
        if self.true_field:
            rho = field_at(self.world.true_dist, step.pos, step.heading)
            rho3 = field_at3(self.world.true_dist, pos3, head3)
        return Successors(pos3, head3, (pos3[:, 0] == step.pos).all(-1), rho, rho3)

    def cover_now(self, learner: LearnerState, step: Decision, succ: Successors) -> tuple[LearnerState, Decision]:
        """Phase 4: a supervised covering pool covers every state where the action about to be taken has
        regret on the true map; with new genes the step is decided again (same observation)."""
        added = 0
        for p, pot in enumerate(self.potentials):
            if not (pot.covers_now and self.covers[p]):
                continue
            sl = self.pool_slice(p)
            regret, best = regret_and_best(succ.rho3[sl])
            taken = step.actions[sl].to(regret.device)
            bad = step.running[sl].to(regret.device) & (regret.gather(1, taken[:, None])[:, 0] > 0)
            robots = torch.nonzero(bad).flatten()
            proposals = self._proposals(learner, p, robots + p * self.R, step.codes[sl][robots], best[robots],
                                        limited=False)
            if proposals:
                learner, n, full = add_covers(learner, self.cfg.learn.cover, proposals, test_gen=self.generation,
                                              min_idle=self.steps + 1)
                self.stats.covered[p] += n
                self.stats.cover_skipped[p] += full
                added += n
        if not added:
            return learner, step
        return learner, self.decide(learner, step.obs)

    def credit_shares(self, learner: LearnerState, step: Decision) -> tuple[LearnerState, torch.Tensor]:
        """Phase 5: ``[P, R, G + K]`` each gene's share of the step's reward (the rule's); also counts
        deviations from pi_0 and, in the ledger, the keyed genes that voted for the action taken."""
        P, R, pool = self.P, self.R, learner.pool
        dev = pool.device
        taken = step.actions.view(P, R)
        shares = self.rule.shares(step.c, step.info, pool, taken)
        running = step.running.to(step.actions.device)
        self.stats.deviations += ((step.actions != step.obs.naive.to(step.actions.device)) & running).view(P, R).sum(-1).to(dev)
        if pool.keyed is not None:
            kg, ledger = pool.keyed, learner.ledger
            voted = (step.c[..., self.G:] > 0) & (kg.action[:, None, :] == taken[..., None]) & kg.alive[:, None, :] \
                & step.running.view(P, R, 1).to(dev)
            if bool(voted.any()):
                n = voted.sum(1)
                ledger = replace(ledger, hits=ledger.hits + n,
                                 hit_age=torch.where(n > 0, learner.stats.keyed("age"), ledger.hit_age))
                learner = learner.replace(ledger=ledger)
        return learner, shares

    def advance(self, step: Decision) -> None:
        """Phase 6: the world moves; robots that failed a guard (cycle, length cut) stop here."""
        ro = self.rollout
        ro.advance(step.actions)
        fail, self._looped = self._looped, None
        if self.max_len is not None:  # a test that can no longer pass stops here
            over = ~ro.state.done & (ro.state.steps.double() > self.max_len.to(ro.state.steps.device))
            if bool(over.any()):
                fail = over if fail is None else fail | over.to(fail.device)
        if fail is not None and bool(fail.any()):
            ro.stop(fail)
        if self.cycles is not None:
            self.cycles.update(ro.seen)
        self.path0.append(torch.cat([ro.state.pos[self.first], ro.state.heading[self.first, None]], 1))

    def settle(self, learner: LearnerState, step: Decision, succ: Successors, shares: torch.Tensor) -> torch.Tensor:
        """Phase 7: ``[P, G + K] float64`` every gene's payoff from the steps settled now (each pool's
        potential hands over its due steps, the rule pays them)."""
        P, dev = self.P, learner.pool.device
        taken = step.actions.view(P, self.R)
        action = joint(learner.pool)[1]  # [P, G + K] the genes' own actions
        dw = torch.zeros(P, shares.shape[-1], dtype=torch.float64, device=dev)
        for p, pot in enumerate(self.potentials):
            due = pot.settle(self, learner, p, step, succ, shares[p], taken[p])
            if due is not None:  # (share [E, R, G + K], dC [E, R, 3], taken [E, R]): the E steps due, in order
                dw[p] = self.rule.payoff(*due, action[p])
        self.stats.credit_pos += dw.clamp(min=0).sum(-1)
        self.stats.credit_neg += dw.clamp(max=0).sum(-1)
        return dw

    def update_genes(self, learner: LearnerState, dw: torch.Tensor, step: Decision) -> LearnerState:
        """Phase 8: the rule's update of the pools that had a running robot (``dw [P, G + K]``)."""
        acted = step.running.view(self.P, self.R).any(-1)
        learner = self.rule.update(learner, dw, acted, self.keep)
        self.rollout.set_pool(learner.pool)
        self.steps += 1
        return learner

    def result(self, learner: LearnerState) -> EpisodeResult:
        """The episode's outcome; the keyed zone is the frozen pool's (the genes that passed their test)."""
        pool = learner.pool
        if pool.keyed is not None:
            pool = replace(pool, keyed=replace(pool.keyed, active=frozen_zone(pool.keyed, learner.ledger)))
        paths = torch.stack(self.path0, 1).cpu()  # [P, T + 1, 3]
        n0 = self.rollout.state.steps[self.first].cpu()
        path0 = [paths[p, : int(n0[p]) + 1].tolist() for p in range(self.P)]
        return EpisodeResult(learner.replace(pool=pool), self.rollout.state, self.stats, self.proposals, self.steps, path0)

    # ----------------------------------------------------------------------------------- helpers
    def pool_slice(self, p: int) -> slice:
        """Pool ``p``'s robots in the batch."""
        return slice(p * self.R, (p + 1) * self.R)

    def propose_in_hindsight(self, learner: LearnerState, p: int, pos, heading, r3, taken, valid, codes, lower: torch.Tensor) -> None:
        """Record proposals (chains along the settle-time field) where a settled step's action wasted
        ``cover.min_regret`` steps or more in hindsight. The ``E`` settled steps of the pool's ``R``
        robots come entry-major: ``pos [E * R, 2]``, ``heading, taken, codes [E * R]``, ``valid [E * R]
        bool``, ``r3 [E * R, 3]`` the field at their successors, ``lower [R, H, W, 4]`` the pool's
        settle-time field; proposals are made entry by entry, robots in order."""
        cover, R, ro = self.cfg.learn.cover, self.R, self.rollout
        regret, best = regret_and_best(r3)
        bad = valid.to(regret.device) & (regret.gather(1, taken.to(regret.device)[:, None])[:, 0] >= cover.min_regret)
        by_entry: dict[int, list[int]] = {}
        for i in torch.nonzero(bad).flatten().tolist():
            by_entry.setdefault(i // R, []).append(i)
        for e, rows in by_entry.items():
            chains = {}
            for i in rows if cover.chain > 1 else ():
                b = p * R + i % R
                if cover.per_episode and int(self.n_proposed[b]) >= cover.per_episode:
                    continue
                chains[b] = hindsight_chain(self.world.offsets.cpu(), self.world.goal[b].tolist(),
                                            ro.state.memory[b].cpu(), lower[i % R], int(ro.fingerprint[b]),
                                            pos[i].tolist(), int(heading[i]), int(best[i]), cover.chain)
            rows = torch.tensor(rows, dtype=torch.int64, device=best.device)
            self.proposals += self._proposals(learner, p, rows - e * R + p * R, codes[rows.to(codes.device)], best[rows],
                                              limited=True, chains=chains)

    def _proposals(self, learner: LearnerState, p: int, robots, codes, best, limited: bool, chains=None) -> list[Proposal]:
        """New proposals (not tabu, key not covered or proposed yet) for ``robots`` (batch indices) of pool
        ``p``; at most ``cover.per_episode`` per robot and episode where ``limited``. ``chains {robot:
        [(code, action), ...]}``: the rest of each robot's proposal (taken whole or not at all)."""
        limit = self.cfg.learn.cover.per_episode
        seen = {(x.pool, x.code) for x in self.proposals}
        out = []
        if not len(robots):
            return out
        proposable = proposable_in(learner.pool.keyed, learner.ledger, p)
        for b, code, a in zip(robots.tolist(), codes.tolist(), best.tolist()):
            if limited and limit and int(self.n_proposed[b]) >= limit:
                continue
            items = [(code, a)] + (chains.get(b, []) if chains else [])
            items = [(k, x) for k, x in items
                     if (p, k) not in seen and proposable(k, x)]
            if not items or items[0][0] != code:  # the proposal's own state must be new
                continue
            self.n_proposed[b] += 1
            domain = int(self.domain_of[b % self.R])
            for k, x in items:
                seen.add((p, k))
                out.append(Proposal(p, domain, k, x))
        return out


__all__ = ["Decision", "EpisodeResult", "EpisodeStats", "LearningEpisode", "SettleStep", "Successors",
           "learner_of", "learning_episode", "seed_mask"]
