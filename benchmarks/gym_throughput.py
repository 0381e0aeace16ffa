"""Environment steps per second, in one run: torchnav's native vector environment against gymnasium's
SyncVectorEnv over the single environment (the same task, one robot per sub-environment), and
Minigrid's ``MiniGrid-FourRooms-v0`` stepping with random actions (the environment users know).

All three step with cheap actions (torchnav: the naive action from the observation, or random;
Minigrid: random) and count environment steps across sub-environments. Prints one JSON object.

    python benchmarks/gym_throughput.py [--num-envs 64] [--steps 300] [--n 20] [--size 100]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import torchnav  # noqa: F401  (threads, and the gymnasium ids)


def _rate(vec, steps: int, policy) -> float:
    obs, _ = vec.reset(seed=0)
    for _ in range(5):  # warm-up (kernels, caches)
        obs, *_ = vec.step(policy(obs))
    t = time.perf_counter()
    for _ in range(steps):
        obs, *_ = vec.step(policy(obs))
    return vec.num_envs * steps / (time.perf_counter() - t)


def main():
    import gymnasium as gym

    ap = argparse.ArgumentParser()
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--n", type=int, default=20, help="office maps in the domain set")
    ap.add_argument("--size", type=int, default=100, help="office map size")
    args = ap.parse_args()
    opts = dict(n=args.n, height=args.size, width=args.size)
    rng = np.random.default_rng(0)
    N = args.num_envs
    out = {"benchmark": "gym_throughput", "num_envs": N, "steps": args.steps, "maps": f"office {args.n} x {args.size}^2"}

    native = gym.make_vec("torchnav/Office-v0", num_envs=N, vectorization_mode="vector_entry_point", **opts)
    out["torchnav_native_vector_naive_actions"] = round(_rate(native, args.steps, lambda o: o["naive"]))
    out["torchnav_native_vector_random_actions"] = round(_rate(native, args.steps, lambda o: rng.integers(3, size=N)))
    sync = gym.make_vec("torchnav/Office-v0", num_envs=N, vectorization_mode="sync", **opts)
    out["torchnav_sync_vector_naive_actions"] = round(_rate(sync, max(1, args.steps // 10), lambda o: o["naive"]))
    try:
        import minigrid  # noqa: F401

        mg = gym.make_vec("MiniGrid-FourRooms-v0", num_envs=N, vectorization_mode="sync")
        out["minigrid_fourrooms_sync_random_actions"] = round(_rate(mg, args.steps, lambda o: rng.integers(3, size=N)))
    except ImportError:
        out["minigrid_fourrooms_sync_random_actions"] = None  # pip install -e ".[baselines]"
    out["native_over_sync"] = round(out["torchnav_native_vector_naive_actions"] / out["torchnav_sync_vector_naive_actions"], 1)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
