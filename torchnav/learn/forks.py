"""Samples for the accuracy rule: states of the learned planner's episodes on the training floors, each
with what every action costs given what follows it (docs/model.md, section 6e).

:func:`collect` drives the training floors with ``pi_L`` as a gene pool (:func:`~torchnav.policy.genes.prior_pool`,
under the loop guard, every predicate family observed: the portfolio's plans and the robot's own past
included) and samples one state every ``every`` steps of each episode (a random phase per floor, from
the generator). At each sampled state it records the predicate vector and forks the episode there
with each action, every branch then driven on by ``pi_L`` on the *true* floor
(:func:`~torchnav.policy.planner.prior_rollout` with ``forced``: the recorded actions, then the action):
the branch's length is what the action costs, given that ``pi_L`` drives afterwards. The branch that
takes ``pi_L``'s own action is the episode itself (checked, not run again). Training floors only: the
payoffs read the true map; the policy that acts reads the predicates alone.

Shapes: ``N`` samples, ``n`` predicates. Tested in tests/learn/test_accuracy.py.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

from torchnav.errors import ConfigError
from torchnav.learn.credit import field_at3
from torchnav.policy.genes import prior_pool
from torchnav.policy.planner import prior_rollout
from torchnav.policy.rollout import Rollout
from torchnav.world.env import make_world, next_states

#: a branch that does not reach the goal costs this many steps (before the payoff's clip)
FAILED = 10**9


@dataclass(frozen=True)
class Samples:
    """``N`` sampled states: ``x [N, n] float32`` the predicates there, ``cost [N, 3] float64`` each
    action's branch length (steps from the episode's start to the goal; :data:`FAILED` where a branch
    failed), ``lead [N]`` ``pi_L``'s action (the episode's), ``naive [N]`` ``pi_0``'s, ``rho3 [N, 3]
    float64`` the true distance after each action, ``floor [N]`` (index into the floors collected on)
    and ``step [N]`` (the step of the episode), all int64 where not said."""

    x: torch.Tensor
    cost: torch.Tensor
    lead: torch.Tensor
    naive: torch.Tensor
    rho3: torch.Tensor
    floor: torch.Tensor
    step: torch.Tensor

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def payoff(self, kind: str, clip: float) -> torch.Tensor:
        """``[N, 3] float32`` what each action costs beside ``pi_L``'s, in steps, clipped to ``[-clip,
        clip]``: ``"forked"``, the branch's length minus ``pi_L``'s branch (a failed branch: ``clip``);
        ``"supervised"``, the true distance after the action minus after ``pi_L``'s (one step of an
        all-knowing driver)."""
        if kind == "forked":
            base = self.cost.gather(1, self.lead[:, None])
            y = torch.where(self.cost >= FAILED, torch.full_like(self.cost, clip), self.cost - base)
        elif kind == "supervised":
            y = self.rho3 - self.rho3.gather(1, self.lead[:, None])
        else:
            raise ConfigError("pools.potential", f"the accuracy rule's payoffs are 'forked' and 'supervised', got {kind!r}")
        return y.clamp(-clip, clip).to(torch.float32)

    def state_dict(self) -> dict:
        return {f.name: getattr(self, f.name).cpu().clone() for f in fields(self)}

    @classmethod
    def from_state_dict(cls, sd: dict, source: str = "checkpoint") -> "Samples":
        missing = [f.name for f in fields(cls) if f.name not in sd]
        if missing:
            raise ConfigError(f"samples.{missing[0]}", "missing from the checkpoint", source=source)
        out = cls(**{f.name: sd[f.name] for f in fields(cls)})
        N = len(out)
        for f in fields(cls):
            if getattr(out, f.name).shape[0] != N:
                raise ConfigError(f"samples.{f.name}", f"expected {N} rows, got {getattr(out, f.name).shape[0]}", source=source)
        return out

    @classmethod
    def cat(cls, parts: list["Samples"]) -> "Samples":
        """The samples of ``parts``, one after another (``floor`` and ``step`` as they were)."""
        return cls(**{f.name: torch.cat([getattr(p, f.name) for p in parts]) for f in fields(cls)})


def collect(domains: list, pset, env, every: int, generator: torch.Generator, device="cpu", shape=None,
            chunk: int = 384, pool=None, fusion: str = "prediction", follow: float = 1.0,
            horizon: int | None = None) -> Samples:
    """The samples of ``domains`` (see the module doc): ``pset`` the run's predicate set (with its trained
    ``prior`` family), ``env`` the :class:`~torchnav.world.env.EnvConfig`, one state every ``every`` steps;
    the forks run ``chunk`` branches at a time. ``pool`` (one pool, optional): the episodes are this
    pool's (under ``fusion`` and the loop guard) instead of ``pi_L``'s, so the states are the ones the
    pool visits (a DAgger round); every action's branch is then run (the episode's own action is followed
    by ``pi_L`` in its branch, not by the pool), and ``lead`` is ``pi_L``'s action at the state. With
    ``follow < 1`` the episodes take the pool's action with that probability at each step and ``pi_L``'s
    otherwise (DAgger's mixture, drawn from ``generator``). ``horizon``: sample only steps before it (and
    drive a pool's episodes no further)."""
    fam = pset.family("prior")
    if fam is None:
        raise ConfigError("predicates", "forked samples need the learned planner (a predicate set with the prior family)")
    if pool is not None and pool.shape[0] != 1:
        raise ConfigError("pool", f"collect drives one pool, got {pool.shape[0]}")
    world = make_world(domains, env, device, shape=shape)
    own_pool = pool is None
    ro = Rollout(world, pset, prior_pool(pset, device=device) if own_pool else pool.to(device),
                 "vote" if own_pool else fusion, guard=True)
    B = world.batch_size
    want = None
    acts, rows = [], {}
    t = 0
    while not bool(ro.state.done.all()) and (horizon is None or t < horizon):
        obs, _, a, _ = ro.decide()
        if not own_pool and follow < 1:
            mine = (torch.rand(B, generator=generator) < follow).to(a.device)
            a = torch.where(mine, a, obs.inputs["prior"].action.to(a.device, a.dtype))
        if want is None:  # the episodes' lengths are not known yet: sample every step, keep the chosen ones
            want = torch.randint(0, every, (B,), generator=generator)
        live = (~ro.state.done).nonzero().flatten()
        take = live[((t - want[live.cpu()]) % every == 0).to(live.device) & (t >= want[live.cpu()]).to(live.device)]
        if len(take):
            x = pset(obs)[take].to(torch.float32).cpu()
            pos3, head3 = next_states(world, ro.state.pos, ro.state.heading)
            rho3 = field_at3(world.true_dist, pos3[take], head3[take], take)
            lead = a if own_pool else obs.inputs["prior"].action
            for j, b in enumerate(take.tolist()):
                rows[(b, t)] = (x[j], int(lead[b]), int(obs.naive[b]), rho3[j].cpu())
        acts.append(a.cpu())
        ro.advance(a)
        t += 1
    steps = ro.state.steps.cpu()
    success = ro.state.success.cpu()
    actions = torch.stack(acts, 1) if acts else torch.zeros(B, 0, dtype=torch.int64)  # [B, T]
    keys = sorted(rows)
    # the branches: every sampled state with each action; of pi_L's own episode, its own action's branch
    # is the episode and is not run again
    jobs = [(k, a) for k in keys for a in range(3) if not (own_pool and a == rows[k][1])]
    cost = torch.full((len(keys), 3), float(FAILED), dtype=torch.float64)
    at = {k: i for i, k in enumerate(keys)}
    for i, k in enumerate(keys):
        b = k[0]
        if own_pool:
            cost[i, rows[k][1]] = float(steps[b]) if bool(success[b]) else float(FAILED)
    kw = fam.planner_settings
    for s in range(0, len(jobs), chunk):
        part = jobs[s : s + chunk]
        T0 = max(t_ for (_, t_), _ in part) + 1
        forced = torch.full((len(part), T0), -1, dtype=torch.int64)
        for r, ((b, t_), a) in enumerate(part):
            forced[r, :t_] = actions[b, :t_]
            forced[r, t_] = a
        bw = make_world([domains[b] for (b, _), _ in part], env, device, shape=shape)
        st, _ = prior_rollout(bw, fam.model, forced=forced.to(device), **kw)
        for r, (k, a) in enumerate(part):
            cost[at[k], a] = float(st.steps[r]) if bool(st.success[r]) else float(FAILED)
    if not keys:
        n = pset.n
        z = torch.zeros(0, dtype=torch.int64)
        return Samples(torch.zeros(0, n), torch.zeros(0, 3, dtype=torch.float64), z, z, torch.zeros(0, 3, dtype=torch.float64), z, z)
    return Samples(
        x=torch.stack([rows[k][0] for k in keys]),
        cost=cost,
        lead=torch.tensor([rows[k][1] for k in keys]),
        naive=torch.tensor([rows[k][2] for k in keys]),
        rho3=torch.stack([rows[k][3] for k in keys]).to(torch.float64),
        floor=torch.tensor([k[0] for k in keys]),
        step=torch.tensor([k[1] for k in keys]),
    )


__all__ = ["FAILED", "Samples", "collect"]
