"""Sweep files: a base run file, the settings to try (a grid or a seeded random search over the keys
``--set`` takes) and the seeds, expanded into the trials of a sweep.

A sweep file is TOML::

    name = "beta"                  # the sweep folder runs/NAME/ (default: the file's name)
    base = "paper"                 # the run file every trial trains: a built-in name or a path
                                   # (relative to this file)
    set = ["generations=10"]       # optional: overrides of every trial, as --set takes them
    cpus_per_trial = 1             # optional: CPUs Ray gives each trial (and its torch threads)
    max_failures = 1               # optional: retries of a crashed trial

    [seeds]                        # replicate k sets every key to its k-th value (equal lengths)
    seed = [0, 1, 2, 3, 4]
    "train_domains.seed" = [0, 2, 3, 4, 5]

    [grid]                         # every combination of the values, in file order
    "learn.cover.min_regret" = [2, 4]

or, instead of ``[grid]``, a seeded random search (drawn here, before any trial starts, so that a
resumed sweep has the same trials)::

    [random]
    samples = 4
    seed = 0
    "learn.beta" = { loguniform = [0.5, 20.0] }   # also uniform = [lo, hi], randint = [lo, hi]
    "learn.fusion" = { choice = ["vote", "max"] }  # (randint: both ends included)

Keys may be quoted (``"learn.beta"``) or TOML's dotted form (``learn.beta``). Without ``[grid]`` and
``[random]`` the sweep has one setting, the base config; without ``[seeds]`` one replicate. Every
trial's config is built and checked here (:func:`load_sweep`): an unknown key, a value of the wrong
type, an empty grid or a missing map path raises :class:`~torchnav.errors.ConfigError` naming the sweep
file and the key. Nothing here imports Ray.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torchnav.errors import ConfigError
from torchnav.files import builtin_configs
from torchnav.learn.config import apply_values, from_dict, parse_value, read_run_file, to_dict
from torchnav.learn.runs import check_run_name

#: the keys of a sweep file's top level
TOP_KEYS = ("name", "base", "set", "cpus_per_trial", "max_failures", "seeds", "grid", "random")
#: the distributions of ``[random]``: ``{name = [a, b]}`` (``choice``: a list of values)
DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")


@dataclass(frozen=True)
class Trial:
    """One training run of a sweep.

    Attributes:
        name: its folder ``runs/<sweep>/<name>/``: ``<setting>__rep<k>``.
        setting: the setting's label (``learn.beta=2.0``; ``sample03`` in a random search; ``base``).
        replicate: ``k``, the index into the ``[seeds]`` lists.
        values: the setting's ``{key: value}``.
        seeds: the replicate's ``{key: value}``.
        config: the trial's whole config, a plain dict (:func:`~torchnav.learn.config.to_dict`) with
            absolute paths, as its run's ``config.json`` will hold it.
    """

    name: str
    setting: str
    replicate: int
    values: dict
    seeds: dict
    config: dict

    def to_dict(self) -> dict:
        return {"name": self.name, "setting": self.setting, "replicate": self.replicate, "values": self.values,
                "seeds": self.seeds, "config": self.config}


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked sweep file (:func:`load_sweep`).

    Attributes:
        name: the sweep's folder name.
        source: the sweep file.
        base: the base run file.
        settings: ``[(label, {key: value})]``, in order.
        seeds: ``{key: [values]}``, replicate ``k`` taking each list's ``k``-th value.
        trials: every trial, setting-major.
        cpus_per_trial: CPUs per trial (Ray's resource request and the trial's torch threads).
        max_failures: how many times a crashed trial is retried.
        overrides: the ``set`` list.
    """

    name: str
    source: Path
    base: Path
    settings: list
    seeds: dict
    trials: list
    cpus_per_trial: float = 1.0
    max_failures: int = 1
    overrides: tuple = field(default_factory=tuple)

    @property
    def replicates(self) -> int:
        return len(self.trials) // max(1, len(self.settings))

    def to_dict(self) -> dict:
        """What ``runs/<name>/sweep.json`` records (and ``--resume`` compares)."""
        return {"name": self.name, "source": str(self.source), "base": str(self.base),
                "settings": [{"label": lab, "values": v} for lab, v in self.settings], "seeds": self.seeds,
                "cpus_per_trial": self.cpus_per_trial, "max_failures": self.max_failures,
                "trials": [t.to_dict() for t in self.trials]}


def flatten(table: dict, prefix: str = "", leaf=lambda v: False, where: str = "", source: str | None = None) -> dict:
    """``{"learn": {"beta": [1]}}`` -> ``{"learn.beta": [1]}`` (TOML's dotted keys); a dict for which
    ``leaf(dict)`` holds is a value, not a table. A key given twice (``"learn.beta"`` beside
    ``learn.beta``) raises ConfigError naming ``where`` + the key and ``source``."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        items = flatten(v, f"{key}.", leaf, where, source) if isinstance(v, dict) and not leaf(v) else {key: v}
        for kk, vv in items.items():
            if kk in out:
                raise ConfigError(f"{where}{kk}", "is given twice (as a quoted and a dotted key?)", source)
            out[kk] = vv
    return out


def value_label(v) -> str:
    """A value as a trial name shows it: ``2.0``, ``vote``, ``[1, 2]``, ``true``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(value_label(x) for x in v) + "]"
    return str(v)


