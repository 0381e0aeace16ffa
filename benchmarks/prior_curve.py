"""The occupancy prior's learning curve: each point a ``[prior]`` recipe, trained, then measured as a model
and as a planner on floors it never trained on. Prints (or writes) JSON.

    python benchmarks/prior_curve.py --config transfer --point base --point lines:lines=true \\
        --point wide:channels=48,lines=true --json curve.json

A point is ``NAME`` or ``NAME:FIELD=VALUE,...`` over the config's ``[prior]`` table (a field of
:class:`torchnav.learn.prior.PriorConfig`; ``domains.n=1000`` sets a field of ``[prior.domains]``;
values are TOML, a list as ``dilations=1/2/4/8``). Each record: the recipe, the training seconds, the
prior's quality on the scoring floors (:func:`torchnav.learn.prior_quality.prior_quality`: Brier,
skill, cross-entropy, AUC, skill by distance) and, for each ``--plan`` setting (default the config's), the
learned planner's mean cost there beside ``pi_0``'s (paired: mean difference and its standard error,
success rate, and the worst floor's ratio). ``--floors N --seed S`` chooses the
scoring floors (default 200 of seed 1, the held-out floors of ``configs/transfer.toml``; choose a recipe
on another seed, e.g. ``--seed 2``, and report seed 1); ``--size``, ``--params`` and ``--turn`` make them
floors of another kind; ``--maps`` scores map files instead. ``--model`` measures a trained network (a
run folder, or a file written by ``--save``) instead of training points:

    python benchmarks/prior_curve.py --model runs/transfer --floors 100 --seed 2 --turn \
        --plan skill_cells=0 --plan skill_cells=100
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import tomllib
from pathlib import Path

import torch

from torchnav.evaluation import is_run
from torchnav.files import config_file
from torchnav.learn.config import load_config
from torchnav.learn.prior import train_prior
from torchnav.learn.runs import load_run
from torchnav.learn.prior_quality import prior_quality, quality_snapshots
from torchnav.policy.occupancy import OccupancyPrior
from torchnav.policy.planner import prior_rollout
from torchnav.world.domain import make_domain
from torchnav.world.dial import planner_settings
from torchnav.world.env import make_world
from torchnav.world.metrics import domain_results
from torchnav.world.maps import load_many
from torchnav.world.office import OfficeParams, office
from torchnav.world.planning import naive_rollout


def parse_point(text: str, base):
    name, _, body = text.partition(":")
    cfg = base
    for item in filter(None, body.split(",")):
        key, _, raw = item.partition("=")
        value = [int(x) for x in raw.split("/")] if "/" in raw else tomllib.loads(f"v = {raw}")["v"]
        if key.startswith("domains."):
            cfg = dataclasses.replace(cfg, domains=dataclasses.replace(cfg.domains, **{key[8:]: value}))
        else:
            cfg = dataclasses.replace(cfg, **{key: tuple(value) if isinstance(value, list) else value})
    return name, cfg


def costs(world, state):
    return [r["cost"] for r in domain_results(world, state)], [r["success"] for r in domain_results(world, state)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="transfer")
    ap.add_argument("--point", action="append", default=[], help="NAME or NAME:FIELD=VALUE,... (repeatable)")
    ap.add_argument("--floors", type=int, default=200)
    ap.add_argument("--turn", action="store_true", help="score on the floors turned a quarter (corridors vertical, the start "
                    "on the left heading east): generated floors of another kind, for choosing the trust")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--every", type=int, default=20, help="a scoring snapshot every N steps of pi_0")
    ap.add_argument("--size", type=int, default=100, help="the scoring floors' rows and columns")
    ap.add_argument("--params", default="", metavar="FIELD=VALUE,...",
                    help="the scoring floors' generator settings (torchnav.world.office.OfficeParams fields)")
    ap.add_argument("--maps", nargs="+", default=None, metavar="PATH", help="score on these map files or folders instead")
    ap.add_argument("--plan", action="append", default=[], metavar="lam=L,price=P,trust=T,skill_range=LO/HI,skill_cells=N",
                    help="a planner setting to measure each prior with (repeatable; default the config's [prior])")
    ap.add_argument("--model", action="append", default=[], metavar="FILE",
                    help="a run folder, or a network saved by --save, to measure instead of training the points "
                    "(repeatable)")
    ap.add_argument("--save", default=None, metavar="DIR", help="keep each trained network as DIR/NAME.pt (a state_dict)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    run = load_config(config_file(args.config, "transfer"))
    params = {k: tomllib.loads(f"v = {v}")["v"] for k, _, v in (x.partition("=") for x in filter(None, args.params.split(",")))}
    if args.maps:
        doms = load_many(args.maps)
    else:
        doms = office(args.floors, seed=args.seed, height=args.size, width=args.size, params=OfficeParams(**params))
    if args.turn:
        doms = [make_domain(d.occupied.T, d.start[::-1], d.goal[::-1], f"{d.name}-turned", start_heading=1) for d in doms]
    data = quality_snapshots(doms, run.env, args.every)
    world = make_world(doms, run.env)
    naive, _ = costs(world, naive_rollout(world)[0])
    out = []
    for text in [f"@{m}" for m in args.model] or args.point or ["base"]:
        t0 = time.perf_counter()
        if text.startswith("@") and is_run(text[1:]):  # a run's trained network, with the run's planner
            trained = load_run(text[1:])
            if trained.cfg.env != run.env:
                sys.exit(f"prior_curve.py: --model {text[1:]}: its world ({trained.cfg.env}) is not --config's "
                         f"({run.env}); pass the run's own config")
            model, pc, name = trained.predicate_set().family("prior").model, trained.cfg.prior, Path(text[1:]).name
        elif text.startswith("@"):  # a saved network (--model), scored and planned with, not trained
            saved = torch.load(text[1:], weights_only=False)
            model = OccupancyPrior(**saved["spec"])
            model.load_state_dict(saved["state"])
            name, pc = Path(text[1:]).stem, run.prior
        else:
            name, pc = parse_point(text, run.prior)
            model = train_prior(pc, run.env)
        train_s = time.perf_counter() - t0
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            torch.save({"spec": model.spec(), "state": model.state_dict()}, Path(args.save) / f"{name}.pt")
        q = prior_quality(model, data)
        rec = {"point": name, "recipe": text, "train_s": round(train_s, 1), "skill": q.skill, "brier": q.brier,
               "cross_entropy": q.cross_entropy, "auc": q.auc, "skill_by_distance": [b["skill"] for b in q.by_distance],
               "pi_0": sum(naive) / len(naive), "floors": len(doms), "seed": args.seed,
               "parameters": sum(p.numel() for p in model.parameters()), "planners": []}
        for plan in args.plan or [""]:
            kw = {**planner_settings(pc), "skill_range": tuple(pc.skill_range)}
            for item in filter(None, plan.split(",")):
                k, _, v = item.partition("=")
                if k not in kw:
                    sys.exit(f"prior_curve.py: --plan {plan!r}: unknown setting {k!r} (expected one of {sorted(kw)})")
                kw[k] = (float(v) if k in ("lam", "skill_cells") else int(v) if k == "refresh" else
                         tuple(float(x) for x in v.split("/")) if k == "skill_range" else v)
            t1 = time.perf_counter()
            state, _ = prior_rollout(world, model, kw["lam"], kw["refresh"], price=kw["price"], trust=kw["trust"],
                                     skill_range=kw["skill_range"], skill_cells=kw["skill_cells"])
            c, ok = costs(world, state)
            d = [a - b for a, b in zip(c, naive)]
            mean = sum(d) / len(d)
            se = math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1) / len(d))
            rec["planners"].append({**kw, "pi_L": sum(c) / len(c), "ratio": sum(c) / sum(naive), "paired_diff": mean,
                                    "paired_se": se, "success_rate": sum(ok) / len(ok),
                                    "worst": max(zip((a / b for a, b in zip(c, naive)), (d.name for d in doms))),
                                    "plan_s": round(time.perf_counter() - t1, 1)})
        out.append(rec)
        print(json.dumps(rec), file=sys.stderr, flush=True)
    text = json.dumps({"config": args.config, "floors": len(doms), "seed": args.seed, "points": out}, indent=1)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
