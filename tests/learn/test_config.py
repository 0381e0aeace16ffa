"""The run-file configs (:mod:`torchnav.learn.config`): every shipped config resolves to its pinned values,
the defaults are the paper's experiment, shipped configs state only what they change, every field has its
doc beside it, and bad values raise one-line errors naming the key, the file and what was expected."""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import inspect
import json
import tomllib
from dataclasses import replace

import pytest
from hypothesis import given, settings, strategies as st

from conftest import REPO
from torchnav.errors import ConfigError, field_type
from torchnav.files import builtin_configs
from torchnav.learn.config import (PAPER_POOLS, CoverConfig, LearnConfig, PoolSpec, TrainConfig, TuneConfig,
                                   apply_overrides, from_dict, load_config, to_dict)
from torchnav.learn.prior import PriorConfig
from torchnav.world.env import EnvConfig
from torchnav.world.sets import DomainsConfig

PINNED = REPO / "tests" / "learn" / "pinned_configs"
_spec = importlib.util.spec_from_file_location("pinned_configs_record", PINNED / "record.py")
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)


def _typed(x):
    """``x`` with every leaf paired with its type, so that ``5`` and ``5.0`` differ (``==`` would not say)."""
    if isinstance(x, dict):
        return {k: _typed(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_typed(v) for v in x]
    return (type(x).__name__, x)


RESOLVED = record.resolved()


@pytest.mark.parametrize("name", sorted(p.stem for p in PINNED.glob("*.json")))
def test_every_shipped_config_resolves_to_its_pinned_values(name):
    pinned = json.loads((PINNED / f"{name}.json").read_text())
    got = json.loads(json.dumps(RESOLVED[name]))  # tuples as lists, as recorded
    assert _typed(got) == _typed(pinned)


def test_every_shipped_config_is_pinned():
    assert sorted(RESOLVED) == sorted(p.stem for p in PINNED.glob("*.json"))


# --- the defaults are the paper's experiment; shipped configs state only what they change --------------

CONFIGS = REPO / "torchnav" / "configs"
#: every config record of a run file
RECORDS = (TrainConfig, EnvConfig, DomainsConfig, LearnConfig, CoverConfig, PoolSpec, TuneConfig, PriorConfig)


def _defaults() -> dict:
    """``{dotted key: default}`` of every settable key, an optional table's keys at its record's defaults."""
    out = record.flat(dataclasses.asdict(TrainConfig()))
    out |= {f"prior.{k}": v for k, v in record.flat(dataclasses.asdict(PriorConfig())).items()}
    return out


def test_the_defaults_are_the_paper_experiment():
    assert load_config(CONFIGS / "paper.toml") == TrainConfig(name="paper")
    assert TrainConfig().pools == PAPER_POOLS and [p.potential for p in PAPER_POOLS] == ["supervised", "retrospective", "classical"]
    assert TrainConfig().learn.cover == CoverConfig() and TrainConfig().prior is None


def _stated(path) -> dict:
    """``{dotted key: value}`` a TOML file states (``pools`` as one key: the array)."""
    data = tomllib.loads(path.read_text())
    pools = data.pop("pools", None)
    out = {k: v for k, v in record.flat(data).items()}
    if pools is not None:
        out["pools"] = pools
    return out


def test_paper_toml_states_at_most_20_settings_each_its_default():
    stated = _stated(CONFIGS / "paper.toml")
    n = len(stated) - 1 + sum(len(p) for p in stated["pools"])  # each key of each [[pools]] table counts
    assert n <= 20
    defaults = _defaults()
    assert all(defaults[k] == v for k, v in stated.items() if k not in ("name", "pools"))
    assert from_dict({"pools": stated["pools"]}).pools == TrainConfig().pools


@pytest.mark.parametrize("name", sorted(n for n in builtin_configs("run") if n != "paper"))
def test_every_other_run_file_states_only_what_it_changes(name):
    path = builtin_configs("run")[name]
    assert path.read_text().startswith("# Against the defaults (the paper's experiment as shipped, configs/paper.toml")
    defaults = _defaults()
    stated = _stated(path)
    same = {k: v for k, v in stated.items() if k != "pools" and k in defaults and defaults[k] == v
            and not (k == "learn.cover" and v is False)}
    assert not same, f"{name} restates defaults: {same}"
    unknown = [k for k in stated if k not in defaults and k not in ("pools", "learn.cover")]
    assert not unknown
    if "pools" in stated:
        assert tuple(PoolSpec(**p) for p in stated["pools"]) != TrainConfig().pools


@pytest.mark.parametrize("name", sorted(builtin_configs("sweep")))
def test_sweep_files_set_only_what_they_change_against_their_base(name):
    data = tomllib.loads(builtin_configs("sweep")[name].read_text())
    base = load_config(builtin_configs("run")[data["base"]])
    assert "with only what this file changes" in builtin_configs("sweep")[name].read_text()
    flat_base = record.flat(dataclasses.asdict(base))
    for item in data.get("set", []):
        key, value = item.split("=", 1)
        assert str(flat_base[key]) != value, f"{name}: set {item} is the base's own value"


# --- each field's doc stands under it -----------------------------------------------------------------

def _field_docs(cls) -> dict[str, str | None]:
    """``{field: the string literal right under it}`` (None where none) from the class's source."""
    body = ast.parse(inspect.getsource(cls).lstrip()).body[0].body
    out = {}
    for stmt, nxt in zip(body, body[1:] + [None]):
        if isinstance(stmt, ast.AnnAssign):
            doc = (nxt.value.value if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                   and isinstance(nxt.value.value, str) else None)
            out[stmt.target.id] = doc
    return out


@pytest.mark.parametrize("cls", RECORDS, ids=lambda c: c.__name__)
def test_every_field_has_its_doc_under_it(cls):
    docs = _field_docs(cls)
    assert sorted(docs) == sorted(f.name for f in dataclasses.fields(cls))
    assert all(d and d.strip() for d in docs.values()), [k for k, d in docs.items() if not (d and d.strip())]
    assert "Attributes:" not in (cls.__doc__ or "")  # the docs stand under the fields, not in the class docstring


# --- validation: one helper -----------------------------------------------------------------------------

@pytest.mark.parametrize("cls", RECORDS, ids=lambda c: c.__name__)
def test_no_record_checks_a_field_by_hand(cls):
    """Every record's ``__post_init__`` calls :func:`check_fields`, and writes no ``isinstance`` of its own
    (its own checks are the ones across fields)."""
    src = ast.parse(inspect.getsource(cls.__post_init__).lstrip())
    calls = [n.func.id for n in ast.walk(src) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)]
    assert "check_fields" in calls and "isinstance" not in calls


