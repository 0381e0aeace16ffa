"""Every benchmark script runs at a tiny size and prints one JSON object (the numbers themselves are
measured by running the scripts at their defaults, see the README). The scripts' runs are the slow tier."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import REPO, require_ray_tune

TINY = {
    "naive_throughput.py": ["--sizes", "3", "--ref-domains", "2", "--repeats", "1"],
    "policy_throughput.py": ["--B", "4", "--G", "8", "--steps", "2", "--dense-steps", "1"],
    "train_throughput.py": ["--generations", "1", "--domains", "2", "--big-domains", "3", "--size", "40"],
    "stateless_bound.py": ["--n", "2", "--candidates", "2"],
    "baselines.py": ["--budget", "2", "--methods", "naive,cautious,lcs,tune,dagger,evo,xcsf", "--real", "",
                     "--set", "generations=1", "--set", "tune.rounds=1", "--set", "tune.steps=2",
                     *[x for o in ("train_domains.n=2", "heldout_domains.n=1", "train_domains.height=30",
                                   "train_domains.width=30", "heldout_domains.height=30", "heldout_domains.width=30")
                       for x in ("--set", o)]],
    "gym_throughput.py": ["--num-envs", "2", "--steps", "3", "--n", "2", "--size", "30"],
    "transfer_ablation.py": None,  # needs a finished transfer run: trained at a tiny size in the test
    "startup.py": ["--repeat", "1"],
    "scale.py": ["--sizes", "20", "100", "--naive-batches", "2", "4", "--train-batches", "3", "--floors", "2",
                 "--budget-gib", "0.00028"],
    "sweep.py": None,  # needs Ray: a one-trial sweep, written in the test
    "prior_throughput.py": ["--floors", "2", "--size", "30", "--steps", "2", "--channels", "4", "--lines"],
    "prior_curve.py": ["--floors", "2", "--size", "30", "--point",
                       "tiny:domains.n=2,domains.height=30,domains.width=30,epochs=1,channels=4,rounds=1,monitor=0",
                       "--params", "corridor_width=2", "--plan", "trust=skill,skill_cells=50"],
    "fork_headroom.py": None,  # needs a run with a prior: a tiny one, trained in the test
    "step_profile.py": ["--set", "train_domains.n=2", "--set", "train_domains.height=30", "--set", "train_domains.width=30"],
    "lcs_ablation.py": ["--config", "accuracy", "--variants", "full,ga off,two planners",
                        *[x for o in ("generations=1", "train_domains.n=2", "heldout_domains.n=2", "prior.domains.n=2",
                                      "prior.epochs=1", "prior.channels=4", "learn.accuracy.every=15",
                                      *[f"{t}.{k}=30" for t in ("train_domains", "heldout_domains", "prior.domains")
                                        for k in ("height", "width")])
                          for x in ("--set", o)]],
}


def _one_trial_sweep(tmp_path) -> list[str]:
    require_ray_tune()
    f = tmp_path / "one.toml"
    f.write_text('base = "quick"\nset = ["generations=1", "train_domains.n=1", "heldout_domains.n=0", "eval_every=0", '
                 '"frozen_every=0", "paths_every=0", "train_domains.height=30", "train_domains.width=30"]\n')
    return ["--tiny", "--tiny-config", str(f), "--cpus", "1"]


def _tiny_transfer_run(tmp_path) -> list[str]:
    """Train a tiny configs/transfer.toml run into ``tmp_path`` and return the ablation's arguments."""
    small = ["generations=1", "frozen_every=1", "paths_every=0", "train_domains.n=2", "heldout_domains.n=2",
             "prior.domains.n=2", "prior.epochs=1", "prior.channels=4"]
    small += [f"{t}.{k}=30" for t in ("train_domains", "heldout_domains", "prior.domains") for k in ("height", "width")]
    cmd = [sys.executable, "-m", "torchnav", "train", "--config", "transfer", "--name", "t"]
    p = subprocess.run(cmd + [x for o in small for x in ("--set", o)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=600, env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    (tmp_path / "tiny.txt").write_text("S....\n.##..\n....G\n")
    return ["--run", str(tmp_path / "runs" / "t"), "--retrain", "--real", str(tmp_path / "tiny.txt")]


def test_every_benchmark_is_listed():
    assert sorted(TINY) == sorted(p.name for p in (REPO / "benchmarks").glob("*.py"))


@pytest.mark.slow  # 0.5-3 min each on 2 cores
@pytest.mark.parametrize("script", sorted(TINY))
def test_benchmark_runs_and_prints_json(script, tmp_path):
    if TINY[script] is not None:
        args = TINY[script]
    else:
        args = _one_trial_sweep(tmp_path) if script == "sweep.py" else _tiny_transfer_run(tmp_path)
        if script == "fork_headroom.py":
            args = ["--model", args[1], "--floors", "2", "--size", "30", "--every", "10", "--improve"]
    p = subprocess.run([sys.executable, str(REPO / "benchmarks" / script), *args], cwd=REPO,
                       capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout)
    assert isinstance(out, dict) and out
    if script == "scale.py":  # every case ran or says why not; 20 x 20 fits the tiny budget, 100 x 100 does not
        cases = {(c["task"], c["size"], c["B"]): c for c in out["cases"]}
        assert sorted(cases) == [("naive", 20, 2), ("naive", 20, 4), ("naive", 100, 2), ("naive", 100, 4),
                                 ("train", 20, 3), ("train", 100, 3)]
        assert all(cases[k]["robot_steps_per_s"] > 0 and cases[k]["peak_mib"] > 0 for k in cases if k[1] == 20)
        assert all("over the budget" in cases[k]["skipped"] for k in cases if k[1] == 100)
        assert set(out["marginal_kib_per_robot"]) == {"naive@20"}
    if script == "fork_headroom.py":  # a choice by the forks never lengthens an episode (ties go to pi_L's)
        assert out["states"] > 0 and out["improved"]["improved"] <= out["improved"]["pi_L"] + 1e-12
    if script == "step_profile.py":  # every phase timed and counted, the total their sum
        for key in ("ms_per_step", "torch_calls_per_step"):
            phases = {k: v for k, v in out[key].items() if k != "total"}
            assert len(phases) == 8 and all(v >= 0 for v in phases.values())
            assert out[key]["total"] == pytest.approx(sum(phases.values()), abs=0.05 * len(phases))  # each rounded
        assert out["torch_calls_per_step"]["decide"] > 0 and out["batch_steps"] > 0


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has CUDA: benchmarks/gpu.sh runs for real")
def test_the_gpu_script_stops_in_one_line_without_cuda():
    p = subprocess.run(["bash", str(REPO / "benchmarks" / "gpu.sh")], cwd=REPO, capture_output=True, text=True,
                       timeout=120, env=dict(os.environ))
    assert p.returncode == 1 and p.stderr.strip().splitlines()[-1].startswith("benchmarks/gpu.sh: no CUDA device")
    assert p.stdout == ""  # it stopped before any test or benchmark
