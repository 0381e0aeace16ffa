"""The gymnasium ids are registered without the core ever importing gymnasium, in either import order."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest

from conftest import REPO

needs_gym = pytest.mark.skipif(importlib.util.find_spec("gymnasium") is None, reason="the [gym] extra is not installed")


def _run(code: str) -> str:
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def test_importing_torchnav_and_its_core_does_not_import_gymnasium():
    code = ("import sys, torchnav, torchnav.world.domain, torchnav.world.env, torchnav.policy.rollout, "
            "torchnav.report.figures, torchnav.learn.train; print('gymnasium' in sys.modules)")
    assert _run(code) == "False"


@needs_gym
@pytest.mark.parametrize("code", [
    "import torchnav\nimport gymnasium as gym",            # torchnav first: registered when gymnasium arrives
    "import gymnasium as gym\nimport torchnav",            # gymnasium first: registered by import torchnav
    "import gymnasium as gym\nimport torchnav.envs",       # the envs package registers on import
    "import gymnasium as gym\ngym.make('torchnav:torchnav/Office-v0', n=1, height=20, width=20).close()",
    "from gymnasium import spaces\nimport torchnav\nimport gymnasium as gym",
])
def test_the_ids_are_registered_in_every_import_order(code):
    out = _run(code + "\nimport gymnasium as gym\n"
               "print(all(i in gym.registry for i in ('torchnav/Office-v0', 'torchnav/Map-v0')))\n"
               "env = gym.make('torchnav/Office-v0', n=1, height=20, width=20)\n"
               "print(env.reset(seed=0)[0]['window'].shape)")
    assert out.splitlines() == ["True", "(11, 11)"]
