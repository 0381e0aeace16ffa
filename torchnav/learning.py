"""The learner (SPEC section 6): potentials, shared-reward credit, zones, death and genetic operators.

Everything here is a batched tensor function over ``P`` pools; the trainer (:mod:`torchnav.train`)
strings them together. Randomness is drawn in ``sample_*`` functions from an explicit
``torch.Generator`` and applied by pure transforms, so tests can pass hand-made noise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from torchnav.errors import ConfigError
from torchnav.genes import ROLE_COVER, ROLE_DILUTER, GenePool, KeyedGenes, sample_alpha

POTENTIALS = ("supervised", "classical", "retrospective")
COVERING = ("off", "end", "step")
ON_CYCLE = ("kill", "fail", "off")
ACCEPT = ("none", "length")
TIE_BREAKS = ("none", "diluter", "seed_margin")
CREDITS = ("voters", "counterfactual")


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

    Covering, keys, tie-break and credit (none in the paper; every default is the paper's rule, so a
    config that does not name them trains exactly as before):

        covering: ``"off"`` (default), ``"end"`` or ``"step"``. XCS-style covering: where the action a
            robot took had a positive regret under its pool's own potential (``rho(s'_a) - min_b
            rho(s'_b) > 0``; supervised: the true map at once; classical and retrospective: the memory
            map when the step is settled, ``M`` steps later), a *covering gene* is added to the pool's
            keyed block (:class:`~torchnav.genes.KeyedGenes`): key = that state's code
            (:mod:`torchnav.keys`), ``key_alpha = 1``, no other term (so ``c = +1`` at that state and
            ``-1`` everywhere else), action = the best action under the same potential (ties forward,
            left, right), weight ``w_cover``, born mature and active. ``"end"`` records the states
            during the episode and adds the genes after it; ``"step"`` adds each gene as soon as its
            regret is known (supervised: before the action is taken, which is then decided again with
            the new gene; retrospective: at settle time, for later visits). A state whose key already
            has a live covering gene in the pool is skipped.
        cover_potentials: the potentials whose pools cover (default all three).
        cover_per_episode: at most this many new covering genes (not tabu, key not yet covered) per
            robot and episode, the first ones of the episode (0 = no limit). It does not limit the
            supervised pool's ``"step"`` genes (each is exact and acts at once). With
            ``cover_accept = "length"`` a domain's genes are accepted or rejected together, so a small
            number makes the test precise.
        cover_capacity: keyed slots per pool (covering genes and diluters). Keyed genes are outside
            the active-zone count ``N`` and the GA's slots (they are never a GA parent and never
            evicted for a child). When the block is full, a new covering gene takes the slots of the
            covering gene idle longest (steps since it last acted, or since birth, if more than 0) and
            its diluters (``evict_idle``, default True), else it is skipped (history:
            ``cover_skipped``).
        evict_idle: see ``cover_capacity``. Why: hindsight covering genes of the retrospective pool
            pile up at states the policy no longer visits (measured on the 20 paper maps: the block of
            1024 slots was full after 6 generations and the pool stopped learning).
        key_scheme: the state code, ``"origin+view"`` (default) or ``"origin"`` (:mod:`torchnav.keys`).
        tie_break: ``"none"`` (default), ``"diluter"`` or ``"seed_margin"``. Under pi_2 a covering
            gene's camp scores exactly 1 at its state, and so does a lone naive seed's camp; ties go to
            the lower action, so without help a correction to ``right`` (or to ``left`` against
            ``forward``) never acts. ``"diluter"``: each covering gene comes with a diluter for each of
            the two other actions, a keyed gene with ``key_alpha = 1`` and ``1/3`` on each
            ``naive[...]`` predicate: since exactly one naive predicate is +1, ``alpha . b = -1/3``
            always, so ``c = 1/3`` at the key's state and ``-2/3`` elsewhere. At its state it pulls
            that camp's weighted mean below 1 and so the covering gene's camp wins; elsewhere it never
            votes. Diluters take no credit (weight ``w_diluter``, fixed) and die with their covering
            gene. ``"seed_margin"``: the naive seeds get ``seed_margin`` on each naive predicate
            besides their own, so a seed's condition is ``(1 - m) / (1 + 3 m) < 1`` where it votes
            (and negative elsewhere: the initial policy is still pi_0); any vote of exactly 1 beats a
            camp of seeds.
        seed_margin: ``m`` above (default 0.05: seeds vote 0.826).
        w_cover, w_diluter: initial weights of covering genes and (fixed) weights of diluters.
        credit: ``"voters"`` (default; the paper: the reward of the action taken goes to the genes
            that voted for it, ``R c_g / Z``) or ``"counterfactual"``: every gene with ``c_g > 0`` is
            paid the reward of its *own* action, ``beta * (rho(s) - rho(s'_a)) / rho(s0)``, shared
            within its camp by ``c_g / Z_a``, whether or not that action was taken (for the camp of the
            action taken this is the paper's credit). It needs each action's successor potential only,
            so it exists for every potential (classical/retrospective: on the field at settle time).
            Needs ``fusion = "vote"``.
        cover_probation: (with covering) a covering gene acts in the evaluated, frozen pool only once it
            has acted in a learning episode (voted for the action taken) and is still alive after it;
            in learning episodes every live keyed gene acts. Default True. Why: a covering gene of the
            classical or retrospective potential is a hindsight correction (the memory of the settle
            time knew more than the robot will when it takes the correction), and untested ones put
            the frozen pool into loops (measured: frozen C = 10, step cap, on office-s0-00 while the
            learning episodes ended at 1.6-2.3). Supervised covering genes made with ``"step"`` act at
            once and are never on probation.
        on_cycle: (with covering) what happens when a robot is back at a state with its memory
            unchanged since the last visit (a stateless policy then cycles until the step cap):
            ``"kill"`` (default) every covering gene that acted for that robot since that visit dies at
            once and the step is decided again; ``"fail"`` the robot's episode ends there as a failure
            (its length is the cap; with ``cover_accept = "length"`` the untested genes of its domain
            are then rejected, and the pool's tested genes stay as they were); ``"off"``. Why: a
            hindsight correction (turn away from what the robot would only see by going there) is
            undone by the naive genes, which do not know what the correction knew,
            and the 2-step cycle of turns costs the pool nothing under any potential (turn regret 1
            earns 0), so weight-based death alone let the robot sit at the cap.
        cover_accept: ``"none"`` (default) or ``"length"``: a covering gene is *tested* by the first
            learning episode that could use it (``"step"`` genes of the supervised pool: the episode
            that made them; the others: the next one) and at the end of that episode the untested genes
            of each training domain are accepted if that domain's episode was no longer than its best
            accepted episode so far (``|p|``, the robot's own step count: no map knowledge), else they
            die and their ``(key, action)`` is never proposed again (``tabu``). With ``"length"`` the
            frozen pool acts with accepted genes only, covering genes do not die by weight (death is
            by rejection, or eviction when idle; their weight is held at ``w_min`` at least), the
            classical and retrospective pools add their genes at the episode's end, and the trainer
            stops a learning episode that has run longer than its domain's best accepted one (it can
            no longer pass; it counts as a failure in the learning-episode costs). Why: hindsight covering genes are right only in the memory
            context they were made in; measured on office-s0-00..04 with ``"none"``, the retrospective
            frozen pool reached 1.06-1.86 at its best but ended at 10 (the step cap) on 2 of 5 maps and
            above naive on a third. With ``"length"`` the frozen pool of every domain is, at every
            generation, exactly a configuration that a learning episode ran (the policy is
            deterministic and keyed genes fire only on their own floor), so its cost never rises.
        cover_chain: (classical and retrospective pools) a proposal is a chain of up to this many
            covering genes: the state where the taken action had a positive regret, then the states
            along the greedy path of the same settle-time field from there (:func:`hindsight_chain`),
            each with its best action; the chain counts as one proposal for ``cover_per_episode`` and
            is tested as a whole. Default 1 (a single gene). Why: a hindsight correction that turns
            away from a dead end the robot has not seen yet is undone by the naive genes at the next
            state (they do not know what the correction knew): measured on the 20 paper maps, about 3
            of 4 single-gene proposals were rejected, most of them for a cycle.
        cover_min_regret: (classical and retrospective pools) a state is proposed only where the taken
            action's regret under the settle-time field is at least this many steps. Default 1 (any
            positive regret).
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
    covering: str = "off"
    cover_potentials: tuple = POTENTIALS
    cover_per_episode: int = 0
    cover_capacity: int = 1024
    key_scheme: str = "origin+view"
    tie_break: str = "none"
    seed_margin: float = 0.05
    w_cover: float = 1.0
    w_diluter: float = 1.0
    credit: str = "voters"
    cover_probation: bool = True
    on_cycle: str = "kill"
    evict_idle: bool = True
    cover_accept: str = "none"
    cover_chain: int = 1
    cover_min_regret: int = 1

    def __post_init__(self):
        from torchnav.keys import SCHEMES

        for f, allowed in (("covering", COVERING), ("tie_break", TIE_BREAKS), ("credit", CREDITS), ("key_scheme", SCHEMES),
                           ("on_cycle", ON_CYCLE), ("cover_accept", ACCEPT)):
            if getattr(self, f) not in allowed:
                raise ConfigError(f"learn.{f}", f"must be one of {list(allowed)}, got {getattr(self, f)!r}")
        if not isinstance(self.cover_potentials, tuple) or not all(p in POTENTIALS for p in self.cover_potentials):
            raise ConfigError("learn.cover_potentials", f"must be a list of {list(POTENTIALS)}, got {self.cover_potentials!r}")
        for f in ("cover_probation", "evict_idle"):
            if not isinstance(getattr(self, f), bool):
                raise ConfigError(f"learn.{f}", f"must be true or false, got {getattr(self, f)!r}")
        if isinstance(self.cover_min_regret, bool) or not isinstance(self.cover_min_regret, int) or self.cover_min_regret < 1:
            raise ConfigError("learn.cover_min_regret", f"must be an integer >= 1, got {self.cover_min_regret!r}")
        if isinstance(self.cover_chain, bool) or not isinstance(self.cover_chain, int) or self.cover_chain < 1:
            raise ConfigError("learn.cover_chain", f"must be an integer >= 1, got {self.cover_chain!r}")
        for f in ("cover_per_episode", "cover_capacity"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"learn.{f}", f"must be an integer >= 0, got {v!r}")
        if self.covering != "off" and self.cover_capacity < 3:
            raise ConfigError("learn.cover_capacity", f"must hold a covering gene and its diluters (>= 3), got {self.cover_capacity}")
        if not isinstance(self.seed_margin, (int, float)) or isinstance(self.seed_margin, bool) or not 0 < self.seed_margin < 1:
            raise ConfigError("learn.seed_margin", f"must be a number in (0, 1), got {self.seed_margin!r}")
        for f in ("w_cover", "w_diluter"):
            v = getattr(self, f)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > self.w_min:
                raise ConfigError(f"learn.{f}", f"must be a number above w_min = {self.w_min}, got {v!r}")
        if self.credit == "counterfactual" and self.fusion != "vote":
            raise ConfigError("learn.credit", "'counterfactual' shares credit within vote camps and needs fusion = 'vote'")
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
    from torchnav.kernels import INF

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


def camp_shares(c: torch.Tensor, action: torch.Tensor, credited: torch.Tensor) -> torch.Tensor:
    """Counterfactual credit shares ``[P, R, G]``: ``c_g / Z_a`` for every credited gene with ``c_g > 0``,
    ``Z_a`` the sum of ``c`` over the credited genes of the same action with ``c > 0`` (0 elsewhere).
    For the camp of the action taken this equals :func:`vote_shares`. ``c [P, R, G]``,
    ``action, credited [P, G]``."""
    from torchnav.fusion import A

    m = credited[:, None, :] & (c > 0)
    cc = torch.where(m, c, torch.zeros_like(c))
    onehot = torch.nn.functional.one_hot(action, A).to(c.dtype)  # [P, G, A]
    Z = torch.einsum("prg,pga->pra", cc, onehot)  # [P, R, A]
    Zg = torch.gather(Z, 2, action[:, None, :].expand_as(cc))  # [P, R, G]
    return torch.where(Zg > 0, cc / torch.where(Zg > 0, Zg, torch.ones_like(Zg)), torch.zeros_like(cc))


def counterfactual_credit(shares: torch.Tensor, action: torch.Tensor, reward: torch.Tensor) -> torch.Tensor:
    """``[P, G]`` weight change ``sum_r share[p, r, g] * reward[p, r, action[p, g]]``: every voter paid the
    reward of its own action. ``shares [P, R, G]``, ``action [P, G]``, ``reward [P, R, 3]``."""
    r = torch.gather(reward.to(shares.dtype), 2, action[:, None, :].expand(shares.shape))  # [P, R, G]
    return (shares * r).sum(1)


def action_delta_cost(rho_s: torch.Tensor, rho3: torch.Tensor, rho_start: torch.Tensor, blocked: torch.Tensor,
                      blocked_cost: float = 0.0) -> torch.Tensor:
    """``[B, 3] float64`` ``dC`` of forward, left and right from states with potential ``rho_s [B]`` to
    successors with ``rho3 [B, 3]`` (:func:`delta_cost` per action); a blocked forward (``blocked [B]``)
    is also charged ``blocked_cost / rho(s0)`` (see :attr:`LearnConfig.blocked_cost`)."""
    d = delta_cost(rho_s[:, None], rho3, rho_start[:, None])
    if blocked_cost:
        ch = blocked.double().to(d.device) * (float(blocked_cost) / rho_start.to(d.device).clamp(min=1).double())
        d[:, 0] = d[:, 0] - ch
    return d


def field_at3(dist: torch.Tensor, pos3: torch.Tensor, head3: torch.Tensor) -> torch.Tensor:
    """``[B, 3] int64`` ``dist [B, H, W, 4]`` at the three successor states ``(pos3 [B, 3, 2],
    head3 [B, 3])`` (one gather; :func:`field_at` per action)."""
    b = torch.arange(pos3.shape[0], device=dist.device)[:, None]
    p = pos3.to(dist.device)
    return dist[b, p[..., 0], p[..., 1], head3.to(dist.device)].to(torch.int64)


def regret_and_best(rho3: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(regret [B, 3] int64, best [B] int64)`` from successor potentials ``rho3 [B, 3]``:
    ``rho(s'_a) - min_b rho(s'_b)`` and the first best action (ties: forward, left, right)."""
    rho3 = rho3.to(torch.int64)
    return rho3 - rho3.min(1, keepdim=True).values, rho3.argmin(1)


