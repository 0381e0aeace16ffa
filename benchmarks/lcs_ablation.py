"""What each part of the accuracy rule adds: train a run file's accuracy pools with one part taken away at a
time and evaluate each on the same held-out floors, beside the learned planner ``pi_L``. Prints JSON.

    python benchmarks/lcs_ablation.py --config configs/accuracy.toml --json OUT

Variants: ``"full"`` (the run file as it is), ``"ga off"`` (``learn.accuracy.ga = false``),
``"prediction off"`` (``learn.accuracy.learn = false``: predictions and fitness stay at their initial
values), ``"covering off"``, ``"constant"`` (``prediction = "constant"``) and ``"two planners"`` (the
portfolio emptied: only ``pi_0`` and ``pi_L`` as planner predicates). The prior is trained once (by the
first variant, or ``--prior RUN``'s is copied); the variants with the same predicates share the first
one's forked samples, so they differ by the learner alone. ``OUT`` (and stdout's ``"variants"``) is a
list of records ``{"variant", "pool", "heldout": {floor: C}, "success_rate", "left_pi_L", "mean",
"paired": [mean difference against pi_L, its standard error]}``, one per variant and pool, then pi_L's.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

from torchnav.files import config_file
from torchnav.learn.config import load_config
from torchnav.learn.train import Trainer
from torchnav.policy.genes import cat_pools, prior_pool
from torchnav.policy.rollout import evaluate_pools

VARIANTS = {
    "full": [],
    "ga off": ["learn.accuracy.ga=false"],
    "prediction off": ["learn.accuracy.learn=false"],
    "covering off": ["learn.accuracy.covering=false"],
    "constant": ['learn.accuracy.prediction="constant"'],
    "two planners": ["prior.portfolio=[]"],
}


def paired(a: list[float], b: list[float]) -> list[float]:
    d = torch.tensor(a, dtype=torch.float64) - torch.tensor(b, dtype=torch.float64)
    return [float(d.mean()), float(d.std() / len(d) ** 0.5) if len(d) > 1 else 0.0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="accuracy", help="an accuracy run file or built-in name (default: accuracy)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override the run file (every variant)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated subset of: " + ", ".join(VARIANTS))
    ap.add_argument("--prior", default=None, metavar="RUN", help="copy this run's prior instead of training one")
    ap.add_argument("--runs", default=None, help="folder for the variants' runs (default: a temporary one)")
    ap.add_argument("--json", default=None, metavar="OUT")
    args = ap.parse_args(argv)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in names if v not in VARIANTS]
    if bad or not names:
        sys.exit(f"lcs_ablation.py: --variants: unknown {bad} (expected some of {list(VARIANTS)})")
    path = config_file(args.config, "accuracy")
    base = load_config(path, args.set)
    if base.learn.rule != "accuracy":
        sys.exit(f"lcs_ablation.py: {args.config} trains rule {base.learn.rule!r}, not the accuracy rule")
    root = Path(args.runs or tempfile.mkdtemp(prefix="lcs_ablation_"))
    prior = args.prior
    shared = None  # the first variant's samples, for the variants with the same predicates
    records, pi_L, t0 = [], None, time.perf_counter()
    for v in names:
        over = list(args.set) + VARIANTS[v] + ([f'prior.load="{prior}"'] if prior else [])
        cfg = load_config(path, over)
        tr = Trainer(cfg, root / v.replace(" ", "-"), log=False)
        tr.fit_prior()
        if shared is not None and v != "two planners":
            tr.samples = list(shared)
        tr.collect_samples()  # pi_L's samples (the first variant's, shared), before any DAgger round
        if shared is None and v != "two planners":
            shared = list(tr.samples)
        tr.train()
        if prior is None:
            prior = str(root / v.replace(" ", "-"))
        pool = tr.best_pool if tr.best_pool is not None else tr.pool
        alone = prior_pool(tr.pset, pool.shape[1], pool.device)
        alone = replace(alone, predict=pool.predict[:1] * 0,  # beside an accuracy pool: its genes predict 0
                        doubt=None if pool.doubt is None else pool.doubt[:1] * 0)
        res = evaluate_pools(tr.pset, cat_pools([pool, alone]), tr.heldout_domains, cfg.env, "prediction", tr.device)
        if pi_L is None:
            pi_L = res[-1]
        base_costs = [d["cost"] for d in pi_L["domains"]]
        for spec, r in zip(cfg.pools, res[:-1]):
            d = r["domains"]
            records.append({"variant": v, "pool": spec.name, "heldout": {x["name"]: x["cost"] for x in d},
                            "success_rate": r["summary"]["success_rate"], "mean": r["summary"]["mean_cost"],
                            "left_pi_L": sum(x.get("left_pi_L", 0) for x in d) / max(1, sum(x["length"] for x in d)),
                            "paired": paired([x["cost"] for x in d], base_costs)})
    records.append({"variant": "pi_L", "pool": "learned planner", "heldout": {x["name"]: x["cost"] for x in pi_L["domains"]},
                    "success_rate": pi_L["summary"]["success_rate"], "mean": pi_L["summary"]["mean_cost"],
                    "left_pi_L": 0.0, "paired": [0.0, 0.0]})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=1)
    print(json.dumps({"config": args.config, "set": args.set, "runs": str(root), "seconds": round(time.perf_counter() - t0, 1),
                      "variants": [{k: r[k] for k in ("variant", "pool", "mean", "success_rate", "left_pi_L", "paired")}
                                   for r in records]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
