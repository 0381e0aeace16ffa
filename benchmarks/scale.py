"""How cost grows with the map and the batch: the naive planner and one training generation on office
floors of 100 x 100, 200 x 200 and 400 x 400 (the office generator at larger sizes), B robots.

Each case runs in its own interpreter (``--case``), so that its peak resident memory is its own:
``peak_mib`` is the process's peak RSS, ``per_robot_kib`` the peak above an interpreter that imported
the same modules and built nothing, divided by B (fixed costs included), and
``marginal_kib_per_robot`` the slope of the peak between the two largest batches of a task and size
(what one more robot costs). ``robot_steps_per_s`` is the rollout's (naive: the
fused planner, world construction not timed) or the generation's (train: ``configs/paper.toml``'s
learner with its three pools, ``B = 3 x floors``, no evaluations; the world, its true fields and the
compile are not timed). A case whose estimated memory is over ``--budget-gib`` is not run and says
so; one that runs past ``--timeout`` seconds is reported as such.

Prints one JSON object.

    python benchmarks/scale.py [--sizes 100 200 400] [--naive-batches 20 256 1024 4096]
                               [--train-batches 21 255 1023] [--budget-gib 16] [--timeout 900]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")


def estimate_bytes(task: str, size: int, B: int) -> int:
    """A case's peak, from the marginal memory per robot measured by this script (2026-12-18): the naive
    planner about 20 bytes a cell (the true field ``[H, W, 4] int32``, the map, the memory), a
    training generation about 130 (the true and memory-map fields, the cycle guard's visit table
    ``[H * W * 4] int32``, the view-hash and code tables ``[H, W] int64``, the state's memory copies)."""
    per_cell = 20 if task == "naive" else 130
    return per_cell * size * size * B


def _floors(n: int, size: int, seed: int = 0):
    from torchnav.world.office import office

    return office(n=n, seed=seed, height=size, width=size)


def run_case(task: str, size: int, B: int, floors: int) -> dict:
    """One case in this interpreter: ``{"robot_steps_per_s", "robot_steps", "seconds"}``."""
    if task == "base":
        import torch  # noqa: F401

        import torchnav.learn.train  # noqa: F401
        import torchnav.world.planning  # noqa: F401
        return {}
    if task == "naive":
        from torchnav.world.env import make_world
        from torchnav.world.planning import naive_rollout

        doms = _floors(min(B, floors), size)
        world = make_world([doms[i % len(doms)] for i in range(B)])
        naive_rollout(make_world(doms[:1]))  # the kernels compiled (cached after the first run)
        t = time.perf_counter()
        state, _ = naive_rollout(world)
        dt = time.perf_counter() - t
        steps = int(state.steps.sum())
        return {"robot_steps_per_s": round(steps / dt), "robot_steps": steps, "seconds": round(dt, 2)}
    if task == "train":
        from dataclasses import replace

        from torchnav.learn.config import load_config
        from torchnav.learn.train import Trainer

        cfg = load_config(ROOT / "configs" / "paper.toml")
        P = len(cfg.pools)
        if B % P:
            raise SystemExit(f"train: B must be a multiple of the {P} pools, got {B}")
        doms = replace(cfg.train_domains, n=B // P, height=size, width=size)
        cfg = replace(cfg, train_domains=doms, heldout_domains=replace(cfg.heldout_domains, n=0), eval_every=0,
                      frozen_every=0, paths_every=0, generations=1)
        tr = Trainer(cfg, None, log=False)
        m = tr.train_generation()
        return {"robot_steps_per_s": round(m["robot_steps_per_s"]), "robot_steps": int(m["robot_steps"]),
                "seconds": round(m["seconds"], 2)}
    raise SystemExit(f"unknown task {task!r}")


def spawn(task: str, size: int, B: int, floors: int, timeout: float) -> dict:
    cmd = [sys.executable, __file__, "--case", task, str(size), str(B), "--floors", str(floors)]
    try:
        p = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"skipped": f"ran past {timeout:g} s"}
    if p.returncode:
        return {"error": p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}"}
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400])
    ap.add_argument("--naive-batches", type=int, nargs="*", default=[20, 256, 1024, 4096])
    ap.add_argument("--train-batches", type=int, nargs="*", default=[21, 255, 1023])
    ap.add_argument("--floors", type=int, default=64, help="distinct floors per case; robots beyond share them (default 64)")
    ap.add_argument("--budget-gib", type=float, default=16.0)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per case (default 900)")
    ap.add_argument("--case", nargs=3, metavar=("TASK", "SIZE", "B"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        task, size, B = args.case[0], int(args.case[1]), int(args.case[2])
        out = run_case(task, size, B, args.floors)
        out["peak_mib"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        print(json.dumps(out))
        return
    import numba

    base = spawn("base", 0, 1, 1, args.timeout)
    out = {"benchmark": "scale", "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(),
           "baseline_peak_mib": base["peak_mib"], "floors_per_case": args.floors, "cases": []}
    for task, batches in (("naive", args.naive_batches), ("train", args.train_batches)):
        for size in args.sizes:
            for B in batches:
                case = {"task": task, "size": size, "B": B}
                need = estimate_bytes(task, size, B) / 2**30
                if need > args.budget_gib:
                    case["skipped"] = f"estimated {need:.1f} GiB over the budget of {args.budget_gib:g} GiB"
                else:
                    case.update(spawn(task, size, B, args.floors, args.timeout))
                    if "peak_mib" in case:
                        case["per_robot_kib"] = round((case["peak_mib"] - base["peak_mib"]) * 1024 / B, 1)
                out["cases"].append(case)
                print(json.dumps(case), file=sys.stderr, flush=True)
    out["marginal_kib_per_robot"] = marginal(out["cases"])
    print(json.dumps(out, indent=2))


def marginal(cases: list[dict]) -> dict:
    """Per task and size, the memory one more robot costs: the peak's slope between the two largest
    batches that ran (``{"naive@100": KiB, ...}``); the fixed cost of the interpreter, the kernels and
    the floors shared by the robots drops out."""
    out = {}
    for task in sorted({c["task"] for c in cases}):
        for size in sorted({c["size"] for c in cases}):
            ran = sorted((c["B"], c["peak_mib"]) for c in cases if c["task"] == task and c["size"] == size and "peak_mib" in c)
            if len(ran) >= 2:
                (b1, m1), (b2, m2) = ran[-2], ran[-1]
                out[f"{task}@{size}"] = round((m2 - m1) * 1024 / (b2 - b1), 1)
    return out


if __name__ == "__main__":
    main()
