"""One learning episode: every robot of a batch runs its pool's policy to the end while the pool learns.

The order of one step is the loop of :func:`learning_episode`; each phase is a method of
:class:`LearningEpisode` that takes and returns records (:class:`Decision`, :class:`Successors`,
:class:`SettleStep`, :class:`EpisodeStats`):

1. **decide**: observe, evaluate every gene's condition, fuse them into each robot's action;
2. **guard cycles** (covering learner): a robot back at a state with its memory unchanged since the
   last visit would repeat itself forever, so its episode ends there as a failure;
3. **successors**: the states forward, left and right lead to (and the true field there, for the
   supervised potential);
4. **cover now** (supervised pools): where the action about to be taken wastes steps on the true map,
   add a covering gene for the best action and decide again;
5. **credit shares**: which genes the step pays, and how much of it each;
6. **advance**: the world moves; an episode that ran longer than its domain's best accepted one stops;
7. **settle**: the reward of every step that is due (supervised: this one; classical: this one on the
   memory map; retrospective: the step ``M`` steps back) goes to its genes; where a settled step had
   regret in hindsight, the covering learner proposes a chain of genes, tested after the episode;
8. **update genes**: weights, ages, death at ``w_min``, the active zone.

A batch holds ``B = P * R`` robots, pool-major (robots ``p*R .. p*R + R - 1`` run pool ``p``; the
glossary is in :mod:`torchnav`). docs/model.md, sections 6 and 6b, gives the rules.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch

from torchnav.learn.config import TrainConfig
from torchnav.learn.covering import CoverLedger, Proposal, add_covers, frozen_zone, hindsight_chain, proposable_in
from torchnav.learn.credit import (
    StepBuffer, action_delta_cost, camp_shares, counterfactual_credit, credit, field_at, field_at3, max_shares,
    regret_and_best, vote_shares,
)
from torchnav.learn.genetic import apply_death, select_zones
from torchnav.policy.genes import GenePool, joint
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
class SettleStep:
    """A classical or retrospective pool's step waiting to be settled (``[R, ...]``, the pool's robots):
    the state ``pos, heading``, its successors ``pos3 [R, 3, 2], head3 [R, 3]``, ``blocked``, the credit
    ``share [R, G + K]``, ``taken [R]``, ``valid [R] bool`` (robots that were running), ``codes [R]`` (if the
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


@dataclass(frozen=True)
class EpisodeResult:
    """What :func:`learning_episode` returns: the learned ``pool`` and ``ledger``, the final ``state``,
    ``stats`` (:class:`EpisodeStats`), ``proposals`` (the covering genes proposed by classical and
    retrospective pools, to be added once the episode's length test passed), ``steps`` (batch steps) and
    ``path0`` (each pool's first robot's path, ``[(row, col, heading), ...]``)."""

    pool: GenePool
    ledger: CoverLedger | None
    state: object
    stats: EpisodeStats
    proposals: list[Proposal]
    steps: int
    path0: list


# --------------------------------------------------------------------------------------------- zones
def seed_mask(cfg: TrainConfig, device="cpu", G: int | None = None) -> torch.Tensor:
    """``[P, G] bool`` the slots of the seed genes: slots 0..2 (the naive seeds) of every pool that is
    seeded, and 3..5 (the learned-planner seeds) of every pool with ``seed_prior``."""
    P, G = len(cfg.pools), (cfg.learn.capacity if G is None else G)
    m = torch.zeros(P, G, dtype=torch.bool, device=device)
    m[:, :3] = torch.tensor([p.seed_naive for p in cfg.pools], device=device)[:, None]
    if any(p.seed_prior for p in cfg.pools):
        m[:, 3:6] = torch.tensor([p.seed_prior for p in cfg.pools], device=device)[:, None]
    return m


def with_zones(pool: GenePool, active_size: int, min_life: int, keep: torch.Tensor | None) -> GenePool:
    """The zones after a change of weights: the dense genes' active zone (:func:`select_zones`); every
    live keyed gene acts (covering genes are born mature and sit outside ``N``)."""
    pool = replace(pool, active=select_zones(pool.weight, pool.age, pool.alive, active_size, min_life, keep))
    if pool.keyed is not None:
        pool = replace(pool, keyed=replace(pool.keyed, active=pool.keyed.alive.clone()))
    return pool


# ---------------------------------------------------------------------------------------- the episode
def learning_episode(world: World, pset, pool: GenePool, ledger: CoverLedger | None, cfg: TrainConfig, generation: int,
                     domains: torch.Tensor | None = None, max_len: torch.Tensor | None = None,
                     views: torch.Tensor | None = None) -> EpisodeResult:
    """One learning episode for every robot of ``world`` (``B = P * R``, pool-major).

    ``domains [R] int64``: the training-domain index of each of a pool's robots (default ``0 .. R-1``),
    recorded with the covering proposals. ``max_len [B] float64`` (optional): a robot still running after
    this many steps stops there as a failure (the trainer passes each domain's best accepted length: a
    longer test episode can no longer pass). ``views [B, H, W] int64`` (optional): the world's
    :func:`~torchnav.policy.keys.view_hash_map`, for a caller that runs many episodes on one world.
    """
    episode = LearningEpisode(world, pset, pool, ledger, cfg, generation, domains, max_len, views)
    while not episode.finished():
        step = episode.decide()
        episode.guard_cycles(step)
        succ = episode.successors(step)
        step = episode.cover_now(step, succ)
        shares = episode.credit_shares(step)
        episode.advance(step)
        dw = episode.settle(step, succ, shares)
        episode.update_genes(dw, step)
    return episode.result()


@dataclass
class LearningEpisode:
    """The state of one learning episode between its steps, and its phases (see the module docstring).
    Built by :func:`learning_episode`; the fields after ``views`` are its working state."""

    world: World
    pset: object
    pool: GenePool
    ledger: CoverLedger | None
    cfg: TrainConfig
    generation: int
    domains: torch.Tensor | None = None
    max_len: torch.Tensor | None = None
    views: torch.Tensor | None = None
    steps: int = field(default=0, init=False)

    def __post_init__(self):
        lc, dev = self.cfg.learn, self.pool.device
        P, G, _ = self.pool.shape
        self.P, self.G = P, G
        self.keep = seed_mask(self.cfg, dev, G) if lc.keep_seeds else None
        self.pool = self._zoned(self.pool)
        if self.pool.keyed is not None and self.ledger is None:  # a keyed pool fresh from a file or a test
            self.ledger = CoverLedger.empty(P, self.pool.K, dev)
        self.rollout = Rollout(self.world, self.pset, self.pool, lc.fusion, views=self.views, guard=lc.loop_guard)
        R = self.R = self.rollout.R
        self.potentials = [s.potential for s in self.cfg.pools]
        self.covers = [lc.covers(pot) and self.pool.keyed is not None for pot in self.potentials]
        self.buffers = {p: StepBuffer(s.delay(self.generation)) for p, s in enumerate(self.cfg.pools)
                        if s.potential != "supervised"}
        self.stats = EpisodeStats.zeros(P, dev)
        self.proposals: list[Proposal] = []
        self.n_proposed = torch.zeros(P * R, dtype=torch.int64)  # proposals per robot this episode
        self.domain_of = torch.arange(R) if self.domains is None else self.domains.cpu()
        self.first = torch.arange(P, device=dev) * R  # each pool's first robot: its path is kept for the figures
        state = self.rollout.state
        self.path0 = [torch.cat([state.pos[self.first], state.heading[self.first, None]], 1)]
        self.cycles = CycleGuard(self.world, dev) if self.pool.keyed is not None else None

    # ------------------------------------------------------------------------------------ phases
    def finished(self) -> bool:
        return bool(self.rollout.state.done.all())

    def decide(self, obs=None) -> Decision:
        """Phase 1: every robot's action under the current pool (``obs``: reuse this observation)."""
        state = self.rollout.state
        obs, c, actions, info = self.rollout.decide(obs)
        codes = self.rollout.codes() if any(self.covers) else None
        return Decision(obs, c, actions, info, ~state.done, state.pos, state.heading, codes)

    def guard_cycles(self, step: Decision) -> None:
        """Phase 2: robots back at a state with unchanged memory will fail at the end of this step."""
        if self.cycles is not None:
            looped = self.cycles.check(step, self.rollout.state.steps)
            self.stats.cover_looped += looped.view(self.P, self.R).sum(-1).cpu()

    def successors(self, step: Decision) -> Successors:
        """Phase 3: the successors of forward, left and right, and the true field there if needed."""
        pos3, head3 = next_states(self.world, step.pos, step.heading)
        rho = rho3 = None
        if "supervised" in self.potentials:
            rho = field_at(self.world.true_dist, step.pos, step.heading)
            rho3 = field_at3(self.world.true_dist, pos3, head3)
        return Successors(pos3, head3, (pos3[:, 0] == step.pos).all(-1), rho, rho3)

    def cover_now(self, step: Decision, succ: Successors) -> Decision:
        """Phase 4: a supervised pool covers every state where the action about to be taken has regret
        on the true map; with new genes the step is decided again (same observation)."""
        added = 0
        for p, pot in enumerate(self.potentials):
            if pot != "supervised" or not self.covers[p]:
                continue
            sl = self._slice(p)
            regret, best = regret_and_best(succ.rho3[sl])
            taken = step.actions[sl].to(regret.device)
            bad = step.running[sl].to(regret.device) & (regret.gather(1, taken[:, None])[:, 0] > 0)
            robots = torch.nonzero(bad).flatten()
            proposals = self._proposals(p, robots + p * self.R, step.codes[sl][robots], best[robots], limited=False)
            if proposals:
                keyed, ledger, n, full = add_covers(self.pool.keyed, self.ledger, self.cfg.learn.cover, proposals,
                                                    test_gen=self.generation, min_idle=self.steps + 1)
                self.pool, self.ledger = replace(self.pool, keyed=keyed), ledger
                self.stats.covered[p] += n
                self.stats.cover_skipped[p] += full
                added += n
        if not added:
            return step
        self.rollout.set_pool(self.pool)
        return self.decide(step.obs)

    def credit_shares(self, step: Decision) -> torch.Tensor:
        """Phase 5: ``[P, R, G + K]`` each gene's share of the step's reward (the credit rule); also
        counts deviations from pi_0 and the keyed genes that voted for the action taken."""
        lc, P, R, dev = self.cfg.learn, self.P, self.R, self.pool.device
        taken = step.actions.view(P, R)
        _, action_all, alive_all, _ = joint(self.pool)
        if lc.credit == "counterfactual":
            shares = camp_shares(step.c, action_all, alive_all)
        elif lc.fusion == "vote":
            shares = vote_shares(step.c, action_all, alive_all, taken)
        else:
            shares = max_shares(step.info, action_all.shape[1])
        running = step.running.to(step.actions.device)
        self.stats.deviations += ((step.actions != step.obs.naive.to(step.actions.device)) & running).view(P, R).sum(-1).to(dev)
        if self.pool.keyed is not None:
            kg = self.pool.keyed
            voted = (step.c[..., self.G:] > 0) & (kg.action[:, None, :] == taken[..., None]) & kg.alive[:, None, :] \
                & step.running.view(P, R, 1).to(dev)
            if bool(voted.any()):
                n = voted.sum(1)
                self.ledger = replace(self.ledger, hits=self.ledger.hits + n,
                                      hit_age=torch.where(n > 0, kg.age, self.ledger.hit_age))
        return shares

    def advance(self, step: Decision) -> None:
        """Phase 6: the world moves; robots that failed a guard (cycle, length cut) stop here."""
        ro = self.rollout
        ro.advance(step.actions)
        fail = self.cycles.take_failures() if self.cycles is not None else None
        if self.max_len is not None:  # a test that can no longer pass stops here
            over = ~ro.state.done & (ro.state.steps.double() > self.max_len.to(ro.state.steps.device))
            if bool(over.any()):
                fail = over if fail is None else fail | over.to(fail.device)
        if fail is not None and bool(fail.any()):
            ro.stop(fail)
        if self.cycles is not None:
            self.cycles.note_memory(ro.seen, ro.state.steps)
        self.path0.append(torch.cat([ro.state.pos[self.first], ro.state.heading[self.first, None]], 1))

    def settle(self, step: Decision, succ: Successors, shares: torch.Tensor) -> torch.Tensor:
        """Phase 7: ``[P, G + K] float64`` the weight change of every gene from the steps settled now."""
        lc, P, dev = self.cfg.learn, self.P, self.pool.device
        taken = step.actions.view(P, self.R)
        action_all = joint(self.pool)[1] if lc.credit == "counterfactual" else None  # the genes' own actions
        dw = torch.zeros(P, shares.shape[-1], dtype=torch.float64, device=dev)
        for p, pot in enumerate(self.potentials):
            sl = self._slice(p)
            if pot == "supervised":
                dc3 = action_delta_cost(succ.rho[sl], succ.rho3[sl], self.world.pstar[sl].to(succ.rho3.device),
                                        succ.blocked[sl], lc.blocked_cost)
                due = (shares[p][None], (dc3.to(dev) * step.running[sl, None])[None], taken[p][None])
            else:
                due = self._settle_memory(p, step, succ, shares[p], taken[p])
            if due is None:
                continue
            share, dc3, tk = due  # [E, R, G + K], [E, R, 3], [E, R]: the E steps due, paid in this order
            acc = dw[p]
            if lc.credit == "counterfactual":
                for e in range(share.shape[0]):
                    acc += lc.beta * counterfactual_credit(share[e : e + 1].double(), action_all[p : p + 1], dc3[e : e + 1])[0]
            else:
                r = lc.beta * dc3.gather(2, tk.to(dc3.device)[..., None])[..., 0]  # [E, R]
                for e in range(share.shape[0]):
                    acc += credit(share[e : e + 1].double(), r[e : e + 1])[0]
        self.stats.credit_pos += dw.clamp(min=0).sum(-1)
        self.stats.credit_neg += dw.clamp(max=0).sum(-1)
        return dw

    def update_genes(self, dw: torch.Tensor, step: Decision) -> None:
        """Phase 8: weights ``+= dw``, ages of the pools with a running robot, death at ``w_min`` (dense
        genes; covering genes die by failing their test, so their weight is held at ``w_min``), zones."""
        lc, G = self.cfg.learn, self.G
        pool = self.pool
        acted = step.running.view(self.P, self.R).any(-1)
        weight = pool.weight + dw[:, :G].to(pool.weight.dtype)
        age = pool.age + (pool.alive & acted[:, None]).to(torch.int64)
        pool = apply_death(replace(pool, weight=weight, age=age), lc.w_min, self.keep)
        if pool.keyed is not None:
            kg = pool.keyed
            weight = kg.weight + dw[:, G:].to(kg.weight.dtype)
            kg = replace(kg, weight=torch.where(kg.alive, weight.clamp(min=lc.w_min), weight),
                         age=kg.age + (kg.alive & acted[:, None]).to(torch.int64))
            pool = replace(pool, keyed=kg)
        self.pool = self._zoned(pool)
        self.rollout.set_pool(self.pool)
        self.steps += 1

    def result(self) -> EpisodeResult:
        """The episode's outcome; the keyed zone is the frozen pool's (the genes that passed their test)."""
        pool = self.pool
        if pool.keyed is not None:
            pool = replace(pool, keyed=replace(pool.keyed, active=frozen_zone(pool.keyed, self.ledger)))
        paths = torch.stack(self.path0, 1).cpu()  # [P, T + 1, 3]
        n0 = self.rollout.state.steps[self.first].cpu()
        path0 = [paths[p, : int(n0[p]) + 1].tolist() for p in range(self.P)]
        return EpisodeResult(pool, self.ledger, self.rollout.state, self.stats, self.proposals, self.steps, path0)

    # ----------------------------------------------------------------------------------- helpers
    def _slice(self, p: int) -> slice:
        return slice(p * self.R, (p + 1) * self.R)

    def _zoned(self, pool: GenePool) -> GenePool:
        return with_zones(pool, self.cfg.learn.active_size, self.cfg.learn.min_life, self.keep)

    def _settle_memory(self, p: int, step: Decision, succ: Successors, share, taken):
        """A classical or retrospective pool's due steps, settled together on the memory-map field of now:
        ``(share [E, R, G + K], dC [E, R, 3], taken [E, R])`` for the ``E`` steps due (the one this step
        displaces from the delay line, then those of robots that just finished, oldest first), or None.
        Where a settled step had hindsight regret of at least ``cover.min_regret``, a proposal (with its
        chain) is recorded."""
        lc, G, dev = self.cfg.learn, self.G, self.pool.device
        ro, sl, kg = self.rollout, self._slice(p), self.pool.keyed
        lower = ro.lower.dist_t[sl]
        entry = SettleStep(step.pos[sl], step.heading[sl], succ.pos[sl], succ.heading[sl], succ.blocked[sl], share,
                           taken, step.running[sl], step.codes[sl] if self.covers[p] else None,
                           kg.key[p] if kg is not None else None)
        buffer = self.buffers[p]
        due = buffer.push(entry)
        settled = ([due] if due is not None else []) + buffer.drain(ro.state.done[sl] & step.running[sl])
        if not settled:
            return None
        E, R = len(settled), self.R
        one = E == 1

        def joined(name):  # the settled steps' field, entry-major: [E * R, ...]
            return getattr(settled[0], name) if one else torch.cat([getattr(en, name) for en in settled])

        pos, heading, valid, taken = joined("pos"), joined("heading"), joined("valid"), joined("taken")
        robots = None if one else torch.arange(R, device=lower.device).repeat(E)
        rho0 = field_at(lower, self.world.start[sl], self.world.start_heading[sl])
        r3 = field_at3(lower, joined("pos3"), joined("head3"), robots)
        dc3 = action_delta_cost(field_at(lower, pos, heading, robots), r3, rho0 if one else rho0.repeat(E),
                                joined("blocked"), lc.blocked_cost)
        dc3 = (dc3.to(dev) * valid.to(dev)[:, None]).view(E, R, 3)
        share = joined("share").view(E, R, -1)
        if kg is not None:  # a keyed slot reused since the step was taken: its new gene gets nothing
            keys = settled[0].keys[None] if one else torch.stack([en.keys for en in settled])
            same = torch.cat([torch.ones(E, G, dtype=torch.bool, device=dev), kg.key[p][None] == keys], 1)
            share = share * same[:, None, :].to(share.dtype)
        if self.covers[p]:
            self._propose_in_hindsight(p, pos, heading, r3, taken, valid, joined("codes"), lower)
        return share, dc3, taken.view(E, R)

    def _propose_in_hindsight(self, p: int, pos, heading, r3, taken, valid, codes, lower: torch.Tensor) -> None:
        """Record proposals (chains along the settle-time field) where a settled step's action wasted
        ``cover.min_regret`` steps or more in hindsight. The ``E`` settled steps of the pool's ``R``
        robots come entry-major: ``pos [E * R, 2]``, ``heading, taken, codes [E * R]``, ``valid [E * R]
        bool``, ``r3 [E * R, 3]`` the field at their successors; proposals are made entry by entry,
        robots in order."""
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
            self.proposals += self._proposals(p, rows - e * R + p * R, codes[rows.to(codes.device)], best[rows],
                                              limited=True, chains=chains)

    def _proposals(self, p: int, robots, codes, best, limited: bool, chains=None) -> list[Proposal]:
        """New proposals (not tabu, key not covered or proposed yet) for ``robots`` (batch indices) of pool
        ``p``; at most ``cover.per_episode`` per robot and episode where ``limited``. ``chains {robot:
        [(code, action), ...]}``: the rest of each robot's proposal (taken whole or not at all)."""
        limit = self.cfg.learn.cover.per_episode
        seen = {(x.pool, x.code) for x in self.proposals}
        out = []
        if not len(robots):
            return out
        proposable = proposable_in(self.rollout.pool.keyed, self.ledger, p)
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


class CycleGuard:
    """Finds robots back at a state ``(row, col, heading)`` whose memory has not changed since their last
    visit there: a deterministic, memoryless policy would go round the same cycle until the step cap, so
    the covering learner ends such an episode as a failure (its untested genes then fail their test)."""

    def __init__(self, world: World, device):
        B, H, W = world.occupied.shape
        self.W = W
        self.last_visit = torch.full((B, H * W * 4), -1, dtype=torch.int32, device=device)  # step of the last visit
        self.last_change = torch.zeros(B, dtype=torch.int32, device=device)  # step of the last memory change
        self.robots = torch.arange(B, device=device)
        self.failed = torch.zeros(B, dtype=torch.bool, device=device)

    def check(self, step: Decision, steps: torch.Tensor) -> torch.Tensor:
        """``[B] bool`` the running robots that repeat a state with unchanged memory (they fail in
        :meth:`take_failures`); records this step's visits (``steps [B]`` each robot's step count)."""
        dev = self.last_visit.device
        now = steps.to(torch.int32).to(dev)
        cell = ((step.pos[:, 0] * self.W + step.pos[:, 1]) * 4 + step.heading).to(dev)
        last = self.last_visit[self.robots, cell]
        running = step.running.to(dev)
        repeat = running & (last >= 0) & (last >= self.last_change)
        if bool(repeat.any()):
            self.failed = repeat
        self.last_visit[self.robots[running], cell[running]] = now[running]
        return repeat

    def take_failures(self) -> torch.Tensor:
        """``[B] bool`` the robots found repeating since the last call (then cleared)."""
        out, self.failed = self.failed, torch.zeros_like(self.failed)
        return out

    def note_memory(self, seen, steps: torch.Tensor) -> None:
        """Record the step at which each robot's memory last changed (``seen``: this step's new cells)."""
        changed = (seen.new_occupied | seen.new_free).any(-1).to(self.last_change.device)
        self.last_change = torch.where(changed, steps.to(torch.int32).to(self.last_change.device), self.last_change)


__all__ = ["CycleGuard", "Decision", "EpisodeResult", "EpisodeStats", "LearningEpisode", "SettleStep", "Successors",
           "learning_episode", "seed_mask", "with_zones"]
