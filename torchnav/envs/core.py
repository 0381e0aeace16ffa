"""The batched core shared by the gymnasium environments: ``B`` robots over a fixed set of ``D``
domains, every robot restartable on its own domain, stepped as one batch by the tensor simulator
(:mod:`torchnav.world.env`) with the exact freespace field of the naive planner
(:class:`torchnav.world.planning.MemoryField`).

Shapes use the package glossary; ``k = 2w + 1`` is the side of the egocentric window.

Tested in tests/envs/test_gym.py (through the two envs).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np
import torch

from torchnav.errors import ConfigError
from torchnav.policy.observation import Observation
from torchnav.policy.predicates import Egocentric
from torchnav.world.env import EnvConfig, State, World, forward_cell, make_world, observe, reset, step
from torchnav.world.headings import DC_NP, DR_NP, left_of, right_of
from torchnav.world.planning import MemoryField

REWARDS = ("cost", "supervised")
_ROW_FIELDS = ("occupied", "size", "start", "start_heading", "goal", "true_dist", "pstar", "cap")


class NavBatch:
    """``num`` robots, each in one of ``domains`` (padded to their common ``H x W``).

    Args:
        domains: the ``D`` domains episodes are drawn from.
        config: vision, radius and cap (:class:`~torchnav.world.env.EnvConfig`).
        num: robots ``B`` stepped together.
        window: ``w``; the observation holds the ``(2w + 1) x (2w + 1)`` egocentric memory window.
        reward: ``"cost"`` (each action costs ``1 / |p*|``: the return of an episode is ``-C``) or
            ``"supervised"`` (the paper's supervised potential, ``beta * (rho(s) - rho(s')) / rho(s0)``
            on the true map: a successful episode returns ``beta``).
        beta: scale of the supervised reward.
        full_memory: also observe the whole memory map ``[H, W]``.
        device: torch device of the simulator.
    """

    def __init__(self, domains: Sequence, config: EnvConfig = EnvConfig(), num: int = 1, window: int = 5,
                 reward: str = "cost", beta: float = 1.0, full_memory: bool = False, device="cpu"):
        if not domains:
            raise ConfigError("domains", "need at least one domain")
        if reward not in REWARDS:
            raise ConfigError("reward", f"must be one of {REWARDS}, got {reward!r}")
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise ConfigError("num_envs", f"must be an integer >= 1, got {num!r}")
        self.domains = list(domains)
        self.config, self.num, self.reward, self.beta, self.full_memory = config, num, reward, float(beta), full_memory
        self.all = make_world(self.domains, config, device)  # D rows, computed once
        self.ego = Egocentric(window)
        self.window = int(window)
        self.domain = torch.zeros(num, dtype=torch.int64)
        self.world = self._gather(self.domain)
        self.state = None
        self.field = None

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.all.occupied.shape[1:])

    @property
    def device(self) -> torch.device:
        return self.all.device

    def _gather(self, idx: torch.Tensor) -> World:
        i = idx.to(self.device)
        kw = {f: getattr(self.all, f)[i].clone() for f in _ROW_FIELDS}
        return replace(self.all, **kw, names=tuple(self.all.names[j] for j in idx.tolist()))

    # ------------------------------------------------------------------------------------------ reset
    def reset_all(self, domain: torch.Tensor) -> None:
        """Start every robot's episode, robot ``b`` in domain ``domain[b]`` (``[B] int64``)."""
        self.domain = domain.to(torch.int64).cpu().clone()
        self.world = self._gather(self.domain)
        self.state, _ = reset(self.world)
        self.field = MemoryField(self.world, self.state, "free")

    def reset_rows(self, rows: torch.Tensor, domain: torch.Tensor) -> None:
        """Restart the robots ``rows [k] int64`` in the domains ``domain [k] int64``."""
        if len(rows) == 0:
            return
        rows_d = rows.to(self.device)
        src = domain.to(self.device)
        for f in _ROW_FIELDS:
            getattr(self.world, f)[rows_d] = getattr(self.all, f)[src]
        self.domain[rows.cpu()] = domain.cpu()
        names = list(self.world.names)
        for r, d in zip(rows.tolist(), domain.tolist()):
            names[r] = self.all.names[d]
        self.world = replace(self.world, names=tuple(names))
        sub = replace(self.world, occupied=self.world.occupied[rows_d])
        mem0 = self.world.outside()[rows_d].to(torch.int8)
        mem, _ = observe(sub, mem0, self.world.start[rows_d])
        s = self.state
        pos, heading, memory = s.pos.clone(), s.heading.clone(), s.memory.clone()
        steps, done, success = s.steps.clone(), s.done.clone(), s.success.clone()
        pos[rows_d] = self.world.start[rows_d]
        heading[rows_d] = self.world.start_heading[rows_d]
        memory[rows_d] = mem
        steps[rows_d] = 0
        done[rows_d] = False
        success[rows_d] = False
        self.state = State(pos=pos, heading=heading, memory=memory, steps=steps, done=done, success=success)
        self.field.reset_rows(self.state, rows_d)

    # ------------------------------------------------------------------------------------------- step
    def _rho(self, pos: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
        """``[B] float64`` true-map state distance to the goal at ``(pos [B, 2], heading [B])``."""
        b = torch.arange(self.num, device=self.device)
        return self.world.true_dist[b, pos[:, 0], pos[:, 1], heading].double()

    def step(self, actions: torch.Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply ``actions [B]`` to every running robot. Returns ``(reward [B] float64, terminated [B]
        bool, truncated [B] bool)``; the last two flag the robots whose episode ends at this step
        (terminated: the goal; truncated: the cap). Robots already done do not move and get 0."""
        s = self.state
        was = ~s.done
        new, seen = step(self.world, s, actions.to(self.device))
        self.field.update(seen)
        self.state = new
        pstar = self.world.pstar.double()
        if self.reward == "cost":
            r = -was.double() / pstar
        else:
            r = self.beta * (self._rho(s.pos, s.heading) - self._rho(new.pos, new.heading)) / pstar * was.double()
        ended = was & new.done
        return r.cpu().numpy(), (ended & new.success).cpu().numpy(), (ended & ~new.success).cpu().numpy()

    def expert_actions(self) -> torch.Tensor:
        """``[B] int64`` the true-map expert's action: the action whose successor state is nearest the
        goal on the true map (ties forward, left, right). Privileged: it reads the true map, as the
        supervised potential does; imitation learning uses it as the teacher."""
        s = self.state
        ahead, free = forward_cell(self.world, s.pos, s.heading)
        fwd = torch.where(free[:, None], ahead, s.pos)
        rho = torch.stack([self._rho(fwd, s.heading), self._rho(s.pos, left_of(s.heading)),
                           self._rho(s.pos, right_of(s.heading))], 1)
        return rho.argmin(1)  # first minimum: forward, left, right

    # ---------------------------------------------------------------------------------- observations
    def naive_actions(self) -> torch.Tensor:
        """``[B] int64`` the naive planner's action for every robot now."""
        return self.field.naive_actions(self.state)

    def observation(self) -> dict:
        """The batched observation: ``window [B, k, k] int8`` (egocentric memory, heading up: row 0 is
        ahead, column ``k - 1`` to the right; -1 free / 0 unknown / +1 occupied or off the map),
        ``heading [B] int64``, ``goal [B, 2] float32`` (the goal's offset ``(ahead, right)`` in cells),
        ``naive [B] int64`` (pi_0's action) and, with ``full_memory``, ``memory [B, H, W] int8``."""
        s = self.state
        naive = self.naive_actions()
        obs = Observation(memory=s.memory, pos=s.pos, heading=s.heading, goal=self.world.goal, naive=naive,
                          lower=self.field.dist_t, size=self.world.size)
        k = 2 * self.window + 1
        window = self.ego(obs).to(torch.int8).view(self.num, k, k)
        d = (self.world.goal - s.pos).cpu().numpy()
        h = s.heading.cpu().numpy()
        ahead = d[:, 0] * DR_NP[h] + d[:, 1] * DC_NP[h]
        right = d[:, 0] * DR_NP[right_of(h)] + d[:, 1] * DC_NP[right_of(h)]
        out = {
            "window": window.cpu().numpy(),
            "heading": h.astype(np.int64),
            "goal": np.stack([ahead, right], 1).astype(np.float32),
            "naive": naive.cpu().numpy().astype(np.int64),
        }
        if self.full_memory:
            out["memory"] = s.memory.cpu().numpy()
        return out

    def info(self) -> dict:
        """Per robot: ``pstar``, ``length`` (actions so far), ``cost`` (``length / pstar``; the cap's
        cost for a failed episode), ``success``, ``domain`` (index into the domain list)."""
        s, w = self.state, self.world
        length = s.steps.cpu().numpy()
        pstar = w.pstar.cpu().numpy()
        failed = (s.done & ~s.success).cpu().numpy()
        cost = np.where(failed, w.cap.cpu().numpy(), length) / pstar
        return {"pstar": pstar, "length": length, "cost": cost, "success": s.success.cpu().numpy(),
                "domain": self.domain.numpy().copy()}
