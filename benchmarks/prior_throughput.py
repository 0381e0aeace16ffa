"""The occupancy prior's training speed on one device: collecting the memories (pi_0 on every floor at
once) and the gradient steps of :func:`torchnav.learn.prior.fit_prior`. Prints one JSON object.

    python benchmarks/prior_throughput.py --device cpu      # benchmarks/gpu.sh runs it on cpu and cuda
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from torchnav.learn.prior import PriorConfig, collect_snapshots, fit_prior
from torchnav.policy.occupancy import OccupancyPrior
from torchnav.world.env import make_world, resolve_device
from torchnav.world.office import office


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--floors", type=int, default=50)
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--steps", type=int, default=40, help="gradient steps timed (after 2 of warm-up)")
    ap.add_argument("--channels", type=int, default=PriorConfig.channels)
    ap.add_argument("--lines", action="store_true")
    args = ap.parse_args(argv)
    dev = resolve_device(args.device)
    cfg = PriorConfig()
    t0 = time.perf_counter()
    world = make_world(office(args.floors, seed=0, height=args.size, width=args.size), device=dev)
    data = collect_snapshots(world, cfg.every)
    collect_s = time.perf_counter() - t0
    model = OccupancyPrior(args.channels, lines=args.lines).to(dev)
    model.reset_parameters(torch.Generator().manual_seed(0))
    n = min(len(data), (args.steps + 2) * cfg.batch)
    sub = type(data)(data.memory[:n], data.robot[:n], data.world)

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize()

    fit_prior(model, [type(data)(data.memory[:2 * cfg.batch], data.robot[:2 * cfg.batch], data.world)], 1, cfg.batch,
              cfg.lr, torch.Generator().manual_seed(0))  # warm-up
    sync()
    t1 = time.perf_counter()
    fit_prior(model, [sub], 1, cfg.batch, cfg.lr, torch.Generator().manual_seed(0))
    sync()
    fit_s = time.perf_counter() - t1
    steps = -(-n // cfg.batch)
    print(json.dumps({"device": str(dev), "floors": args.floors, "size": args.size, "snapshots": len(data),
                      "collect_s": round(collect_s, 3), "batch": cfg.batch, "steps": steps,
                      "step_ms": round(1000 * fit_s / steps, 2), "snapshots_per_s": round(n / fit_s, 1),
                      "channels": args.channels, "lines": args.lines, "threads": torch.get_num_threads()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
