"""Covering: keyed genes that single out one state of one floor as the robot knows it (XCS-style).

Where the action a robot took had a positive regret under its pool's own potential, the learner proposes
a *covering gene* whose condition has a single key term (the state's code, :mod:`torchnav.policy.keys`)
and whose action is the best one under the same potential (docs/model.md, section 6b). The genes
themselves are policy (:class:`~torchnav.policy.genes.KeyedGenes`, in ``pool.keyed``); what the learner
keeps about each slot (how often it acted, which domain made it, whether it passed its test, the
rejected pairs) is the :class:`CoverLedger`, slot for slot beside them.

The pieces, each a function of records: :class:`Proposal` (one proposed gene), :func:`add_covers`,
:func:`accept_covers` (the length test), :func:`hindsight_chain` (a proposal continued along the
settle-time field), :func:`is_proposable`, :func:`frozen_zone`, :func:`seed_margin_alpha` (the pi_2
tie-break). :mod:`torchnav.learn.episode` and :mod:`torchnav.learn.train` string them together.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import CoverConfig
from torchnav.policy.genes import NAIVE_SLOTS, KeyedGenes
from torchnav.policy.keys import codes_at
from torchnav.world.env import ACTIONS, successors_at


@dataclass(frozen=True)
class Proposal:
    """One proposed covering gene: in pool ``pool``, for the state with code ``code`` (made by a robot on
    training domain ``domain``), take ``action``."""

    pool: int
    domain: int
    code: int
    action: int


@dataclass(frozen=True)
class CoverLedger:
    """The covering learner's bookkeeping for the ``K`` keyed slots of ``P`` pools (``[P, K]`` unless
    stated, aligned with ``pool.keyed``).

    Attributes: ``hits`` int64 (steps of learning episodes on which the slot's gene voted for the action
    taken), ``hit_age`` int64 (the gene's age when it last did, 0 if never), ``domain`` int64 (the
    training domain whose robot proposed it), ``test_gen`` int64 (the generation whose learning episode
    tests it), ``accepted`` bool (it passed that test), ``tabu`` int64 (a ring of rejected
    ``(key, action)`` tags, -1 empty) and ``tabu_n [P]`` int64 (tags written so far).
    """

    hits: torch.Tensor
    hit_age: torch.Tensor
    domain: torch.Tensor
    test_gen: torch.Tensor
    accepted: torch.Tensor
    tabu: torch.Tensor
    tabu_n: torch.Tensor

    @classmethod
    def empty(cls, P: int, K: int, device="cpu") -> "CoverLedger":
        z = dict(device=device)
        return cls(hits=torch.zeros(P, K, dtype=torch.int64, **z), hit_age=torch.zeros(P, K, dtype=torch.int64, **z),
                   domain=torch.full((P, K), -1, dtype=torch.int64, **z), test_gen=torch.zeros(P, K, dtype=torch.int64, **z),
                   accepted=torch.zeros(P, K, dtype=torch.bool, **z), tabu=torch.full((P, K), -1, dtype=torch.int64, **z),
                   tabu_n=torch.zeros(P, dtype=torch.int64, **z))

    def to(self, device) -> "CoverLedger":
        return replace(self, **{f.name: getattr(self, f.name).to(device) for f in fields(self)})

    def state_dict(self) -> dict:
        return {f.name: getattr(self, f.name).detach().cpu().clone() for f in fields(self)}

    @classmethod
    def from_state_dict(cls, sd: dict, keyed: KeyedGenes, source: str = "checkpoint") -> "CoverLedger":
        """Rebuild the ledger of the keyed block ``keyed`` (its shape is checked against the block's)."""
        names = [f.name for f in fields(cls)]
        missing = [k for k in names if k not in sd]
        if missing:
            raise ConfigError(f"cover_ledger.{missing[0]}", "missing from the checkpoint", source=source)
        P, K = keyed.key.shape
        for k in names:
            want = (P,) if k == "tabu_n" else (P, K)
            if tuple(sd[k].shape) != want:
                raise ConfigError(f"cover_ledger.{k}", f"expected shape {want} (the keyed block's), got {tuple(sd[k].shape)}",
                                  source=source)
        return cls(**{k: sd[k] for k in names})


def cover_tag(code: int, action: int) -> int:
    """The tabu tag of a ``(key, action)`` pair (63 bits, >= 0)."""
    return (int(code) * 3 + int(action)) % (1 << 63)


def add_covers(learner, cover: CoverConfig, proposals: list[Proposal], test_gen: int = 0, min_idle: int = 1):
    """Add a covering gene for each proposal to the keyed block of ``learner`` (a
    :class:`~torchnav.learn.state.LearnerState`): key = its code, ``key_alpha = 1``, no other term (so
    ``c = +1`` at that state and ``-1`` everywhere else), its action, vote weight and strength
    ``cover.w_cover``, born mature (age 0) and active, to be tested by generation ``test_gen``. A code that
    already has a live gene in its pool (or comes twice), or whose ``(code, action)`` is tabu, is skipped.
    When the block is full, the gene idle longest (at least ``min_idle`` steps since it last acted or was
    born) gives up its slot; else the new one is skipped. Returns ``(learner, added, skipped_full)``."""
    if not proposals:
        return learner, 0, 0
    keyed, ledger, stats = learner.pool.keyed, learner.ledger, learner.stats
    # the loop is scalar and branchy: it runs on host (numpy) copies, one slot at a time, and the
    # blocks go back to the pool's device at the end (the same result as on tensors, without a torch
    # call per field and proposal)
    gk = ("key", "key_alpha", "alpha", "action", "weight", "alive", "active")
    lk = ("hits", "hit_age", "domain", "test_gen", "accepted")
    g_t = {k: getattr(keyed, k).cpu().numpy().copy() for k in gk}
    l_t = {k: getattr(ledger, k).cpu().numpy().copy() for k in lk}
    age = stats.keyed("age").cpu().numpy()
    born = np.zeros(age.shape, dtype=bool)
    tabu = {p: set(ledger.tabu[p][ledger.tabu[p] >= 0].tolist()) for p in {x.pool for x in proposals}}
    added = full = 0
    for x in proposals:
        p = x.pool
        alive, key = g_t["alive"][p], g_t["key"][p]  # views: written through below
        if (alive & (key == x.code)).any() or cover_tag(x.code, x.action) in tabu[p]:
            continue
        free = np.flatnonzero(~alive)
        if not len(free):  # evict the gene idle longest (a slot born in this call has age 0)
            idle = np.where(alive, np.where(born[p], 0, age[p]) - l_t["hit_age"][p], -1)
            g = int(idle.argmax())  # the first maximum, as torch's
            if int(idle[g]) >= min_idle:
                gone = alive & (key == key[g])
                alive &= ~gone
                g_t["active"][p] &= ~gone
                key[gone] = -1
                free = np.flatnonzero(~alive)
        if not len(free):
            full += 1
            continue
        g = int(free[0])
        for k, v in (("key", x.code), ("key_alpha", 1.0), ("alpha", 0.0), ("action", x.action), ("weight", cover.w_cover),
                     ("alive", True), ("active", True)):
            g_t[k][p, g] = v
        for k, v in (("hits", 0), ("hit_age", 0), ("domain", x.domain), ("test_gen", test_gen), ("accepted", False)):
            l_t[k][p, g] = v
        born[p, g] = True
        added += 1
    dev = keyed.key.device
    back = lambda a: torch.from_numpy(a).to(dev)  # noqa: E731
    slots = torch.cat([torch.zeros(born.shape[0], stats.G, dtype=torch.bool), torch.from_numpy(born)], 1)
    pool = replace(learner.pool, keyed=replace(keyed, **{k: back(v) for k, v in g_t.items()}))
    return (learner.replace(pool=pool, ledger=replace(ledger, **{k: back(v) for k, v in l_t.items()}),
                            stats=stats.born(slots, cover.w_cover)), added, full)


def accept_covers(keyed: KeyedGenes, ledger: CoverLedger, generation: int, lengths: dict, best_len: torch.Tensor):
    """The length test after the learning episode of ``generation``: ``lengths {(pool, domain): |p|}``
    (the cap for a failure) of the domains that ran, ``best_len [P, D] float64`` the best accepted length
    per pool and domain (``inf`` at first). The untested covering genes of each such domain
    (``test_gen <= generation``, not accepted) are accepted if its length is no more than its best (which
    then becomes that length), else they die and their ``(key, action)`` goes into the tabu ring.
    Returns ``(keyed, ledger, best_len, accepted [P], rejected [P], passed)``: counts of genes, and
    ``passed {(pool, domain): bool}`` (False where untested genes were rejected)."""
    P, K = keyed.key.shape
    best_len = best_len.clone()
    untested = keyed.alive & ~ledger.accepted & (ledger.test_gen <= generation)
    acc = torch.zeros(P, K, dtype=torch.bool, device=keyed.key.device)
    rej = torch.zeros_like(acc)
    passed = {}
    for (p, d), n in lengths.items():
        mine = untested[p] & (ledger.domain[p] == d)
        passed[(p, d)] = float(n) <= float(best_len[p, d])
        if passed[(p, d)]:
            acc[p] |= mine
            best_len[p, d] = float(n)
        else:
            rej[p] |= mine
    tabu, tabu_n = ledger.tabu.clone(), ledger.tabu_n.clone()
    for p in range(P):
        for g in torch.nonzero(rej[p]).flatten().tolist():
            tabu[p, int(tabu_n[p]) % K] = cover_tag(int(keyed.key[p, g]), int(keyed.action[p, g]))
            tabu_n[p] += 1
    alive = keyed.alive & ~rej
    keyed = replace(keyed, alive=alive, active=keyed.active & alive, key=torch.where(rej, -1, keyed.key),
                    key_alpha=torch.where(rej, 0.0, keyed.key_alpha), alpha=torch.where(rej[..., None], 0.0, keyed.alpha))
    ledger = replace(ledger, accepted=(ledger.accepted | acc) & alive, tabu=tabu, tabu_n=tabu_n,
                     hits=torch.where(rej, 0, ledger.hits))
    return keyed, ledger, best_len, acc.sum(-1), rej.sum(-1), passed


def frozen_zone(keyed: KeyedGenes, ledger: CoverLedger) -> torch.Tensor:
    """``[P, K] bool`` the keyed genes that act in the evaluated (frozen) pool: the live ones that passed
    their test. (In learning episodes every live keyed gene acts.)"""
    return keyed.alive & ledger.accepted


def is_proposable(keyed: KeyedGenes, ledger: CoverLedger, p: int, code: int, action: int) -> bool:
    """Whether :func:`add_covers` would take ``(code, action)`` in pool ``p``: no live gene with that key
    and not tabu. (Many questions of one pool: :func:`proposable_in`.)"""
    return proposable_in(keyed, ledger, p)(code, action)


def proposable_in(keyed: KeyedGenes, ledger: CoverLedger, p: int):
    """:func:`is_proposable` for pool ``p`` as a function ``(code, action) -> bool`` of plain ints, on host
    copies of the pool's keys and tabu list taken now (ask it before the block changes)."""
    live = set(keyed.key[p][keyed.alive[p]].tolist())
    tabu = set(ledger.tabu[p][ledger.tabu[p] >= 0].tolist())
    return lambda code, action: int(code) not in live and cover_tag(code, action) not in tabu


def hindsight_chain(offsets: torch.Tensor, goal, memory: torch.Tensor, dist: torch.Tensor, fingerprint: int, pos, head: int,
                    action: int, n: int) -> list[tuple[int, int]]:
    """The covering proposals that continue one: from state ``(pos, head)`` take ``action``, then follow
    the greedy path of the field ``dist [H, W, 4]`` (the settle-time field of a classical or retrospective
    pool, on the robot's memory ``memory [H, W]`` with unknown as free) for up to ``n - 1`` states.
    Returns ``[(code, best action), ...]`` for those states (see :attr:`CoverConfig.chain`).
    ``offsets [V, 2]`` the vision stencil, ``goal`` the goal cell, ``fingerprint`` the robot's origin
    fingerprint (:func:`torchnav.policy.keys.origin_fingerprint`).

    Only what the robot knows is used: a forward into a known obstacle or off the grid stays put, one
    into an unknown cell is taken as the field takes it (free), and the chain stops at a state whose
    view is not fully known (its code could not be named), at the goal, or where it would repeat."""
    H, W = memory.shape
    goal = tuple(int(x) for x in goal)
    r, c, h = int(pos[0]), int(pos[1]), int(head)

    def passable(fr, fc):  # what the robot knows: unknown counts as free
        return 0 <= fr < H and 0 <= fc < W and int(memory[fr, fc]) != 1

    def known_view(r, c):
        cells = torch.tensor([r, c]) + offsets.cpu()
        on = (cells[:, 0] >= 0) & (cells[:, 0] < H) & (cells[:, 1] >= 0) & (cells[:, 1] < W)
        m = memory[cells[:, 0].clamp(0, H - 1), cells[:, 1].clamp(0, W - 1)]
        return bool(((m != 0) | ~on).all())

    out, seen = [], {(r, c, h)}
    fp = torch.tensor([fingerprint], dtype=torch.int64)
    for _ in range(n - 1):
        r, c, h = successors_at(r, c, h, passable)[action]
        if (r, c) == goal or (r, c, h) in seen or not known_view(r, c):
            break
        seen.add((r, c, h))
        vals = [int(dist[a, b, d]) for a, b, d in successors_at(r, c, h, passable)]
        action = vals.index(min(vals))  # ties: forward, left, right
        code = codes_at(offsets, memory[None], torch.tensor([[r, c]]), torch.tensor([h]), fp)
        out.append((int(code[0]), action))
    return out


def seed_margin_alpha(alpha: torch.Tensor, names: list[str], margin: float) -> torch.Tensor:
    """``alpha [P, G, n]`` with ``margin`` added on every ``naive[...]`` column of the 3 naive seed slots
    (:data:`~torchnav.policy.genes.NAIVE_SLOTS`), see :attr:`CoverConfig.seed_margin`."""
    out = alpha.clone()
    idx = [names.index(f"naive[{a}]") for a in ACTIONS]
    for g in NAIVE_SLOTS:
        for i in idx:
            out[:, g, i] += margin
    return out


__all__ = ["CoverLedger", "Proposal", "accept_covers", "add_covers", "cover_tag", "frozen_zone", "hindsight_chain",
           "is_proposable", "proposable_in", "seed_margin_alpha"]
