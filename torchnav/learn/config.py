"""Typed configuration records for training runs, read from TOML files with command-line overrides.

A run file has top-level keys (``name``, ``generations``, ...) and the tables ``[env]``,
``[train_domains]``, ``[heldout_domains]``, ``[learn]``, ``[tune]`` and an array ``[[pools]]``. Unknown keys and
wrong types raise :class:`~torchnav.errors.ConfigError` naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from torchnav.errors import ConfigError
from torchnav.world.env import EnvConfig
from torchnav.world.sets import DomainsConfig

POTENTIALS = ("supervised", "classical", "retrospective")
COVERING = ("off", "end", "step")
ON_CYCLE = ("kill", "fail", "off")
ACCEPT = ("none", "length")
TIE_BREAKS = ("none", "diluter", "seed_margin")
CREDITS = ("voters", "counterfactual")
# the default families of new genes and of the tuner: the heuristic predicates and heading
HEURISTIC_FAMILIES = ("naive", "deadend", "obstacle", "distance", "heading")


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
            keyed block (:class:`~torchnav.policy.genes.KeyedGenes`): key = that state's code
            (:mod:`torchnav.policy.keys`), ``key_alpha = 1``, no other term (so ``c = +1`` at that state and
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
        key_scheme: the state code, ``"origin+view"`` (default) or ``"origin"`` (:mod:`torchnav.policy.keys`).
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
            no longer pass; it counts as a failure in the learning-episode costs). Why: hindsight
            covering genes are right only in the memory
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
    gene_families: tuple = HEURISTIC_FAMILIES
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
        from torchnav.policy.keys import SCHEMES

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


@dataclass(frozen=True)
class TuneConfig:
    """Settings of ``torchnav tune`` (the ``[tune]`` table of a run file).

    Attributes:
        rounds: DAgger rounds (roll out the hard policy, add its states, tune).
        steps: Adam steps per round.
        lr: Adam learning rate on ``alpha``.
        tau: temperature of the relaxation (:func:`soft_vote`); smaller is closer to pi_2.
        families: predicate families whose columns are collected and tuned (names as in
            ``learn.gene_families``).
        extra_per_action: extra genes per action next to the 3 naive seeds, the free parameters
            beyond the seeds. Each starts as its action's seed plus ``n_terms`` random terms over
            ``families`` of total ``|alpha|`` mass ``init_scale`` (the seed term has mass 1), so the
            initial hard policy is still pi_0 (a fully random gene usually is not: under pi_2 a
            forward gene with ``c = 1`` ties with, and so beats, every naive turn).
        n_terms: random terms of each extra gene's initial alpha.
        init_scale: ``|alpha|`` mass of those random terms, relative to the seed term; below 1.
        w_extra: weight of each extra gene (the seeds have ``learn.w_seed``). Weights are not tuned.
        tune_seeds: also tune the seeds' alpha (else they stay one-hot on ``naive[a]``).
        max_samples: keep at most this many collected states per pool (the newest).
    """

    rounds: int = 8
    steps: int = 200
    lr: float = 0.05
    tau: float = 0.3
    families: tuple = HEURISTIC_FAMILIES
    extra_per_action: int = 4
    n_terms: int = 3
    init_scale: float = 0.1
    w_extra: float = 0.5
    tune_seeds: bool = True
    max_samples: int = 400_000

    def __post_init__(self):
        for f, lo in (("rounds", 0), ("steps", 0), ("extra_per_action", 0), ("n_terms", 1), ("max_samples", 1)):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ConfigError(f"tune.{f}", f"must be an integer >= {lo}, got {v!r}")
        if not isinstance(self.tune_seeds, bool):
            raise ConfigError("tune.tune_seeds", f"must be true or false, got {self.tune_seeds!r}")
        if isinstance(self.init_scale, bool) or not isinstance(self.init_scale, (int, float)) or not 0 <= self.init_scale < 1:
            raise ConfigError("tune.init_scale", f"must be a number in [0, 1), got {self.init_scale!r}")
        for f in ("lr", "tau", "w_extra"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf"):
                raise ConfigError(f"tune.{f}", f"must be a finite number > 0, got {v!r}")
        if not isinstance(self.families, tuple) or not self.families or not all(isinstance(f, str) for f in self.families):
            raise ConfigError("tune.families", f"must be a non-empty list of predicate family names, got {self.families!r}")


@dataclass(frozen=True)
class PoolSpec:
    """One independent gene pool of a run.

    Attributes:
        name: label in logs and tables.
        potential: ``supervised`` (true-map distance), ``classical`` (memory-map distance, M = 0) or
            ``retrospective`` (credit for step t settled at t + M, ``M = M0 + dM * generation``).
        M0, dM: the retrospective delay schedule.
        seed_naive: start from the 3 naive genes.
    """

    name: str = "supervised"
    potential: str = "supervised"
    M0: int = 0
    dM: int = 2
    seed_naive: bool = True

    def __post_init__(self):
        if self.potential not in POTENTIALS:
            raise ConfigError("pools.potential", f"must be one of {POTENTIALS}, got {self.potential!r}")
        if not isinstance(self.M0, int) or self.M0 < 0 or not isinstance(self.dM, int) or self.dM < 0:
            raise ConfigError("pools.M0", f"M0 and dM must be integers >= 0, got {self.M0!r}, {self.dM!r}")

    def delay(self, generation: int) -> int:
        """The retrospective delay ``M`` at ``generation`` (0 for the other potentials)."""
        if self.potential == "retrospective":
            return self.M0 + self.dM * generation
        return 0


@dataclass(frozen=True)
class TrainConfig:
    """A whole training run.

    Attributes:
        name: run folder ``runs/<name>/``.
        generations: generations to train (a generation = one episode in every training domain).
        seed: the learning RNG seed (the maps have their own seeds).
        mode: ``batch`` (all domains as one batch) or ``sequential`` (one domain after another in
            random order, as in the paper).
        predicates: predicate preset (see :data:`torchnav.policy.predicates.PRESETS`).
        device: torch device.
        eval_every: held-out evaluation every k generations (0 = never); the frozen pool (as checkpointed,
            no learning).
        frozen_every: evaluation of the frozen pool on the training domains every k generations (0 =
            never; default 5, as eval_every); the trainer keeps the best frozen pool so far (``torchnav eval RUN
            --best``). Choose ``generations`` a multiple of both so that the last pool is evaluated.
        paths_every: log a PNG of a few paths every k generations (0 = never).
        env, train_domains, heldout_domains, learn, pools: the sub-records.
        tune: the gradient tuner's settings (``torchnav tune``; :class:`~torchnav.learn.gradient.TuneConfig`).
    """

    name: str = "run"
    generations: int = 30
    seed: int = 0
    mode: str = "batch"
    predicates: str = "paper"
    device: str = "cpu"
    eval_every: int = 5
    frozen_every: int = 5
    paths_every: int = 10
    env: EnvConfig = field(default_factory=EnvConfig)
    train_domains: DomainsConfig = field(default_factory=DomainsConfig)
    heldout_domains: DomainsConfig = field(default_factory=lambda: DomainsConfig(n=20, seed=1))
    learn: LearnConfig = field(default_factory=LearnConfig)
    pools: tuple = (PoolSpec(),)
    tune: TuneConfig = field(default_factory=TuneConfig)

    def __post_init__(self):
        if self.mode not in ("batch", "sequential"):
            raise ConfigError("mode", f"must be 'batch' or 'sequential', got {self.mode!r}")
        for f in ("generations", "eval_every", "frozen_every", "paths_every"):
            v = getattr(self, f)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f, f"must be an integer >= 0, got {v!r}")
        if not self.pools:
            raise ConfigError("pools", "need at least one pool")
        names = [p.name for p in self.pools]
        if len(set(names)) != len(names):
            raise ConfigError("pools.name", f"pool names must be unique, got {names}")
        from torchnav.policy.predicates import PRESETS

        if self.predicates not in PRESETS:
            raise ConfigError("predicates", f"must be one of {sorted(PRESETS)}, got {self.predicates!r}")

    def predicate_set(self, shape: tuple[int, int]):
        """The run's predicate set (preset ``predicates``, radius ``env.radius``) for ``shape = (H, W)``."""
        from torchnav.policy.predicates import predicate_set

        return predicate_set(self.predicates, *shape, radius=self.env.radius)