class StepBuffer:
    """Delay line of the last ``M`` steps of ``B`` robots (named ``[B, ...]`` tensors per step), for the
    retrospective potential: the step taken at time ``t`` is settled at ``t + M``, or when the robot's
    episode ends. ``M = 0`` hands every step back at once (the classical potential). Every entry has a
    ``valid [B] bool`` tensor; entries handed back by :meth:`drain` have it restricted to the robots
    that finished."""

    def __init__(self, M: int):
        self.M = int(M)
        self.slots: list[dict | None] = [None] * max(self.M, 1)
        self.t = 0

    def push(self, entry: dict) -> dict | None:
        """Store step ``t``; returns the entry it displaces (due now), or None."""
        if self.M == 0:
            return entry
        i = self.t % self.M
        out = self.slots[i]
        self.slots[i] = dict(entry)  # the tensors are never written in place (drain replaces "valid")
        self.t += 1
        return out

    def drain(self, robots: torch.Tensor) -> list[dict]:
        """Pop every stored entry of the robots ``robots [B] bool`` (their episodes just ended)."""
        if self.M == 0 or not bool(robots.any()):
            return []
        out = []
        for e in self.slots:
            if e is None:
                continue
            sel = e["valid"] & robots
            if bool(sel.any()):
                out.append(dict(e, valid=sel.clone()))
                e["valid"] = e["valid"] & ~robots
        return out


# --------------------------------------------------------------------------------------------------
# covering (keyed genes)
# --------------------------------------------------------------------------------------------------
def naive_columns(columns) -> list[int]:
    """Indices of ``naive[forward|left|right]`` in a keyed block's ``columns``."""
    from torchnav.env import ACTIONS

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
    fingerprint (:func:`torchnav.keys.origin_fingerprint`).

    Only what the robot knows is used: a forward into a known obstacle or off the grid stays put, one
    into an unknown cell is taken as the field takes it (free), and the chain stops at a state whose
    view is not fully known (its code could not be named), at the goal, or where it would repeat."""
    from types import SimpleNamespace

    from torchnav.keys import state_codes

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
    from torchnav.env import ACTIONS

    out = alpha.clone()
    idx = [names.index(f"naive[{a}]") for a in ACTIONS]
    for g in range(3):
        for i in idx:
            out[:, g, i] += margin
    return out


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