@pytest.mark.parametrize("make, message", [
    (lambda: LearnConfig(beta=-1), "learn.beta: must be a number >= 0, got -1"),
    (lambda: LearnConfig(capacity=2, active_size=2), "learn.capacity: must be an integer >= 3 (it holds the 3 naive genes), got 2"),
    (lambda: LearnConfig(p_add_term=1.5), "learn.p_add_term: must be a number in [0, 1], got 1.5"),
    (lambda: LearnConfig(keep_seeds=1), "learn.keep_seeds: must be true or false, got 1"),
    (lambda: LearnConfig(fusion="sum"), "learn.fusion: must be one of ['max', 'vote', 'prediction'], got 'sum'"),
    (lambda: LearnConfig(gene_families=("naive", 3)), "learn.gene_families: must be a list of strings, got ('naive', 3)"),
    (lambda: LearnConfig(cover=3), "learn.cover: must be CoverConfig or none, got 3"),
    (lambda: CoverConfig(seed_margin=1.0), "learn.cover.seed_margin: must be a number in [0, 1), got 1.0"),
    (lambda: CoverConfig(potentials=("oracle",)),
     "learn.cover.potentials: must be a list of ['supervised', 'classical', 'retrospective'], got ('oracle',)"),
    (lambda: TuneConfig(tau=float("inf")), "tune.tau: must be a finite number > 0, got inf"),
    (lambda: TuneConfig(families=()), "tune.families: must be a non-empty list of strings, got ()"),
    (lambda: TuneConfig(rounds=True), "tune.rounds: must be an integer >= 0, got True"),
    (lambda: PoolSpec(dM=-1), "pools.dM: must be an integer >= 0, got -1"),
    (lambda: TrainConfig(mode="fast"), "mode: must be one of ['batch', 'sequential'], got 'fast'"),
    (lambda: TrainConfig(pools=()), "pools: must be a non-empty list of PoolSpec (at least one pool), got ()"),
    (lambda: TrainConfig(seed=1.5), "seed: must be an integer, got 1.5"),
    (lambda: EnvConfig(cap_factor=0.5), "env.cap_factor: must be a finite number >= 1 (a cap below |p*| would fail every "
                                        "episode), got 0.5"),
    (lambda: EnvConfig(radius=float("nan")), "env.radius: must be a finite number > 0, got nan"),
    (lambda: DomainsConfig(width=-1), "width: must be an integer >= 0, got -1"),
])
def test_a_bad_value_names_the_field_and_what_it_takes(make, message):
    with pytest.raises(ConfigError) as e:
        make()
    assert str(e.value) == message


