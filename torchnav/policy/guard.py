"""The loop guard: a fixed policy that never traps the robot (docs/model.md, section 5b).

A frozen pool is a deterministic function of the robot's state ``(row, col, heading)`` and memory, so
a robot back at a state whose memory has not changed since it was there will go round the same cycle
until the step cap. :class:`LoopGuard` makes that impossible: at such a repeated state the pool's
action is replaced by pi_0's (:meth:`LoopGuard.apply`): that makes it part of the evaluated policy. The
covering learner's episodes (:mod:`torchnav.learn.episode`) use the same guard's :meth:`~LoopGuard.check`
to end such an episode as a failure instead (it is the length test's signal).

Why it is complete. Take a robot after its last memory change, at step ``t0`` (its memory, and with
it the lower-bound field ``L``, is fixed from there on; a change clears the visited set, so the argument
restarts at each change). Every later step is of one of two kinds:

* at a state not visited since ``t0``: the pool acts, and the state is marked. Call their number
  ``a``; they are at distinct states, so ``a <= 4 F`` (``F``: the free cells of the robot's own map);
* at a visited state: pi_0 acts (``b`` such steps). Every cell next to the robot is in its vision
  (radius ``r >= 1``, as in every shipped config), so pi_0's step is the one it planned on ``L`` and
  lowers ``L`` by exactly one.

``L`` is 0 on the goal cell. A pool step raises it by at most 1 on a turn (one turn back), by 0 on a
blocked forward and by at most 3 on a forward move from ``(p, h)``: from the cell ahead, two turns and
a step back (3 actions) reach ``(p, -h)``, and ``L(p, -h) <= L(p, h)`` unless forward was the best move
from ``(p, h)`` (then ``L`` fell by 1). Summing the changes up to the goal gives
``b <= L(s_t0) + 3 a``, so the robot is at the goal after at most

    ``t0 + L(s_t0) + 4 a  <=  t0 + L(s_t0) + 16 F``

steps. ``L(s_t0)`` is finite wherever the goal is reachable on the true map (``L`` is a lower bound of
the true distance), which is where pi_0 arrives. The same count bounds every stretch between two
memory changes (``b <= L(s_start) + 3 a`` on that stretch's field), and each change reveals at least
one of the ``U`` cells unknown after the first view, so a whole guarded episode lasts at most
``(1 + U) (L_max + 16 F)`` steps (``L_max``: the largest finite true distance): it ends at the goal
wherever pi_0's does, unless the step cap comes first. (The per-stretch bound is what the tests check
step by step; a pool that keeps revealing cells can still use up the cap.) A pool equal to pi_0 never
repeats a state with unchanged memory (``L`` falls at every step), so the guard never changes pi_0
(tested).
"""

from __future__ import annotations

import torch

__all__ = ["LoopGuard"]


class LoopGuard:
    """For ``B`` robots on ``H x W`` maps, the states each has been in since its memory last changed.

    Attributes:
        visited: ``[B, H, W, 4] bool`` (read-only, computed) state ``(row, col, heading)`` of robot ``b``
            was visited (and decided) since robot ``b``'s memory last changed.

    Use per step: :meth:`apply` (before the world steps; it marks the current state) and :meth:`update`
    with the step's :class:`~torchnav.world.env.Seen` record (after it). :meth:`check` and :meth:`mark`
    are the two halves of :meth:`apply`, for a caller that may decide twice in one state.

    Stored as stamps, so that forgetting costs ``O(B)``, not ``O(B H W)``: robot ``b``'s memory has a
    version ``[B] int32`` that a change of its memory raises by one, a visit writes the version into the
    state's stamp ``[B, H, W, 4] int32``, and a state counts as visited when its stamp equals the
    robot's version (versions only grow, so a stale stamp never matches again).
    """

    def __init__(self, B: int, H: int, W: int, device="cpu"):
        self._stamp = torch.zeros(B, H, W, 4, dtype=torch.int32, device=device)
        self._version = torch.ones(B, dtype=torch.int32, device=self._stamp.device)
        self._robots = torch.arange(B, device=self._stamp.device)

    @property
    def device(self) -> torch.device:
        return self._stamp.device

    @property
    def visited(self) -> torch.Tensor:
        """``[B, H, W, 4] bool`` the states visited since each robot's memory last changed (a new tensor)."""
        return self._stamp == self._version[:, None, None, None]

    def reset(self) -> None:
        """Forget every robot's visits (new episodes)."""
        self._stamp.zero_()
        self._version.fill_(1)

    def reset_rows(self, rows: torch.Tensor) -> None:
        """Forget the visits of the robots ``rows [k] int64`` (or ``[B] bool``): their episodes restarted."""
        self._version[rows.to(self.device)] += 1

    def _index(self, state):
        pos = state.pos.to(self.device)
        return self._robots, pos[:, 0], pos[:, 1], state.heading.to(self.device)

    def check(self, state) -> torch.Tensor:
        """``[B] bool`` the running robots (not ``state.done``) whose current state is already visited."""
        return (self._stamp[self._index(state)] == self._version) & ~state.done.to(self.device)

    def mark(self, state) -> None:
        """Mark every robot's current state as visited."""
        self._stamp[self._index(state)] = self._version

    def apply(self, state, actions: torch.Tensor, naive: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(actions [B], fell_back [B] bool)``: ``actions [B]`` with pi_0's action ``naive [B]`` where the
        robot's current state is already visited (``fell_back``, running robots only: the guard decided,
        whether or not pi_0's action differed from the pool's); then the current states are marked."""
        fell_back = self.check(state).to(actions.device)
        out = torch.where(fell_back, naive.to(device=actions.device, dtype=actions.dtype), actions)
        self.mark(state)
        return out, fell_back

    def update(self, seen) -> None:
        """After a step: robots whose observation revealed a cell (``seen.new_occupied | seen.new_free``
        over ``V``, ``[B, V] bool``) have a new memory, so their visits are forgotten."""
        changed = (seen.new_occupied | seen.new_free).any(-1).to(self.device)
        self._version += changed.to(torch.int32)
