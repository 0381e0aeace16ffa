"""Covering: keyed genes that single out one state of one floor as the robot knows it (XCS-style).

Where the action a robot took had a positive regret under its pool's own potential, the learner adds a
*covering gene* whose condition has a single key term (the state's code, :mod:`torchnav.policy.keys`),
proposing the best action; :attr:`~torchnav.learn.config.LearnConfig.covering` and the options after it
say when, how many, how they are tested and when they die. This module holds the pure pieces:
:func:`add_covers`, :func:`accept_covers`, :func:`hindsight_chain`, :func:`is_proposable`,
:func:`keyed_death`, :func:`keyed_zone`, :func:`seed_margin_alpha`; the trainer
(:mod:`torchnav.learn.train`) strings them together.
"""

from __future__ import annotations

from dataclasses import replace

import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import LearnConfig
from torchnav.policy.genes import ROLE_COVER, ROLE_DILUTER, KeyedGenes


def naive_columns(columns) -> list[int]:
    """Indices of ``naive[forward|left|right]`` in a keyed block's ``columns``."""
    from torchnav.world.env import ACTIONS

    try:
        return [list(columns).index(f"naive[{a}]") for a in ACTIONS]
    except ValueError:
        raise ConfigError("learn.tie_break", "'diluter' needs the 'naive' predicate family") from None


def cover_tag(code: int, action: int) -> int:
    """The tabu tag of a ``(key, action)`` pair (63 bits, >= 0)."""
    return (int(code) * 3 + int(action)) % (1 << 63)


def add_covers(keyed: KeyedGenes, cfg: LearnConfig, pools: list[int], codes: list[int], best: list[int],
               domains: list[int] | None = None, test_gen: int = 0, min_idle: int = 1):
    """Add a covering gene (and, with ``tie_break = "diluter"``, its two diluters) for each
    ``(pool, state code, best action)``; see :attr:`LearnConfig.covering`. ``domains``: the training
    domain of each (default -1), ``test_gen``: the generation whose episode tests them. A code that
    already has a live covering gene in its pool (or comes twice), or whose ``(code, action)`` is tabu,
    is skipped. When the block is full, the covering gene idle longest (at least ``min_idle`` steps since
    it last acted or was born) gives up its slots (``evict_idle``); else the new one is skipped.
    Returns ``(keyed, added, skipped_full)``."""
    need = 3 if cfg.tie_break == "diluter" else 1
    if not pools:
        return keyed, 0, 0
    t = {k: getattr(keyed, k).clone() for k in ("key", "key_alpha", "alpha", "action", "weight", "age", "alive", "active",
                                                "role", "hits", "hit_age", "domain", "test_gen", "accepted")}
    ncols = naive_columns(keyed.columns) if cfg.tie_break == "diluter" else None
    tabu = {p: set(keyed.tabu[p][keyed.tabu[p] >= 0].tolist()) for p in set(pools)}
    added = full = 0
    for i, (p, code, a) in enumerate(zip(pools, codes, best)):
        alive, role, key = t["alive"][p], t["role"][p], t["key"][p]
        if bool((alive & (role == ROLE_COVER) & (key == code)).any()) or cover_tag(code, a) in tabu[p]:
            continue
        free = torch.nonzero(~alive).flatten()
        if len(free) < need and cfg.evict_idle:
            idle = torch.where(alive & (role == ROLE_COVER), t["age"][p] - t["hit_age"][p], torch.full_like(key, -1))
            g = int(idle.argmax())
            if int(idle[g]) >= min_idle:
                gone = alive & (key == key[g])
                t["alive"][p] &= ~gone
                t["active"][p] &= ~gone
                t["key"][p] = torch.where(gone, -1, key)
                free = torch.nonzero(~t["alive"][p]).flatten()
        if len(free) < need:
            full += 1
            continue
        slots = free[:need].tolist()
        acts = [a] + [b for b in range(3) if b != a][: need - 1]
        for j, (g, act) in enumerate(zip(slots, acts)):
            t["key"][p, g] = code
            t["key_alpha"][p, g] = 1.0
            t["alpha"][p, g] = 0.0
            if j:
                t["alpha"][p, g, ncols] = 1.0 / 3.0
            t["action"][p, g] = act
            t["weight"][p, g] = cfg.w_cover if j == 0 else cfg.w_diluter
            t["age"][p, g] = 0
            t["alive"][p, g] = True
            t["active"][p, g] = True
            t["role"][p, g] = ROLE_COVER if j == 0 else ROLE_DILUTER
            t["hits"][p, g] = 0
            t["hit_age"][p, g] = 0
            t["domain"][p, g] = -1 if domains is None else int(domains[i])
            t["test_gen"][p, g] = test_gen
            t["accepted"][p, g] = False
        added += 1
    return replace(keyed, **t), added, full


