"""The learned planner ``pi_L``: Dial's search on a memory map priced by an occupancy map (docs/model.md, 4b).

:class:`PriorPlanner` is a sibling of ``pi_0`` (:mod:`torchnav.world.planning`): like ``pi_0`` it takes
the first action of a cheapest path to the goal on the memory map, but entering an unknown cell costs
``1 + lam * q`` instead of 1 (known free cells and turns cost 1, known obstacles cannot be entered),
``q [B, H, W]`` the predicted occupancy of an *occupancy model*: any object with
``occupancy(memory [b, H, W] int8, goal [b, 2], size [b, 2]) -> q [b, H, W] float32`` (the learned
one is :class:`torchnav.policy.occupancy.OccupancyPrior`). Every unknown cell keeps a finite cost,
so a path exists on the memory map wherever ``pi_0`` has one; with the policy's loop guard
(:mod:`torchnav.policy.guard`) the robot arrives wherever ``pi_0`` does (tested on edited floors).
``lam = 0`` is ``pi_0`` exactly (tested). With ``trust="skill"`` the planner prices with ``lam`` times its
trust in the prior, from the prior's Brier skill on the cells the robot has revealed so far (0 where it
predicts them no better than the robot's own obstacle rate: the planner is then ``pi_0``).

Costs are integers in units of 1/:data:`~torchnav.world.kernels.UNIT` (``q`` rounded to that grid)
so that the search is Dial's bucket queue (:func:`torchnav.world.kernels.weighted_actions`). The
model runs every ``refresh`` steps (default 8; the memory changes by a few cells per step); the
search runs every step on the current memory. The planner alone on a world is
:func:`torchnav.policy.rollout.prior_rollout` (it needs the policy's loop guard).

Shapes: ``memory [B, H, W] int8`` (``-1 free / 0 unknown / +1 occupied``), ``goal [B, 2] int64``,
``size [B, 2] int64`` (each domain's own rows and columns; the padding beyond is known occupied).
Tested in ``tests/world/test_dial.py`` (the planner, its twins and its trust) and
``tests/policy/test_prior.py`` (with the learned network, alone and as a predicate family).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import torch

from torchnav.errors import ConfigError
from torchnav.world import kernels

__all__ = ["FULL_SKILL", "PLANNER_SETTINGS", "PRICES", "SKILL_RANGE", "PriorPlanner", "PriorView", "TRUSTS", "Twins",
           "check_planner", "planner_settings"]


@dataclass(frozen=True)
class PriorView:
    """What the learned planner offers a policy at one step: ``action [B] int64`` (``pi_L``'s action,
    0 forward, 1 left, 2 right) and ``q [B, H, W] float32`` (the prior's occupancy map, exact on
    known cells, as of the last refresh). A :class:`~torchnav.world.portfolio.Portfolio`'s view adds
    ``plans [B, P] int64`` (each plan's action), ``last [B] int64`` (the action that led here, -1 at the
    start) and ``off [B, 1 + P] bool`` (that action was not ``pi_L``'s, then each plan's, at the state
    before); a plain planner's leaves them None."""

    action: torch.Tensor
    q: torch.Tensor
    plans: torch.Tensor | None = None
    last: torch.Tensor | None = None
    off: torch.Tensor | None = None

    def take(self, idx) -> "PriorView":
        """The view of the robots ``idx`` (an int, a slice, or ``[B'] int64 / bool`` on any device)."""
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)
        if isinstance(idx, torch.Tensor):
            idx = idx.to(self.action.device)
        pick = lambda t: None if t is None else t[idx]  # noqa: E731
        return PriorView(action=self.action[idx], q=self.q[idx], plans=pick(self.plans), last=pick(self.last),
                         off=pick(self.off))


#: how the planner prices an unknown cell from ``q``: ``"absolute"`` ``1 + lam * q``; ``"excess"``
#: ``1 + lam * max(0, q - qbar)``, ``qbar`` the mean ``q`` over the robot's unknown cells (only cells the
#: prior finds more likely walls than the rest of the unknown space cost more: on a kind of map it has
#: not learned, where its ``q`` is flat, the planner stays near ``pi_0``)
PRICES = ("absolute", "excess")

#: how far the planner trusts its prior: ``"always"`` prices with ``lam`` as given; ``"skill"`` with
#: ``lam * trust``, ``trust`` in [0, 1] the prior's skill on what the robot has seen so far
#: (:meth:`PriorPlanner.skill`): on a floor whose layout the prior predicts worse than the robot's own
#: occupancy rate would, the planner becomes ``pi_0``
TRUSTS = ("always", "skill")

