"""Rollouts of a fixed gene pool: predicates -> conditions -> fusion -> step, batched.

A world of ``B = P * R`` robots runs ``P`` pools, pool-major (:func:`pool_major`; see
:mod:`torchnav.policy.conditions`). :class:`Rollout` drives an episode step by step (the learners use
it), :func:`rollout_pool` runs a fixed pool to the end, :func:`evaluate_pools` runs pools on any list
of maps and returns their costs. The learned planner ``pi_L`` alone under the same loop guard is
:func:`torchnav.policy.planner.prior_rollout`.

What the predicate families read beyond the observation proper (:meth:`Family.inputs
<torchnav.policy.predicates.Family.inputs>`) the rollout builds at each episode's start from
:meth:`PredicateSet.inputs <torchnav.policy.predicates.PredicateSet.inputs>` and hands to every
observation, whatever the families are.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from torchnav.policy.conditions import Conditions, dense_conditions
from torchnav.policy.fusion import fuse
from torchnav.policy.genes import GenePool, joint, transfer_pool
from torchnav.policy.guard import LoopGuard
from torchnav.policy.keys import code_tables, codes_from_tables, origin_fingerprint, view_hash_map
from torchnav.policy.observation import make_observation
from torchnav.world.env import EnvConfig, State, World, make_world, reset, step
from torchnav.world.metrics import domain_results, summarize
from torchnav.world.planning import MemoryField
from torchnav.world.sets import common_shape


@dataclass
class Rollout:
    """A stateful episode driver (``Policy`` state lives in the fields and the condition cache).

    Attributes: ``world``, ``state``, ``seen``, ``lower`` / ``upper`` (:class:`MemoryField`),
    ``cond`` (:class:`Conditions`), ``fingerprint [B] int64`` (the origin fingerprints,
    :func:`torchnav.policy.keys.origin_fingerprint`), ``inputs`` (the sources the families read,
    :meth:`PredicateSet.inputs <torchnav.policy.predicates.PredicateSet.inputs>`, built anew at each
    :meth:`reset`). With a keyed block in ``pool`` (``pool.keyed``),
    conditions, fusion and :meth:`codes` cover the ``G + K`` genes. ``views [B, H, W] int64`` (optional):
    :func:`torchnav.policy.keys.view_hash_map` of ``world``, for a caller that runs many episodes on one
    world (the trainer); built on first use otherwise. ``guard`` (opt-in): the loop guard is part of the
    policy (:class:`~torchnav.policy.guard.LoopGuard`): at a state visited since the robot's memory last
    changed, :meth:`decide` takes pi_0's action, and ``fell_back [B] bool`` says where it did.
    """

    world: World
    pset: object
    pool: GenePool
    fusion: str = "vote"
    dense: bool = False
    views: torch.Tensor | None = None
    guard: bool = False

    def __post_init__(self):
        P = self.pool.shape[0]
        if self.world.batch_size % P:
            raise ValueError(f"batch of {self.world.batch_size} robots does not split into {P} pools")
        self.R = self.world.batch_size // P
        self.cond = Conditions(self.pset, self.pool, self.R)
        self.reset()

    def reset(self) -> State:
        self.state, self.seen = reset(self.world)
        self.lower = MemoryField(self.world, self.state, "free")
        self.upper = MemoryField(self.world, self.state, "occupied") if self.pset.needs_upper else None
        self.inputs = self.pset.inputs(self.world)
        self.cond.reset(self.state.memory)
        self.fingerprint = origin_fingerprint(self.world, self.state)
        self._views = self.views  # keys.view_hash_map, built on first use unless given
        self._tables = None  # keys.code_tables of the views, built on first use
        self.loop_guard = LoopGuard(*self.world.occupied.shape, self.world.device) if self.guard else None
        self.fell_back = None
        return self.state

    def codes(self) -> torch.Tensor:
        """``[B] int64`` the state codes of the current states (:func:`torchnav.policy.keys.state_codes`);
        cached per state."""
        hit = getattr(self, "_codes", None)
        if hit is not None and hit[0] is self.state:
            return hit[1]
        if self._tables is None:
            self._tables = code_tables(self._views if self._views is not None else view_hash_map(self.world))
        out = codes_from_tables(self._tables, self.fingerprint, self.state.pos, self.state.heading)
        self._codes = (self.state, out)
        return out

    def observation(self):
        return make_observation(self.world, self.state, self.lower, self.upper, self.inputs)

    def decide(self, obs=None):
        """``(obs, c [P, R, G], actions [B], info)`` for the current state under the current pool.
        ``obs`` (optional): the current observation, when the caller already has it (a learner that
        changed the pool within a step decides again without observing again)."""
        if obs is None:
            obs = self.observation()
        p = self.pool
        codes = self.codes() if p.keyed is not None else None
        if self.dense:
            c = dense_conditions(self.pset, p, obs, codes)
        else:
            c = self.cond(obs, p.keyed, codes)
        weight, action, _, active = joint(p)
        extra = {}
        if self.fusion == "prediction" and p.predict is not None:  # each gene's payoff prediction here
            P, R = c.shape[:2]
            b = self.pset(obs).to(p.predict.dtype).view(P, R, -1)
            lead = obs.inputs["prior"].action if "prior" in obs.inputs else obs.naive  # ties: pi_L, else pi_0
            extra = {"prediction": p.predict[..., 0][:, None, :] + torch.einsum("prk,pgk->prg", b, p.predict[..., 1:]),
                     "default": lead.to(obs.naive.device, torch.int64).view(P, R), "doubt": p.doubt}
        actions, info = fuse(self.fusion, c, weight, action, active, **extra)
        actions = actions.reshape(-1)
        if self.loop_guard is not None:  # checked here, marked in advance: deciding twice in a state is allowed
            self.fell_back = self.loop_guard.check(self.state).to(actions.device)
            actions = torch.where(self.fell_back, obs.naive.to(actions.device), actions)
        return obs, c, actions, info

    def set_pool(self, pool: GenePool) -> None:
        """Go on with ``pool``: new weights, ages, zones, deaths or keyed block (a learner's update between
        two decisions). The dense genes' condition cache keeps the ``alpha`` of the episode's start: the
        only change a learning episode makes to it is a death (alpha zeroed), and dead genes do not vote."""
        self.pool = pool

    def stop(self, robots: torch.Tensor) -> State:
        """End the episodes of ``robots [B] bool`` here, as failures (they are done, not at the goal)."""
        self.state = replace(self.state, done=self.state.done | robots.to(self.state.done.device))
        return self.state

    def advance(self, actions: torch.Tensor) -> State:
        """Step the world and every cache with ``actions [B]``."""
        if self.loop_guard is not None:
            self.loop_guard.mark(self.state)
        self.state, self.seen = step(self.world, self.state, actions)
        if self.loop_guard is not None:
            self.loop_guard.update(self.seen)
        self.lower.update(self.seen)
        if self.upper is not None:
            self.upper.update(self.seen)
        self.cond.update(self.seen)
        return self.state


def rollout_pool(world: World, pset, pool: GenePool, fusion: str = "vote", record: bool = False, dense: bool = False,
                 stats: dict | None = None, guard: bool = True):
    """Run a fixed pool to the end of every episode, with the loop guard unless ``guard=False``
    (:class:`~torchnav.policy.guard.LoopGuard`: an evaluated policy arrives wherever pi_0 does).

    Returns ``(state, trajectory)`` with ``trajectory [T + 1, B, 3]`` (row, col, heading) if ``record``.
    ``stats`` (a dict, optional) receives ``"deviations" [B] int64``: each robot's steps on which the
    (guarded) pool's action differed from pi_0's (0 = the robot followed pi_0 exactly), and
    ``"fallbacks" [B] int64``: its steps at a repeated state, where the guard took pi_0's action (0
    without the guard). With the learned family (``pset.family("prior")``) also ``"left_pi_L" [B] int64``,
    the steps on which the action differed from the learned planner's, and with its portfolio
    ``"left_for" [B, P] int64``, how many of those took plan ``k``'s action.
    """
    ro = Rollout(world, pset, pool, fusion, dense, guard=guard)
    traj = [torch.cat([ro.state.pos, ro.state.heading[:, None]], 1)] if record else None
    dev = torch.zeros(world.batch_size, dtype=torch.int64, device=world.device)
    fell = torch.zeros_like(dev)
    left = torch.zeros_like(dev) if pset.family("prior") is not None else None
    left_for = None
    while not bool(ro.state.done.all()):
        obs, _, actions, _ = ro.decide()
        running = ~ro.state.done.to(actions.device)
        dev += ((actions != obs.naive.to(actions.device)) & running).to(dev.device)
        if left is not None:
            view = obs.inputs["prior"]
            off = (actions != view.action.to(actions.device)) & running
            left += off.to(dev.device)
            if getattr(view, "plans", None) is not None:
                plans = view.plans.to(actions.device)
                hit = (off[:, None] & (plans == actions[:, None])).to(dev.dtype)
                left_for = hit if left_for is None else left_for + hit
        if ro.fell_back is not None:
            fell += ro.fell_back.to(fell.device)
        ro.advance(actions)
        if record:
            traj.append(torch.cat([ro.state.pos, ro.state.heading[:, None]], 1))
    if stats is not None:
        stats["deviations"] = dev
        stats["fallbacks"] = fell
        if left is not None:
            stats["left_pi_L"] = left
        if left_for is not None:
            stats["left_for"] = left_for
    return ro.state, (torch.stack(traj) if record else None)


def pool_major(domains: list, P: int) -> list:
    """The domain list of a ``P``-pool batch: every domain once per pool, pool-major (robots
    ``p*D .. p*D + D - 1`` run pool ``p``)."""
    return [d for _ in range(P) for d in domains]


def evaluate_pools(pset, pool: GenePool, domains: list, env_config=None, fusion: str = "vote", device="cpu",
                   record: bool = False, guard: bool = True) -> list[dict]:
    """Run every pool of ``pool`` (``P`` pools, fixed: no learning) once on every domain.

    Maps up to the predicate set's ``H x W`` are padded to it; for a larger map the pools are
    re-expressed by predicate name over a set of the larger size
    (:func:`~torchnav.policy.genes.transfer_pool`, built by ``pset``'s preset and radius). Returns one
    ``{"summary", "domains"}`` dict per pool (``torchnav.world.metrics`` records), plus
    ``"trajectory" [T + 1, D, 3]`` with ``record``. Each domain record also has ``"deviations"``, the
    steps on which the pool's action differed from pi_0's, and ``"fallbacks"``, the steps on which the
    loop guard took pi_0's action at a repeated state (``guard``, on by default; see
    :func:`rollout_pool`), and each pool ``"deviation_rate"``, the deviations' share of all its steps;
    with the learned family, ``"left_pi_L"`` (and with a portfolio ``"left_for"``, one count per plan) as
    :func:`rollout_pool` counts them.
    """
    P, D = pool.shape[0], len(domains)
    shape = common_shape(domains, at_least=(pset.H, pset.W))
    if shape != (pset.H, pset.W):
        bigger = pset.resized(*shape)
        pool, pset = transfer_pool(pool, pset.names, bigger), bigger
    world = make_world(pool_major(domains, P), env_config or EnvConfig(), device, shape=shape)
    stats: dict = {}
    state, traj = rollout_pool(world, pset, pool.to(world.device), fusion, record=record, stats=stats, guard=guard)
    res = domain_results(world, state)
    for r, n, f in zip(res, stats["deviations"].tolist(), stats["fallbacks"].tolist()):
        r["deviations"] = int(n)
        r["fallbacks"] = int(f)
    for key in ("left_pi_L", "left_for"):
        if key in stats:
            for r, v in zip(res, stats[key].tolist()):
                r[key] = v
    out = []
    for p in range(P):
        r = res[p * D : (p + 1) * D]
        rate = sum(x["deviations"] for x in r) / max(1, sum(x["length"] for x in r))
        out.append({"summary": summarize(r), "domains": r, "deviation_rate": rate})
        if record:
            out[-1]["trajectory"] = traj[:, p * D : (p + 1) * D]
    return out