def accept_covers(keyed: KeyedGenes, generation: int, lengths: dict, best_len: torch.Tensor):
    """The test of :attr:`LearnConfig.cover_accept` = ``"length"`` after the learning episode of
    ``generation``: ``lengths {(pool, domain): |p|}`` (the cap for a failure) of the domains that ran,
    ``best_len [P, D] float64`` the best accepted length per pool and domain (``inf`` at first). The
    untested covering genes of each such domain (``test_gen <= generation``, not accepted) are accepted
    if its length is no more than its best (which then becomes that length), else they die with their
    diluters and their ``(key, action)`` goes into the tabu ring. Returns ``(keyed, best_len,
    accepted [P], rejected [P], passed)``: counts of covering genes, and ``passed {(pool, domain): bool}``
    (False where untested genes were rejected)."""
    P, K = keyed.key.shape
    best_len = best_len.clone()
    cover = keyed.alive & (keyed.role == ROLE_COVER)
    untested = cover & ~keyed.accepted & (keyed.test_gen <= generation)
    acc = torch.zeros(P, K, dtype=torch.bool, device=keyed.key.device)
    rej = torch.zeros_like(acc)
    passed = {}
    for (p, d), n in lengths.items():
        mine = untested[p] & (keyed.domain[p] == d)
        passed[(p, d)] = float(n) <= float(best_len[p, d])
        if passed[(p, d)]:
            acc[p] |= mine
            best_len[p, d] = float(n)
        else:
            rej[p] |= mine
    tabu, tabu_n = keyed.tabu.clone(), keyed.tabu_n.clone()
    for p in range(P):
        for g in torch.nonzero(rej[p]).flatten().tolist():
            tabu[p, int(tabu_n[p]) % K] = cover_tag(int(keyed.key[p, g]), int(keyed.action[p, g]))
            tabu_n[p] += 1
    out = replace(keyed, accepted=keyed.accepted | acc, tabu=tabu, tabu_n=tabu_n)
    out, _ = keyed_death(out, float("-inf"), rej)
    return out, best_len, acc.sum(-1), rej.sum(-1), passed


def hindsight_chain(offsets: torch.Tensor, goal, memory: torch.Tensor, dist: torch.Tensor, fingerprint: int, pos, head: int,
                    action: int, n: int, scheme: str) -> list[tuple[int, int]]:
    """The covering proposals that continue one: from state ``(pos, head)`` take ``action``, then follow
    the greedy path of the field ``dist [H, W, 4]`` (the settle-time field of a classical or retrospective
    pool, on the robot's memory ``memory [H, W]`` with unknown as free) for up to ``n - 1`` states.
    Returns ``[(code, best action), ...]`` for those states (see :attr:`LearnConfig.cover_chain`).
    ``offsets [K, 2]`` the vision stencil, ``goal`` the goal cell, ``fingerprint`` the robot's origin
    fingerprint (:func:`torchnav.policy.keys.origin_fingerprint`).

    Only what the robot knows is used: a forward into a known obstacle or off the grid stays put, one
    into an unknown cell is taken as the field takes it (free), and the chain stops at a state whose
    view is not fully known (its code could not be named), at the goal, or where it would repeat."""
    from types import SimpleNamespace

    from torchnav.policy.keys import state_codes

    H, W = memory.shape
    goal = tuple(int(x) for x in goal)
    r, c, h = int(pos[0]), int(pos[1]), int(head)
    dr, dc = (-1, 0, 1, 0), (0, 1, 0, -1)

    def succ(r, c, h):
        fr, fc = r + dr[h], c + dc[h]
        ok = 0 <= fr < H and 0 <= fc < W and int(memory[fr, fc]) != 1
        return [(fr, fc, h) if ok else (r, c, h), (r, c, (h + 3) % 4), (r, c, (h + 1) % 4)]

    def known_view(r, c):
        pos_t = torch.tensor([[r, c]])
        cells = pos_t[:, None, :] + offsets[None].to(pos_t.device)
        rr, cc = cells[..., 0], cells[..., 1]
        on = (rr >= 0) & (rr < H) & (cc >= 0) & (cc < W)
        m = memory[rr.clamp(0, H - 1), cc.clamp(0, W - 1)]
        return bool(((m != 0) | ~on).all())

    out, seen = [], {(r, c, h)}
    fp = torch.tensor([fingerprint], dtype=torch.int64)
    for _ in range(n - 1):
        r, c, h = succ(r, c, h)[action]
        if (r, c) == goal or (r, c, h) in seen or not known_view(r, c):
            break
        seen.add((r, c, h))
        nxt = succ(r, c, h)
        vals = [int(dist[a, b, d]) for a, b, d in nxt]
        action = vals.index(min(vals))  # ties: forward, left, right
        st = SimpleNamespace(pos=torch.tensor([[r, c]]), heading=torch.tensor([h]), memory=memory[None])
        code = int(state_codes(SimpleNamespace(offsets=offsets), st, fp, scheme)[0])
        out.append((code, action))
    return out


