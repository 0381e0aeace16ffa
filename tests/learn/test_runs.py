"""torchnav.learn.runs: starting a run (every refusal before anything is written), the run-folder lock,
the files' mode, and reading a run back with its learning statistics."""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.files import builtin_configs
from torchnav.learn.runs import load_run, lock_run_dir, open_run, run_config

QUICK = builtin_configs()["quick"]
TINY = [f"{t}.{k}=30" for t in ("train_domains", "heldout_domains") for k in ("height", "width")]
TINY += ["train_domains.n=1", "heldout_domains.n=1", "generations=1", "paths_every=0"]


def test_a_second_lock_on_a_run_folder_is_refused_until_the_first_is_released(tmp_path):
    run_dir = tmp_path / "runs" / "r"
    first = lock_run_dir(run_dir, "train")
    assert (tmp_path / "runs" / ".r.lock").read_text() == f"torchnav train\n{os.getpid()}\n"
    assert not run_dir.exists()  # the lock lives beside the folder, which --overwrite removes
    with pytest.raises(ConfigError, match=f"another torchnav train is running in {run_dir} \\(pid {os.getpid()}:"):
        lock_run_dir(run_dir, "tune")
    first.close()
    with lock_run_dir(run_dir, "tune"):
        assert (tmp_path / "runs" / ".r.lock").read_text() == f"torchnav tune\n{os.getpid()}\n"
    lock_run_dir(tmp_path / "runs" / "other", "train").close()  # another folder, another lock


def test_a_lock_held_by_another_process_names_its_pid(tmp_path):
    run_dir = tmp_path / "r"
    code = ("import sys, time\nfrom torchnav.learn.runs import lock_run_dir\nf = lock_run_dir(sys.argv[1], 'sweep')\n"
            "print('held', flush=True)\ntime.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(run_dir)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ConfigError, match=f"another torchnav sweep is running in {run_dir} \\(pid {holder.pid}:"):
            lock_run_dir(run_dir, "train")
    finally:
        holder.kill()
        holder.wait()
    lock_run_dir(run_dir, "train").close()  # the process's end released it


@pytest.mark.parametrize("kw, needle", [
    ({"overrides": ["generations=0"]}, "generations: is 0: torchnav train needs at least 1"),
    ({"overrides": ["generations=-3"]}, "generations: must be"),  # the config refuses it itself
    ({"name": "../up"}, "plain folder name"),
    ({"resume": True, "overwrite": True}, "cannot be combined with --overwrite"),
    ({"resume": True, "name": "none"}, "no run at"),
    ({"name": "old"}, "already exists (use --resume to continue or --overwrite"),
    ({"name": "old", "resume": True}, "has no checkpoint.pt to resume"),
])
def test_run_config_refuses_before_anything_is_written(tmp_path, kw, needle):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "events.out").write_text("")
    args = {"overrides": [], "name": "r", "runs": tmp_path} | kw
    with pytest.raises(ConfigError, match=re.escape(needle)):
        run_config("train", QUICK, **args)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]


def test_run_config_names_the_run_and_leaves_generations_to_tune(tmp_path):
    cfg, run_dir = run_config("train", QUICK, ["generations=3"], "mine", tmp_path)
    assert (cfg.name, cfg.generations, run_dir) == ("mine", 3, tmp_path / "mine") and not run_dir.exists()
    cfg, _ = run_config("tune", builtin_configs()["tune"], ["generations=0"], None, tmp_path)  # tune has rounds
    assert cfg.name == "tune"


class _Learner:
    """Records what it saw when it was made: whether the folder existed and whether it was locked."""

    seen: list = []

    def __init__(self, cfg, run_dir):
        try:
            lock_run_dir(run_dir, "probe").close()
            locked = False
        except ConfigError:
            locked = True
        _Learner.seen.append((run_dir.exists(), locked))

    @classmethod
    def resume(cls, run_dir, cfg):
        return cls(cfg, run_dir)


def test_open_run_locks_then_makes_the_learner_then_prepares_the_folder(tmp_path):
    cfg, run_dir = run_config("train", QUICK, [], "r", tmp_path)
    _Learner.seen = []
    with open_run(_Learner, cfg, run_dir, "train") as made:
        assert isinstance(made, _Learner) and run_dir.is_dir()
        with pytest.raises(ConfigError, match="another torchnav train is running"):
            lock_run_dir(run_dir, "train")
        (run_dir / "checkpoint.pt").write_text("")
    assert _Learner.seen == [(False, True)]  # made under the lock, before the folder
    lock_run_dir(run_dir, "train").close()  # released at the end of the block
    with open_run(_Learner, cfg, run_dir, "train", overwrite=True):
        assert list(run_dir.iterdir()) == []  # cleared after the learner was made
    assert _Learner.seen[-1] == (True, True)

    class Failing(_Learner):
        def __init__(self, cfg, run_dir):
            raise ConfigError("learn.beta", "bad")

    with pytest.raises(ConfigError, match="learn.beta"):
        with open_run(Failing, cfg, tmp_path / "new", "train"):
            pass
    assert not (tmp_path / "new").exists()  # a refused learner leaves no folder
    lock_run_dir(tmp_path / "new", "train").close()


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_every_file_of_a_run_follows_the_umask(tmp_path, umask):
    """The checkpoint, config.json, the event files and a pool file: one mode, ``0o666 & ~umask``."""
    from torchnav.learn.train import Trainer
    from torchnav.policy.genes import save_pool

    old = os.umask(umask)
    try:
        cfg, run_dir = run_config("train", QUICK, TINY, "r", tmp_path)
        with open_run(Trainer, cfg, run_dir, "train") as tr:
            tr.train()
        save_pool(tr.pool, run_dir / "pool.pt")
    finally:
        os.umask(old)
    files = [run_dir / "checkpoint.pt", run_dir / "config.json", run_dir / "pool.pt",
             *run_dir.glob("events.out.tfevents.*")]
    assert len(files) == 4
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~umask, f.name
    # the run read back carries its learning statistics: the ages genes prints
    run = load_run(run_dir)
    assert run.gene_stats is not None and torch.equal(run.gene_stats.age, tr.gene_stats.age)
    assert int(run.gene_stats.age[run.pool.alive.nonzero(as_tuple=True)].max()) > 0
    if umask == 0o022:  # and the TensorBoard genes text shows them too
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        from torchnav.policy.genes import describe

        ea = EventAccumulator(str(run_dir), size_guidance={"tensors": 0})
        ea.Reload()
        for p, spec in enumerate(cfg.pools):
            (event,) = ea.Tensors(f"genes/{spec.name}/text_summary")
            text = event.tensor_proto.string_val[0].decode()
            assert text == "    " + describe(run.pool, tr.pset.names, k=10, p=p, age=run.gene_stats.age).replace("\n", "\n    ")
            assert "age " in text
