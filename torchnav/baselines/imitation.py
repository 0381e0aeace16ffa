"""Imitation of the true-map expert: DAgger (Ross et al. 2011) with a small CNN over the memory window.

The expert takes, at every state, the action whose successor is nearest the goal on the *true* map
(:meth:`torchnav.envs.core.NavBatch.expert_actions`; the same quantity as the supervised potential
and the gradient tuner's regret). The student sees what the robot may know: the egocentric memory
window (one-hot free / unknown / occupied), the goal's offset and the naive planner's action.
Iteration ``i`` rolls out the mixture that follows the expert with probability ``0.5^i`` on every
training domain, labels every visited state with the expert's action, adds them to the data, and
trains the network on all of it; the iterate with the lowest training cost is kept.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from torchnav.baselines.common import Budget, evaluate_policy


class WindowNet(nn.Module):
    """``logits [B, 3]`` from ``window [B, k, k]`` (-1/0/+1), ``goal [B, 2]`` and ``naive [B]``."""

    def __init__(self, k: int, scale: float = 100.0):
        super().__init__()
        self.scale = scale
        self.conv = nn.Sequential(nn.Conv2d(3, 16, 3, padding=1), nn.ReLU(), nn.Conv2d(16, 32, 3, stride=2, padding=1),
                                  nn.ReLU(), nn.Flatten())
        m = (k + 1) // 2
        self.head = nn.Sequential(nn.Linear(32 * m * m + 5, 128), nn.ReLU(), nn.Linear(128, 3))

    def forward(self, window, goal, naive):
        x = torch.nn.functional.one_hot((window.long() + 1).clamp(0, 2), 3).permute(0, 3, 1, 2).float()
        extra = torch.cat([goal.float() / self.scale, torch.nn.functional.one_hot(naive.long(), 3).float()], 1)
        return self.head(torch.cat([self.conv(x), extra], 1))

    def act(self, obs) -> np.ndarray:
        with torch.no_grad():
            logits = self(torch.as_tensor(obs["window"]), torch.as_tensor(obs["goal"]), torch.as_tensor(obs["naive"]))
        return logits.argmax(1).numpy()


def _collect(net, domains, options, beta: float, rng: np.random.Generator, device):
    """One DAgger rollout on every domain; returns ``(window, goal, naive, expert)`` arrays and steps."""
    from torchnav.envs.vector import NavVectorEnv  # local: torchnav.envs needs gymnasium, an optional extra

    D = len(domains)
    env = NavVectorEnv(num_envs=D, domains=domains, device=device, **options)
    obs, _ = env.reset(options={"domains": np.arange(D)})
    live = np.ones(D, dtype=bool)
    data = [[], [], [], []]
    steps = 0
    while live.any():
        expert = env.core.expert_actions().cpu().numpy()
        for store, v in zip(data, (obs["window"], obs["goal"], obs["naive"], expert)):
            store.append(v[live])
        steps += int(live.sum())
        own = net.act(obs) if beta < 1 else expert
        act = np.where(rng.random(D) < beta, expert, own)
        obs, _, term, trunc, _ = env.step(act)
        live &= ~(term | trunc)
    return [np.concatenate(x) for x in data], steps


def train_dagger(domains: list, options: dict, seconds: float, seed: int = 0, device="cpu", epochs: int = 3,
                 min_updates: int = 300, batch: int = 512, lr: float = 1e-3, max_samples: int = 600_000,
                 iterations: int | None = None):
    """DAgger for about ``seconds`` (or exactly ``iterations``, which makes a run reproducible to the
    bit); returns ``(policy, robot steps used, iterations)``. Each iteration trains ``epochs`` passes
    over the data, and at least ``min_updates`` Adam steps."""
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    budget = Budget(seconds)
    net = WindowNet(2 * options.get("window", 5) + 1)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.05)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    data = None
    best, best_cost, it = None, float("inf"), 0
    while (budget.left() > 0) if iterations is None else (it < iterations):
        beta = 0.5 ** it
        (w, g, nv, y), steps = _collect(net, domains, options, beta, rng, device)
        budget.robot_steps += steps
        new = [torch.as_tensor(w), torch.as_tensor(g), torch.as_tensor(nv), torch.as_tensor(y)]
        data = new if data is None else [torch.cat([a, b])[-max_samples:] for a, b in zip(data, new)]
        n = len(data[0])
        updates = max(min_updates, epochs * -(-n // batch))
        for u in range(updates):
            idx = torch.randint(n, (min(batch, n),), generator=gen)
            loss = nn.functional.cross_entropy(net(data[0][idx], data[1][idx], data[2][idx]), data[3][idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            if iterations is None and u % 50 == 0 and budget.left() <= 0:
                break
        it += 1
        res = evaluate_policy(net.act, domains, options, device)
        budget.robot_steps += sum(r["length"] for r in res["domains"])
        if res["summary"]["mean_cost"] < best_cost:
            best_cost = res["summary"]["mean_cost"]
            best = {k: v.clone() for k, v in net.state_dict().items()}
    final = WindowNet(2 * options.get("window", 5) + 1)
    final.load_state_dict(best if best is not None else net.state_dict())
    return final.act, budget.robot_steps, it