def is_proposable(keyed: KeyedGenes, p: int, code: int, action: int) -> bool:
    """Whether :func:`add_covers` would take ``(code, action)`` in pool ``p``: no live covering gene with
    that key and not tabu."""
    if bool((keyed.alive[p] & (keyed.role[p] == ROLE_COVER) & (keyed.key[p] == code)).any()):
        return False
    return not bool((keyed.tabu[p] == cover_tag(code, action)).any())


def keyed_death(keyed: KeyedGenes, w_min: float, kill: torch.Tensor | None = None) -> tuple[KeyedGenes, torch.Tensor]:
    """Covering genes with ``weight <= w_min`` (or flagged in ``kill [P, K] bool``) die, and with them
    every diluter whose key has no live covering gene left in its pool (slots freed: key -1, alpha 0).
    Returns ``(keyed, [P] int64 covering genes that died)``."""
    cover = keyed.alive & (keyed.role == ROLE_COVER)
    low = cover & (keyed.weight <= w_min)
    if kill is not None:
        low = low | (cover & kill)
    n = low.sum(-1)
    if not bool(low.any()):
        return keyed, n
    cover = cover & ~low
    dead = low.clone()
    dil = keyed.alive & (keyed.role == ROLE_DILUTER)
    for p in range(keyed.key.shape[0]):
        if bool(dil[p].any()):
            orphan = dil[p] & ~torch.isin(keyed.key[p], keyed.key[p][cover[p]])
            dead[p] |= orphan
    alive = keyed.alive & ~dead
    return replace(keyed, alive=alive, active=keyed.active & alive, key=torch.where(dead, -1, keyed.key),
                   hits=torch.where(dead, 0, keyed.hits), accepted=keyed.accepted & alive,
                   key_alpha=torch.where(dead, 0.0, keyed.key_alpha),
                   alpha=torch.where(dead[..., None], 0.0, keyed.alpha)), n


def keyed_zone(keyed: KeyedGenes, probation: bool, accept: str = "none") -> torch.Tensor:
    """``[P, K] bool`` the keyed genes that act in the evaluated (frozen) pool: with ``accept =
    "length"`` the accepted covering genes; else every live one, or with ``probation`` only the covering
    genes that have acted in a learning episode (``hits > 0``); and the diluters of those (see
    :attr:`LearnConfig.cover_probation`, :attr:`LearnConfig.cover_accept`)."""
    if accept == "length":
        cover = keyed.alive & (keyed.role == ROLE_COVER) & keyed.accepted
    elif not probation:
        return keyed.alive.clone()
    else:
        cover = keyed.alive & (keyed.role == ROLE_COVER) & (keyed.hits > 0)
    dil = keyed.alive & (keyed.role == ROLE_DILUTER)
    out = cover.clone()
    for p in range(keyed.key.shape[0]):
        if bool(dil[p].any()):
            out[p] |= dil[p] & torch.isin(keyed.key[p], keyed.key[p][cover[p]])
    return out


def seed_margin_alpha(alpha: torch.Tensor, names: list[str], margin: float) -> torch.Tensor:
    """``alpha [P, G, n]`` with ``margin`` added on every ``naive[...]`` column of the 3 seed slots
    (0..2), see :attr:`LearnConfig.tie_break`."""
    from torchnav.world.env import ACTIONS

    out = alpha.clone()
    idx = [names.index(f"naive[{a}]") for a in ACTIONS]
    for g in range(3):
        for i in idx:
            out[:, g, i] += margin
    return out
