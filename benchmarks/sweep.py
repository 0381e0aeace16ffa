"""Sweeps on a local Ray (the ``[sweep]`` extra): the tiny sweep's wall time, Ray start-up included, and
how well a real sweep uses the cores, with its table checked against the same trials run one by one.

* ``--tiny`` (default): ``torchnav sweep --config sweep-tiny --cpus 2`` end to end (4 trials).
* ``--paper``: ``torchnav sweep --config sweep`` (configs/paper.toml, learn.cover.chain in {1, 8} x 5
  seeds: 10 trials), its wall time against the sum of its trials' wall times, then every trial again
  with ``torchnav train`` and ``torchnav eval --json`` (training and ``--heldout``), one after another,
  and the largest difference between those costs and the sweep's table (0 when they match).

Prints one JSON object.

    python benchmarks/sweep.py [--tiny] [--paper] [--cpus 2] [--keep DIR]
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
    return subprocess.run([sys.executable, "-m", "torchnav", *args], capture_output=True, text=True, cwd=cwd or ROOT,
                          env=env, check=True)


def sweep(config: str, runs: Path, cpus: int) -> tuple[float, dict]:
    t0 = time.perf_counter()
    torchnav("sweep", "--config", config, "--cpus", str(cpus), "--runs", str(runs))
    wall = time.perf_counter() - t0
    name = json.loads(next(runs.glob("*/sweep.json")).read_text())["name"]
    return wall, json.loads((runs / name / "results.json").read_text())


def one_by_one(plan: dict, res: dict, runs: Path) -> dict:
    """Each trial again with ``torchnav train --config BASE --set ...`` and ``torchnav eval``; the
    largest |difference| from the sweep's records, and the sum of the one-by-one training times."""
    worst, total = 0.0, 0.0
    for t in plan["trials"]:
        sets = [f"{k}={json.dumps(v)}" for k, v in {**t["values"], **t["seeds"]}.items()]
        args = ["train", "--config", plan["base"], "--runs", str(runs), "--name", t["name"]]
        for s in sets:
            args += ["--set", s]
        t0 = time.perf_counter()
        torchnav(*args)
        total += time.perf_counter() - t0
        rec = next(r for r in res["trials"] if r["trial"] == t["name"])
        for split, flag in (("train", []), ("heldout", ["--heldout"])):
            out = json.loads(torchnav("eval", str(runs / t["name"]), "--json", *flag).stdout)
            for pool in out["pools"]:
                if pool["name"] in rec["pools"]:
                    worst = max(worst, abs(pool["summary"]["mean_cost"] - rec["pools"][pool["name"]][split]["mean_cost"]))
    return {"max_abs_cost_difference": worst, "one_by_one_train_s": round(total, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="the tiny sweep (default when nothing is chosen)")
    ap.add_argument("--paper", action="store_true", help="the 2 x 5 paper sweep and its one-by-one check (~35 min)")
    ap.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray (default 2)")
    ap.add_argument("--keep", default=None, help="keep the runs in this folder (default: a temporary one)")
    args = ap.parse_args()
    out = {"cpus": args.cpus}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.keep or tmp)
        if args.tiny or not args.paper:
            wall, res = sweep("sweep-tiny", base / "tiny", args.cpus)
            out["tiny"] = {"trials": len(res["trials"]), "wall_s": round(wall, 1), "target_s": 60,
                           "finished": sum(r["status"] == "finished" for r in res["trials"])}
        if args.paper:
            wall, res = sweep("sweep", base / "paper", args.cpus)
            trial_s = sum(r["wall_s"] for r in res["trials"] if r["wall_s"])
            plan = json.loads((base / "paper" / "sweep" / "sweep.json").read_text())
            out["paper"] = {"trials": len(res["trials"]), "wall_s": round(wall, 1), "sum_trial_s": round(trial_s, 1),
                            "wall_over_sum": round(wall / trial_s, 3), "target_wall_over_sum": 0.6,
                            "rows": [{k: r[k] for k in ("setting", "pool", "n", "train_cost", "train_cost_ci95",
                                                        "heldout_cost", "heldout_cost_ci95", "heldout_success",
                                                        "wall_s")} for r in res["rows"]],
                            **one_by_one(plan, res, base / "one-by-one")}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
