"""Sweeps on a local Ray (the ``[sweep]`` extra): the tiny sweep's wall time, Ray start-up included, and
how well a real sweep uses the cores, with its table checked against the same trials run one by one.

* ``--tiny`` (default): ``torchnav sweep --config sweep-tiny --cpus 2`` end to end (4 trials).
* ``--paper``: ``torchnav sweep --config sweep`` (configs/paper.toml, learn.cover.chain in {1, 8} x 5
  seeds: 10 trials), its wall time against the sum of its trials' wall times, then every trial again
  with ``torchnav train`` and ``torchnav eval --json`` (training and ``--heldout``), one after another,
  and the largest difference between those costs and the sweep's table (0 when they match).
* ``--check DIR``: only that last part, for a paper sweep that ran already (its wall time from the
  times ``sweep.json`` and ``results.json`` were written: Ray's start-up and every trial).

Prints one JSON object.

    python benchmarks/sweep.py [--tiny] [--paper | --check runs/sweep] [--cpus 2] [--jobs 1] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def torchnav(*args, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    p = subprocess.run([sys.executable, "-m", "torchnav", *args], capture_output=True, text=True, cwd=cwd or ROOT, env=env)
    if p.returncode != 0:
        sys.exit(f"torchnav {' '.join(args)} failed (exit {p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p


def sweep(config: str, runs: Path, cpus: int) -> tuple[float, dict]:
    t0 = time.perf_counter()
    torchnav("sweep", "--config", config, "--cpus", str(cpus), "--runs", str(runs))
    wall = time.perf_counter() - t0
    name = json.loads(next(runs.glob("*/sweep.json")).read_text())["name"]
    return wall, json.loads((runs / name / "results.json").read_text())


def _train_and_eval(plan: dict, t: dict, runs: Path) -> tuple[dict, float]:
    sets = [f"{k}={json.dumps(v)}" for k, v in {**t["values"], **t["seeds"]}.items()]
    args = ["train", "--config", plan["base"], "--runs", str(runs), "--name", t["name"]]
    for s in sets:
        args += ["--set", s]
    t0 = time.perf_counter()
    torchnav(*args)
    secs = time.perf_counter() - t0
    costs = {}
    for split, flag in (("train", []), ("heldout", ["--heldout"])):
        out = json.loads(torchnav("eval", str(runs / t["name"]), "--json", *flag).stdout)
        costs[split] = {p["name"]: p["summary"]["mean_cost"] for p in out["pools"]}
    return costs, secs


def one_by_one(plan: dict, res: dict, runs: Path, jobs: int) -> dict:
    """Each trial again with ``torchnav train --config BASE --set ...`` and ``torchnav eval --json``
    (``jobs`` of them at a time, each its own process); the largest |difference| from the sweep's
    records, and the one-by-one training times."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(jobs) as ex:
        done = list(ex.map(lambda t: _train_and_eval(plan, t, runs), plan["trials"]))
    worst = 0.0
    for t, (costs, _) in zip(plan["trials"], done):
        rec = next(r for r in res["trials"] if r["trial"] == t["name"])
        for split, pools in costs.items():
            for pool, c in pools.items():
                if pool in rec["pools"]:
                    worst = max(worst, abs(c - rec["pools"][pool][split]["mean_cost"]))
    return {"compared_trials": len(done), "max_abs_cost_difference": worst,
            "one_by_one_train_s": [round(s, 1) for _, s in done], "one_by_one_jobs": jobs}


def paper_summary(sweep_dir: Path, wall: float | None) -> dict:
    res = json.loads((sweep_dir / "results.json").read_text())
    if wall is None:  # --check: from the plan's writing (before Ray starts) to the table's
        wall = (sweep_dir / "results.json").stat().st_mtime - (sweep_dir / "sweep.json").stat().st_mtime
    trial_s = sum(r["wall_s"] for r in res["trials"] if r["wall_s"])
    return res, {"trials": len(res["trials"]), "finished": sum(r["status"] == "finished" for r in res["trials"]),
                 "wall_s": round(wall, 1), "sum_trial_s": round(trial_s, 1), "wall_over_sum": round(wall / trial_s, 3),
                 "target_wall_over_sum": 0.6,
                 "rows": [{k: r[k] for k in ("setting", "pool", "n", "train_cost", "train_cost_ci95", "heldout_cost",
                                             "heldout_cost_ci95", "heldout_success", "wall_s")} for r in res["rows"]]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="the tiny sweep (default when nothing is chosen)")
    ap.add_argument("--paper", action="store_true", help="the 2 x 5 paper sweep and its one-by-one check")
    ap.add_argument("--check", default=None, metavar="DIR",
                    help="only the one-by-one check of a finished paper sweep folder (e.g. runs/sweep)")
    ap.add_argument("--tiny-config", default="sweep-tiny", metavar="NAME|FILE",
                    help="the sweep file of --tiny (default sweep-tiny, the tests' 2 x 2 sweep)")
    ap.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray (default 2)")
    ap.add_argument("--jobs", type=int, default=1, help="one-by-one trainings run at a time (default 1)")
    ap.add_argument("--keep", default=None, help="keep the runs in this folder (default: a temporary one)")
    args = ap.parse_args()
    out = {"cpus": args.cpus}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.keep or tmp)
        if args.tiny or not (args.paper or args.check):
            wall, res = sweep(args.tiny_config, base / "tiny", args.cpus)
            out["tiny"] = {"trials": len(res["trials"]), "wall_s": round(wall, 1), "target_s": 60,
                           "finished": sum(r["status"] == "finished" for r in res["trials"])}
        if args.paper or args.check:
            if args.check:
                sweep_dir, wall = Path(args.check), None
            else:
                wall, _ = sweep("sweep", base / "paper", args.cpus)
                sweep_dir = base / "paper" / "sweep"
            res, out["paper"] = paper_summary(sweep_dir, wall)
            plan = json.loads((sweep_dir / "sweep.json").read_text())
            out["paper"].update(one_by_one(plan, res, base / "one-by-one", args.jobs))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
