"""Activation + fusion throughput (robot-steps/s) for the paper predicate set on 100 x 100 office maps.

Fast path (:class:`torchnav.policy.conditions.Conditions`: incremental vision, factored position/goal,
dense small families) against the dense reference (full ``b [B, n]`` times ``alpha``), in one run, on
the same observations of a naive rollout. Prints one JSON object.

    python benchmarks/policy_throughput.py [--B 1024] [--G 256] [--steps 20] [--device cpu|cuda]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch

torch.set_num_threads(1)

from torchnav.policy.conditions import dense_conditions  # noqa: E402
from torchnav.world.env import make_world  # noqa: E402
from torchnav.policy.fusion import fuse_vote  # noqa: E402
from torchnav.policy.genes import empty_pool, sample_alpha  # noqa: E402
from torchnav.world.office import office  # noqa: E402
from torchnav.policy.rollout import Rollout  # noqa: E402
from torchnav.policy.predicates import predicate_set  # noqa: E402
from dataclasses import replace  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--B", type=int, default=1024)
    ap.add_argument("--G", type=int, default=256)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--dense-steps", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    dev = torch.device(args.device)

    def sync():  # CUDA runs asynchronously: time what was done, not what was queued
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    doms = office(n=20, seed=0)
    world = make_world([doms[i % 20] for i in range(args.B)], device=dev)
    pset = predicate_set("paper", 100, 100)
    gen = torch.Generator().manual_seed(0)
    G = args.G
    pool = empty_pool(1, G, pset.spec())
    alpha = sample_alpha(gen, G, pset.n, n_terms=8).view(1, G, pset.n)
    pool = replace(pool, alpha=alpha, action=torch.randint(0, 3, (1, G), generator=gen), weight=torch.rand(1, G, generator=gen) + 0.1,
                   alive=torch.ones(1, G, dtype=torch.bool), active=torch.ones(1, G, dtype=torch.bool)).to(dev)
    ro = Rollout(world, pset, pool, "vote")
    fast_t = dense_t = 0.0
    n_dense = 0
    max_err = 0.0
    for t in range(args.steps):
        obs = ro.observation()
        sync()
        a = time.perf_counter()
        c = ro.cond(obs)
        actions, _ = fuse_vote(c, pool.weight, pool.action, pool.active)
        sync()
        fast_t += time.perf_counter() - a
        if t < args.dense_steps:
            a = time.perf_counter()
            cd = dense_conditions(pset, pool, obs)
            fuse_vote(cd, pool.weight, pool.action, pool.active)
            sync()
            dense_t += time.perf_counter() - a
            n_dense += 1
            max_err = max(max_err, float((cd - c).abs().max()))
        ro.advance(ro.lower.naive_actions(ro.state))  # walk the naive path so memory grows
    out = {
        "benchmark": "policy_throughput", "device": str(dev), "predicates": "paper", "n": pset.n, "G": G, "B": args.B, "map": "office 100x100",
        "fast_robot_steps_per_s": round(args.B * args.steps / fast_t),
        "dense_robot_steps_per_s": round(args.B * n_dense / dense_t),
        "speedup": round((dense_t / n_dense) / (fast_t / args.steps), 1),
        "max_abs_difference": max_err,
        "note": "activation + fusion only (conditions for all G genes, pi_2); the observation's predicates are included",
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
