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

from torchnav.env import EnvConfig
from torchnav.errors import ConfigError
from torchnav.gradient import TuneConfig
from torchnav.learning import POTENTIALS, LearnConfig


@dataclass(frozen=True)
class DomainsConfig:
    """Where a run's domains come from.

    Attributes:
        n: number of generated office maps (ignored when ``paths`` is given); 0 = none.
        seed: office generator seed.
        height, width: office map size.
        paths: map files or folders instead of generated maps.
    """

    n: int = 20
    seed: int = 0
    height: int = 100
    width: int = 100
    paths: tuple = ()

    def __post_init__(self):
        for f in ("n", "height", "width"):
            v = getattr(self, f)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f, f"must be an integer >= 0, got {v!r}")

    def load(self):
        """The list of :class:`~torchnav.domain.Domain` this describes."""
        if self.paths:
            from torchnav.io import load_many

            return load_many(list(self.paths))
        if self.n == 0:
            return []
        from torchnav.office import office

        return office(n=self.n, seed=self.seed, height=self.height, width=self.width)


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
        predicates: predicate preset (see :data:`torchnav.predicates.PRESETS`).
        device: torch device.
        eval_every: held-out evaluation every k generations (0 = never); the frozen pool (as checkpointed,
            no learning).
        frozen_every: evaluation of the frozen pool on the training domains every k generations (0 =
            never; default 5, as eval_every); the trainer keeps the best frozen pool so far (``torchnav eval RUN
            --best``). Choose ``generations`` a multiple of both so that the last pool is evaluated.
        paths_every: log a PNG of a few paths every k generations (0 = never).
        env, train_domains, heldout_domains, learn, pools: the sub-records.
        tune: the gradient tuner's settings (``torchnav tune``; :class:`~torchnav.gradient.TuneConfig`).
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
        from torchnav.predicates import PRESETS

        if self.predicates not in PRESETS:
            raise ConfigError("predicates", f"must be one of {sorted(PRESETS)}, got {self.predicates!r}")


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
