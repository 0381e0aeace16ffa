"""torchnav is as fast used as a library as from the CLI, with no OpenMP settings from the user.

Each case runs in a fresh interpreter without ``OMP_WAIT_POLICY`` in its environment: the README's
Python API snippet (read from the README itself) and a short training, against ``torchnav train``
doing the same training. Importing torchnav sets the threads (see ``torchnav/__init__.py``); before
it did, the snippet trained ``configs/quick.toml`` about 13x slower than the CLI on 2 cores.

The comparison is of CPU time (user + system of the child process): threads that spin or fight over
the cores show in it as much as in wall time, and it does not depend on what else runs on the machine
(the suite runs a test per core, :mod:`xdist`).
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys

import pytest

from conftest import REPO

OVERRIDES = ["generations=1", "heldout_domains.n=0", "eval_every=0", "paths_every=0"]
ENV = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "TORCHNAV_TORCH_THREADS", "OMP_NUM_THREADS")}


def readme_snippet() -> str:
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has a Python API snippet"
    return blocks[0]


def _cpu(cmd: list[str]) -> float:
    """The CPU seconds (user + system) a fresh interpreter running ``cmd`` takes."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run(cmd, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=600)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert p.returncode == 0, p.stderr[-2000:]
    return (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def _library(torch_first: bool) -> list[str]:
    code = ("import torch\n" if torch_first else "") + (
        "from torchnav import Trainer, load_config\n"
        f"Trainer(load_config('configs/quick.toml', {OVERRIDES!r})).train()\n"
    )
    return [sys.executable, "-c", code]


@pytest.mark.slow  # the README's training, in full
def test_the_readme_snippet_runs_in_a_fresh_interpreter():
    p = subprocess.run([sys.executable, "-c", readme_snippet()], cwd=REPO, env=ENV, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]


@pytest.fixture(scope="module")
def cli_seconds(tmp_path_factory) -> float:
    """The CPU time of ``torchnav train`` doing the short training (the better of two runs)."""
    runs = tmp_path_factory.mktemp("cli")
    cli = [sys.executable, "-m", "torchnav", "train", "--config", "configs/quick.toml", "--runs", str(runs),
           "--overwrite", "--name", "t", *[x for o in OVERRIDES for x in ("--set", o)]]
    return min(_cpu(cli) for _ in range(2))


@pytest.mark.slow  # six short trainings in fresh interpreters
@pytest.mark.parametrize("torch_first", [False, True], ids=["torchnav-first", "torch-first"])
def test_library_training_is_as_fast_as_the_cli(torch_first, cli_seconds):
    t_lib = min(_cpu(_library(torch_first)) for _ in range(2))
    print(f"library {t_lib:.1f} s, CLI {cli_seconds:.1f} s (CPU)")
    assert t_lib <= 1.5 * cli_seconds, f"library {t_lib:.1f} s of CPU against the CLI's {cli_seconds:.1f} s"
