"""The sweep's results table (:mod:`torchnav.sweep.table`): the t quantiles, the 95% interval by hand,
the rows over a setting's finished trials, both wall times, the printed table, CSV and JSON."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings, strategies as st

from torchnav.sweep.table import T975, format_table, mean_ci, rows, t975, to_csv, to_json


def test_t_quantiles_match_scipy():
    scipy_stats = pytest.importorskip("scipy.stats")
    for df, t in T975.items():
        assert t == pytest.approx(scipy_stats.t.ppf(0.975, df), abs=6e-5)
    assert t975(35) == T975[30] and t975(500) == T975[120]


def test_the_interval_by_hand():
    mean, half = mean_ci([1.0, 2.0, 3.0])  # s = 1, t_{0.975, 2} = 4.3027
    assert mean == 2.0 and half == pytest.approx(4.3027 / math.sqrt(3))
    assert mean_ci([5.0])[0] == 5.0 and math.isnan(mean_ci([5.0])[1])
    assert all(math.isnan(x) for x in mean_ci([]))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.5, 10.0), min_size=2, max_size=30))
def test_the_interval_holds_the_mean_and_shrinks_with_the_spread(xs):
    mean, half = mean_ci(xs)
    assert min(xs) - 1e-9 <= mean <= max(xs) + 1e-9 and half >= 0
    m2, h2 = mean_ci([mean + (x - mean) / 2 for x in xs])  # half the spread: half the interval
    assert m2 == pytest.approx(mean) and h2 == pytest.approx(half / 2, abs=1e-9)


def _rec(setting, rep, cost, held=None, status="finished"):
    pools = {"a": {"train": {"mean_cost": cost, "success_rate": 1.0},
                   "heldout": None if held is None else {"mean_cost": held, "success_rate": 0.5}}}
    return {"trial": f"{setting}__rep{rep}", "setting": setting, "replicate": rep, "status": status, "attempts": 1,
            "wall_s": 10.0 + rep, "generations": 1, "error": None if status == "finished" else "boom",
            "pools": pools if status == "finished" else {}}


def test_rows_pool_and_average_the_finished_trials_of_each_setting():
    recs = [_rec("x=1", 0, 1.0, 2.0), _rec("x=1", 1, 3.0, 4.0), _rec("x=2", 0, 5.0), _rec("x=2", 1, 0, status="failed")]
    table = rows(recs, [("x=1", {"x": 1}), ("x=2", {"x": 2})], ["a"])
    r1, r2 = table
    assert (r1["n"], r1["not_finished"], r1["train_cost"], r1["heldout_cost"], r1["heldout_success"]) == (2, 0, 2.0, 3.0, 0.5)
    assert r1["train_cost_ci95"] == pytest.approx(12.7062 * math.sqrt(2) / math.sqrt(2))
    assert (r2["n"], r2["not_finished"], r2["train_cost"]) == (1, 1, 5.0) and math.isnan(r2["heldout_cost"])
    lines = to_csv(table).splitlines()
    assert lines[0].split(",")[:4] == ["setting", "x", "pool", "n"] and lines[2].startswith("x=2,2,a,1,1,5.0,,")
    json.dumps(table, allow_nan=True)


def _timed(setting, rep, cost, wall, last):
    r = _rec(setting, rep, cost)
    r["wall_s"], r["wall_s_last"] = wall, last
    return r


def test_the_table_gives_all_attempts_time_beside_the_last():
    """Two seeds: one retried (3 s, then 6 s: 9 s in all), one in one attempt of 4 s; an older record
    has no wall_s_last (its wall_s was its last attempt's)."""
    recs = [_timed("x=1", 0, 1.0, 9.0, 6.0), _timed("x=1", 1, 1.0, 4.0, 4.0), _rec("x=2", 0, 2.0)]
    table = rows(recs, [("x=1", {"x": 1}), ("x=2", {"x": 2})], ["a"])
    assert (table[0]["wall_s"], table[0]["wall_s_last"]) == (6.5, 5.0)
    assert table[0]["wall_s_ci95"] == pytest.approx(12.7062 * math.sqrt(12.5) / math.sqrt(2))  # s^2 of (9, 4): 12.5
    assert (table[1]["wall_s"], table[1]["wall_s_last"]) == (10.0, 10.0)
    text = format_table(table, recs, "title").splitlines()
    assert text[1].endswith("  wall s  last attempt s")
    assert text[3].endswith("  6 ± 32  5") and text[4].endswith("  10      10")  # 6.5 to even: 6; 31.77: 32
    lines = to_csv(table).splitlines()
    assert lines[0].split(",")[-3:] == ["wall_s", "wall_s_ci95", "wall_s_last"]
    assert lines[1].split(",")[-1] == "5.0" and lines[2].split(",")[-3:] == ["10.0", "", "10.0"]
    assert to_json(table, recs, "s")["rows"][0]["wall_s_last"] == 5.0