_SUB = {"env": EnvConfig, "train_domains": DomainsConfig, "heldout_domains": DomainsConfig, "learn": LearnConfig,
        "tune": TuneConfig}


def _coerce(key: str, value, default, source):
    """Check ``value`` against the type of the field's default; tuples accept lists."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, tuple):
        ok = isinstance(value, (list, tuple))
        value = tuple(value) if ok else value
    else:
        ok = True
    if not ok:
        raise ConfigError(key, f"expected {type(default).__name__}, got {type(value).__name__} {value!r}", source)
    return value


def _build(cls, data: dict, prefix: str, source):
    known = {f.name: f for f in fields(cls)}
    inst = cls()
    kwargs = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if k not in known:
            raise ConfigError(key, f"unknown key (expected one of {sorted(known)})", source)
        if cls is TrainConfig and k in _SUB:
            if not isinstance(v, dict):
                raise ConfigError(key, f"expected a table, got {type(v).__name__}", source)
            kwargs[k] = _build(_SUB[k], v, f"{k}.", source)
        elif cls is TrainConfig and k == "pools":
            if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
                raise ConfigError(key, "expected an array of tables [[pools]]", source)
            kwargs[k] = tuple(_build(PoolSpec, x, "pools.", source) for x in v)
        else:
            kwargs[k] = _coerce(key, v, getattr(inst, k), source)
    try:
        return cls(**kwargs)
    except ConfigError as e:
        field_name = e.field if e.field.startswith(prefix) or "." in e.field else f"{prefix}{e.field}"
        raise ConfigError(field_name, str(e).split(": ", 1)[-1], source) from None


def to_dict(cfg) -> dict:
    """A plain, TOML-able dict of a config record (tuples as lists)."""
    def conv(x):
        if dataclasses.is_dataclass(x):
            return {f.name: conv(getattr(x, f.name)) for f in fields(x)}
        if isinstance(x, (tuple, list)):
            return [conv(v) for v in x]
        return x

    return conv(cfg)


def from_dict(data: dict, source: str | None = None) -> TrainConfig:
    """Build a :class:`TrainConfig` from a dict (as read from TOML), validating every key."""
    return _build(TrainConfig, data, "", source)


def parse_value(text: str):
    """A ``--set`` value: TOML syntax (``3``, ``0.5``, ``"vote"``, ``[1, 2]``, ``true``), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``key=value`` overrides (dotted keys into tables, e.g. ``learn.beta=2``) to ``data``."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(item, "override must look like key=value (e.g. learn.beta=2)", "--set")
        key, text = item.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if len(parts) == 1:
            out[key] = parse_value(text)
        elif len(parts) == 2 and parts[0] != "pools":
            out.setdefault(parts[0], {})
            if not isinstance(out[parts[0]], dict):
                raise ConfigError(key, f"{parts[0]} is not a table", "--set")
            out[parts[0]][parts[1]] = parse_value(text)
        else:
            raise ConfigError(key, "expected 'key' or 'table.key' (pools are set in the TOML file)", "--set")
    return out


def load_config(path, overrides: list[str] = ()) -> TrainConfig:
    """Read a TOML run file, apply ``--set`` overrides, validate."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError("--config", f"no such file: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError("toml", str(e), str(path)) from None
    data = apply_overrides(data, list(overrides))
    return from_dict(data, source=str(path))
