"""Episode costs and summaries (:mod:`torchnav.world.metrics`) against numbers worked out by hand: a
corridor's |p*| and cost, a failure costed at its cap, the population summary, the paired comparison
(with a hypothesis check against a plain recomputation), the printed table's columns and width."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch
from hypothesis import given, settings, strategies as st

from torchnav.world.env import EnvConfig, make_world
from torchnav.world.maps import parse_ascii
from torchnav.world.metrics import display_width, domain_results, format_table, paired, summarize, summary_line
from torchnav.world.planning import naive_rollout


def _corridors():
    """Two corridors, both started heading south (the default): east along row 0 is one left turn then
    the forwards, so |p*| = 1 + 4 = 5 for ``S...G`` and 1 + 2 = 3 for ``S.G``."""
    return make_world([parse_ascii("S...G", name="long"), parse_ascii("S.G", name="short")], EnvConfig(cap_factor=2.5))


def test_a_corridor_costs_its_length_over_its_shortest_path_and_a_failure_its_cap():
    world = _corridors()
    assert world.pstar.tolist() == [5, 3] and world.cap.tolist() == [13, 8]  # ceil(2.5 * 5), ceil(2.5 * 3)
    state, _ = naive_rollout(world)
    res = domain_results(world, state)
    assert res == [{"name": "long", "pstar": 5, "length": 5, "cost": 1.0, "success": True},
                   {"name": "short", "pstar": 3, "length": 3, "cost": 1.0, "success": True}]
    failed = replace(state, success=torch.tensor([True, False]), steps=torch.tensor([7, 8]))
    res = domain_results(world, failed)
    assert (res[0]["length"], res[0]["cost"]) == (7, 7 / 5)
    assert (res[1]["length"], res[1]["cost"], res[1]["success"]) == (8, 8 / 3, False)  # the cap, whatever its steps


def test_the_summary_is_the_population_mean_and_sd():
    res = [{"cost": c, "success": s} for c, s in ((1.0, True), (2.0, True), (4.0, False))]
    s = summarize(res)
    mean = 7 / 3
    assert s == pytest.approx({"mean_cost": mean, "std_cost": math.sqrt(((1 - mean) ** 2 + (2 - mean) ** 2 + (4 - mean) ** 2) / 3),
                               "min_cost": 1.0, "max_cost": 4.0, "success_rate": 2 / 3})
    assert summary_line(s, 3) == "mean C = 2.333  std 1.247  min 1.000  max 4.000  success 67% over 3 domains"


def test_the_paired_comparison_by_hand():
    p = paired([1.0, 2.0, 3.0, 5.0], [1.0, 3.0, 2.0, 2.0])  # differences 0, -1, +1, +3: mean 0.75
    sd = math.sqrt(((0 - 0.75) ** 2 + (-1 - 0.75) ** 2 + (1 - 0.75) ** 2 + (3 - 0.75) ** 2) / 3)
    assert p == pytest.approx({"n": 4, "mean": 2.75, "baseline_mean": 2.0, "ratio": 1.375, "diff": 0.75,
                               "se": sd / 2, "better": 1, "worse": 2, "equal": 1})
    assert paired([2.0], [1.0])["se"] == 0.0  # one domain: no spread
    for a, b in (([1.0], [1.0, 2.0]), ([], [])):
        with pytest.raises(ValueError, match="equally long, non-empty"):
            paired(a, b)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(1.0, 20.0), st.floats(1.0, 20.0)), min_size=2, max_size=40))
def test_the_paired_difference_is_the_difference_of_the_means_and_counts_every_domain(pairs):
    a, b = [x for x, _ in pairs], [y for _, y in pairs]
    p = paired(a, b)
    assert p["diff"] == pytest.approx(p["mean"] - p["baseline_mean"], abs=1e-9)
    assert p["better"] + p["worse"] + p["equal"] == len(pairs) and p["se"] >= 0
    swapped = paired(b, a)
    assert swapped["diff"] == pytest.approx(-p["diff"], abs=1e-9) and swapped["se"] == pytest.approx(p["se"])
    assert (swapped["better"], swapped["worse"]) == (p["worse"], p["better"])


def test_the_table_pads_by_display_width_and_marks_failures():
    assert display_width("ab") == 2 and display_width("東京") == 4  # wide characters take two columns
    res = [{"name": "東京", "pstar": 5, "length": 5, "cost": 1.0, "success": True},
           {"name": "b", "pstar": 4, "length": 40, "cost": 10.0, "success": False}]
    naive = [{"name": "東京", "pstar": 5, "length": 6, "cost": 1.2, "success": True},
             {"name": "b", "pstar": 4, "length": 8, "cost": 2.0, "success": True}]
    lines = format_table(res, summarize(res), title="t", naive=naive, cap_factor=10).splitlines()
    assert lines[0] == "t"
    assert lines[1] == "domain    |p*|     |p|       C  success  naive C"
    assert lines[2] == "東京         5       5   1.000  yes        1.200"
    assert lines[3] == "b            4      40  failed  NO         2.000"
    assert lines[4].startswith("mean C = 5.500") and lines[4].endswith(
        "-- FAILED on 1 of 2 domains: a failure counts as C = cap / |p*| ~ 10 (the cap factor), so this mean C is no path cost")
    assert lines[5] == "naive: mean C = 1.600  std 0.400  min 1.200  max 2.000  success 100% over 2 domains"
    assert "NO ROBOT ARRIVED" in format_table(res[1:], summarize(res[1:]))
