"""Every benchmark script runs at a tiny size and prints one JSON object (the numbers themselves are
measured by running the scripts at their defaults, see the README)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import REPO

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
}


def test_every_benchmark_is_listed():
    assert sorted(TINY) == sorted(p.name for p in (REPO / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("script", sorted(TINY))
def test_benchmark_runs_and_prints_json(script):
    p = subprocess.run([sys.executable, str(REPO / "benchmarks" / script), *TINY[script]], cwd=REPO,
                       capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout)
    assert isinstance(out, dict) and out
