"""Training throughput (robot-steps/s) for the paper configuration, and the full paper run's wall time.

* ``B = 60``: the paper run's batch, 20 domains x 3 potentials (configs/paper.toml).
* ``B = 1024``: the same settings with 341 training domains x 3 potentials (1,023 robots).
* ``--full``: the whole ``configs/paper.toml`` run (30 generations), timed end to end.

Prints one JSON object.

    python benchmarks/train_throughput.py [--generations 2] [--full] [--device cpu|cuda]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch

torch.set_num_threads(1)

from pathlib import Path  # noqa: E402

from torchnav.learn.config import load_config  # noqa: E402
from torchnav.learn.train import Trainer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def rate(cfg, generations: int) -> dict:
    tr = Trainer(cfg, None, log=False)
    rates, secs = [], []
    for _ in range(generations):
        m = tr.train_generation()
        rates.append(m["robot_steps_per_s"])
        secs.append(m["seconds"])
    return {"robots": tr.world.batch_size, "robot_steps_per_s": round(max(rates)), "seconds_per_generation": round(min(secs), 2)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--generations", type=int, default=2)
    ap.add_argument("--full", action="store_true", help="also time the full configs/paper.toml run")
    ap.add_argument("--domains", type=int, default=20, help="training domains of the small batch (default 20)")
    ap.add_argument("--big-domains", type=int, default=341, help="training domains of the large batch (default 341)")
    ap.add_argument("--size", type=int, default=100, help="office map size (default 100)")
    ap.add_argument("--device", default="cpu", help="where the learner runs (default cpu)")
    args = ap.parse_args()
    cfg = load_config(ROOT / "configs" / "paper.toml")
    doms = replace(cfg.train_domains, height=args.size, width=args.size)
    cfg = replace(cfg, eval_every=0, paths_every=0, heldout_domains=replace(cfg.heldout_domains, n=0), device=args.device)
    out = {"benchmark": "train_throughput", "config": "configs/paper.toml", "map_size": args.size, "device": args.device}
    P = len(cfg.pools)
    out[f"B{P * args.domains}"] = rate(replace(cfg, train_domains=replace(doms, n=args.domains)), args.generations)
    out[f"B{P * args.big_domains}"] = rate(replace(cfg, train_domains=replace(doms, n=args.big_domains)), args.generations)
    if args.full:
        full = replace(load_config(ROOT / "configs" / "paper.toml"), device=args.device)
        t = time.perf_counter()
        tr = Trainer(full, None, log=False)
        tr.train()
        out["full_paper_run_seconds"] = round(time.perf_counter() - t, 1)
        out["full_paper_run_final_mean_cost"] = {k: round(v["mean_cost"], 3) for k, v in tr.history[-1]["pools"].items()}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
