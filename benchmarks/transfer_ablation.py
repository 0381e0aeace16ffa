"""What each part of the transfer learner does on unseen floors (the README's transfer ablation).

On a finished ``configs/transfer.toml`` run (``torchnav train --config transfer``), on its held-out
floors (200 office floors of seed 1, never used in training), paired against ``pi_0`` and against the
learned planner alone:

* ``naive``, ``planner`` (``pi_L`` alone, with the run's settings), the planner with the other price
  rule (``prior.price``: absolute or excess occupancy) and with the other trust rule (``prior.trust``:
  always, or scaled by the prior's skill on what the robot has seen), and every final pool of the run;
* ``weights randomised``: each pool with every gene weight drawn log-uniform in [0.02, 100] (seeded);
* ``learned predicates removed``: each pool with the ``prior`` family's columns of every alpha zeroed
  (the planner seeds then never vote; the pool falls back on pi_0 and the heuristic genes);
* with ``--retrain``, runs trained again from the same prior (``prior.load``, so only the LCS differs):
  ``credit off`` (``learn.beta = 0``: the weights never move), ``GA off`` (no new, mutated or crossed
  genes: only the seeds) and, for an ``elitist`` run, ``elitist off`` (no pool goes back to its best).

Prints one JSON object. ``python benchmarks/transfer_ablation.py --run runs/transfer [--retrain] [--n 200]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import torch  # noqa: E402

from torchnav.learn.runs import load_run  # noqa: E402
from torchnav.learn.train import Trainer  # noqa: E402
from torchnav.policy.planner import prior_rollout  # noqa: E402
from torchnav.policy.rollout import evaluate_pools  # noqa: E402
from torchnav.world.env import make_world  # noqa: E402
from torchnav.world.metrics import domain_results, paired  # noqa: E402
from torchnav.world.planning import naive_rollout  # noqa: E402
from torchnav.world.sets import DomainsConfig  # noqa: E402


def costs_of(results) -> list[float]:
    return [r["cost"] for r in results]


def row(name, results, naive, planner, seconds=None) -> dict:
    c = costs_of(results)
    out = {"policy": name, "mean_cost": sum(c) / len(c), "success": sum(r["success"] for r in results) / len(results),
           "vs_naive": paired(c, naive), "vs_planner": paired(c, planner) if planner else None}
    if results and "deviations" in results[0]:
        out["deviation_rate"] = sum(r["deviations"] for r in results) / max(1, sum(r["length"] for r in results))
    if seconds is not None:
        out["seconds"] = round(seconds, 1)
    return out


def planner_run(world, fam, stats=None, **change):
    """The learned planner alone with the family's settings, ``change`` (``price``, ``trust``) replaced."""
    kw = {"price": fam.price, "trust": fam.trust, **change}
    return prior_rollout(world, fam.model, fam.lam, fam.refresh, stats=stats, **kw)[0]


