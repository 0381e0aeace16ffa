"""Typed configuration records for training runs, read from TOML files with command-line overrides.

A run file has top-level keys (``name``, ``generations``, ...) and the tables ``[env]``,
``[train_domains]``, ``[heldout_domains]``, ``[learn]`` (the paper's rules) with an optional ``[learn.cover]``
(the covering learner), an optional ``[prior]`` (the learned occupancy prior, with ``[prior.domains]``),
``[tune]`` and an array ``[[pools]]``. Unknown keys and
wrong types raise :class:`~torchnav.errors.ConfigError` naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from torchnav.errors import ConfigError
from torchnav.learn.prior import PriorConfig
from torchnav.policy.predicates import LEARNED_PRESETS, PRESETS, Prior, predicate_set
from torchnav.world.env import EnvConfig
from torchnav.world.sets import DomainsConfig

POTENTIALS = ("supervised", "classical", "retrospective")
CREDITS = ("voters", "counterfactual")
# the default families of new genes and of the tuner: the heuristic predicates and heading
HEURISTIC_FAMILIES = ("naive", "deadend", "obstacle", "distance", "heading")


def _int_at_least(field_name: str, value, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ConfigError(field_name, f"must be an integer >= {lo}, got {value!r}")


def _number_at_least(field_name: str, value, lo: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= lo:
        raise ConfigError(field_name, f"must be a number >= {lo}, got {value!r}")


@dataclass(frozen=True)
class CoverConfig:
    """The covering learner (the ``[learn.cover]`` table; its presence turns covering on).

    Where the action a robot took had a positive regret under its pool's own potential, a *covering
    gene* (a keyed gene whose key is that state's code, :mod:`torchnav.policy.keys`) proposes the best
    action; it is tested by its domain's next learning episode and kept only if that episode got no
    longer (:mod:`torchnav.learn.covering`). docs/model.md, section 6b, gives the rules and the
    measurement behind each value. The defaults are the values of ``configs/paper.toml``.

    Attributes:
        potentials: the potentials whose pools cover.
        capacity: keyed slots ``K`` per pool (a full block gives the slot of the gene idle longest).
        per_episode: at most this many new proposals per robot and episode (0 = no limit); the
            supervised pool's genes, exact and acting at once, are not limited.
        chain: (classical and retrospective pools) a proposal is a chain of up to this many genes
            along the settle-time field.
        min_regret: (classical and retrospective pools) propose only where the taken action wasted
            at least this many steps in hindsight.
        seed_margin: the pi_2 tie-break ``m``: the naive seeds carry ``m`` on every naive predicate, so
            they vote ``(1 - m) / (1 + 3 m) < 1`` and a covering gene's 1 beats them (0 = no tie-break).
        w_cover: the weight a covering gene is born with.
    """

    potentials: tuple = POTENTIALS
    capacity: int = 320
    per_episode: int = 1
    chain: int = 8
    min_regret: int = 4
    seed_margin: float = 0.05
    w_cover: float = 1.0

    def __post_init__(self):
        if not isinstance(self.potentials, tuple) or not all(p in POTENTIALS for p in self.potentials):
            raise ConfigError("learn.cover.potentials", f"must be a list of {list(POTENTIALS)}, got {self.potentials!r}")
        _int_at_least("learn.cover.capacity", self.capacity, 1)
        _int_at_least("learn.cover.per_episode", self.per_episode, 0)
        _int_at_least("learn.cover.chain", self.chain, 1)
        _int_at_least("learn.cover.min_regret", self.min_regret, 1)
        if isinstance(self.seed_margin, bool) or not isinstance(self.seed_margin, (int, float)) or not 0 <= self.seed_margin < 1:
            raise ConfigError("learn.cover.seed_margin", f"must be a number in [0, 1), got {self.seed_margin!r}")
        _number_at_least("learn.cover.w_cover", self.w_cover, 0)


@dataclass(frozen=True)
class LearnConfig:
    """Learner settings shared by every pool of a run: the paper's rules (docs/model.md, section 6),
    and optionally the covering learner (``cover``). Defaults are the paper's rules.

    Attributes:
        fusion: ``"vote"`` (pi_2, the paper's choice) or ``"max"`` (pi_1).
        beta: reward scale, ``r = beta * dC``.
        capacity: dense gene slots ``G`` per pool.
        active_size: ``N``, the size of the active zone.
        min_life: steps a gene must live before it may become active.
        w_seed: initial weight of the 3 naive seed genes (they start mature and active).
        w0: initial weight of every child gene.
        w_min: a gene whose weight falls to ``w_min`` or below dies.
        n_new: random new genes per generation.
        n_mutate: Gaussian alpha mutations per generation (children of weight-chosen parents).
        sigma: standard deviation of the alpha mutation, relative to the gene's mean ``|alpha|``.
        p_add_term: probability that a mutation also adds one new random term.
        n_action_mutate: action mutations per generation.
        n_crossover: crossovers per generation (two weight-chosen parents, uniform mask).
        n_terms: terms of a new random gene.
        gene_families: predicate families new random genes and added terms draw from (empty = every
            predicate); an unknown name is an error.
        blocked_cost: charge for a forward into an obstacle, ``dC = -blocked_cost / rho(s0)`` (0: the
            paper's reward; docs/model.md, section 8).
        keep_seeds: the 3 naive seed genes never die and always act (docs/model.md, section 8).
        credit: ``"voters"`` (the paper: the reward of the action taken goes to the genes that voted for
            it) or ``"counterfactual"`` (every gene with ``c > 0`` is paid the reward of its own action;
            needs ``fusion = "vote"``; docs/model.md, section 6).
        rule: the learning rule, a name in :data:`torchnav.learn.rules.RULES`: how a step's outcome
            becomes credit and vote weights, and which genes the GA breeds from and replaces
            (``"strength"``, the paper's; docs/design.md, "Add a learning rule").
        cover: the covering learner (:class:`CoverConfig`), or None (the paper's learner).
        loop_guard: the learning episodes run the policy with its loop guard
            (:class:`~torchnav.policy.guard.LoopGuard`: at a state repeated with unchanged memory the
            robot takes pi_0's action), as every evaluation does; off, a looping pool runs to the step cap
            (the covering learner ends such an episode itself). Off by default, so that the shipped
            paper configs learn exactly as before; on in ``transfer.toml``, whose pools mix two planners.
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
    credit: str = "voters"
    rule: str = "strength"
    cover: CoverConfig | None = None
    loop_guard: bool = False

    def __post_init__(self):
        if self.fusion not in ("vote", "max"):
            raise ConfigError("learn.fusion", f"must be 'vote' or 'max', got {self.fusion!r}")
        if self.credit not in CREDITS:
            raise ConfigError("learn.credit", f"must be one of {list(CREDITS)}, got {self.credit!r}")
        from torchnav.learn.rules import RULES  # the rules import this module

        if self.rule not in RULES:
            raise ConfigError("learn.rule", f"must be one of {list(RULES)}, got {self.rule!r}")
        if self.credit == "counterfactual" and self.fusion != "vote":
            raise ConfigError("learn.credit", "'counterfactual' shares credit within vote camps and needs fusion = 'vote'")
        if self.cover is not None and self.fusion != "vote":
            raise ConfigError("learn.cover", "covering genes win through pi_2's vote and need fusion = 'vote'")
        for f in ("beta", "w_seed", "w0", "sigma", "blocked_cost"):
            v = getattr(self, f)
            if not isinstance(v, (int, float)) or not v >= 0:
                raise ConfigError(f"learn.{f}", f"must be a number >= 0, got {v!r}")
        if not self.w_seed > self.w_min or not self.w0 > self.w_min:
            raise ConfigError("learn.w_min", f"must be below w_seed and w0, got {self.w_min!r}")
        if self.cover is not None and not self.cover.w_cover > self.w_min:
            raise ConfigError("learn.cover.w_cover", f"must be above w_min = {self.w_min}, got {self.cover.w_cover!r}")
        if not isinstance(self.keep_seeds, bool):
            raise ConfigError("learn.keep_seeds", f"must be true or false, got {self.keep_seeds!r}")
        if not isinstance(self.loop_guard, bool):
            raise ConfigError("learn.loop_guard", f"must be true or false, got {self.loop_guard!r}")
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

    def covers(self, potential: str) -> bool:
        """Whether pools of ``potential`` cover."""
        return self.cover is not None and potential in self.cover.potentials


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
        seed_prior: start from the 3 learned-planner genes too (``prior[a] -> a``, weight ``w_seed``,
            no margin: where ``pi_L`` and ``pi_0`` disagree the pool starts as ``pi_L``); needs a predicate
            set with the ``prior`` family.
    """

    name: str = "supervised"
    potential: str = "supervised"
    M0: int = 0
    dM: int = 2
    seed_naive: bool = True
    seed_prior: bool = False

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
        elitist: at each frozen evaluation, a pool whose frozen training cost is above its best so far
            (the initial pool, evaluated before the first generation, included) goes back to that best
            pool (genes, weights, ages and zones) and learns on from there: a
            generation's credit and GA changes are kept only where they do not make the frozen pool
            worse on the training domains (selection of whole pools over the genes' own). The GA's random
            state is not rewound, so the next generations try other changes. Needs ``frozen_every > 0``;
            not with the covering learner (its ledger has no snapshot to go back to). Off by default.
        paths_every: log a PNG of a few paths every k generations (0 = never).
        env, train_domains, heldout_domains, learn, pools: the sub-records.
        tune: the gradient tuner's settings (``torchnav tune``; :class:`~torchnav.learn.gradient.TuneConfig`).
        prior: the learned occupancy prior (:class:`~torchnav.learn.prior.PriorConfig`, the ``[prior]``
            table), trained before the first generation; None without one. A predicate preset with a
            learned family (``transfer``) needs it.
    """

    name: str = "run"
    generations: int = 30
    seed: int = 0
    mode: str = "batch"
    predicates: str = "paper"
    device: str = "cpu"
    eval_every: int = 5
    frozen_every: int = 5
    elitist: bool = False
    paths_every: int = 10
    env: EnvConfig = field(default_factory=EnvConfig)
    train_domains: DomainsConfig = field(default_factory=DomainsConfig)
    heldout_domains: DomainsConfig = field(default_factory=lambda: DomainsConfig(n=20, seed=1))
    learn: LearnConfig = field(default_factory=LearnConfig)
    pools: tuple = (PoolSpec(),)
    tune: TuneConfig = field(default_factory=TuneConfig)
    prior: PriorConfig | None = None

    def __post_init__(self):
        if self.mode not in ("batch", "sequential"):
            raise ConfigError("mode", f"must be 'batch' or 'sequential', got {self.mode!r}")
        for f in ("generations", "eval_every", "frozen_every", "paths_every"):
            v = getattr(self, f)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f, f"must be an integer >= 0, got {v!r}")
        if not isinstance(self.elitist, bool):
            raise ConfigError("elitist", f"must be true or false, got {self.elitist!r}")
        if self.elitist and not self.frozen_every:
            raise ConfigError("elitist", "needs frozen_every > 0 (it acts at the frozen evaluations)")
        if self.elitist and self.learn.cover is not None:
            raise ConfigError("elitist", "cannot be combined with [learn.cover] (the covering ledger has no snapshot "
                              "to go back to)")
        if not self.pools:
            raise ConfigError("pools", "need at least one pool")
        names = [p.name for p in self.pools]
        if len(set(names)) != len(names):
            raise ConfigError("pools.name", f"pool names must be unique, got {names}")
        if self.predicates not in PRESETS:
            raise ConfigError("predicates", f"must be one of {sorted(PRESETS)}, got {self.predicates!r}")
        if self.predicates in LEARNED_PRESETS and self.prior is None:
            raise ConfigError("prior", f"predicates = {self.predicates!r} has a learned family: the run file needs a "
                              "[prior] table (e.g. configs/transfer.toml)")
        if self.predicates not in LEARNED_PRESETS and any(p.seed_prior for p in self.pools):
            raise ConfigError("pools.seed_prior", f"needs a predicate set with the prior family (e.g. predicates = "
                              f"\"transfer\"), got {self.predicates!r}")

    def family_settings(self) -> dict[str, dict]:
        """The predicate families' own settings from the run file, by family name (the ``settings`` of
        :func:`~torchnav.policy.predicates.predicate_set`): the learned family's are the ``[prior]``
        fields its class names (:attr:`Prior.SETTINGS <torchnav.policy.predicates.Family.SETTINGS>`)."""
        if self.predicates not in LEARNED_PRESETS:
            return {}
        return {Prior.family_name: {k: getattr(self.prior, k) for k in Prior.SETTINGS}}

    def predicate_set(self, shape: tuple[int, int]):
        """The run's predicate set (preset ``predicates``, radius ``env.radius``, the families' settings,
        :meth:`family_settings`) for ``shape = (H, W)``; a learned family starts untrained."""
        return predicate_set(self.predicates, *shape, radius=self.env.radius, settings=self.family_settings())


_SUB = {"env": EnvConfig, "train_domains": DomainsConfig, "heldout_domains": DomainsConfig, "learn": LearnConfig,
        "tune": TuneConfig}
# optional tables and tables inside tables: [learn.cover], [prior], [prior.domains]
_NESTED = {(LearnConfig, "cover"): CoverConfig, (TrainConfig, "prior"): PriorConfig, (PriorConfig, "domains"): DomainsConfig}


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
        elif (cls, k) in _NESTED:
            if v is not None and not isinstance(v, dict):
                raise ConfigError(key, f"expected a table [{key}], got {type(v).__name__}", source)
            kwargs[k] = None if v is None else _build(_NESTED[cls, k], v, f"{key}.", source)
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
    pairs = []
    for item in overrides:
        if "=" not in item:
            raise ConfigError(item, "override must look like key=value (e.g. learn.beta=2)", "--set")
        key, text = item.split("=", 1)
        pairs.append((key.strip(), parse_value(text)))
    return apply_values(data, pairs)


def apply_values(data: dict, pairs, source: str = "--set") -> dict:
    """A copy of ``data`` with each ``(key, value)`` of ``pairs`` set: ``key`` is ``'key'``,
    ``'table.key'`` or ``'learn.cover.key'`` / ``'prior.domains.key'`` (the keys ``--set`` takes; pools
    are set in the TOML file), ``value`` a TOML value. The caller's dicts are never written; a bad key
    raises :class:`ConfigError` naming it and ``source``. The values are checked later, by
    :func:`from_dict`."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for key, value in pairs:
        parts = key.split(".")
        if len(parts) == 1 and key:
            out[key] = value
        elif 2 <= len(parts) <= 3 and parts[0] != "pools" and all(parts):
            table = out
            for i, part in enumerate(parts[:-1]):
                sub = table.get(part)
                if not isinstance(sub, (dict, type(None))):
                    raise ConfigError(key, f"{'.'.join(parts[: i + 1])} is not a table", source)
                table[part] = dict(sub or {})  # a copy: the caller's dict is never written
                table = table[part]
            table[parts[-1]] = value
        else:
            raise ConfigError(key, "expected 'key', 'table.key' or 'learn.cover.key' / 'prior.domains.key' (pools are set in "
                              "the TOML file)", source)
    return out


def read_run_file(path) -> dict:
    """The table a TOML run file holds. A missing file, a folder, a binary file, a TOML syntax error
    (with its line) and a file that sets nothing (it would silently run the defaults) raise
    :class:`ConfigError` naming the file."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError("--config", f"{path} is a folder (expected a TOML run file)")
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError("--config", f"no such file: {path}") from None
    except OSError as e:
        raise ConfigError("--config", f"cannot read {path}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise ConfigError("--config", f"{path} is not a text file (byte {e.start} is not UTF-8; expected a TOML run file)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError("toml", str(e), str(path)) from None
    if not data:
        raise ConfigError("--config", f"{path} sets nothing (a run file must set at least one key, e.g. "
                          "name = \"mine\"; or use a built-in one, e.g. --config quick)")
    return data


def load_config(path, overrides: list[str] = ()) -> TrainConfig:
    """Read a TOML run file (:func:`read_run_file`), apply ``--set`` overrides, validate."""
    data = apply_overrides(read_run_file(path), list(overrides))
    return from_dict(data, source=str(path))