def test_the_rule_is_checked_against_the_registry():
    from torchnav.learn.rules import RULES

    assert LearnConfig(rule="strength").rule == "strength"
    with pytest.raises(ConfigError) as e:
        LearnConfig(rule="frozen")
    assert str(e.value) == f"learn.rule: must be one of {list(RULES)}, got 'frozen'"


def _int_fields():
    """``(record, field, lower bound)`` of every integer field with a lower bound."""
    return [(cls, f.name, f.metadata["rules"]["ge"]) for cls in RECORDS for f in dataclasses.fields(cls)
            if field_type(cls, f.name)[0] is int and "ge" in f.metadata.get("rules", {})]


VALUES = st.one_of(st.integers(-5, 500), st.booleans(), st.floats(-5, 500), st.just(float("nan")), st.text(max_size=2), st.none())


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(_int_fields()), VALUES)
def test_an_integer_field_takes_exactly_the_integers_at_or_above_its_bound(spec, value):
    """Against the plain rule: accepted iff the value is an ``int`` (no bool) and ``>= ge``; a record whose
    check across fields refuses the value (e.g. ``active_size`` above ``capacity``) is built with room."""
    cls, name, lo = spec
    room = {LearnConfig: dict(capacity=1000, keep_seeds=False), TrainConfig: {}}.get(cls, {})
    room = {k: v for k, v in room.items() if k != name}
    ok = type(value) is int and value >= lo
    try:
        rec = cls(**room, **{name: value})
    except ConfigError as e:
        assert not ok and e.field.endswith(name) and "must be an integer" in e.message
    else:
        assert ok and getattr(rec, name) == value


def test_a_list_is_stored_as_a_tuple():
    assert LearnConfig(gene_families=["naive"]).gene_families == ("naive",)
    assert hash(DomainsConfig(paths=["a.map"])) == hash(DomainsConfig(paths=("a.map",)))


# --- the run file: tables start from their field's default; errors name the key and the file --------------

def test_a_table_starts_from_its_fields_default():
    cfg = from_dict({"heldout_domains": {"n": 4}, "prior": {"domains": {"seed": 2}}})
    assert cfg.heldout_domains == DomainsConfig(n=4, seed=1)  # TrainConfig's held-out default: seed 1
    assert cfg.prior.domains == DomainsConfig(n=400, seed=2)  # PriorConfig's domains default: 400 floors
    assert from_dict(apply_overrides({}, ["heldout_domains.n=3"])).heldout_domains == DomainsConfig(n=3, seed=1)
    assert from_dict({"pools": [{"potential": "classical", "name": "c"}]}).pools == (PoolSpec("c", "classical"),)


