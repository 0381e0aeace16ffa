"""torchnav is as fast used as a library as from the CLI, with no OpenMP settings from the user.

Each case runs in a fresh interpreter without ``OMP_WAIT_POLICY`` in its environment: the README's
Python API snippet (read from the README itself) and a short training, against ``torchnav train``
doing the same training. Importing torchnav sets the threads (see ``torchnav/__init__.py``); before
it did, the snippet trained ``configs/quick.toml`` about 13x slower than the CLI on 2 cores.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import pytest

from conftest import REPO

OVERRIDES = ["generations=1", "heldout_domains.n=0", "eval_every=0", "paths_every=0"]
ENV = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "TORCHNAV_TORCH_THREADS", "OMP_NUM_THREADS")}


def readme_snippet() -> str:
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has a Python API snippet"
    return blocks[0]


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    return time.perf_counter() - t0


def _library(torch_first: bool) -> list[str]:
    code = ("import torch\n" if torch_first else "") + (
        "from torchnav import Trainer, load_config\n"
        f"Trainer(load_config('configs/quick.toml', {OVERRIDES!r})).train()\n"
    )
    return [sys.executable, "-c", code]


def test_the_readme_snippet_runs_in_a_fresh_interpreter():
    p = subprocess.run([sys.executable, "-c", readme_snippet()], cwd=REPO, env=ENV, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]


@pytest.mark.parametrize("torch_first", [False, True], ids=["torchnav-first", "torch-first"])
def test_library_training_is_as_fast_as_the_cli(torch_first, tmp_path):
    cli = [sys.executable, "-m", "torchnav", "train", "--config", "configs/quick.toml", "--runs", str(tmp_path),
           "--overwrite", "--name", "t", *[x for o in OVERRIDES for x in ("--set", o)]]
    lib = _library(torch_first)
    t_cli = min(_wall(cli) for _ in range(2))
    t_lib = min(_wall(lib) for _ in range(2))
    print(f"library {t_lib:.1f} s, CLI {t_cli:.1f} s")
    assert t_lib <= 1.5 * t_cli, f"library {t_lib:.1f} s against the CLI {t_cli:.1f} s"
