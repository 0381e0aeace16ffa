"""The learned planner ``pi_L`` as a policy of its own: alone on every robot of a world, under the
policy's loop guard (docs/model.md, section 4b).

:func:`prior_rollout` drives the episodes of :class:`~torchnav.world.dial.PriorPlanner` (Dial's search
priced by an occupancy model, in :mod:`torchnav.world.dial`) as :func:`torchnav.policy.rollout.rollout_pool`
drives a gene pool's, with the same :class:`~torchnav.policy.guard.LoopGuard` and the same per-robot
statistics. The ``prior`` predicate family runs it with its own settings
(:meth:`torchnav.policy.predicates.Prior.rollout`). Tested in ``tests/policy/test_prior.py``.
"""

from __future__ import annotations

import torch

from torchnav.errors import ConfigError
from torchnav.policy.guard import LoopGuard
from torchnav.world.dial import SKILL_RANGE, PriorPlanner
from torchnav.world.env import World, reset, step
from torchnav.world.headings import action_between
from torchnav.world.planning import MemoryField

__all__ = ["prior_rollout", "recorded_actions"]


def recorded_actions(trajectory: torch.Tensor, steps: torch.Tensor) -> torch.Tensor:
    """``[B, T] int64``: the actions of recorded episodes (``trajectory [T + 1, B, 3]`` rows ``(row, col,
    heading)``, as :func:`prior_rollout` records them; ``steps [B]`` each episode's length), read from the
    headings (a turn changes it, a forward, blocked or not, does not); -1 from each episode's end on.
    ``forced=recorded_actions(...)`` replays the episodes."""
    a = action_between(trajectory[:-1, :, 2], trajectory[1:, :, 2])
    k = torch.arange(a.shape[0], device=a.device)[:, None]
    return torch.where(k < steps.to(a.device)[None, :], a, -1).T


def prior_rollout(world: World, model, lam: float = 10.0, refresh: int = 8, record: bool = False,
                  guard: bool = True, stats: dict | None = None, price: str = "absolute", trust: str = "always",
                  skill_range: tuple[float, float] = SKILL_RANGE, skill_cells: float = 0.0,
                  forced: torch.Tensor | None = None):
    """Run the learned planner alone on every robot of ``world`` until all are done, with the policy's
    loop guard (:class:`~torchnav.policy.guard.LoopGuard`; ``guard=False`` without: ``q`` changes at each
    refresh, so the plan can, rarely, send the robot back to a state it left with the same memory).

    ``model``: the occupancy model (:class:`~torchnav.policy.occupancy.OccupancyPrior`, or anything with
    its ``occupancy``); ``lam``, ``refresh``, ``price``, ``trust``, ``skill_range``, ``skill_cells``: the planner's settings
    (:class:`~torchnav.world.dial.PriorPlanner`; a ``prior`` family's are its ``planner_settings``).
    Returns ``(state, trajectory)`` like :func:`torchnav.world.planning.naive_rollout`:
    ``trajectory [T + 1, B, 3] int64`` rows ``(row, col, heading)`` when ``record``, else None.
    ``stats`` (a dict, optional) receives ``"deviations" [B]`` (steps where pi_L's action differed from
    pi_0's) and ``"fallbacks" [B]`` (steps where the guard took pi_0's), as for a gene pool, and
    ``"trust" [B]`` (the planner's factor on ``lam`` at the end, see :class:`~torchnav.world.dial.PriorPlanner`)
    and, with ``trust="skill"``, ``"skill" [B]`` (the prior's skill it came from, NaN where nothing was scored).

    ``forced [B, T0] int64`` (optional): at step ``k < T0`` robot ``b`` takes ``forced[b, k]`` instead of the
    guarded planner's action where it is 0, 1 or 2 (-1: the planner's); the planner still sees every
    state. A branch of an episode forked at step ``t`` with action ``a`` is its recorded actions up to
    ``t`` and then ``a``: the planner and the guard see the same states as in the episode, so the branch
    that takes the episode's own action is the episode (tested), and the others cost what ``a`` costs
    when pi_L drives on afterwards (``benchmarks/fork_headroom.py``).
    """
    if forced is not None and (not isinstance(forced, torch.Tensor) or forced.ndim != 2
                               or forced.shape[0] != world.batch_size or forced.is_floating_point()
                               or bool(((forced < -1) | (forced > 2)).any())):
        raise ConfigError("forced", f"must be a [B, T0] integer tensor of actions 0-2 or -1 with B = "
                          f"{world.batch_size}, got {getattr(forced, 'shape', type(forced).__name__)}")
    state, seen = reset(world)
    planner = PriorPlanner(model, world, lam, refresh, price, trust=trust, skill_range=skill_range,
                           skill_cells=skill_cells)
    lower = MemoryField(world, state, "free")
    lg = LoopGuard(*world.occupied.shape, world.device) if guard else None
    dev = torch.zeros(world.batch_size, dtype=torch.int64, device=world.device)
    fell = torch.zeros_like(dev)
    traj = [torch.cat([state.pos, state.heading[:, None]], dim=1)] if record else None
    k = 0
    while not bool(state.done.all()):
        naive = lower.naive_actions(state)
        a = planner.view(state).action
        if lg is not None:
            a, fb = lg.apply(state, a, naive)
        if forced is not None and k < forced.shape[1]:
            f = forced[:, k].to(a.device)
            a = torch.where(f >= 0, f, a)
            if lg is not None:
                fb = fb & (f < 0).to(fb.device)
        if lg is not None:
            fell += fb.to(fell.device)
        k += 1
        dev += ((a != naive) & ~state.done).to(dev.device)
        state, seen = step(world, state, a)
        lower.update(seen)
        if lg is not None:
            lg.update(seen)
        if record:
            traj.append(torch.cat([state.pos, state.heading[:, None]], dim=1))
    if stats is not None:
        stats["deviations"], stats["fallbacks"], stats["trust"] = dev, fell, planner.trust
        if trust == "skill":
            stats["skill"] = planner.skill()
    return state, (torch.stack(traj) if record else None)
