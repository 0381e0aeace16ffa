"""Potentials and credit (docs/model.md, section 6): what a step is worth, and which genes it is paid to.

* potentials: :func:`delta_cost` (``dC = (rho(s) - rho(s')) / rho(s0)``), :func:`action_delta_cost` (per
  action, with the blocked-forward charge), :func:`field_at`, :func:`field_at3`, :func:`regret_and_best`,
  and :class:`StepBuffer`, which holds steps back ``M`` steps for the retrospective potential;
* credit shares ``[P, R, G]``: :func:`vote_shares` (pi_2, the paper's shared reward),
  :func:`max_shares` (pi_1) and :func:`camp_shares` (counterfactual); :func:`credit` sums ``r * share``
  over a pool's robots, :func:`counterfactual_credit` pays each gene the reward of its own action.

Everything is a batched tensor function over ``P`` pools (shapes in :mod:`torchnav`'s glossary).
"""

from __future__ import annotations

import dataclasses

import torch

from torchnav.policy.fusion import A
from torchnav.world.kernels import INF

# --------------------------------------------------------------------------------------------------
# potentials
# --------------------------------------------------------------------------------------------------
def delta_cost(rho_s: torch.Tensor, rho_next: torch.Tensor, rho_start: torch.Tensor) -> torch.Tensor:
    """``dC = (rho(s) - rho(s')) / rho(s0)``, all ``[B]``; 0 where ``rho(s0)`` is 0 or unreachable."""
    ok = (rho_start > 0) & (rho_start < int(INF)) & (rho_s < int(INF)) & (rho_next < int(INF))
    d = (rho_s - rho_next).double() / rho_start.clamp(min=1).double()
    return torch.where(ok, d, torch.zeros_like(d))


def field_at(dist: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor, robots: torch.Tensor | None = None) -> torch.Tensor:
    """``[N] int64`` ``dist [B, H, W, 4]`` at the states ``(pos [N, 2], heading [N])`` (on ``dist.device``);
    state ``i`` is robot ``robots[i]``'s (``robots [N] int64``; default ``0 .. N-1``, one state per robot)."""
    b = torch.arange(pos.shape[0], device=dist.device) if robots is None else robots.to(dist.device)
    p = pos.to(dist.device)
    return dist[b, p[:, 0], p[:, 1], heading.to(dist.device)].to(torch.int64)


# --------------------------------------------------------------------------------------------------
# credit
# --------------------------------------------------------------------------------------------------
def vote_shares(c: torch.Tensor, action: torch.Tensor, alive: torch.Tensor, taken: torch.Tensor) -> torch.Tensor:
    """pi_2 credit shares ``[P, R, G]``: ``c_g / Z`` over alive genes with the performed action and
    ``c_g > 0`` (``Z`` their sum); 0 elsewhere. ``c [P, R, G]``, ``action, alive [P, G]``, ``taken [P, R]``."""
    m = alive[:, None, :] & (action[:, None, :] == taken[:, :, None]) & (c > 0)
    cc = torch.where(m, c, torch.zeros_like(c))
    Z = cc.sum(-1, keepdim=True)
    return torch.where(Z > 0, cc / torch.where(Z > 0, Z, torch.ones_like(Z)), torch.zeros_like(cc))


def max_shares(responsible: torch.Tensor, G: int) -> torch.Tensor:
    """pi_1 credit shares ``[P, R, G]``: 1 for the responsible gene, 0 elsewhere (none when -1)."""
    out = torch.zeros(responsible.shape + (G,), device=responsible.device)
    ok = responsible >= 0
    out[ok] = torch.nn.functional.one_hot(responsible[ok], G).float()
    return out


def credit(shares: torch.Tensor, reward: torch.Tensor) -> torch.Tensor:
    """``[P, G]`` weight change: ``sum_r R[p, r] * share[p, r, g]`` (the batch's credit summed per step).
    ``shares [P, R, G]``, ``reward [P, R]``."""
    return torch.einsum("prg,pr->pg", shares, reward.to(shares.dtype))


