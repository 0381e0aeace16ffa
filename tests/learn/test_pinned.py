"""The learner's results, pinned: short runs of the shipped configs give exactly the per-generation
history recorded in ``tests/learn/pinned/*.json`` (costs, credit totals, deviations, covering counts,
frozen and held-out evaluations, the first robot's path). A refactor must leave every number as it was;
a change that is meant to change results re-records them (``python tests/learn/pinned/record.py``) and
says so in its commit.

Integers, strings and paths must be equal; floats to a relative 1e-9. The credit totals are sums of many
float terms whose last digits depend on the CPU's vector units (measured: ``122.74318725483363`` on an
AVX2 EPYC against ``122.74318725201884`` where the pins were recorded, every other number equal), and a
pin that only one CPU can pass pins the CPU, not the learner. Costs, lengths, counts and paths are exact
on both.

Re-recorded: ``quick`` (the guarded frozen evaluations: its GA pools looped to the step cap unguarded;
the learning episodes are unchanged)."""

from __future__ import annotations

import importlib.util
import json
import math

import pytest

from conftest import REPO

HERE = REPO / "tests" / "learn" / "pinned"
_spec = importlib.util.spec_from_file_location("pinned_record", HERE / "record.py")
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)


REL = 1e-9


def _first_difference(a, b, path="history"):
    """The first path at which two JSON values differ (for a readable failure), or None; floats may
    differ by a relative :data:`REL`."""
    if isinstance(a, float) and isinstance(b, float):
        return None if math.isclose(a, b, rel_tol=REL, abs_tol=1e-12) or a == b else f"{path}: {a!r} != {b!r}"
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
def test_history_is_bit_identical_to_the_pinned_one(case, device):
    """On the CPU, and with ``--device cuda`` on a GPU (benchmarks/gpu.sh): the same pins."""
    expected = json.loads((HERE / f"{case}.json").read_text())
    got = record.run_case(case, device)
    diff = _first_difference(got, expected)
    assert diff is None, diff


def test_the_comparison_is_strict_where_it_should_be():
    assert _first_difference({"a": [1, 2.0]}, {"a": [1, 2.0 * (1 + 1e-12)]}) is None
    assert _first_difference({"a": [1, 2.0]}, {"a": [1, 2.0 * (1 + 1e-6)]}) is not None
    assert _first_difference({"a": [1]}, {"a": [2]}) is not None
    assert _first_difference({"a": "x"}, {"a": "y"}) is not None
