"""Sweep files (:mod:`torchnav.sweep.spec`): parsing, the trials they expand to, every refusal. None
of this needs Ray; the results table is tested in tests/sweep/test_table.py."""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from conftest import REPO, require_ray_tune
from torchnav.cli import main
from torchnav.errors import ConfigError
from torchnav.learn.config import from_dict, load_config
from torchnav.sweep.spec import load_sweep

CONFIGS = REPO / "torchnav" / "configs"


def write(tmp_path, text, name="s.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_the_shipped_sweep_expands_to_its_trials_setting_major():
    spec = load_sweep(CONFIGS / "sweep.toml")
    assert spec.name == "sweep" and len(spec.settings) == 2 and spec.replicates == 5
    assert [t.name for t in spec.trials[:2]] == ["learn.cover.chain=1__rep0", "learn.cover.chain=1__rep1"]
    t = spec.trials[7]  # setting 1 (chain = 8), replicate 2
    assert (t.setting, t.replicate, t.values, t.seeds) == ("learn.cover.chain=8", 2, {"learn.cover.chain": 8},
                                                          {"seed": 2, "train_domains.seed": 3})
    # each trial's config is the base file with the trial's values, exactly as --set would give it
    want = load_config(CONFIGS / "paper.toml", ["learn.cover.chain=8", "seed=2", "train_domains.seed=3",
                                                 f'name="{t.name}"'])
    assert from_dict(t.config) == want


def test_dotted_and_quoted_keys_fixed_overrides_and_a_seedless_sweep(tmp_path):
    f = write(tmp_path, 'base = "quick"\nset = ["generations=3"]\n[grid]\nlearn.beta = [1.0, 2.0]\n'
                        '"learn.w0" = [0.1]\n')
    spec = load_sweep(f)
    assert spec.name == "s" and [t.name for t in spec.trials] == ["learn.beta=1.0,learn.w0=0.1__rep0",
                                                                 "learn.beta=2.0,learn.w0=0.1__rep0"]
    cfg = from_dict(spec.trials[1].config)
    assert (cfg.generations, cfg.learn.beta, cfg.learn.w0) == (3, 2.0, 0.1)
    only_seeds = load_sweep(write(tmp_path, 'base = "quick"\n[seeds]\nseed = [4, 5, 6]\n', "o.toml"))
    assert [(t.name, from_dict(t.config).seed) for t in only_seeds.trials] == [
        ("base__rep0", 4), ("base__rep1", 5), ("base__rep2", 6)]


def test_a_random_search_is_drawn_from_its_seed_within_its_bounds(tmp_path):
    text = ('base = "quick"\n[random]\nsamples = 6\nseed = 3\n"learn.beta" = { loguniform = [0.5, 20.0] }\n'
            '"learn.w0" = { uniform = [0.1, 0.3] }\n"learn.min_life" = { randint = [10, 12] }\n'
            '"learn.fusion" = { choice = ["vote", "max"] }\n')
    a = load_sweep(write(tmp_path, text))
    b = load_sweep(write(tmp_path, text, "b.toml"))
    assert [t.values for t in a.trials] == [t.values for t in b.trials]  # the same seed, the same draw
    c = load_sweep(write(tmp_path, text.replace("seed = 3", "seed = 4"), "c.toml"))
    assert [t.values for t in a.trials] != [t.values for t in c.trials]
    assert [t.setting for t in a.trials] == [f"sample{i:02d}" for i in range(6)]
    for t in a.trials:
        v = t.values
        assert 0.5 <= v["learn.beta"] <= 20 and 0.1 <= v["learn.w0"] <= 0.3
        assert v["learn.min_life"] in (10, 11, 12) and v["learn.fusion"] in ("vote", "max")
        assert from_dict(t.config).learn.beta == v["learn.beta"]


@pytest.mark.parametrize("text, field, says", [
    ('base = "quick"\n[grid]\n"learn.nope" = [1]\n', "learn.nope", "unknown key"),
    ('base = "quick"\n[grid]\n"learn.beta" = ["high", 2.0]\n', "learn.beta", "expected float, got str"),
    ('base = "quick"\n[grid]\n', "grid", "is empty"),
    ('base = "quick"\n[grid]\n"learn.beta" = []\n', "grid.learn.beta", "empty list"),
    ('base = "quick"\n[grid]\n"learn.beta" = 2.0\n', "grid.learn.beta", "expected a list"),
    ('base = "quick"\ngird = 1\n', "gird", "unknown key"),
    ('[grid]\n"learn.beta" = [1.0]\n', "base", "expected the run file"),
    ('base = "quick"\n[seeds]\nseed = [0, 1]\n"train_domains.seed" = [0]\n', "seeds", "different lengths"),
    ('base = "quick"\n[grid]\n"pools.name" = ["a"]\n', "pools.name", "pools are set in the TOML file"),
    ('base = "quick"\n[random]\nsamples = 2\nseed = 0\n"learn.beta" = { normal = [0, 1] }\n', "random.learn.beta",
     "expected one of"),
    ('base = "quick"\n[random]\nsamples = 0\nseed = 0\n"learn.beta" = { uniform = [0, 1] }\n', "random.samples",
     "integer >= 1"),
    ('base = "quick"\n[random]\nsamples = 1\nseed = 0\n"learn.beta" = { loguniform = [0, 1] }\n',
     "random.learn.beta.loguniform", "low > 0"),
    ('base = "quick"\ncpus_per_trial = 0\n', "cpus_per_trial", "number > 0"),
    ('base = "quick"\n[grid]\n"train_domains.paths" = [["no/such/maps"]]\n', "train_domains.paths",
     "no such file or folder"),
    ('base = "quick"\n[grid]\n"learn.beta" = [1.0]\n[random]\nsamples = 1\nseed = 0\n', "random", "not both"),
    ('base = "quick"\n[seeds]\nseed = [0, 1]\n[grid]\nseed = [5, 6]\n', "seeds.seed", "also a key of the grid"),
    ('base = "quick"\n[grid]\nname = ["a", "b"]\n', "grid.name", "set by the sweep"),
    ('base = "quick"\nset = ["name=x"]\n', "set.name", "set by the sweep"),
    ('base = "nope.toml"\n', "base", "no such run file"),
    ('name = 5\nbase = "quick"\n', "name", "expected a folder name"),
    ('name = "../up"\nbase = "quick"\n', "name", "plain folder name"),
    ('base = "quick"\n[grid]\n"learn.beta" = [1.0]\nlearn.beta = [2.0]\n', "grid.learn.beta", "given twice"),
])
def test_a_bad_sweep_file_is_refused_naming_the_file_and_the_key(tmp_path, text, field, says):
    f = write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_sweep(f)
    assert e.value.field == field and says in str(e.value) and str(f) in str(e.value)


def test_the_cli_refuses_a_bad_sweep_in_one_line_with_status_2_before_any_trial(tmp_path, capsys):
    f = write(tmp_path, 'base = "quick"\n[grid]\n"learn.beta" = ["high"]\n')
    runs = tmp_path / "runs"
    assert main(["sweep", "--config", str(f), "--runs", str(runs)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "learn.beta" in err and str(f) in err
    assert not runs.exists()  # nothing was written, no Ray was started


def test_without_ray_the_sweep_names_the_extra_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    runs = tmp_path / "runs"
    assert main(["sweep", "--config", "sweep-tiny", "--runs", str(runs)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and '.[sweep]' in err
    assert not runs.exists()


def test_nothing_outside_the_sweep_runner_imports_ray():
    for path in (REPO / "torchnav").rglob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        if path != REPO / "torchnav" / "sweep" / "runner.py":
            assert "ray" not in names, f"{path} imports ray"
    code = ("import sys, torchnav, torchnav.cli, torchnav.sweep, torchnav.sweep.spec, torchnav.sweep.table; "
            "from torchnav import Trainer; print('ray' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "False"


def test_errors_survive_pickling_whole():
    """A trial's error travels from a Ray worker to the driver by pickle."""
    import pickle

    from torchnav.errors import MapFormatError

    for e in (MapFormatError("a.map", "height is not a number", 2), ConfigError("learn.beta", "expected float", "s.toml"),
              ConfigError("x", "bad")):
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is type(e) and str(back) == str(e) and vars(back) == vars(e)


def test_too_few_cpus_and_a_second_driver_are_refused_before_any_trial(tmp_path, capsys):
    require_ray_tune()
    from torchnav.learn.runs import lock_run_dir

    f = write(tmp_path, 'base = "quick"\ncpus_per_trial = 3\n')
    runs = tmp_path / "runs"
    assert main(["sweep", "--config", str(f), "--runs", str(runs), "--cpus", "2"]) == 2
    assert "cpus_per_trial" in capsys.readouterr().err and not runs.exists()
    held = lock_run_dir(runs / "sweep-tiny", "sweep")  # as a running driver holds it
    try:
        assert main(["sweep", "--config", "sweep-tiny", "--runs", str(runs), "--cpus", "2"]) == 2
        assert "another torchnav sweep is running" in capsys.readouterr().err
        assert not (runs / "sweep-tiny").exists()
    finally:
        held.close()
