"""Real sweeps on a local Ray with 2 CPUs (the ``[sweep]`` extra; CI installs it): the tiny sweep with its
driver killed by SIGKILL and resumed, its table against trials trained one by one, the report, the
TensorBoard HParams sessions; and the faults: a killed worker is retried, a crashing trial is
reported without stopping the others, and its time is all its attempts'. The slow tier: each starts
a Ray (tests/sweep/test_runner.py tests the runner's own parts without one)."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, require_ray_tune

require_ray_tune()

from torchnav.learn.config import from_dict  # noqa: E402
from torchnav.learn.train import Trainer  # noqa: E402
from torchnav.world.metrics import summarize  # noqa: E402

pytestmark = pytest.mark.slow

#: what Ray Tune's ExperimentAnalysis logs for each trial folder without Tune's result.json
FETCH_WARNING = "Failed to fetch metrics"


def _start(args, log: Path) -> subprocess.Popen:
    """The CLI in its own process group (so that what it leaves behind can be cleaned up)."""
    return subprocess.Popen([sys.executable, "-m", "torchnav", "sweep", *args], stdout=log.open("w"),
                            stderr=subprocess.STDOUT, cwd=REPO, start_new_session=True)


def _reap(proc: subprocess.Popen) -> None:
    """SIGKILL what is left of a driver's process group (Ray's agents outlive a killed driver)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _wait_for(cond, timeout: float, what: str):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        got = cond()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _md5(f: Path) -> str:
    return hashlib.md5(f.read_bytes()).hexdigest()


def _direct(config: dict) -> dict:
    """The trial trained and evaluated in this process, without Ray: ``{pool: (train C, held-out C)}``."""
    tr = Trainer(from_dict(config))
    tr.train()
    train = tr.evaluate(tr.train_domains)
    held = tr.evaluate(tr.heldout_domains) if tr.heldout_domains else None
    return {s.name: (summarize(train[s.name]["domains"])["mean_cost"],
                     summarize(held[s.name]["domains"])["mean_cost"] if held else None) for s in tr.cfg.pools}


def _costs(record: dict) -> dict:
    return {p: (r["train"]["mean_cost"], r["heldout"]["mean_cost"] if r["heldout"] else None)
            for p, r in record["pools"].items()}


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    """The tiny sweep (2 settings x 2 seeds), its driver killed by SIGKILL once a trial has finished,
    then ``--resume``."""
    tmp = tmp_path_factory.mktemp("sweep")
    runs, sweep = tmp / "runs", tmp / "runs" / "sweep-tiny"
    args = ["--config", "sweep-tiny", "--cpus", "2", "--runs", str(runs)]
    driver = _start(args, tmp / "first.log")
    try:
        first = _wait_for(lambda: sorted(sweep.glob("*/result.json")), 180, "a finished trial")
        driver.send_signal(signal.SIGKILL)
        driver.wait(30)
    finally:
        time.sleep(1)
        _reap(driver)
    before = {f.parent.name: (_md5(f), _md5(f.parent / "checkpoint.pt"), f.read_text()) for f in first}
    again = _start(args + ["--resume"], tmp / "resume.log")
    try:
        rc = again.wait(240)
    finally:
        _reap(again)
    return {"sweep": sweep, "runs": runs, "before": before, "rc": rc, "log": (tmp / "resume.log").read_text(),
            "first": (tmp / "first.log").read_text()}


def test_resume_after_a_killed_driver_finishes_only_what_was_missing(resumed):
    assert resumed["rc"] == 0, resumed["log"]
    res = json.loads((resumed["sweep"] / "results.json").read_text())
    assert [r["status"] for r in res["trials"]] == ["finished"] * 4
    assert "finished in" not in resumed["first"].split("\n")[-1]  # the first driver really died mid-sweep
    for name, (rec_md5, ck_md5, text) in resumed["before"].items():
        d = resumed["sweep"] / name
        assert (_md5(d / "result.json"), _md5(d / "checkpoint.pt")) == (rec_md5, ck_md5), f"{name} was run again"
        assert next(r for r in res["trials"] if r["trial"] == name) == json.loads(text)
    assert len(resumed["before"]) < 4  # something was left for --resume


def test_the_table_matches_the_trials_trained_one_by_one(resumed):
    plan = json.loads((resumed["sweep"] / "sweep.json").read_text())
    res = json.loads((resumed["sweep"] / "results.json").read_text())
    for trial in (plan["trials"][0], plan["trials"][3]):  # one per setting and seed
        rec = next(r for r in res["trials"] if r["trial"] == trial["name"])
        assert _costs(rec) == _direct(trial["config"])
    row = next(r for r in res["rows"] if r["setting"] == plan["trials"][0]["setting"] and r["pool"] == "retrospective")
    recs = [r for r in res["trials"] if r["setting"] == row["setting"]]
    assert row["n"] == 2 and row["train_cost"] == pytest.approx(
        sum(r["pools"]["retrospective"]["train"]["mean_cost"] for r in recs) / 2)
    csv = (resumed["sweep"] / "results.csv").read_text().splitlines()
    assert len(csv) == 1 + 2 * 3 and csv[0].startswith("setting,learn.blocked_cost,pool,n,")


