"""An evolutionary baseline: a genetic algorithm from EvoTorch over a gene pool's alpha.

The pool is the gradient tuner's: the 3 naive seeds plus ``extra_per_action`` genes per action, each
extra gene a clone of its action's seed (so the zero solution is exactly pi_0), and the solution
vector is what is added to the extra genes' alpha on the columns of the chosen predicate families
(the heuristic families and heading by default). Fitness is the mean cost of the frozen pool on the
training domains; a population is evaluated as one batch of ``popsize x D`` robots
(:func:`torchnav.policy.rollout.rollout_pool`, pool-major).
"""

from __future__ import annotations

import logging
from dataclasses import replace

import torch

from torchnav.baselines.common import Budget
from torchnav.policy.genes import empty_pool, seed_naive
from torchnav.policy.predicates import DEFAULT_GENE_FAMILIES, predicate_set
from torchnav.policy.rollout import pool_major, rollout_pool
from torchnav.world.env import episode_cost, make_world
from torchnav.world.sets import common_shape

class AlphaSpace:
    """Solutions ``x [N, L]`` <-> pools of ``N`` (``L = 3 * extra_per_action * k``, ``k`` family columns)."""

    def __init__(self, pset, extra_per_action: int = 4, families=DEFAULT_GENE_FAMILIES, w_extra: float = 0.5):
        self.pset = pset
        self.cols = torch.nonzero(pset.family_mask(tuple(families), "families")).flatten()
        self.E = extra_per_action
        G = 3 + 3 * self.E
        base = seed_naive(empty_pool(1, G, pset.spec()), pset.names)
        acts = torch.arange(3).repeat_interleave(self.E)
        alpha = base.alpha.clone()
        alpha[:, 3:] = base.alpha[:, acts]
        action = base.action.clone()
        action[:, 3:] = acts
        weight = base.weight.clone()
        weight[:, 3:] = w_extra
        ones = torch.ones_like(base.alive)
        self.base = replace(base, alpha=alpha, action=action, weight=weight, alive=ones, active=ones)
        self.length = 3 * self.E * len(self.cols)

    def pools(self, x: torch.Tensor):
        """The ``N`` pools of the solutions ``x [N, L]``."""
        N = x.shape[0]
        b = self.base
        alpha = b.alpha.expand(N, -1, -1).clone()
        alpha[:, 3:, self.cols] += x.view(N, 3 * self.E, len(self.cols)).to(alpha.dtype)
        bad = alpha.abs().sum(-1) == 0  # never a zero alpha: fall back to the clone of the seed
        alpha = torch.where(bad[..., None], b.alpha.expand(N, -1, -1), alpha)
        rep = lambda t: t.expand(N, *t.shape[1:]).clone()  # noqa: E731
        return replace(b, alpha=alpha, action=rep(b.action), weight=rep(b.weight), alive=rep(b.alive),
                       active=rep(b.active))


def train_evo(domains: list, env_config, seconds: float, seed: int = 0, popsize: int = 16, extra_per_action: int = 4,
              stdev: float = 0.3, families=DEFAULT_GENE_FAMILIES, device="cpu", generations: int | None = None):
    """Run EvoTorch's ``GeneticAlgorithm`` for about ``seconds`` (or exactly ``generations``); returns
    ``(pool, pset, robot steps, generations)`` with the best pool found (one pool, ``P = 1``)."""
    from evotorch import Problem  # local: an optional extra ([baselines])
    from evotorch.algorithms import GeneticAlgorithm
    from evotorch.operators import GaussianMutation, SimulatedBinaryCrossOver

    budget = Budget(seconds)
    pset = predicate_set("paper", *common_shape(domains), radius=env_config.radius)
    space = AlphaSpace(pset, extra_per_action, families)
    D = len(domains)
    worlds = {}

    def fitness(x: torch.Tensor) -> torch.Tensor:
        N = x.shape[0]
        if N not in worlds:
            worlds[N] = make_world(pool_major(domains, N), env_config, device, shape=(pset.H, pset.W))
        world = worlds[N]
        state, _ = rollout_pool(world, pset, space.pools(x.detach().cpu()).to(world.device))
        budget.robot_steps += int(state.steps.sum())
        return episode_cost(world, state).view(N, D).mean(1).float().cpu()

    log = logging.getLogger("evotorch")
    level = log.level
    log.setLevel(logging.WARNING)  # EvoTorch announces its dtypes and devices on stdout at INFO
    try:
        problem = Problem("min", fitness, solution_length=space.length, initial_bounds=(-0.05, 0.05), vectorized=True,
                          seed=seed, dtype=torch.float32)
    finally:
        log.setLevel(level)
    ga = GeneticAlgorithm(problem, popsize=popsize, operators=[
        SimulatedBinaryCrossOver(problem, tournament_size=4, eta=8.0), GaussianMutation(problem, stdev=stdev)])
    done = 0
    while (budget.left() > 0) if generations is None else (done < generations):
        ga.step()
        done += 1
    best = ga.status["best"]
    x = best.values.detach().cpu()[None]
    return space.pools(x), pset, budget.robot_steps, done
