"""The baselines table: every method trained on the paper's 20 training domains with the same wall-time
budget, then evaluated frozen on the training domains, the 20 held-out domains and the real maps.

Methods: the naive planner; the cautious planner (K chosen on the training maps); torchnav's LCS
(``configs/paper.toml``) and gradient-tuned alpha (``configs/tune.toml``); PPO (stable-baselines3)
on the vector environment; DAgger imitation of the true-map expert (a small CNN over the memory
window); a genetic algorithm from EvoTorch over a gene pool's alpha; XCSF when it is installed.
Each row: training C, held-out C, real-map C, success rates, wall time, robot-steps used. Prints one
JSON object (and, with ``--markdown``, the README's table).

    python benchmarks/baselines.py [--budget 600] [--methods naive,cautious,lcs,tune,ppo,dagger,evo,xcsf]
                                   [--config configs/paper.toml] [--real ../shared/maps] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import torchnav  # noqa: F401  (threads)
from torchnav.baselines.common import env_options, evaluate_policy
from torchnav.learn.config import load_config
from torchnav.policy.rollout import evaluate_pools
from torchnav.world.sets import load_sets

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("naive", "cautious", "lcs", "tune", "ppo", "dagger", "evo", "xcsf")


def _summary(res) -> dict:
    s = res["summary"]
    out = {"mean_cost": round(s["mean_cost"], 3), "std_cost": round(s["std_cost"], 3),
           "success_rate": round(s["success_rate"], 3)}
    if "deviation_rate" in res:  # the share of steps off pi_0's action
        out["deviation_rate"] = round(res["deviation_rate"], 3)
    return out


def _window_rows(policy, sets, opts) -> dict:
    return {name: _summary(evaluate_policy(policy, doms, opts)) for name, doms in sets.items() if doms}


def _pools_rows(pset, pool, sets, env) -> list[dict]:
    """One ``{set name: summary}`` per pool of ``pool`` (every pool evaluated in one batch per set)."""
    rows = [{} for _ in range(pool.shape[0])]
    for name, doms in sets.items():
        if doms:
            for p, r in enumerate(evaluate_pools(pset, pool, doms, env)):
                rows[p][name] = _summary(r)
    return rows


def _pool_rows(pset, pool, sets, env) -> dict:
    return _pools_rows(pset, pool, sets, env)[0]


def run(method: str, cfg, sets: dict, budget: float, seed: int, overrides=()) -> dict:
    env = cfg.env
    opts = env_options(env)
    train = sets["train"]
    t0 = time.perf_counter()
    out: dict = {"method": method}
    if method == "naive":
        out["eval"] = _window_rows(lambda o: o["naive"], sets, opts)
        out["robot_steps"] = 0
    elif method == "cautious":
        from torchnav.world.env import make_world
        from torchnav.world.metrics import domain_results, summarize
        from torchnav.world.planning import cautious_rollout

        def cautious(doms, k):
            world = make_world(doms, env)
            state, _ = cautious_rollout(world, k)
            return {"summary": summarize(domain_results(world, state))}

        ks = [1.5, 2.0, 3.0, 4.0]
        scores = {k: cautious(train, k)["summary"]["mean_cost"] for k in ks}
        k = min(ks, key=lambda x: (scores[x], x))
        out["K"] = k
        out["eval"] = {name: _summary(cautious(doms, k)) for name, doms in sets.items() if doms}
        out["robot_steps"] = 0
    elif method == "lcs":
        from torchnav.learn.train import Trainer

        tr = Trainer(cfg)
        tr.train()
        pool, pset = tr.pool, tr.pset
        best = getattr(tr, "best_pool", None)
        out["robot_steps"] = int(sum(m["robot_steps"] for m in tr.history))
        out["generations"] = tr.generation
        rows = _pools_rows(pset, best if best is not None else pool, sets, env)  # the best frozen pools
        out["pool"] = cfg.pools[0].name
        out["eval"] = rows[0]
        out["other_pools"] = {cfg.pools[p].name: rows[p] for p in range(1, len(rows))}
    elif method == "tune":
        from torchnav.learn.gradient import Tuner

        # the same maps and world as the other rows: the --set overrides of domains, env and tune apply here too
        tcfg = load_config(ROOT / "configs" / "tune.toml",
                           [o for o in overrides if o.split("=")[0].split(".")[0] in ("train_domains", "heldout_domains", "env", "tune")])
        tuner = Tuner(tcfg)
        tuner.run()
        out["robot_steps"] = int(sum(m["robot_steps"] for m in tuner.history))
        out["eval"] = _pool_rows(tuner.pset, tuner.best, sets, env)
    elif method == "ppo":
        from torchnav.baselines.ppo import train_ppo

        policy, steps = train_ppo(train, opts, budget, seed)
        out["robot_steps"] = steps
        out["eval"] = _window_rows(policy, sets, opts)
    elif method == "dagger":
        from torchnav.baselines.imitation import train_dagger

        policy, steps, iters = train_dagger(train, opts, budget, seed)
        out["robot_steps"], out["iterations"] = steps, iters
        out["eval"] = _window_rows(policy, sets, opts)
    elif method == "evo":
        from torchnav.baselines.evo import train_evo

        pool, pset, steps, gens = train_evo(train, env, budget, seed)
        out["robot_steps"], out["generations"] = steps, gens
        out["eval"] = _pool_rows(pset, pool, sets, env)
    elif method == "xcsf":
        from torchnav.baselines import xcs

        if not xcs.available():
            return {"method": method, "skipped": "xcsf is not installed (pip install -e \".[xcsf]\")"}
        policy, steps, trials = xcs.train_xcsf(train, opts, budget, seed)
        out["robot_steps"], out["trials"] = steps, trials
        out["eval"] = _window_rows(policy, sets, opts)
    else:
        raise SystemExit(f"unknown method {method!r} (expected some of {METHODS})")
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def markdown(rows: list[dict], budget: float) -> str:
    head = "| method | training C | held-out C | real maps C | success (train / held-out / real) | wall time | robot-steps |"
    lines = [head, "|---|---|---|---|---|---|---|"]

    def cells(e: dict) -> str:
        cost = " | ".join(f"{e[k]['mean_cost']:.3f} ± {e[k]['std_cost']:.3f}" if k in e else "-"
                          for k in ("train", "heldout", "real"))
        succ = " / ".join(f"{100 * e[k]['success_rate']:.0f}%" if k in e else "-" for k in ("train", "heldout", "real"))
        return f"{cost} | {succ}"

    for r in rows:
        if "skipped" in r:
            lines.append(f"| {r['method']} | - | - | - | {r['skipped']} | - | - |")
            continue
        label = f"{r['method']} ({r['pool']})" if "pool" in r else r["method"]
        lines.append(f"| {label} | {cells(r['eval'])} | {r['seconds']:.0f} s | {r['robot_steps']:,} |")
        for name, e in r.get("other_pools", {}).items():  # the run's other pools: same run, same time
            lines.append(f"| {r['method']} ({name}) | {cells(e)} | same run | same run |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=600.0, help="wall-time budget per learner, seconds (default 600)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.toml"))
    ap.add_argument("--set", action="append", default=[], help="override the config (as torchnav train --set)")
    ap.add_argument("--real", default=str(ROOT.parent / "shared" / "maps"), help="real maps folder ('' for none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--out", help="also write the JSON here, rewritten after every method (a crash keeps the rows done)")
    args = ap.parse_args()
    cfg = load_config(args.config, args.set)
    train, held, _ = load_sets(cfg.train_domains, cfg.heldout_domains)
    sets = {"train": train, "heldout": held, "real": []}
    real = Path(args.real) if args.real else None
    if real is not None and real.is_dir():
        from torchnav.world.maps import load_many

        sets["real"] = load_many([real / "office", real / "movingai", real / "movingai_crops"])
    out = {"benchmark": "baselines", "budget_seconds": args.budget, "config": args.config, "overrides": args.set,
           "domains": {k: len(v) for k, v in sets.items()}, "rows": []}
    for m in args.methods.split(","):
        if m:
            out["rows"].append(run(m, cfg, sets, args.budget, args.seed, args.set))
            if args.out:
                tmp = Path(args.out).with_suffix(".tmp")
                tmp.write_text(json.dumps(out, indent=2))
                tmp.replace(args.out)
    rows = out["rows"]
    print(json.dumps(out, indent=2))
    if args.markdown:
        print(markdown(rows, args.budget))


if __name__ == "__main__":
    main()
