"""The learner's results, pinned: short runs of the shipped configs give exactly the per-generation
history recorded in ``tests/learn/pinned/*.json`` (costs, credit totals, deviations, covering counts,
frozen and held-out evaluations, the first robot's path). A refactor must leave every number as it was;
a change that is meant to change results re-records them (``python tests/learn/pinned/record.py``) and
says so in its commit."""

from __future__ import annotations

import importlib.util
import json

import pytest

from conftest import REPO

HERE = REPO / "tests" / "learn" / "pinned"
_spec = importlib.util.spec_from_file_location("pinned_record", HERE / "record.py")
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)


def _first_difference(a, b, path="history"):
    """The first path at which two JSON values differ (for a readable failure), or None."""
    if type(a) is not type(b):
        return f"{path}: {a!r} != {b!r}"
    if isinstance(a, dict):
        if a.keys() != b.keys():
            return f"{path}: keys {sorted(a.keys() ^ b.keys())} differ"
        for k in a:
            d = _first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {a!r} != {b!r}"


@pytest.mark.parametrize("case", sorted(record.CASES))
def test_history_is_bit_identical_to_the_pinned_one(case):
    expected = json.loads((HERE / f"{case}.json").read_text())
    got = record.run_case(case)
    assert got == expected, _first_difference(got, expected)
