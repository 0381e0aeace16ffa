"""Record the resolved configs that tests/learn/test_config.py pins: every shipped run file
(``torchnav/configs/*.toml``) and every trial of every shipped sweep file, as the code resolves them.

Run only when a change is *meant* to change what a shipped config resolves to (and say so in the commit):

    python tests/learn/pinned_configs/record.py

``<name>.json`` holds ``{dotted key: value}`` of ``dataclasses.asdict`` of the config (a run file), or
``{trial name: {dotted key: value}}`` (a sweep file).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent


def flat(x, prefix: str = "") -> dict:
    """``{dotted key: leaf}`` of a nested dict / list (``pools.0.name``); an empty table or list is a leaf."""
    if isinstance(x, dict) and x:
        return {k: v for key, sub in x.items() for k, v in flat(sub, f"{prefix}{key}.").items()}
    if isinstance(x, (list, tuple)) and x and any(isinstance(v, (dict, list, tuple)) for v in x):
        return {k: v for i, sub in enumerate(x) for k, v in flat(sub, f"{prefix}{i}.").items()}
    return {prefix[:-1]: list(x) if isinstance(x, tuple) else x}


def resolved() -> dict[str, dict]:
    """``{config name: its pinned form}`` of every shipped run file and sweep file, as the code resolves them today."""
    from torchnav.files import builtin_configs
    from torchnav.learn.config import from_dict, load_config
    from torchnav.sweep.spec import load_sweep

    out = {name: flat(dataclasses.asdict(load_config(path))) for name, path in builtin_configs("run").items()}
    for name, path in builtin_configs("sweep").items():
        out[name] = {t.name: flat(dataclasses.asdict(from_dict(t.config))) for t in load_sweep(path).trials}
    return out


if __name__ == "__main__":
    for name, cfg in resolved().items():
        (HERE / f"{name}.json").write_text(json.dumps(cfg, indent=1) + "\n")
        print(name, len(cfg), "trials" if isinstance(next(iter(cfg.values())), dict) else "keys")