def test_the_report_prints_the_same_table_without_running_anything(resumed):
    out = subprocess.run([sys.executable, "-m", "torchnav", "sweep", "--report", str(resumed["sweep"])],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    # a complete sweep: no warning from Tune's results (it read a ray/TRIAL/result.json for every trial)
    assert FETCH_WARNING not in out.stdout + out.stderr and FETCH_WARNING not in resumed["log"]
    assert all((resumed["sweep"] / "ray" / r["trial"] / "result.json").exists()
               for r in json.loads((resumed["sweep"] / "results.json").read_text())["trials"])
    keep = lambda text: [ln for ln in text.splitlines() if ln.startswith(("sweep sweep-tiny: 2", "setting", "learn."))]  # noqa: E731
    table = keep(resumed["log"])
    assert len(table) == 2 + 6 and keep(out.stdout) == table
    js = subprocess.run([sys.executable, "-m", "torchnav", "sweep", "--report", str(resumed["sweep"]), "--json"],
                        capture_output=True, text=True, cwd=REPO, timeout=120)
    assert json.loads(js.stdout) == json.loads((resumed["sweep"] / "results.json").read_text())
    assert not list(resumed["sweep"].glob("*/attempt.json.tmp*"))


def test_each_trial_is_a_normal_run_with_an_hparams_session(resumed):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from torchnav.learn.runs import load_run

    res = json.loads((resumed["sweep"] / "results.json").read_text())
    for rec in res["trials"]:
        d = resumed["sweep"] / rec["trial"]
        run = load_run(d)
        assert run.generation == 2 and run.cfg.name == rec["trial"]
        ea = EventAccumulator(str(d / "hparams"))
        ea.Reload()
        assert {"_hparams_/experiment", "_hparams_/session_start_info"} <= set(ea.PluginTagToContent("hparams"))
        for pool, r in rec["pools"].items():
            (ev,) = ea.Scalars(f"sweep/train_cost/{pool}")
            assert ev.value == pytest.approx(r["train"]["mean_cost"], rel=1e-6)
        main = EventAccumulator(str(d))
        main.Reload()
        assert "cost/mean/supervised" in main.Tags()["scalars"]  # the trainer's own events, as in torchnav train


def test_a_killed_worker_is_retried_and_a_crashing_trial_is_reported(tmp_path):
    from torchnav.world.maps import write_movingai
    from torchnav.world.office import office

    good, bad = tmp_path / "good", tmp_path / "bad"
    good.mkdir(), bad.mkdir()
    for d in office(n=2, seed=0, height=60, width=60):
        write_movingai(d, good / f"{d.name}.map")
    (bad / "broken.map").write_text("type octile\nheight sixty\n")
    f = tmp_path / "faults.toml"
    f.write_text('base = "quick"\nset = ["generations=4", "heldout_domains.n=0", "eval_every=0", "frozen_every=0", '
                 '"paths_every=0"]\n[grid]\n'
                 f'"train_domains.paths" = [["{good}"], ["{bad}"]]\n')
    runs = tmp_path / "runs"
    sweep = runs / "faults"
    driver = _start(["--config", str(f), "--cpus", "2", "--runs", str(runs)], tmp_path / "log")
    try:
        ok = sweep / f"train_domains.paths=[{str(good).replace('/', '_')}]__rep0"
        # kill the good trial's worker once its first generation is checkpointed
        pid = _wait_for(lambda: (ok / "checkpoint.pt").exists() and json.loads((ok / "attempt.json").read_text())["pid"],
                        180, "the first checkpoint")
        os.kill(pid, signal.SIGKILL)
        rc = driver.wait(240)
    finally:
        _reap(driver)
    log = (tmp_path / "log").read_text()
    assert rc == 1, log  # one trial failed
    res = json.loads((sweep / "results.json").read_text())
    done, failed = res["trials"]
    assert (done["status"], done["attempts"], done["generations"]) == ("finished", 2, 4), log
    # its time: the killed attempt's (up to its first generation's end) and the retry's
    first_s = json.loads((sweep / done["trial"] / "attempt.json").read_text())["before_s"]
    assert first_s > 0 and done["wall_s"] == pytest.approx(first_s + done["wall_s_last"], abs=1e-9)
    assert f"{done['trial']} finished in {done['wall_s']:.0f} s (2 attempts, the last {done['wall_s_last']:.0f} s)" in log
    assert (failed["status"], failed["attempts"]) == ("failed", 2), log
    assert "broken.map" in failed["error"], failed["error"]
    assert f"failed: {failed['trial']} after 2 attempt(s)" in log and "retrying" in log
    # the retried trial went on from its checkpoint to the result of an uninterrupted run
    plan = json.loads((sweep / "sweep.json").read_text())
    assert _costs(done) == _direct(plan["trials"][0]["config"])
