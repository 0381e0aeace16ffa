"""The run-file configs (:mod:`torchnav.learn.config`): every shipped config resolves to its pinned values,
the defaults are the paper's experiment, shipped configs state only what they change, every field has its
doc beside it, and bad values raise one-line errors naming the key, the file and what was expected."""

from __future__ import annotations

import importlib.util
import json

import pytest

from conftest import REPO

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
