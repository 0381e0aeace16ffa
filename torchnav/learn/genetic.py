"""Selection and genetic operators (docs/model.md, section 6): the active zone, death, and the operators that
add, mutate and cross genes once per generation.

Randomness is drawn from an explicit ``torch.Generator`` (``pick_parents``, the draws in
:func:`evolve`) and applied by pure transforms (:func:`mutate_alpha`, :func:`crossover_alpha`), so
tests and notebooks can pass hand-made noise.
"""

from __future__ import annotations

from dataclasses import replace

import torch

from torchnav.learn.config import LearnConfig
from torchnav.policy.genes import GenePool, sample_alpha

# --------------------------------------------------------------------------------------------------
# zones and death
# --------------------------------------------------------------------------------------------------
def select_zones(weight: torch.Tensor, age: torch.Tensor, alive: torch.Tensor, N: int, min_life: int,
                 keep: torch.Tensor | None = None) -> torch.Tensor:
    """``[P, G] bool`` active zone: the top ``N`` by weight among alive genes with ``age >= min_life``
    (ties: the lower slot).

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


def apply_death(pool: GenePool, w_min: float, keep: torch.Tensor | None = None) -> GenePool:
    """Genes with ``weight <= w_min`` die (slot freed, alpha zeroed).

    ``keep [P, G] bool`` (optional, see :attr:`LearnConfig.keep_seeds`): genes that never die; their
    weight is held at ``w_min`` instead (so it stays positive, as ``pi_2`` needs).
    """
    low = pool.alive & (pool.weight <= w_min)
    if keep is not None:
        keep = keep.to(low.device)
        held = low & keep
        low = low & ~keep
        if bool(held.any()):
            pool = replace(pool, weight=torch.where(held, torch.full_like(pool.weight, w_min), pool.weight))
    dead = low
    if not bool(dead.any()):
        return pool
    alive = pool.alive & ~dead
    return replace(pool, alive=alive, active=pool.active & alive, alpha=torch.where(dead[..., None], 0.0, pool.alpha))


# --------------------------------------------------------------------------------------------------
# genetic operators: draws (sample_*) separated from transforms
# --------------------------------------------------------------------------------------------------
def mutate_alpha(alpha: torch.Tensor, noise: torch.Tensor, add: torch.Tensor) -> torch.Tensor:
    """Pure Gaussian mutation: ``alpha + noise * scale`` on the nonzero terms, plus the new terms ``add``.

    ``alpha, noise, add [k, n]``; ``scale`` is each row's mean nonzero ``|alpha|``. A row that would
    become all zero keeps its parent's alpha.
    """
    nz = alpha != 0
    scale = alpha.abs().sum(-1, keepdim=True) / nz.sum(-1, keepdim=True).clamp(min=1)
    child = torch.where(nz, alpha + noise * scale, alpha) + torch.where(nz, torch.zeros_like(add), add * scale)
    bad = child.abs().sum(-1) == 0
    return torch.where(bad[:, None], alpha, child)


def crossover_alpha(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Pure uniform crossover: ``where(mask, a, b)``; an all-zero child falls back to ``a``. ``[k, n]``."""
    child = torch.where(mask, a, b)
    bad = child.abs().sum(-1) == 0
    return torch.where(bad[:, None], a, child)


def pick_parents(generator: torch.Generator, weight: torch.Tensor, alive: torch.Tensor, k: int) -> torch.Tensor:
    """``[k]`` slots of one pool drawn with probability proportional to weight (alive genes only)."""
    w = torch.where(alive, weight.clamp(min=0), torch.zeros_like(weight)).double().cpu()
    if float(w.sum()) <= 0:
        w = alive.double().cpu()
    return torch.multinomial(w, k, replacement=True, generator=generator).to(weight.device)


def free_slots(pool: GenePool, p: int, k: int) -> torch.Tensor:
    """Up to ``k`` slots of pool ``p`` for children: dead slots first, then the weakest incubating genes."""
    dead = torch.nonzero(~pool.alive[p]).flatten()
    if len(dead) >= k:
        return dead[:k]
    inc = torch.nonzero(pool.alive[p] & ~pool.active[p]).flatten()
    inc = inc[torch.argsort(pool.weight[p, inc], stable=True)]
    return torch.cat([dead, inc])[:k]


def evolve(pool: GenePool, cfg: LearnConfig, generator: torch.Generator, allowed: torch.Tensor | None) -> tuple[GenePool, dict]:
    """One generation of genetic operators on every pool: new random genes, alpha mutation, action
    mutation and crossover. Children get weight ``w0`` and age 0. Returns ``(pool, counts)``."""
    P, G, n = pool.shape
    alpha, action, weight = pool.alpha.clone(), pool.action.clone(), pool.weight.clone()
    age, alive, active = pool.age.clone(), pool.alive.clone(), pool.active.clone()
    born = 0
    for p in range(P):
        children_a, children_act = [], []
        if cfg.n_new:
            children_a.append(sample_alpha(generator, cfg.n_new, n, cfg.n_terms, allowed, pool.device))
            children_act.append(torch.randint(0, 3, (cfg.n_new,), generator=generator).to(pool.device))
        if cfg.n_mutate:
            par = pick_parents(generator, weight[p], alive[p], cfg.n_mutate)
            noise = torch.randn(cfg.n_mutate, n, generator=generator).to(pool.device) * cfg.sigma
            add = sample_alpha(generator, cfg.n_mutate, n, 1, allowed, pool.device)
            add = add * (torch.rand(cfg.n_mutate, 1, generator=generator).to(pool.device) < cfg.p_add_term)
            children_a.append(mutate_alpha(alpha[p, par], noise, add))
            children_act.append(action[p, par])
        if cfg.n_action_mutate:
            par = pick_parents(generator, weight[p], alive[p], cfg.n_action_mutate)
            shift = torch.randint(1, 3, (cfg.n_action_mutate,), generator=generator).to(pool.device)
            children_a.append(alpha[p, par])
            children_act.append((action[p, par] + shift) % 3)
        if cfg.n_crossover:
            pa = pick_parents(generator, weight[p], alive[p], cfg.n_crossover)
            pb = pick_parents(generator, weight[p], alive[p], cfg.n_crossover)
            mask = torch.rand(cfg.n_crossover, n, generator=generator).to(pool.device) < 0.5
            children_a.append(crossover_alpha(alpha[p, pa], alpha[p, pb], mask))
            children_act.append(action[p, pa])
        if not children_a:
            continue
        ca, cact = torch.cat(children_a), torch.cat(children_act)
        slots = free_slots(replace(pool, alive=alive, active=active, weight=weight), p, len(ca))
        k = len(slots)
        alpha[p, slots], action[p, slots] = ca[:k], cact[:k]
        weight[p, slots] = cfg.w0
        age[p, slots] = 0
        alive[p, slots] = True
        active[p, slots] = False
        born += k
    out = replace(pool, alpha=alpha, action=action, weight=weight, age=age, alive=alive, active=active)
    return out, {"born": born}
