"""The learner (SPEC section 6): potentials, shared-reward credit, zones, death and genetic operators.

Everything here is a batched tensor function over ``P`` pools; the trainer (:mod:`torchnav.learn.train`)
strings them together. Randomness is drawn in ``sample_*`` functions from an explicit
``torch.Generator`` and applied by pure transforms, so tests can pass hand-made noise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from torchnav.errors import ConfigError
from torchnav.policy.genes import GenePool, sample_alpha

POTENTIALS = ("supervised", "classical", "retrospective")


@dataclass(frozen=True)
class LearnConfig:
    """Learner settings shared by every pool of a run.

    Attributes:
        fusion: ``"vote"`` (pi_2, the paper's choice) or ``"max"`` (pi_1).
        beta: reward scale, ``R = beta * dC``.
        capacity: gene slots ``G`` per pool.
        active_size: ``N``, the size of the active zone.
        min_life: steps a gene must live before it may become active.
        w_seed: initial weight of the 3 naive seed genes (they start mature and active).
        w0: initial weight of every child gene.
        w_min: a gene whose weight falls to ``w_min`` or below dies.
        n_new: random new genes per generation.
        n_mutate: Gaussian alpha mutations per generation (children of weight-chosen parents).
        sigma: standard deviation of the alpha mutation, relative to the gene's mean ``|alpha|``.
        p_add_term: probability that a mutation also adds one new random term. Note that a condition
            is invariant to the scale of ``alpha``, so Gaussian noise alone turns a one-term gene (the
            naive seeds) into an exact clone, or, when the noise flips the sign, into its negation.
        n_action_mutate: action mutations per generation.
        n_crossover: crossovers per generation (two weight-chosen parents, uniform mask).
        n_terms: terms of a new random gene.
        gene_families: predicate families new random genes and added terms draw from
            (empty = every predicate). Names are family names (``obstacle``, not ``obstacles``); an
            unknown name is an error.
        blocked_cost: charge for a step that leaves the state unchanged (a forward into an obstacle):
            such a step gets ``dC = -blocked_cost / rho(s0)`` instead of the 0 that every potential
            gives it (``s' = s``). Default 0 is the paper's reward ``R = beta * dC`` exactly. Why it
            exists: under ``R = beta * dC`` a gene that drives a robot into a wall is never penalised,
            and a stateless policy that blocks once blocks until the step cap (same state, same
            decision). Under pi_2 such genes are easy to make (ties go to forward, so any forward gene
            with ``c = 1`` beats a turning naive gene), and they were what made the untuned learner
            collapse (almost all of its deviations from the naive action were blocked forwards). The
            naive policy never walks into a known wall, so the charge never touches the naive genes,
            and only blocked steps change.
        keep_seeds: the 3 naive seed genes (slots 0..2 of a seeded pool) never die (their weight is
            held at ``w_min``) and are always in the active zone (counted in ``N``). Default False (the
            paper's rule: every gene can die). Why it exists: pi_2 has no fallback but forward, so if the
            seed for some action dies, or is outranked out of the top ``N`` (weights are sums of credit,
            and forward genes earn far more of it than turning genes), a state that needs that turn can
            only be left by forward: the robot blocks until the cap, and with no voter for that step
            nobody is ever charged for it. Kept seeds still only vote: their votes are averaged with
            every other gene of their action, so they do not dictate the policy.
    """

    fusion: str = "vote"
    beta: float = 1.0
    capacity: int = 64
    active_size: int = 32
    min_life: int = 200
    w_seed: float = 1.0
    w0: float = 0.2
    w_min: float = 0.01
    n_new: int = 6
    n_mutate: int = 6
    sigma: float = 0.5
    p_add_term: float = 0.3
    n_action_mutate: int = 2
    n_crossover: int = 4
    n_terms: int = 2
    gene_families: tuple = ("naive", "deadend", "obstacle", "distance", "heading")
    blocked_cost: float = 0.0
    keep_seeds: bool = False

    def __post_init__(self):
        if self.fusion not in ("vote", "max"):
            raise ConfigError("learn.fusion", f"must be 'vote' or 'max', got {self.fusion!r}")
        for f in ("beta", "w_seed", "w0", "sigma", "blocked_cost"):
            v = getattr(self, f)
            if not isinstance(v, (int, float)) or not v >= 0:
                raise ConfigError(f"learn.{f}", f"must be a number >= 0, got {v!r}")
        if not self.w_seed > self.w_min or not self.w0 > self.w_min:
            raise ConfigError("learn.w_min", f"must be below w_seed and w0, got {self.w_min!r}")
        if not isinstance(self.keep_seeds, bool):
            raise ConfigError("learn.keep_seeds", f"must be true or false, got {self.keep_seeds!r}")
        if not isinstance(self.gene_families, tuple) or not all(isinstance(f, str) for f in self.gene_families):
            raise ConfigError("learn.gene_families", f"must be a list of predicate family names, got {self.gene_families!r}")
        if not 0 <= self.p_add_term <= 1:
            raise ConfigError("learn.p_add_term", f"must be in [0, 1], got {self.p_add_term!r}")
        for f in ("capacity", "active_size", "n_terms"):
            v = getattr(self, f)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"learn.{f}", f"must be an integer >= 1, got {v!r}")
        for f in ("min_life", "n_new", "n_mutate", "n_action_mutate", "n_crossover"):
            v = getattr(self, f)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f"learn.{f}", f"must be an integer >= 0, got {v!r}")
        if self.capacity < 3:
            raise ConfigError("learn.capacity", f"must hold the 3 naive genes (>= 3), got {self.capacity}")
        if self.keep_seeds and self.active_size < 3:
            raise ConfigError("learn.active_size", f"must hold the 3 kept naive genes (>= 3) with keep_seeds, got {self.active_size}")
        if self.active_size > self.capacity:
            raise ConfigError("learn.active_size", f"N = {self.active_size} exceeds the capacity {self.capacity}")


# --------------------------------------------------------------------------------------------------
# potentials
# --------------------------------------------------------------------------------------------------
def delta_cost(rho_s: torch.Tensor, rho_next: torch.Tensor, rho_start: torch.Tensor) -> torch.Tensor:
    """``dC = (rho(s) - rho(s')) / rho(s0)``, all ``[B]``; 0 where ``rho(s0)`` is 0 or unreachable."""
    from torchnav.world.kernels import INF

    ok = (rho_start > 0) & (rho_start < int(INF)) & (rho_s < int(INF)) & (rho_next < int(INF))
    d = (rho_s - rho_next).double() / rho_start.clamp(min=1).double()
    return torch.where(ok, d, torch.zeros_like(d))


def blocked_charge(pos, head, pos2, head2, rho_start: torch.Tensor, cost: float) -> torch.Tensor:
    """``[B] float64`` ``cost / rho(s0)`` where the step ``(pos, head) -> (pos2, head2)`` left the state
    unchanged (a forward into an obstacle), else 0; 0 everywhere when ``cost`` is 0.

    Every potential gives such a step ``dC = 0`` exactly (``s' = s``); the learner subtracts this charge
    from ``dC`` (see :attr:`LearnConfig.blocked_cost`).
    """
    same = (pos == pos2).all(-1) & (head == head2)
    if not cost:
        return torch.zeros(same.shape, dtype=torch.float64, device=same.device)
    return same.double() * (float(cost) / rho_start.to(same.device).clamp(min=1).double())


def field_at(dist: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
    """``[B] int64`` ``dist [B, H, W, 4]`` at the states ``(pos [B, 2], heading [B])`` (on ``dist.device``)."""
    b = torch.arange(pos.shape[0], device=dist.device)
    p = pos.to(dist.device)
    return dist[b, p[:, 0], p[:, 1], heading.to(dist.device)].to(torch.int64)


class RetroBuffer:
    """Ring buffer of the last ``M`` steps of ``B`` robots, for the retrospective potential.

    Each entry holds the step's states ``s, s'`` and its credit shares ``[B, G]``; the step taken at
    time ``t`` is settled at ``t + M`` against the field of that time, or at episode end against the
    final field. ``M = 0`` settles every step immediately (the classical potential).
    """

    def __init__(self, M: int, B: int, G: int, device):
        self.M = int(M)
        n = max(self.M, 1)
        self.pos = torch.zeros(n, B, 2, dtype=torch.int64, device=device)
        self.head = torch.zeros(n, B, dtype=torch.int64, device=device)
        self.pos2 = torch.zeros(n, B, 2, dtype=torch.int64, device=device)
        self.head2 = torch.zeros(n, B, dtype=torch.int64, device=device)
        self.share = torch.zeros(n, B, G, device=device)
        self.valid = torch.zeros(n, B, dtype=torch.bool, device=device)
        self.t = 0

    def push(self, pos, head, pos2, head2, share, valid):
        """Store step ``t``; returns the entry it displaces (due now) as a tuple, or None."""
        if self.M == 0:
            return (pos, head, pos2, head2, share, valid)
        i = self.t % self.M
        out = None
        if self.t >= self.M:
            out = (self.pos[i].clone(), self.head[i].clone(), self.pos2[i].clone(), self.head2[i].clone(),
                   self.share[i].clone(), self.valid[i].clone())
        self.pos[i], self.head[i], self.pos2[i], self.head2[i] = pos, head, pos2, head2
        self.share[i], self.valid[i] = share, valid
        self.t += 1
        return out

    def drain(self, robots: torch.Tensor):
        """Pop every stored entry of the robots ``robots [B] bool`` (their episodes just ended)."""
        if self.M == 0 or not bool(robots.any()):
            return []
        out = []
        for i in range(min(self.t, self.M)):
            sel = self.valid[i] & robots
            if bool(sel.any()):
                out.append((self.pos[i], self.head[i], self.pos2[i], self.head2[i], self.share[i], sel.clone()))
                self.valid[i] &= ~robots
        return out


# --------------------------------------------------------------------------------------------------
# credit
# --------------------------------------------------------------------------------------------------
def vote_shares(c: torch.Tensor, action: torch.Tensor, alive: torch.Tensor, taken: torch.Tensor) -> torch.Tensor:
    """pi_2 credit shares ``[P, R, G]``: ``c_g / Z`` over alive genes with the performed action and
    ``c_g > 0`` (``Z`` their sum); 0 elsewhere. ``c [P, R, G]``, ``action, alive [P, G]``, ``taken [P, R]``."""
    m = alive[:, None, :] & (action[:, None, :] == taken[:, :, None]) & (c > 0)
    cc = torch.where(m, c, torch.zeros_like(c))
    Z = cc.sum(-1, keepdim=True)
    return torch.where(Z > 0, cc / torch.where(Z > 0, Z, torch.ones_like(Z)), torch.zeros_like(cc))


def max_shares(responsible: torch.Tensor, G: int) -> torch.Tensor:
    """pi_1 credit shares ``[P, R, G]``: 1 for the responsible gene, 0 elsewhere (none when -1)."""
    out = torch.zeros(responsible.shape + (G,), device=responsible.device)
    ok = responsible >= 0
    out[ok] = torch.nn.functional.one_hot(responsible[ok], G).float()
    return out


def credit(shares: torch.Tensor, reward: torch.Tensor) -> torch.Tensor:
    """``[P, G]`` weight change: ``sum_r R[p, r] * share[p, r, g]`` (the batch's credit summed per step).
    ``shares [P, R, G]``, ``reward [P, R]``."""
    return torch.einsum("prg,pr->pg", shares, reward.to(shares.dtype))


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