#: the skill (``1 - Brier(q) / Brier(base rate)`` over the revealed cells) at which ``"skill"`` trust is
#: full by default; below it the trust falls linearly to 0 at skill 0 (the default ``skill_range``)
FULL_SKILL = 0.05

#: the default ``skill_range``: trust 0 at or below the first skill, 1 at or above the second, linear between
SKILL_RANGE = (0.0, FULL_SKILL)


#: the planner's settings: the keyword arguments of :class:`PriorPlanner` after ``share`` (and of
#: :func:`check_planner`, :func:`torchnav.policy.planner.prior_rollout`)
PLANNER_SETTINGS = ("lam", "refresh", "price", "trust", "skill_range", "skill_cells")


def planner_settings(source) -> dict:
    """``{name: source.name}`` for each of :data:`PLANNER_SETTINGS` (a ``[prior]`` config, a ``prior``
    family, anything that carries them)."""
    return {k: getattr(source, k) for k in PLANNER_SETTINGS}


def check_planner(lam, refresh, price="absolute", trust="always", skill_range=SKILL_RANGE, skill_cells=0.0):
    if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not 0 <= lam < 1e6:
        raise ConfigError("prior.lam", f"must be a number >= 0, got {lam!r}")
    if price not in PRICES:
        raise ConfigError("prior.price", f"must be one of {list(PRICES)}, got {price!r}")
    if trust not in TRUSTS:
        raise ConfigError("prior.trust", f"must be one of {list(TRUSTS)}, got {trust!r}")
    if isinstance(refresh, bool) or not isinstance(refresh, int) or refresh < 1:
        raise ConfigError("prior.refresh", f"must be an integer >= 1, got {refresh!r}")
    lo_hi = tuple(skill_range)
    if len(lo_hi) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in lo_hi) \
            or not -1e6 < lo_hi[0] < lo_hi[1] <= 1:
        raise ConfigError("prior.skill_range", f"must be two skills [lo, hi] with lo < hi <= 1, got {list(lo_hi)!r}")
    if isinstance(skill_cells, bool) or not isinstance(skill_cells, (int, float)) or not 0 <= skill_cells < 1e9:
        raise ConfigError("prior.skill_cells", f"must be a number of cells in [0, 1e9), got {skill_cells!r}")


class Twins:
    """Robots of one world that are in the same situation: on the same floor (the same map, start,
    start heading, goal and extent) and, so far, in the same states. Such robots have the same memory
    (it is a function of the floor and the states visited), so the learned planner computes for one of
    them (the group's *representative*, its lowest robot index) and copies to the others. A batch that
    runs several pools on the same floors (pool-major) starts with one group per floor; a group splits
    where its robots' states part (:meth:`update`) and never merges again.

    ``rep [B] int64`` each robot's representative (``rep[b] == b`` for a representative); with
    ``share=False`` every robot is its own."""

    def __init__(self, world, share: bool = True):
        self.rep = np.arange(world.batch_size, dtype=np.int64)
        if not share:
            return
        occ = world.occupied.cpu().numpy()
        meta = torch.cat([world.start, world.start_heading[:, None], world.goal, world.size], 1).cpu().numpy()
        first: dict[bytes, int] = {}
        for b in range(world.batch_size):
            self.rep[b] = first.setdefault(occ[b].tobytes() + meta[b].astype(np.int64).tobytes(), b)

    def update(self, state) -> None:
        """Split the groups whose robots are no longer in one state (position, heading, done)."""
        key = np.concatenate([state.pos.cpu().numpy(), state.heading.cpu().numpy()[:, None],
                              state.done.cpu().numpy()[:, None].astype(np.int64)], 1)
        moved = (key != key[self.rep]).any(1)
        if not moved.any():
            return
        rows = np.flatnonzero(moved)  # regrouped by (old group, state); the new representative is the lowest
        first: dict[tuple, int] = {}
        for b in rows:
            self.rep[b] = first.setdefault((int(self.rep[b]), *key[b].tolist()), b)

    @property
    def is_rep(self) -> np.ndarray:
        return self.rep == np.arange(len(self.rep))


