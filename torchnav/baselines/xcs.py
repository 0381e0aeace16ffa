"""XCSF (Preen et al.), the classifier system users know, on one robot at a time (optional).

XCSF is GPL-3.0: it is never a default dependency and this module imports it only inside
:func:`train_xcsf`; ``benchmarks/baselines.py`` skips the row when it is not installed
(``pip install -e ".[xcsf]"``). Inputs are the egocentric memory window (scaled to [0, 1]) and the
naive planner's action one-hot; the reward is the per-step cost, so XCSF's payoff estimates the
negative remaining cost. Hyperrectangle conditions, linear predictions (XCSF's defaults).
"""

from __future__ import annotations

import importlib.util

import numpy as np

from torchnav.baselines.common import Budget


def available() -> bool:
    return importlib.util.find_spec("xcsf") is not None


def features(obs) -> np.ndarray:
    """``[B, x_dim] float64``: the window in ``[0, 1]`` (``(m + 1) / 2``) and the naive action one-hot."""
    w = (obs["window"].reshape(len(obs["naive"]), -1).astype(np.float64) + 1.0) / 2.0
    return np.concatenate([w, np.eye(3)[obs["naive"]]], 1)


def train_xcsf(domains: list, options: dict, seconds: float, seed: int = 0, pop_size: int = 2000, device="cpu"):
    """Explore trials on random training domains for about ``seconds``; returns ``(policy, robot steps,
    trials)`` with ``policy`` XCSF's greedy decision on each robot."""
    import xcsf  # local: optional and GPL, imported only where installed

    from torchnav.envs.nav import NavEnv  # local: torchnav.envs needs gymnasium, an optional extra

    budget = Budget(seconds)
    env = NavEnv(domains=domains, device=device, **options)
    k = 2 * options.get("window", 5) + 1
    xcs = xcsf.XCS(x_dim=k * k + 3, y_dim=1, n_actions=3, random_state=seed, pop_size=pop_size, omp_num_threads=1,
                   max_trials=1, perf_trials=1, gamma=0.95)
    trials = 0
    rng = np.random.default_rng(seed)
    while budget.left() > 0:
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        xcs.init_trial()
        done = False
        while not done:
            xcs.init_step()
            a = xcs.decision(features({kk: np.asarray(v)[None] for kk, v in obs.items()})[0], True)
            obs, r, term, trunc, _ = env.step(int(a))
            done = term or trunc
            xcs.update(float(r), bool(term))
            xcs.end_step()
            budget.robot_steps += 1
            if budget.left() <= 0:
                break
        xcs.end_trial()
        trials += 1

    def policy(obs):
        f = features(obs)
        return np.array([xcs.decision(row, False) for row in f], dtype=np.int64)

    return policy, budget.robot_steps, trials