def test_toml_values_take_the_fields_type():
    cfg = from_dict({"env": {"radius": 5, "cap_factor": 3}, "learn": {"beta": 2}})
    assert type(cfg.env.radius) is int and cfg.env.cap_factor == 3.0 and type(cfg.env.cap_factor) is float
    assert type(cfg.learn.beta) is float
    assert from_dict({"env": {"radius": 5.5}}).env.radius == 5.5
    with pytest.raises(ConfigError, match=r"^learn\.gene_families: expected list, got str 'naive'$"):
        from_dict({"learn": {"gene_families": "naive"}})
    with pytest.raises(ConfigError, match=r"^f\.toml: learn\.keep_seeds: expected bool, got int 1$"):
        from_dict({"learn": {"keep_seeds": 1}}, source="f.toml")
    with pytest.raises(ConfigError, match=r"^env: expected a table \[env\], got int 3$"):
        from_dict({"env": 3})
    with pytest.raises(ConfigError, match=r"^pools: expected an array of tables \[\[pools\]\]$"):
        from_dict({"pools": {"name": "a"}})


def test_cover_false_turns_the_covering_learner_off_and_a_set_key_on_again():
    assert from_dict({"learn": {"cover": False}}).learn.cover is None
    assert from_dict({"learn": {"cover": None}}).learn.cover is None  # as a checkpoint's config holds it
    assert from_dict(apply_overrides({"learn": {"cover": False}}, ["learn.cover.chain=2"])).learn.cover == CoverConfig(chain=2)
    assert from_dict(to_dict(replace(TrainConfig(), learn=LearnConfig(cover=None)))).learn.cover is None


