"""Record the pinned training histories that tests/learn/test_pinned.py compares against.

Run only when a change is *meant* to change results (and say so in the commit):

    python tests/learn/pinned/record.py            # every case
    python tests/learn/pinned/record.py paper      # one case

Each case is a shipped config with a few ``--set`` overrides that keep it short; the file
``<case>.json`` holds the per-generation history without the wall-clock fields.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONFIGS = HERE.parents[2] / "configs"

# name -> (config file, overrides)
CASES = {
    "paper": ("paper.toml", ["generations=3", "frozen_every=3", "eval_every=3"]),
    "single": ("single.toml", ["generations=6", "frozen_every=3", "eval_every=6"]),
    "paper-as-written": ("paper-as-written.toml", ["generations=2", "frozen_every=2", "eval_every=2"]),
    "quick": ("quick.toml", ["generations=2", "frozen_every=2", "eval_every=2"]),
    "single-counterfactual": ("single.toml", ["generations=3", "frozen_every=3", "learn.credit=\"counterfactual\""]),
    "single-sequential": ("single.toml", ["generations=2", "frozen_every=2", "mode=\"sequential\"", "train_domains.n=2"]),
}

WALL_CLOCK = ("robot_steps_per_s", "seconds")


def clean(history: list[dict]) -> list[dict]:
    """The history as JSON would give it back, without wall-clock fields."""
    out = [{k: v for k, v in m.items() if k not in WALL_CLOCK} for m in history]
    return json.loads(json.dumps(out))


def run_case(name: str, device: str = "cpu") -> list[dict]:
    """The case's history, trained on ``device`` (the pins are recorded on the CPU)."""
    from torchnav.learn.config import load_config
    from torchnav.learn.train import Trainer

    path, overrides = CASES[name]
    trainer = Trainer(load_config(CONFIGS / path, overrides + ([f'device="{device}"'] if device != "cpu" else [])))
    return clean(trainer.train())


if __name__ == "__main__":
    for name in sys.argv[1:] or CASES:
        hist = run_case(name)
        (HERE / f"{name}.json").write_text(json.dumps(hist, indent=None, separators=(",", ":")) + "\n")
        print(name, len(hist), "generations")