def camp_shares(c: torch.Tensor, action: torch.Tensor, credited: torch.Tensor) -> torch.Tensor:
    """Counterfactual credit shares ``[P, R, G]``: ``c_g / Z_a`` for every credited gene with ``c_g > 0``,
    ``Z_a`` the sum of ``c`` over the credited genes of the same action with ``c > 0`` (0 elsewhere).
    For the camp of the action taken this equals :func:`vote_shares`. ``c [P, R, G]``,
    ``action, credited [P, G]``."""
    m = credited[:, None, :] & (c > 0)
    cc = torch.where(m, c, torch.zeros_like(c))
    onehot = torch.nn.functional.one_hot(action, A).to(c.dtype)  # [P, G, A]
    Z = torch.einsum("prg,pga->pra", cc, onehot)  # [P, R, A]
    Zg = torch.gather(Z, 2, action[:, None, :].expand_as(cc))  # [P, R, G]
    return torch.where(Zg > 0, cc / torch.where(Zg > 0, Zg, torch.ones_like(Zg)), torch.zeros_like(cc))


def counterfactual_credit(shares: torch.Tensor, action: torch.Tensor, reward: torch.Tensor) -> torch.Tensor:
    """``[P, G]`` weight change ``sum_r share[p, r, g] * reward[p, r, action[p, g]]``: every voter paid the
    reward of its own action. ``shares [P, R, G]``, ``action [P, G]``, ``reward [P, R, 3]``."""
    r = torch.gather(reward.to(shares.dtype), 2, action[:, None, :].expand(shares.shape))  # [P, R, G]
    return (shares * r).sum(1)


def action_delta_cost(rho_s: torch.Tensor, rho3: torch.Tensor, rho_start: torch.Tensor, blocked: torch.Tensor,
                      blocked_cost: float = 0.0) -> torch.Tensor:
    """``[B, 3] float64`` ``dC`` of forward, left and right from states with potential ``rho_s [B]`` to
    successors with ``rho3 [B, 3]`` (:func:`delta_cost` per action); a blocked forward (``blocked [B]``)
    is also charged ``blocked_cost / rho(s0)`` (see :attr:`LearnConfig.blocked_cost`)."""
    d = delta_cost(rho_s[:, None], rho3, rho_start[:, None])
    if blocked_cost:
        ch = blocked.double().to(d.device) * (float(blocked_cost) / rho_start.to(d.device).clamp(min=1).double())
        d[:, 0] = d[:, 0] - ch
    return d


def field_at3(dist: torch.Tensor, pos3: torch.Tensor, head3: torch.Tensor, robots: torch.Tensor | None = None) -> torch.Tensor:
    """``[N, 3] int64`` ``dist [B, H, W, 4]`` at the three successor states ``(pos3 [N, 3, 2],
    head3 [N, 3])`` (one gather; :func:`field_at` per action); ``robots [N]`` as in :func:`field_at`."""
    b = (torch.arange(pos3.shape[0], device=dist.device) if robots is None else robots.to(dist.device))[:, None]
    p = pos3.to(dist.device)
    return dist[b, p[..., 0], p[..., 1], head3.to(dist.device)].to(torch.int64)


def regret_and_best(rho3: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(regret [B, 3] int64, best [B] int64)`` from successor potentials ``rho3 [B, 3]``:
    ``rho(s'_a) - min_b rho(s'_b)`` and the first best action (ties: forward, left, right)."""
    rho3 = rho3.to(torch.int64)
    return rho3 - rho3.min(1, keepdim=True).values, rho3.argmin(1)


class StepBuffer:
    """Delay line of the last ``M`` steps of a pool's robots, for the retrospective potential: the step
    taken at time ``t`` is settled at ``t + M``, or when the robot's episode ends. ``M = 0`` hands every
    step back at once (the classical potential). An entry is any frozen dataclass with a ``valid [R]
    bool`` field (:class:`torchnav.learn.episode.SettleStep`); entries handed back by :meth:`drain`
    have it restricted to the robots that finished, and those robots are removed from the stored ones."""

    def __init__(self, M: int):
        self.M = int(M)
        self.slots: list = [None] * max(self.M, 1)
        self.t = 0

    def push(self, entry):
        """Store step ``t``; returns the entry it displaces (due now), or None."""
        if self.M == 0:
            return entry
        i = self.t % self.M
        out = self.slots[i]
        self.slots[i] = entry
        self.t += 1
        return out

    def drain(self, robots: torch.Tensor) -> list:
        """Pop every stored entry of the robots ``robots [R] bool`` (their episodes just ended), oldest
        slot first."""
        if self.M == 0 or not bool(robots.any()):
            return []
        out = []
        for i, e in enumerate(self.slots):
            if e is None:
                continue
            sel = e.valid & robots
            if bool(sel.any()):
                out.append(dataclasses.replace(e, valid=sel.clone()))
                self.slots[i] = dataclasses.replace(e, valid=e.valid & ~robots)
        return out