class PriorPlanner:
    """The learned planner ``pi_L`` for ``B`` robots of one world, step by step (see the module doc).

    Call :meth:`view` once per step, before the world steps: it refreshes ``q`` when due (every
    ``refresh`` calls, the first included) and plans on the current memory. Robots in the same
    situation (:class:`Twins`: the same floor and, so far, the same states, as the pools of a batch are
    until their policies part) are computed once; the results are the same as computing each
    (``share=False`` computes each robot: tested equal).

    ``trust="skill"`` scales ``lam`` per robot by how well the prior has predicted the cells the robot
    has revealed so far (:meth:`skill`, updated at each refresh; ``trust [B] float32`` the factor in
    use): 0 at or below ``skill_range[0]``, 1 at or above ``skill_range[1]``, linear between (default
    :data:`SKILL_RANGE`, 0 and :data:`FULL_SKILL`). Only the robot's memory and the planner's own past ``q`` enter it.
    ``skill_cells`` (default 0) makes the prior earn that trust on the robot's own floor: after ``n``
    scored cells the trust reads the skill times ``n / (n + skill_cells)`` (a skill of 0 on
    ``skill_cells`` cells of evidence before the robot's own), so it starts at the ramp's value at skill
    0 (0 for a ramp that starts above 0) instead of full; with 0 the trust is full until the first cells
    are scored.

    ``model``: the occupancy model (see the module doc), run in batches of the live robots'
    representatives every ``refresh`` steps.
    """

    def __init__(self, model, world, lam: float = 10.0, refresh: int = 8, price: str = "absolute",
                 share: bool = True, trust: str = "always", skill_range: tuple[float, float] = SKILL_RANGE,
                 skill_cells: float = 0.0):
        check_planner(lam, refresh, price, trust, skill_range, skill_cells)
        self.skill_range = (float(skill_range[0]), float(skill_range[1]))
        self.skill_cells = float(skill_cells)
        self.model, self.world, self.lam, self.refresh, self.price = model, world, float(lam), int(refresh), price
        self.trust_mode = trust
        self.goals = np.ascontiguousarray(world.goal.cpu().numpy().astype(np.int64))
        self.t = 0
        self.q = None
        self._cost = None
        self._chunks = max(1, min(world.batch_size, 4 * numba.get_num_threads()))
        self.share = share
        self.twins = Twins(world, share)

    def reset(self) -> None:
        self.t = 0
        self.q = None
        self._last = None
        self.twins = Twins(self.world, self.share)

    @property
    def trust(self) -> torch.Tensor:
        """``[B] float32`` the factor on ``lam`` in use for each robot (all 1 with ``trust="always"``)."""
        B, dev = self.world.batch_size, self.world.device
        if self.trust_mode == "always" or self.q is None:
            return torch.ones(B, dtype=torch.float32, device=dev)
        return self._trust

    def skill(self) -> torch.Tensor:
        """``[B] float32`` the prior's Brier skill so far: ``1 - S_q / S_0`` over the cells revealed
        since the planner's first refresh, each scored at the refresh after it was revealed against the
        ``q`` of the refresh before (``S_q``, the sum of ``(q - y)^2`` with ``y = 1`` for an obstacle)
        and against the robot's own obstacle rate over its known cells at that refresh (``S_0``). NaN
        where nothing has been revealed yet."""
        if self.q is None or self.trust_mode == "always":
            raise RuntimeError("the skill is kept with trust='skill', from the first view on")
        return torch.where(self._s0 > 0, 1 - self._sq / self._s0.clamp(min=1e-12),
                           torch.full_like(self._s0, float("nan"))).to(torch.float32)

    def _score(self, mem) -> None:
        """Add the cells revealed since the last refresh to the skill's sums (``mem [B, H, W]``, the
        memory now) and set the trust from them. Computed for each group's representative (finished or
        not: a robot that arrived since the last refresh still has its last cells scored) and copied to
        its twins, whose memory and ``q`` are the representative's."""
        B, dev = mem.shape[0], mem.device
        first = self._seen is None
        lo, hi = self.skill_range
        unscored = min(max(-lo / (hi - lo), 0.0), 1.0) if self.skill_cells > 0 else 1.0  # the trust before evidence
        if first:
            self._sq = torch.zeros(B, dtype=torch.float64, device=dev)
            self._s0 = torch.zeros_like(self._sq)
            self._n = torch.zeros_like(self._sq)
            self._trust = torch.full((B,), unscored, dtype=torch.float32, device=dev)
            self._rate = torch.zeros(B, dtype=torch.float32, device=dev)
        reps = torch.from_numpy(self.twins.is_rep).to(dev)
        rows = reps.nonzero()[:, 0]
        m, inside = mem[rows], self._inside[rows]
        if not first:
            new = (self._seen[rows] == 0) & (m != 0) & inside
            y = (m > 0).to(torch.float32)
            sq = self._sq[rows] + ((self.q[rows] - y) ** 2 * new).sum((1, 2), dtype=torch.float64)
            s0 = self._s0[rows] + ((self._rate[rows, None, None] - y) ** 2 * new).sum((1, 2), dtype=torch.float64)
            n = self._n[rows] + new.sum((1, 2), dtype=torch.float64)
            skill = (1 - sq / s0.clamp(min=1e-12)) * (n / (n + self.skill_cells)).clamp(min=0)
            trust = torch.where(s0 > 0, ((skill - lo) / (hi - lo)).clamp(0, 1), unscored).to(torch.float32)
            self._sq[rows], self._s0[rows], self._n[rows], self._trust[rows] = sq, s0, n, trust
        known = (m != 0) & inside
        self._rate[rows] = ((m > 0) & inside).sum((1, 2)) / known.sum((1, 2)).clamp(min=1)
        others = (~reps).nonzero()[:, 0]
        if len(others):
            of = torch.from_numpy(self.twins.rep).to(dev)[others]
            for t in (self._sq, self._s0, self._n, self._trust, self._rate):
                t[others] = t[of]
        self._seen = mem.clone()

    def _refresh(self, state) -> None:
        """Re-run the network for the robots still going (a finished robot keeps its last ``q``)."""
        alive = ~state.done
        reps = torch.from_numpy(self.twins.is_rep).to(alive.device)
        live = (alive & reps).nonzero()[:, 0]  # computed; the twins copy (below)
        if self.trust_mode == "skill":
            if self.q is None:
                self._seen, self._inside = None, ~self.world.outside()
            self._score(state.memory)  # with the q of the last refresh, before it is replaced
        if self.q is None:
            self.q = torch.zeros(state.memory.shape, dtype=torch.float32, device=state.memory.device)
            self._cost = np.empty(tuple(state.memory.shape), dtype=np.int32)
            self._maxc = np.full(state.memory.shape[0], kernels.UNIT, dtype=np.int32)
        if len(live):
            w = self.world
            mem = state.memory[live]
            q = self.model.occupancy(mem, w.goal[live], w.size[live])
            self.q = self.q.index_copy(0, live, q)
            u = kernels.UNIT
            price = q
            if self.price == "excess":
                unk = mem == 0
                qbar = (q * unk).sum((1, 2)) / unk.sum((1, 2)).clamp(min=1)
                price = (q - qbar[:, None, None]).clamp(min=0)
            if self.trust_mode == "skill":
                price = self._trust[live, None, None] * price
            cost = (u + torch.round(u * self.lam * price)).to(torch.int32).cpu().numpy()
            rows = live.cpu().numpy()
            self._cost[rows] = cost
            self._maxc[rows] = cost.reshape(len(rows), -1).max(1)
        twins = (alive & ~reps).nonzero()[:, 0]
        if len(twins):
            of = torch.from_numpy(self.twins.rep).to(twins.device)[twins]
            self.q = self.q.index_copy(0, twins, self.q[of])
            t, o = twins.cpu().numpy(), of.cpu().numpy()
            self._cost[t] = self._cost[o]
            self._maxc[t] = self._maxc[o]

    def view(self, state) -> PriorView:
        """The planner's actions and ``q`` for ``state`` (a :class:`~torchnav.world.env.State`); asked
        again for the same state object, the same view (the step counter moves once per state)."""
        hit = getattr(self, "_last", None)
        if hit is not None and hit[0] is state:
            return hit[1]
        self.twins.update(state)
        if self.q is None or self.t % self.refresh == 0:
            self._refresh(state)
        self.t += 1
        out = np.zeros(self.world.batch_size, dtype=np.int64)
        alive = (~state.done).cpu().numpy()
        reps = self.twins.is_rep
        kernels.weighted_actions(np.ascontiguousarray(state.memory.cpu().numpy()), self._cost, self._maxc,
                                 np.ascontiguousarray(state.pos.cpu().numpy()), np.ascontiguousarray(state.heading.cpu().numpy()),
                                 self.goals, np.ascontiguousarray(alive & reps), self._chunks, out)
        twins = np.flatnonzero(alive & ~reps)
        out[twins] = out[self.twins.rep[twins]]
        view = PriorView(action=torch.from_numpy(out).to(state.pos.device), q=self.q)
        self._last = (state, view)
        return view
