"""Evaluation and budgets shared by the baselines.

A *window policy* maps a batched observation of :class:`~torchnav.envs.vector.NavVectorEnv` (a dict of
``[B, ...]`` arrays) to ``[B]`` actions; :func:`evaluate_policy` runs it once on every domain of a list,
frozen, and returns the same per-domain records and summary as every other evaluation in torchnav.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from torchnav.world.metrics import summarize

ENV_KEYS = ("vision", "radius", "cap_factor", "window")


def env_options(env_config, window: int = 5) -> dict:
    """The environment keyword options of a run's :class:`~torchnav.world.env.EnvConfig`."""
    return {"vision": env_config.vision, "radius": env_config.radius, "cap_factor": env_config.cap_factor,
            "window": window}


def evaluate_policy(policy, domains: list, options: dict, device="cpu") -> dict:
    """Run ``policy`` once in every domain (one robot each, all as one batch): ``{"summary", "domains",
    "deviation_rate"}``, each domain record with ``"deviations"`` (the steps on which the policy's action
    differed from pi_0's, the observation's ``naive``) as for a gene pool
    (:func:`~torchnav.policy.rollout.evaluate_pools`), and ``deviation_rate`` their share of all steps.

    ``options`` are :class:`NavVectorEnv` keyword options (vision, radius, cap_factor, window, ...).
    """
    from torchnav.envs.vector import NavVectorEnv  # local: torchnav.envs needs gymnasium, an optional extra

    D = len(domains)
    env = NavVectorEnv(num_envs=D, domains=domains, device=device, **options)
    obs, _ = env.reset(options={"domains": np.arange(D)})
    done = np.zeros(D, dtype=bool)
    rows = [None] * D
    deviations = np.zeros(D, dtype=np.int64)
    while not done.all():
        actions = np.asarray(policy(obs), dtype=np.int64)
        deviations += (actions != np.asarray(obs["naive"])) & ~done
        obs, _, term, trunc, info = env.step(actions)
        for b in np.flatnonzero((term | trunc) & ~done):
            rows[b] = {"name": domains[b].name, "pstar": int(info["pstar"][b]),
                       "length": int(round(info["cost"][b] * info["pstar"][b])), "cost": float(info["cost"][b]),
                       "success": bool(term[b]), "deviations": int(deviations[b])}
            done[b] = True
    rate = sum(r["deviations"] for r in rows) / max(1, sum(r["length"] for r in rows))
    return {"summary": summarize(rows), "domains": rows, "deviation_rate": rate}


@dataclass
class Budget:
    """A wall-clock budget: ``left()`` seconds remain of ``seconds`` since creation; ``robot_steps``
    counts the environment steps a learner used."""

    seconds: float
    start: float = field(default_factory=time.perf_counter)
    robot_steps: int = 0

    def left(self) -> float:
        return self.seconds - (time.perf_counter() - self.start)

    def spent(self) -> float:
        return time.perf_counter() - self.start
