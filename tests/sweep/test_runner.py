"""The sweep runner (:mod:`torchnav.sweep.runner`) without a Ray cluster: a trial's attempts and their
wall time (``attempt.json``), a trial run in this process with Tune's ``report`` recorded, the records
built from Tune's results, the plan file. The real sweeps on a local Ray are in tests/sweep/test_ray.py
(the slow tier)."""

from __future__ import annotations

import json
import os
import time
from types import SimpleNamespace

import pytest

from torchnav.errors import ConfigError
from torchnav.sweep.runner import (ATTEMPT, _records, clock, read_attempt, read_plan, start_attempt,
                                   wall_times)
from torchnav.sweep.spec import load_sweep

from conftest import REPO, require_ray_tune

CONFIGS = REPO / "torchnav" / "configs"


def test_a_trial_that_never_started_has_no_attempt_and_no_time(tmp_path):
    a = read_attempt(tmp_path / "nothing")
    assert a == {"attempt": 0, "pid": None, "before_s": 0.0, "last_s": 0.0}
    assert wall_times(a) == {"wall_s": None, "wall_s_last": None}


def test_the_attempts_times_add_up_and_the_last_is_kept_apart(tmp_path):
    d = tmp_path / "trial"
    first = start_attempt(d)  # no checkpoint: a fresh run folder
    assert (first["attempt"], first["pid"], first["before_s"], first["last_s"]) == (1, os.getpid(), 0.0, 0.0)
    clock(d, first, 3.0)  # its generations' ends
    clock(d, first, 7.5)  # then it was killed: 7.5 s counted
    assert read_attempt(d)["last_s"] == 7.5
    second = start_attempt(d)
    assert (second["attempt"], second["before_s"], second["last_s"]) == (2, 7.5, 0.0)
    clock(d, second, 2.0)
    third = start_attempt(d)
    clock(d, third, 4.25)
    assert read_attempt(d) == {"attempt": 3, "pid": os.getpid(), "before_s": 9.5, "last_s": 4.25}
    assert wall_times(read_attempt(d)) == {"wall_s": 13.75, "wall_s_last": 4.25}


def test_an_attempt_file_of_an_older_torchnav_counts_its_starts_only(tmp_path):
    (tmp_path / ATTEMPT).write_text(json.dumps({"attempt": 2, "pid": 17}))
    assert read_attempt(tmp_path) == {"attempt": 2, "pid": 17, "before_s": 0.0, "last_s": 0.0}
    (tmp_path / ATTEMPT).write_text("{half a file")
    assert read_attempt(tmp_path)["attempt"] == 0


def _tiny_plan(tmp_path, small: bool = False) -> dict:
    """sweep-tiny's plan as the driver hands it to the trials; ``small``: each trial on one 40 x 40 map
    and no held-out maps (a few seconds)."""
    spec = load_sweep(CONFIGS / "sweep-tiny.toml")
    plan = spec.to_dict()
    if small:
        for t in plan["trials"]:
            t["config"]["train_domains"].update(n=1, height=40, width=40)
            t["config"]["heldout_domains"]["n"] = 0
    return {**plan, "dir": str(tmp_path), "trials": {t["name"]: t for t in plan["trials"]}}


def test_a_retried_trial_reports_all_its_attempts_time_and_its_last(tmp_path, monkeypatch):
    """run_trial in this process (Tune's report recorded): a first attempt killed after 5 s of recorded
    generations, then the retry that finishes it; wall_s is both, wall_s_last the retry's own."""
    require_ray_tune()
    from ray import tune

    from torchnav.sweep.runner import run_trial

    plan = _tiny_plan(tmp_path, small=True)
    name = next(iter(plan["trials"]))
    d = tmp_path / name
    killed = start_attempt(d)
    clock(d, killed, 5.0)
    reports = []
    monkeypatch.setattr(tune, "report", reports.append)
    t0 = time.perf_counter()
    run_trial({"trial": name}, plan)
    took = time.perf_counter() - t0
    rec = reports[-1]["record"]
    assert reports[-1]["finished"] and [r["generation"] for r in reports[:-1]] == [1, 2]
    assert rec["attempts"] == 2 and 0 < rec["wall_s_last"] <= took
    assert rec["wall_s"] == pytest.approx(5.0 + rec["wall_s_last"], abs=1e-9)
    assert json.loads((d / "result.json").read_text()) == rec
    assert rec["pools"].keys() == {"supervised", "retrospective", "classical"} and rec["pools"]["supervised"]["heldout"] is None
    assert read_attempt(d)["before_s"] == 5.0 and read_attempt(d)["last_s"] == rec["wall_s_last"]
    # started again after it finished (a resumed sweep): its record as it was, nothing runs or counts
    reports.clear()
    run_trial({"trial": name}, plan)
    assert reports == [{"generation": 2, "finished": True, "record": rec}] and read_attempt(d)["attempt"] == 2


def _result(name, record=None, error=None):
    return SimpleNamespace(config={"trial": name}, metrics={"record": record} if record else {}, error=error)


def test_records_from_tunes_results_and_the_trials_own_files(tmp_path):
    plan = _tiny_plan(tmp_path)
    a, b, c, e = plan["trials"]
    done = {"trial": a, "status": "finished", "attempts": 1, "wall_s": 4.0, "wall_s_last": 4.0}
    # b crashed twice: 2 s, then 3 s recorded
    first = start_attempt(tmp_path / b)
    clock(tmp_path / b, first, 2.0)
    clock(tmp_path / b, start_attempt(tmp_path / b), 3.0)
    # c finished after Tune's last save: its result.json counts
    (tmp_path / c).mkdir()
    late = {"trial": c, "status": "finished", "attempts": 1, "wall_s": 6.0, "wall_s_last": 6.0}
    (tmp_path / c / "result.json").write_text(json.dumps(late))
    grid = [_result(a, done), _result(b, error=RuntimeError("worker died\nValueError: broken.map line 2")),
            SimpleNamespace(config=None, metrics=None, error=None)]
    got = _records(grid, plan, tmp_path)
    assert [r["trial"] for r in got] == [a, b, c, e]
    assert got[0] == done and got[2] == late
    assert {k: got[1][k] for k in ("status", "attempts", "wall_s", "wall_s_last", "error")} == {
        "status": "failed", "attempts": 2, "wall_s": 5.0, "wall_s_last": 3.0, "error": "ValueError: broken.map line 2"}
    assert (got[3]["status"], got[3]["attempts"], got[3]["wall_s"]) == ("unfinished", 0, None)
    assert _records(None, plan, tmp_path)[0]["status"] == "unfinished"  # no Tune state saved yet


def test_a_folder_without_a_plan_is_refused_in_one_line(tmp_path):
    with pytest.raises(ConfigError, match="is not a sweep folder") as e:
        read_plan(tmp_path)
    assert "\n" not in str(e.value)
    (tmp_path / "sweep.json").write_text("{")
    with pytest.raises(ConfigError, match="cannot read"):
        read_plan(tmp_path)