def _safe(label: str) -> str:
    """A folder-safe label: anything but letters, digits and ``._=,+-[]`` becomes ``_``."""
    return re.sub(r"[^A-Za-z0-9._=,+\-\[\]]", "_", label)


def _grid(table, source: str) -> list:
    if not isinstance(table, dict):
        raise ConfigError("grid", f"expected a table [grid] of key = [values], got {type(table).__name__}", source)
    keys = flatten(table, where="grid.", source=source)
    if not keys:
        raise ConfigError("grid", "is empty (expected at least one key = [values], e.g. \"learn.beta\" = [2.0, 10.0])",
                          source)
    for k, v in keys.items():
        if not isinstance(v, list):
            raise ConfigError(f"grid.{k}", f"expected a list of values, got {type(v).__name__} {v!r}", source)
        if not v:
            raise ConfigError(f"grid.{k}", "is an empty list (a grid needs at least one value per key)", source)
    combos = [{}]
    for k, vals in keys.items():
        combos = [{**c, k: v} for c in combos for v in vals]
    return [(",".join(f"{k}={value_label(v)}" for k, v in c.items()), c) for c in combos]


def _draw(key: str, dist: dict, rng: np.random.Generator, source: str):
    (kind, arg), = dist.items()
    where = f"random.{key}.{kind}"
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(where, f"expected a non-empty list of values, got {arg!r}", source)
        return arg[int(rng.integers(len(arg)))]
    if not (isinstance(arg, list) and len(arg) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                             for x in arg)):
        raise ConfigError(where, f"expected [low, high], two numbers, got {arg!r}", source)
    lo, hi = arg
    if hi < lo or (kind == "loguniform" and lo <= 0):
        raise ConfigError(where, f"expected low <= high{' and low > 0' if kind == 'loguniform' else ''}, got {arg!r}",
                          source)
    if kind == "randint":
        if not all(isinstance(x, int) for x in arg):
            raise ConfigError(where, f"expected two integers, got {arg!r}", source)
        return int(rng.integers(lo, hi, endpoint=True))
    if kind == "uniform":
        return float(rng.uniform(lo, hi))
    return math.exp(float(rng.uniform(math.log(lo), math.log(hi))))


def _random(table, source: str) -> list:
    if not isinstance(table, dict):
        raise ConfigError("random", f"expected a table [random], got {type(table).__name__}", source)
    table = dict(table)
    samples, seed = table.pop("samples", None), table.pop("seed", None)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise ConfigError("random.samples", f"expected an integer >= 1 (how many settings to draw), got {samples!r}",
                          source)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConfigError("random.seed", f"expected an integer (the draw's seed), got {seed!r}", source)
    is_dist = lambda d: len(d) == 1 and next(iter(d)) in DISTRIBUTIONS  # noqa: E731
    # a one-key table of a non-table is a distribution (a known one or not); others are TOML's dotted keys
    keys = flatten(table, leaf=lambda d: len(d) == 1 and not isinstance(next(iter(d.values())), dict), where="random.",
                   source=source)
    if not keys:
        raise ConfigError("random", "draws nothing (expected at least one key = { uniform = [lo, hi] }, ...)", source)
    for k, v in keys.items():
        if not (isinstance(v, dict) and is_dist(v)):
            raise ConfigError(f"random.{k}", f"expected one of {{ {' | '.join(f'{d} = [...]' for d in DISTRIBUTIONS)} }}, "
                              f"got {v!r}", source)
    rng = np.random.default_rng(seed)  # the draw's own generator: the same seed, the same settings
    draws = [{k: _draw(k, d, rng, source) for k, d in keys.items()} for _ in range(samples)]
    return [(f"sample{i:02d}", d) for i, d in enumerate(draws)]


def _seeds(table, source: str) -> dict:
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ConfigError("seeds", f"expected a table [seeds] of key = [values], got {type(table).__name__}", source)
    keys = flatten(table, where="seeds.", source=source)
    lengths = set()
    for k, v in keys.items():
        if not isinstance(v, list) or not v:
            raise ConfigError(f"seeds.{k}", f"expected a non-empty list of values, got {v!r}", source)
        lengths.add(len(v))
    if len(lengths) > 1:
        raise ConfigError("seeds", f"the lists have different lengths {sorted(lengths)} (replicate k takes every "
                          "list's k-th value: give them equal lengths)", source)
    return keys


_PATH_KEYS = (("train_domains", "paths"), ("heldout_domains", "paths"), ("prior", "domains", "paths"), ("prior", "load"))