def test_bad_config_names_the_key_and_file(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('generations = 3\n[learn]\nbta = 2.0\n')
    with pytest.raises(ConfigError, match=r"c\.toml: learn\.bta: unknown key"):
        load_config(f)
    f.write_text('generations = "many"\n')
    with pytest.raises(ConfigError, match=r"c\.toml: generations: expected int"):
        load_config(f)
    f.write_text('[learn]\nactive_size = 500\ncapacity = 10\n')
    with pytest.raises(ConfigError, match="active_size"):
        load_config(f)
    f.write_text('[learn]\nbeta = -1.0\n')
    with pytest.raises(ConfigError, match=r"c\.toml: learn\.beta: must be a number >= 0, got -1\.0"):
        load_config(f)
    f.write_text('[[pools]]\nname = "a"\npotential = "magic"\n')
    with pytest.raises(ConfigError, match=r"c\.toml: pools\.potential: must be one of"):
        load_config(f)
    f.write_text('[learn]\nmin_life = -1\n')
    with pytest.raises(ConfigError, match="min_life"):
        load_config(f)
    f.write_text('[heldout_domains]\nn = -1\n')
    with pytest.raises(ConfigError, match=r"c\.toml: heldout_domains\.n: must be an integer >= 0, got -1"):
        load_config(f)
    f.write_text('[prior.domains]\nheight = -1\n')
    with pytest.raises(ConfigError, match=r"c\.toml: prior\.domains\.height: must be an integer >= 0"):
        load_config(f)
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(apply_overrides({}, ["learn.nope=3"]))


def test_shipped_configs_load():
    paper = load_config(CONFIGS / "paper.toml")
    assert paper.learn.fusion == "vote" and paper.predicates == "paper" and paper.env.radius == 5
    assert [p.potential for p in paper.pools] == ["supervised", "retrospective", "classical"]
    assert paper.train_domains.n == 20 and paper.generations == 30
    quick = load_config(CONFIGS / "quick.toml", ["generations=1", "learn.beta=3"])
    assert quick.generations == 1 and quick.learn.beta == 3.0
    assert from_dict(to_dict(paper)) == paper
    single = load_config(CONFIGS / "single.toml")
    # the same learner; only the keyed block is smaller (one map needs under 40 slots)
    assert single.train_domains.n == 1 and single.pools == paper.pools
    assert replace(single.learn, cover=replace(single.learn.cover, capacity=paper.learn.cover.capacity)) == paper.learn
    # the shipped covering learner is the [learn.cover] table's defaults (all three potentials cover)
    assert paper.learn.cover == CoverConfig()
    # the paper's rules as written: no covering, every gene may die, the GA on
    written = load_config(CONFIGS / "paper-as-written.toml")
    assert written.learn == replace(LearnConfig(), cover=None, keep_seeds=False, capacity=64, active_size=32, n_new=6,
                                    n_mutate=6, n_action_mutate=2, n_crossover=4)
    assert load_config(CONFIGS / "single-as-written.toml").learn == written.learn


def test_the_cover_table_parses_and_overrides():
    """``[learn.cover]`` starts from the defaults (an empty table: the defaults); ``--set learn.cover.KEY=V``
    reaches into it; an unknown key or a wrong type names the dotted field."""
    assert from_dict({"learn": {"cover": {}}}).learn.cover == CoverConfig()
    assert from_dict({"learn": {}}).learn.cover == CoverConfig()
    cfg = from_dict(apply_overrides({"learn": {"cover": {"capacity": 8}}}, ["learn.cover.chain=3", "learn.beta=2"]))
    assert cfg.learn.cover == CoverConfig(capacity=8, chain=3) and cfg.learn.beta == 2.0
    assert from_dict(apply_overrides({}, ["learn.cover.chain=2"])).learn.cover == CoverConfig(chain=2)
    with pytest.raises(ConfigError, match=r"learn\.cover\.nope: unknown key"):
        from_dict({"learn": {"cover": {"nope": 1}}})
    with pytest.raises(ConfigError, match=r"learn\.cover\.capacity"):
        from_dict({"learn": {"cover": {"capacity": "big"}}})
    with pytest.raises(ConfigError, match=r"learn\.cover\.seed_margin"):
        from_dict({"learn": {"cover": {"seed_margin": 1.0}}})
    with pytest.raises(ConfigError, match=r"learn\.cover: .*fusion"):
        from_dict({"learn": {"fusion": "max"}})
    assert from_dict({"learn": {"fusion": "max", "cover": False}}).learn.fusion == "max"
    with pytest.raises(ConfigError, match=r"learn\.cover: expected a table \[learn\.cover\] or false"):
        from_dict({"learn": {"cover": 3}})
    with pytest.raises(ConfigError, match=r"learn\.beta is not a table"):
        apply_overrides({"learn": {"beta": 1.0}}, ["learn.beta.x=1"])


def test_elitist_needs_frozen_evaluations_and_no_covering():
    plain = TrainConfig(learn=LearnConfig(cover=None))
    assert replace(plain, elitist=True).elitist
    with pytest.raises(ConfigError, match="elitist: needs frozen_every"):
        replace(plain, frozen_every=0, elitist=True)
    with pytest.raises(ConfigError, match=r"elitist: cannot be combined with \[learn.cover\]"):
        replace(plain, elitist=True, learn=LearnConfig())
    with pytest.raises(ConfigError, match="elitist: must be true or false"):
        replace(plain, elitist=1)
    with pytest.raises(ConfigError, match="elitist: expected bool"):
        from_dict({"elitist": "yes"})


@pytest.mark.parametrize("name", sorted(builtin_configs("run")))
def test_a_shipped_config_round_trips_through_its_dict(name):
    """A checkpoint's and a sweep trial's config is ``to_dict`` of the record (``cover``/``prior`` none as
    None); ``from_dict`` gives the same record back."""
    cfg = load_config(builtin_configs("run")[name])
    assert from_dict(json.loads(json.dumps(to_dict(cfg)))) == cfg
