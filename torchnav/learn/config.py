"""Typed configuration records for training runs, read from TOML files with command-line overrides.

A run file has top-level keys (``name``, ``generations``, ...) and the tables ``[env]``,
``[train_domains]``, ``[heldout_domains]``, ``[learn]`` (the learner) with ``[learn.cover]`` (the covering
learner, on by default; ``cover = false`` in ``[learn]`` turns it off), an optional ``[prior]`` (the learned
occupancy prior, with ``[prior.domains]``), ``[tune]`` and an array ``[[pools]]``.

The defaults are the paper's experiment as ``configs/paper.toml`` ships it (but the run's name), and a run
file states only what it changes: a table starts from its field's default (``[heldout_domains]`` from seed
1), a key the file does not name keeps it. Each field's doc is the string under it. Every record checks its
fields with one helper, :func:`~torchnav.errors.check_fields` (the type hint and the :func:`~torchnav.errors.setting`
of each field); unknown keys and bad values raise :class:`~torchnav.errors.ConfigError` naming the key, the
file and what was expected. Tested in ``tests/learn/test_config.py``.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from torchnav.errors import ConfigError, check_fields, field_type, is_kind, setting, tuple_item, type_name
from torchnav.learn.prior import PriorConfig
from torchnav.learn.rules.accuracy import AccuracyConfig
from torchnav.policy.fusion import FUSIONS
from torchnav.learn.potentials import IN_EPISODES, POTENTIALS, SAMPLED
from torchnav.policy.predicates import DEFAULT_GENE_FAMILIES, LEARNED_PRESETS, PRESETS, Prior, predicate_set
from torchnav.world.env import EnvConfig
from torchnav.world.sets import DomainsConfig

CREDITS = ("voters", "counterfactual")


def _rule_names() -> tuple:
    from torchnav.learn.rules import RULES  # late: read when a config is checked, the registry as it is then

    return tuple(RULES)


@dataclass(frozen=True)
class CoverConfig:
    """The covering learner (the ``[learn.cover]`` table; on by default, ``cover = false`` in ``[learn]``
    turns it off).

    Where the action a robot took had a positive regret under its pool's own potential, a *covering
    gene* (a keyed gene whose key is that state's code, :mod:`torchnav.policy.keys`) proposes the best
    action; it is tested by its domain's next learning episode and kept only if that episode got no
    longer (:mod:`torchnav.learn.covering`). docs/model.md, section 6b, gives the rules and the
    measurement behind each value.
    """

    potentials: tuple[str, ...] = setting(("supervised", "retrospective", "classical"), choices=IN_EPISODES)
    """The potentials whose pools cover."""
    capacity: int = setting(320, ge=1)
    """Keyed slots ``K`` per pool (a full block gives the slot of the gene idle longest; the paper's run
    uses at most 275)."""
    per_episode: int = setting(1, ge=0)
    """At most this many new proposals per robot and episode (0 = no limit); the supervised pool's genes,
    exact and acting at once, are not limited."""
    chain: int = setting(8, ge=1)
    """(classical and retrospective pools) a proposal is a chain of up to this many genes along the
    settle-time field."""
    min_regret: int = setting(4, ge=1)
    """(classical and retrospective pools) propose only where the taken action wasted at least this many
    steps in hindsight."""
    seed_margin: float = setting(0.05, ge=0, lt=1)
    """The pi_2 tie-break ``m``: the naive seeds carry ``m`` on every naive predicate, so they vote
    ``(1 - m) / (1 + 3 m) < 1`` and a covering gene's 1 beats them (0 = no tie-break)."""
    w_cover: float = setting(1.0, ge=0)
    """The weight a covering gene is born with (above ``learn.w_min``)."""

    def __post_init__(self):
        check_fields(self, "learn.cover.")


@dataclass(frozen=True)
class LearnConfig:
    """Learner settings shared by every pool of a run (the ``[learn]`` table): the paper's rules
    (docs/model.md, section 6) as the paper's experiment ships them: pi_2 over the 3 naive seeds, which
    never die, ``beta = 10``, the GA off (docs/model.md, section 6c) and the covering learner on
    (``cover``). The paper's rules as written (every gene may die, the GA on, no covering) are
    ``configs/paper-as-written.toml``."""

    fusion: str = setting("vote", choices=FUSIONS)
    """``"vote"`` (pi_2, the paper's choice) or ``"max"`` (pi_1)."""
    beta: float = setting(10.0, ge=0)
    """Reward scale, ``r = beta * dC``: a generation's credit is about ``beta`` per domain, far above
    ``w0``, so the seeds dominate their camps."""
    capacity: int = setting(3, ge=3, why="it holds the 3 naive genes")
    """Dense gene slots ``G`` per pool; 3 holds only the naive seeds (the GA is off)."""
    active_size: int = setting(3, ge=1)
    """``N``, the size of the active zone (the top ``N`` by weight among genes with age >= ``min_life``)."""
    min_life: int = setting(200, ge=0)
    """Steps a gene must live before it may become active."""
    w_seed: float = setting(1.0, ge=0)
    """Initial weight of the 3 naive seed genes (they start mature and active)."""
    w0: float = setting(0.2, ge=0)
    """Initial weight of every child gene."""
    w_min: float = 0.01
    """A gene whose weight falls to ``w_min`` or below dies (below ``w_seed`` and ``w0``)."""
    n_new: int = setting(0, ge=0)
    """Random new genes per generation (0: the GA is off; the paper's rules as written: 6)."""
    n_mutate: int = setting(0, ge=0)
    """Gaussian alpha mutations per generation (children of weight-chosen parents; as written: 6)."""
    sigma: float = setting(0.5, ge=0)
    """Standard deviation of the alpha mutation, relative to the gene's mean ``|alpha|``."""
    p_add_term: float = setting(1.0, ge=0, le=1)
    """Probability that a mutation also adds one new random term (noise alone leaves a one-term gene, the
    seeds, a clone or its negation)."""
    n_action_mutate: int = setting(0, ge=0)
    """Action mutations per generation (as written: 2)."""
    n_crossover: int = setting(0, ge=0)
    """Crossovers per generation (two weight-chosen parents, uniform mask; as written: 4)."""
    n_terms: int = setting(2, ge=1)
    """Terms of a new random gene."""
    gene_families: tuple[str, ...] = DEFAULT_GENE_FAMILIES
    """Predicate families new random genes and added terms draw from (empty = every predicate); an unknown
    name is an error."""
    blocked_cost: float = setting(0.0, ge=0)
    """Charge for a forward into an obstacle, ``dC = -blocked_cost / rho(s0)`` (0: the paper's reward,
    ``R = beta dC`` exactly; docs/model.md, section 8)."""
    keep_seeds: bool = True
    """The 3 naive seed genes never die and always act (docs/model.md, sections 6c and 8; false: the paper
    as written, every gene may die)."""
    credit: str = setting("voters", choices=CREDITS)
    """``"voters"`` (the paper: the reward of the action taken goes to the genes that voted for it) or
    ``"counterfactual"`` (every gene with ``c > 0`` is paid the reward of its own action; needs
    ``fusion = "vote"``; docs/model.md, section 6)."""
    rule: str = setting("strength", choices=_rule_names)
    """The learning rule, a name in :data:`torchnav.learn.rules.RULES`: how a step's outcome becomes
    credit and vote weights, and which genes the GA breeds from and replaces (``"strength"``, the paper's;
    docs/design.md, "Add a learning rule")."""
    cover: CoverConfig | None = setting(factory=CoverConfig)
    """The covering learner (:class:`CoverConfig`, the ``[learn.cover]`` table), or None (``cover =
    false``: the paper's learner)."""
    accuracy: AccuracyConfig = setting(factory=AccuracyConfig)
    """The accuracy rule's settings (:class:`AccuracyConfig`, the ``[learn.accuracy]`` table; read by
    ``rule = "accuracy"`` only)."""
    loop_guard: bool = False
    """The learning episodes run the policy with its loop guard (:class:`~torchnav.policy.guard.LoopGuard`:
    at a state repeated with unchanged memory the robot takes pi_0's action), as every evaluation does;
    off, a looping pool runs to the step cap (the covering learner ends such an episode itself). On in
    ``transfer.toml``, whose pools mix two planners."""

    def __post_init__(self):
        check_fields(self, "learn.")
        if self.credit == "counterfactual" and self.fusion != "vote":
            raise ConfigError("learn.credit", "'counterfactual' shares credit within vote camps and needs fusion = 'vote'")
        if self.cover is not None and self.fusion != "vote":
            raise ConfigError("learn.cover", "covering genes win through pi_2's vote and need fusion = 'vote' "
                              "(or cover = false)")
        if not self.w_seed > self.w_min or not self.w0 > self.w_min:
            raise ConfigError("learn.w_min", f"must be below w_seed and w0, got {self.w_min!r}")
        if self.cover is not None and not self.cover.w_cover > self.w_min:
            raise ConfigError("learn.cover.w_cover", f"must be above w_min = {self.w_min}, got {self.cover.w_cover!r}")
        if self.keep_seeds and self.active_size < 3:
            raise ConfigError("learn.active_size", f"must hold the 3 kept naive genes (>= 3) with keep_seeds, got {self.active_size}")
        if self.active_size > self.capacity:
            raise ConfigError("learn.active_size", f"N = {self.active_size} exceeds the capacity {self.capacity}")
        if (self.rule == "accuracy") != (self.fusion == "prediction"):
            raise ConfigError("learn.fusion", "the accuracy rule acts by its prediction array and only it has one: "
                              f"rule = 'accuracy' goes with fusion = 'prediction' (got rule {self.rule!r}, fusion "
                              f"{self.fusion!r})")
        if self.rule == "accuracy" and self.cover is not None:
            raise ConfigError("learn.cover", "the accuracy rule covers by itself ([learn.accuracy] covering): set cover = false")

    def covers(self, potential: str) -> bool:
        """Whether pools of ``potential`` cover."""
        return self.cover is not None and potential in self.cover.potentials


@dataclass(frozen=True)
class TuneConfig:
    """Settings of ``torchnav tune`` (the ``[tune]`` table of a run file)."""

    rounds: int = setting(8, ge=0)
    """DAgger rounds (roll out the hard policy, add its states, tune)."""
    steps: int = setting(200, ge=0)
    """Adam steps per round."""
    lr: float = setting(0.05, gt=0, finite=True)
    """Adam learning rate on ``alpha``."""
    tau: float = setting(0.3, gt=0, finite=True)
    """Temperature of the relaxation (:func:`~torchnav.learn.gradient.soft_vote`); smaller is closer to
    pi_2 (at 0.1 the softmax of a naive vote, score 1 against -1, saturates: no gradient)."""
    families: tuple[str, ...] = setting(DEFAULT_GENE_FAMILIES, nonempty=True)
    """Predicate families whose columns are collected and tuned (names as in ``learn.gene_families``)."""
    extra_per_action: int = setting(4, ge=0)
    """Extra genes per action next to the 3 naive seeds, the free parameters beyond the seeds. Each starts
    as its action's seed plus ``n_terms`` random terms over ``families`` of total ``|alpha|`` mass
    ``init_scale`` (the seed term has mass 1), so the initial hard policy is still pi_0 (a fully random
    gene usually is not: under pi_2 a forward gene with ``c = 1`` ties with, and so beats, every naive
    turn)."""
    n_terms: int = setting(3, ge=1)
    """Random terms of each extra gene's initial alpha."""
    init_scale: float = setting(0.1, ge=0, lt=1)
    """``|alpha|`` mass of those random terms, relative to the seed term; below 1."""
    w_extra: float = setting(0.5, gt=0, finite=True)
    """Weight of each extra gene (the seeds have ``learn.w_seed``). Weights are not tuned."""
    tune_seeds: bool = True
    """Also tune the seeds' alpha (else they stay one-hot on ``naive[a]``)."""
    max_samples: int = setting(400_000, ge=1)
    """Keep at most this many collected states per pool (the newest)."""

    def __post_init__(self):
        check_fields(self, "tune.")


@dataclass(frozen=True)
class PoolSpec:
    """One independent gene pool of a run (a ``[[pools]]`` table)."""

    name: str = "supervised"
    """Label in logs and tables."""
    potential: str = setting("supervised", choices=tuple(POTENTIALS))
    """``supervised`` (true-map distance), ``classical`` (memory-map distance, M = 0) or ``retrospective``
    (credit for step t settled at t + M, ``M = M0 + dM * generation``); with the accuracy rule
    ``forked`` (the forked continuation) or ``supervised`` (:mod:`torchnav.learn.potentials`)."""
    M0: int = setting(0, ge=0)
    """The retrospective delay at generation 0."""
    dM: int = setting(2, ge=0)
    """The retrospective delay's growth per generation."""
    seed_naive: bool = True
    """Start from the 3 naive genes."""
    seed_prior: bool = False
    """Start from the 3 learned-planner genes too (``prior[a] -> a``, weight ``w_seed``, no margin: where
    ``pi_L`` and ``pi_0`` disagree the pool starts as ``pi_L``); needs a predicate set with the ``prior``
    family."""

    def __post_init__(self):
        check_fields(self, "pools.")

    def delay(self, generation: int) -> int:
        """The retrospective delay ``M`` at ``generation`` (0 for the other potentials)."""
        if self.potential == "retrospective":
            return self.M0 + self.dM * generation
        return 0


#: the paper's three pools, side by side (the default of :attr:`TrainConfig.pools`)
PAPER_POOLS = (PoolSpec("supervised", "supervised"), PoolSpec("retrospective", "retrospective"),
               PoolSpec("classical", "classical"))


@dataclass(frozen=True)
class TrainConfig:
    """A whole training run. The defaults are the paper's experiment as ``configs/paper.toml`` ships it
    (Borisyak & Ustyuzhanin, "Experiment"), but its name: 20 office-like 100 x 100 maps (20 held out),
    vision r = 5, fusion pi_2 over the naive seeds with the covering learner, the experiment predicate set,
    three potentials side by side, 30 generations."""

    name: str = "run"
    """The run folder ``runs/<name>/``."""
    generations: int = setting(30, ge=0)
    """Generations to train (a generation = one episode in every training domain)."""
    seed: int = 0
    """The learning RNG seed (the maps have their own seeds)."""
    mode: str = setting("batch", choices=("batch", "sequential"))
    """``batch`` (all domains as one batch) or ``sequential`` (one domain after another in random order,
    as in the paper)."""
    predicates: str = setting("paper", choices=lambda: sorted(PRESETS))
    """Predicate preset (see :data:`torchnav.policy.predicates.PRESETS`)."""
    device: str = "cpu"
    """Torch device."""
    eval_every: int = setting(5, ge=0)
    """Held-out evaluation every k generations (0 = never); the frozen pool (as checkpointed, no
    learning)."""
    frozen_every: int = setting(5, ge=0)
    """Evaluation of the frozen pool on the training domains every k generations (0 = never); the trainer
    keeps the best frozen pool so far (``torchnav eval RUN --best``). Choose ``generations`` a multiple of
    both so that the last pool is evaluated."""
    elitist: bool = False
    """At each frozen evaluation, a pool whose frozen training cost is above its best so far (the initial
    pool, evaluated before the first generation, included) goes back to that best pool (genes, weights,
    ages and zones) and learns on from there: a generation's credit and GA changes are kept only where
    they do not make the frozen pool worse on the training domains (selection of whole pools over the
    genes' own). The GA's random state is not rewound, so the next generations try other changes. Needs
    ``frozen_every > 0``; not with the covering learner (its ledger has no snapshot to go back to)."""
    paths_every: int = setting(10, ge=0)
    """Log a PNG of a few paths every k generations (0 = never)."""
    env: EnvConfig = setting(factory=EnvConfig)
    """The world (``[env]``: vision radius and formula, step cap)."""
    train_domains: DomainsConfig = setting(factory=DomainsConfig)
    """The training domains (``[train_domains]``; 20 office maps of seed 0)."""
    heldout_domains: DomainsConfig = setting(factory=lambda: DomainsConfig(n=20, seed=1))
    """The held-out domains (``[heldout_domains]``; 20 office maps of seed 1)."""
    learn: LearnConfig = setting(factory=LearnConfig)
    """The learner (``[learn]``, :class:`LearnConfig`)."""
    pools: tuple[PoolSpec, ...] = setting(PAPER_POOLS, nonempty=True, why="at least one pool")
    """The gene pools (``[[pools]]``), trained side by side; default the paper's three potentials
    (:data:`PAPER_POOLS`)."""
    tune: TuneConfig = setting(factory=TuneConfig)
    """The gradient tuner's settings (``torchnav tune``; :class:`TuneConfig`)."""
    prior: PriorConfig | None = None
    """The learned occupancy prior (:class:`~torchnav.learn.prior.PriorConfig`, the ``[prior]`` table),
    trained before the first generation; None without one. A predicate preset with a learned family
    (``transfer``) needs it."""

    def __post_init__(self):
        check_fields(self)
        if self.elitist and not self.frozen_every:
            raise ConfigError("elitist", "needs frozen_every > 0 (it acts at the frozen evaluations)")
        if self.elitist and self.learn.cover is not None:
            raise ConfigError("elitist", "cannot be combined with [learn.cover] (the covering ledger has no snapshot "
                              "to go back to; set learn.cover = false)")
        names = [p.name for p in self.pools]
        if len(set(names)) != len(names):
            raise ConfigError("pools.name", f"pool names must be unique, got {names}")
        if self.predicates in LEARNED_PRESETS and self.prior is None:
            raise ConfigError("prior", f"predicates = {self.predicates!r} has a learned family: the run file needs a "
                              "[prior] table (e.g. configs/transfer.toml)")
        if self.predicates not in LEARNED_PRESETS and any(p.seed_prior for p in self.pools):
            raise ConfigError("pools.seed_prior", f"needs a predicate set with the prior family (e.g. predicates = "
                              f"\"transfer\"), got {self.predicates!r}")
        for p in self.pools:
            if self.learn.rule == "accuracy" and p.potential not in SAMPLED:
                raise ConfigError("pools.potential", f"pool {p.name!r}: the accuracy rule's payoff is one of {SAMPLED}, "
                                  f"got {p.potential!r}")
            if self.learn.rule != "accuracy" and p.potential == "forked":
                raise ConfigError("pools.potential", f"pool {p.name!r}: 'forked' is the accuracy rule's payoff "
                                  "(learn.rule = 'accuracy')")
        if self.learn.rule == "accuracy" and self.elitist:
            raise ConfigError("elitist", "the accuracy rule keeps its best frozen pool (--best) but does not go back "
                              "to it: set elitist = false")
        if self.learn.rule == "accuracy" and (self.prior is None or self.mode != "batch"):
            raise ConfigError("learn.rule", "the accuracy rule forks the learned planner: it needs a [prior] table "
                              "(predicates = 'transfer') and mode = 'batch'")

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


def _value(key: str, kind, value, default, source):
    """A TOML value as the field's type holds it (a list for a tuple field becomes a tuple; an integer for a
    float field a float where the default is a float, so that ``env.radius = 5`` stays 5), or
    :class:`ConfigError` where its TOML type is wrong. The record's own check says what else was expected."""
    item = tuple_item(kind)
    ok = isinstance(value, (list, tuple)) if item is not None else is_kind(value, kind)
    if not ok:
        raise ConfigError(key, f"expected {type_name(kind)}, got {type(value).__name__} {value!r}", source)
    if item is not None:
        return tuple(value)
    if kind is float and isinstance(value, int) and isinstance(default, float):
        return float(value)
    return value


def _build(cls, data: dict, prefix: str, source, base=None):
    """The record ``cls`` from the TOML table ``data`` (its keys below ``prefix``): a key the table does not
    name keeps its value in ``base`` (default ``cls()``), so that a table starts from its field's default
    (``[heldout_domains]`` from seed 1). A dataclass field is a table (``[learn]``; an optional one, e.g.
    ``[learn.cover]``, may be ``false``: none), a tuple of dataclasses an array of tables (``[[pools]]``);
    unknown keys and bad values raise ConfigError naming the key and ``source``."""
    known = {f.name for f in fields(cls)}
    base = cls() if base is None else base
    kwargs = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if k not in known:
            raise ConfigError(key, f"unknown key (expected one of {sorted(known)})", source)
        kind, optional = field_type(cls, k)
        item = tuple_item(kind)
        if dataclasses.is_dataclass(kind):
            if optional and (v is None or v is False):
                kwargs[k] = None
            elif not isinstance(v, dict):
                raise ConfigError(key, f"expected a table [{key}]{' or false' if optional else ''}, got "
                                  f"{type(v).__name__} {v!r}", source)
            else:
                kwargs[k] = _build(kind, v, f"{key}.", source, getattr(base, k))
        elif dataclasses.is_dataclass(item):
            if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
                raise ConfigError(key, f"expected an array of tables [[{key}]]", source)
            kwargs[k] = tuple(_build(item, x, f"{key}.", source) for x in v)
        else:
            kwargs[k] = _value(key, kind, v, getattr(base, k), source)
    try:
        return dataclasses.replace(base, **kwargs)
    except ConfigError as e:
        field_name = e.field if e.field.startswith(prefix) or "." in e.field else f"{prefix}{e.field}"
        raise ConfigError(field_name, e.message, source) from None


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
                if not (sub is None or sub is False or isinstance(sub, dict)):  # false: an optional table, off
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