def _absolute(cfg: dict, trial: str, source: str) -> dict:
    """The config's map and run paths made absolute (against the current folder, as ``torchnav train``
    reads them), so that a trial finds them from any working folder; a missing one raises."""
    for keys in _PATH_KEYS:
        table = cfg
        for k in keys[:-1]:
            table = table.get(k) if isinstance(table, dict) else None
        if not isinstance(table, dict) or not table.get(keys[-1]):
            continue
        val = table[keys[-1]]
        paths = [Path(p).expanduser().resolve() for p in (val if isinstance(val, list) else [val])]
        for p in paths:
            if not p.exists():
                raise ConfigError(".".join(keys), f"no such file or folder: {p} (in trial {trial})", source)
        table[keys[-1]] = [str(p) for p in paths] if isinstance(val, list) else str(paths[0])
    return cfg


def base_file(arg: str, sweep_file) -> Path:
    """A sweep file's ``base``: a built-in run file by name (``paper``, ``quick``, ...), else a path
    relative to the sweep file."""
    builtin = builtin_configs()
    return builtin[arg] if arg in builtin else Path(sweep_file).parent / arg


def load_sweep(path) -> SweepSpec:
    """Read and check a sweep file, and build every trial's config (``base`` as :func:`base_file`
    finds it). Raises :class:`ConfigError` naming the file and the key on the first problem; starts
    nothing.
    """
    path = Path(path)
    source = str(path)
    data = read_run_file(path)
    for k in data:
        if k not in TOP_KEYS:
            raise ConfigError(k, f"unknown key (expected one of {list(TOP_KEYS)})", source)
    name = data.get("name", path.stem)
    if not isinstance(name, str):
        raise ConfigError("name", f"expected a folder name (a string), got {type(name).__name__} {name!r}", source)
    try:
        check_run_name(name, "name")
    except ConfigError as e:
        raise ConfigError("name", e.message, source) from None
    base_arg = data.get("base")
    if not isinstance(base_arg, str) or not base_arg:
        raise ConfigError("base", f"expected the run file every trial trains (a built-in name such as \"paper\" or a "
                          f"path), got {base_arg!r}", source)
    base = base_file(base_arg, path)
    if not base.is_file():
        raise ConfigError("base", f"no such run file {base} (expected a built-in name: {', '.join(builtin_configs())}; "
                          "or a path relative to the sweep file)", source)
    overrides = data.get("set", [])
    if not isinstance(overrides, list) or not all(isinstance(s, str) and "=" in s for s in overrides):
        raise ConfigError("set", f"expected a list of \"key=value\" strings (as --set takes), got {overrides!r}", source)
    cpus = data.get("cpus_per_trial", 1)
    if not isinstance(cpus, (int, float)) or isinstance(cpus, bool) or cpus <= 0:
        raise ConfigError("cpus_per_trial", f"expected a number > 0, got {cpus!r}", source)
    retries = data.get("max_failures", 1)
    if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
        raise ConfigError("max_failures", f"expected an integer >= 0, got {retries!r}", source)
    if "grid" in data and "random" in data:
        raise ConfigError("random", "a sweep has either [grid] or [random], not both", source)
    if "grid" in data:
        settings = _grid(data["grid"], source)
    elif "random" in data:
        settings = _random(data["random"], source)
    else:
        settings = [("base", {})]
    seeds = _seeds(data.get("seeds"), source)
    n_rep = len(next(iter(seeds.values()))) if seeds else 1
    swept = {k for _, values in settings for k in values}
    both = sorted(swept & set(seeds))
    if both:
        raise ConfigError(f"seeds.{both[0]}", "is also a key of the grid or random search (a trial takes one value: "
                          "give it in one place)", source)
    fixed_keys = {s.split("=", 1)[0].strip() for s in overrides}
    if "name" in swept | set(seeds) | fixed_keys:
        where = ("random" if "random" in data else "grid") if "name" in swept else "seeds" if "name" in seeds else "set"
        raise ConfigError(f"{where}.name", "a trial's name is its folder, set by the sweep (<setting>__rep<k>)", source)

    base_data = read_run_file(base)
    from_dict(base_data, source=str(base))  # the base file's own errors name the base file
    fixed = [(k.strip(), parse_value(v)) for k, v in (s.split("=", 1) for s in overrides)]
    trials, names = [], set()
    for label, values in settings:
        for r in range(n_rep):
            rep = {k: v[r] for k, v in seeds.items()}
            trial = f"{_safe(label)}__rep{r}"
            if len(trial) > 120:
                trial = f"setting{len(names) // n_rep:02d}__rep{r}"
            if trial in names:
                raise ConfigError("grid", f"two settings give the same trial name {trial!r}", source)
            names.add(trial)
            pairs = fixed + list(values.items()) + list(rep.items()) + [("name", trial)]
            try:
                cfg = from_dict(apply_values(base_data, pairs, source), source=source)
            except ConfigError as e:
                raise ConfigError(e.field, f"{e.message} (trial {trial})", source) from None
            trials.append(Trial(trial, label, r, dict(values), rep, _absolute(to_dict(cfg), trial, source)))
    return SweepSpec(name, path, Path(base), settings, seeds, trials, float(cpus), retries, tuple(overrides))


__all__ = ["DISTRIBUTIONS", "SweepSpec", "TOP_KEYS", "Trial", "base_file", "flatten", "load_sweep", "value_label"]