def pools_rows(tag, pset, pool, doms, cfg, naive, planner) -> list[dict]:
    t0 = time.perf_counter()
    res = evaluate_pools(pset, pool, doms, cfg.env, cfg.learn.fusion)
    dt = time.perf_counter() - t0
    return [row(f"{spec.name}{tag}", r["domains"], naive, planner, dt) for spec, r in zip(cfg.pools, res)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", default="runs/transfer")
    ap.add_argument("--n", type=int, default=None, help="held-out floors (default: the run's own, 200)")
    ap.add_argument("--retrain", action="store_true", help="also train the credit-off, GA-off (and elitist-off) variants")
    ap.add_argument("--seed", type=int, default=0, help="the randomised weights' seed")
    ap.add_argument("--real", nargs="*", default=[], help="map files or folders: also the real-map rows "
                    "(naive, the planner with both prices, the pools), each map evaluated as given")
    args = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("TORCHNAV_THREADS", "2")))

    run = load_run(args.run)
    cfg = run.cfg
    held = cfg.heldout_domains if args.n is None else dataclasses.replace(cfg.heldout_domains, n=args.n)
    doms = held.load()
    pset = run.predicate_set()
    fam = pset.family("prior")
    world = make_world(doms, cfg.env)
    t0 = time.perf_counter()
    naive_res = domain_results(world, naive_rollout(world)[0])
    naive = costs_of(naive_res)
    t1 = time.perf_counter()
    stats: dict = {}
    planner_res = domain_results(world, planner_run(world, fam, stats))
    for r, d, f in zip(planner_res, stats["deviations"].tolist(), stats["fallbacks"].tolist()):
        r["deviations"], r["fallbacks"] = int(d), int(f)
    t2 = time.perf_counter()
    planner = costs_of(planner_res)
    rows = [row("naive", naive_res, naive, None, t1 - t0)]
    rows.append(row("planner", planner_res, naive, None, t2 - t1))
    alts = {f"planner ({p} price)": {"price": p} for p in ("absolute", "excess") if p != fam.price}
    alts.update({f"planner (trust {t})": {"trust": t} for t in ("always", "skill") if t != fam.trust})
    for name, change in alts.items():
        t3 = time.perf_counter()
        res = domain_results(world, planner_run(world, fam, **change))
        rows.append(row(name, res, naive, planner, time.perf_counter() - t3))
    rows += pools_rows("", pset, run.pool, doms, cfg, naive, planner)

    g = torch.Generator().manual_seed(args.seed)
    w = torch.exp(torch.empty(run.pool.weight.shape).uniform_(float(torch.log(torch.tensor(0.02))),
                                                               float(torch.log(torch.tensor(100.0))), generator=g))
    rows += pools_rows(" / weights randomised", pset, dataclasses.replace(run.pool, weight=w.to(run.pool.weight.dtype)),
                       doms, cfg, naive, planner)
    cols = torch.zeros(pset.n, dtype=torch.bool)
    cols[pset.slices["prior"]] = True
    alpha = run.pool.alpha.masked_fill(cols.to(run.pool.alpha.device), 0.0)
    dead = (alpha == 0).all(-1)
    stripped = dataclasses.replace(run.pool, alpha=alpha, alive=run.pool.alive & ~dead, active=run.pool.active & ~dead)
    rows += pools_rows(" / learned predicates removed", pset, stripped, doms, cfg, naive, planner)

    if args.retrain:
        base = dataclasses.replace(cfg, prior=dataclasses.replace(cfg.prior, load=str(args.run)), eval_every=0,
                                   heldout_domains=DomainsConfig(n=0))
        lc = cfg.learn
        variants = {
            "credit off": dataclasses.replace(base, learn=dataclasses.replace(lc, beta=0.0)),
            "GA off": dataclasses.replace(base, learn=dataclasses.replace(lc, n_new=0, n_mutate=0, n_crossover=0,
                                                                          n_action_mutate=0)),
        }
        if cfg.elitist:
            variants["elitist off"] = dataclasses.replace(base, elitist=False)
        for tag, vcfg in variants.items():
            t0 = time.perf_counter()
            tr = Trainer(vcfg, None, log=False)
            tr.train()
            train_s = time.perf_counter() - t0
            for r, spec in zip(pools_rows(f" / {tag}", pset, tr.pool, doms, cfg, naive, planner), cfg.pools):
                r["train_seconds"] = round(train_s, 1)
                # the frozen evaluations on the training floors: (generation, mean C, sent back to the best)
                r["frozen"] = [(m["generation"], round(m["pools"][spec.name]["frozen"]["mean_cost"], 4),
                                m["pools"][spec.name].get("reverted")) for m in tr.history if "frozen" in m["pools"][spec.name]]
                if "start" in tr.history[0]["pools"][spec.name]:
                    r["frozen_start"] = round(tr.history[0]["pools"][spec.name]["start"]["mean_cost"], 4)
                rows.append(r)
    real_rows = []
    if args.real:
        from torchnav.world.maps import load_many

        maps = load_many(args.real)
        variants = {"planner": {}, **alts}
        nres, pres = [], {name: [] for name in variants}
        for d in maps:  # one at a time: each as given (its own size)
            w1 = make_world([d], cfg.env)
            nres += domain_results(w1, naive_rollout(w1)[0])
            for name, change in variants.items():
                pres[name] += domain_results(w1, planner_run(w1, fam, **change))
        nc = costs_of(nres)
        real_rows.append(row("naive", nres, nc, None))
        for name, res in pres.items():
            real_rows.append(row(name, res, nc, None))
        every = [nres, *pres.values()]
        for spec, r in zip(cfg.pools, evaluate_pools(pset, run.pool, maps, cfg.env, cfg.learn.fusion)):
            real_rows.append(row(spec.name, r["domains"], nc, None))
            every.append(r["domains"])
        for r, res in zip(real_rows, every):
            r["worst_ratio_to_naive"] = max(a["cost"] / b["cost"] for a, b in zip(res, nres))
            r["per_map"] = {a["name"]: round(a["cost"], 3) for a in res}
    print(json.dumps({"run": str(Path(args.run)), "heldout": {"n": len(doms), "seed": held.seed}, "rows": rows,
                      "real": real_rows}, indent=2))


if __name__ == "__main__":
    main()
