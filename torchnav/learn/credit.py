"""Potentials and credit (docs/model.md, section 6): what a step is worth, and which genes it is paid to.

* potentials: :func:`delta_cost` (``dC = (rho(s) - rho(s')) / rho(s0)``), :func:`field_at`,
  :func:`blocked_charge`, and :class:`RetroBuffer`, which holds steps back ``M`` steps for the
  retrospective potential;
* credit shares ``[P, R, G]``: :func:`vote_shares` (pi_2, the paper's shared reward) and
  :func:`max_shares` (pi_1); :func:`credit` sums ``R * share`` over a pool's robots.

Everything is a batched tensor function over ``P`` pools (shapes in :mod:`torchnav`'s glossary).
"""

from __future__ import annotations

import torch

# --------------------------------------------------------------------------------------------------
# potentials
# --------------------------------------------------------------------------------------------------
def delta_cost(rho_s: torch.Tensor, rho_next: torch.Tensor, rho_start: torch.Tensor) -> torch.Tensor:
    """``dC = (rho(s) - rho(s')) / rho(s0)``, all ``[B]``; 0 where ``rho(s0)`` is 0 or unreachable."""
    from torchnav.world.kernels import INF

    ok = (rho_start > 0) & (rho_start < int(INF)) & (rho_s < int(INF)) & (rho_next < int(INF))
    d = (rho_s - rho_next).double() / rho_start.clamp(min=1).double()
    return torch.where(ok, d, torch.zeros_like(d))


def blocked_charge(pos, head, pos2, head2, rho_start: torch.Tensor, cost: float) -> torch.Tensor:
    """``[B] float64`` ``cost / rho(s0)`` where the step ``(pos, head) -> (pos2, head2)`` left the state
    unchanged (a forward into an obstacle), else 0; 0 everywhere when ``cost`` is 0.

    Every potential gives such a step ``dC = 0`` exactly (``s' = s``); the learner subtracts this charge
    from ``dC`` (see :attr:`LearnConfig.blocked_cost`).
    """
    same = (pos == pos2).all(-1) & (head == head2)
    if not cost:
        return torch.zeros(same.shape, dtype=torch.float64, device=same.device)
    return same.double() * (float(cost) / rho_start.to(same.device).clamp(min=1).double())


def field_at(dist: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
    """``[B] int64`` ``dist [B, H, W, 4]`` at the states ``(pos [B, 2], heading [B])`` (on ``dist.device``)."""
    b = torch.arange(pos.shape[0], device=dist.device)
    p = pos.to(dist.device)
    return dist[b, p[:, 0], p[:, 1], heading.to(dist.device)].to(torch.int64)


class RetroBuffer:
    """Ring buffer of the last ``M`` steps of ``B`` robots, for the retrospective potential.

    Each entry holds the step's states ``s, s'`` and its credit shares ``[B, G]``; the step taken at
    time ``t`` is settled at ``t + M`` against the field of that time, or at episode end against the
    final field. ``M = 0`` settles every step immediately (the classical potential).
    """

    def __init__(self, M: int, B: int, G: int, device):
        self.M = int(M)
        n = max(self.M, 1)
        self.pos = torch.zeros(n, B, 2, dtype=torch.int64, device=device)
        self.head = torch.zeros(n, B, dtype=torch.int64, device=device)
        self.pos2 = torch.zeros(n, B, 2, dtype=torch.int64, device=device)
        self.head2 = torch.zeros(n, B, dtype=torch.int64, device=device)
        self.share = torch.zeros(n, B, G, device=device)
        self.valid = torch.zeros(n, B, dtype=torch.bool, device=device)
        self.t = 0

    def push(self, pos, head, pos2, head2, share, valid):
        """Store step ``t``; returns the entry it displaces (due now) as a tuple, or None."""
        if self.M == 0:
            return (pos, head, pos2, head2, share, valid)
        i = self.t % self.M
        out = None
        if self.t >= self.M:
            out = (self.pos[i].clone(), self.head[i].clone(), self.pos2[i].clone(), self.head2[i].clone(),
                   self.share[i].clone(), self.valid[i].clone())
        self.pos[i], self.head[i], self.pos2[i], self.head2[i] = pos, head, pos2, head2
        self.share[i], self.valid[i] = share, valid
        self.t += 1
        return out

    def drain(self, robots: torch.Tensor):
        """Pop every stored entry of the robots ``robots [B] bool`` (their episodes just ended)."""
        if self.M == 0 or not bool(robots.any()):
            return []
        out = []
        for i in range(min(self.t, self.M)):
            sel = self.valid[i] & robots
            if bool(sel.any()):
                out.append((self.pos[i], self.head[i], self.pos2[i], self.head2[i], self.share[i], sel.clone()))
                self.valid[i] &= ~robots
        return out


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
    from torchnav.policy.fusion import A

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


def field_at3(dist: torch.Tensor, pos3: torch.Tensor, head3: torch.Tensor) -> torch.Tensor:
    """``[B, 3] int64`` ``dist [B, H, W, 4]`` at the three successor states ``(pos3 [B, 3, 2],
    head3 [B, 3])`` (one gather; :func:`field_at` per action)."""
    b = torch.arange(pos3.shape[0], device=dist.device)[:, None]
    p = pos3.to(dist.device)
    return dist[b, p[..., 0], p[..., 1], head3.to(dist.device)].to(torch.int64)


def regret_and_best(rho3: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(regret [B, 3] int64, best [B] int64)`` from successor potentials ``rho3 [B, 3]``:
    ``rho(s'_a) - min_b rho(s'_b)`` and the first best action (ties: forward, left, right)."""
    rho3 = rho3.to(torch.int64)
    return rho3 - rho3.min(1, keepdim=True).values, rho3.argmin(1)


class StepBuffer:
    """Delay line of the last ``M`` steps of ``B`` robots (named ``[B, ...]`` tensors per step), for the
    retrospective potential: the step taken at time ``t`` is settled at ``t + M``, or when the robot's
    episode ends. ``M = 0`` hands every step back at once (the classical potential). Every entry has a
    ``valid [B] bool`` tensor; entries handed back by :meth:`drain` have it restricted to the robots
    that finished."""

    def __init__(self, M: int):
        self.M = int(M)
        self.slots: list[dict | None] = [None] * max(self.M, 1)
        self.t = 0

    def push(self, entry: dict) -> dict | None:
        """Store step ``t``; returns the entry it displaces (due now), or None."""
        if self.M == 0:
            return entry
        i = self.t % self.M
        out = self.slots[i]
        self.slots[i] = dict(entry)  # the tensors are never written in place (drain replaces "valid")
        self.t += 1
        return out

    def drain(self, robots: torch.Tensor) -> list[dict]:
        """Pop every stored entry of the robots ``robots [B] bool`` (their episodes just ended)."""
        if self.M == 0 or not bool(robots.any()):
            return []
        out = []
        for e in self.slots:
            if e is None:
                continue
            sel = e["valid"] & robots
            if bool(sel.any()):
                out.append(dict(e, valid=sel.clone()))
                e["valid"] = e["valid"] & ~robots
        return out
