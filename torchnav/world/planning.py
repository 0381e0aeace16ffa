"""Distances on memory maps and the naive freespace planner ``pi_0`` (docs/model.md, sections 2-3).

A :class:`MemoryField` keeps, for every robot of a batch, the exact state distance to the goal on its
memory map with unknown cells taken as free (``unknown="free"``: the lower bound ``L`` that drives the
naive planner and the classical potential) or as occupied (``unknown="occupied"``: the upper bound
``U``; the goal cell always counts as free). Under "free" a newly seen obstacle can only raise
distances and a newly seen free cell changes nothing; under "occupied" a newly seen free cell can only
lower them. The field is repaired incrementally from each :class:`~torchnav.world.env.Seen` record by the
compiled kernels in :mod:`torchnav.world.kernels`, so it is always exact, at every step, for every robot.

The field lives on the CPU (numpy shares the torch tensor's memory); with a CUDA world the few
``[B, V]`` masks of each step are copied to the host and the results back.
"""

from __future__ import annotations

import numba
import numpy as np
import torch

from torchnav.errors import ConfigError
from torchnav.world import kernels
from torchnav.world.env import Seen, State, World, reset, step
from torchnav.world.headings import heading_steps, left_of, right_of

INF = int(kernels.INF)


# A numba thread launch costs about 0.35 ms on this project's 2-core machine, more than the repairs of
# a small batch: with at most this many robots with new cells the field is repaired on one thread
# (measured: 35% less wall time for the 60-robot paper training, 15% for a 120-robot evaluation,
# and parallel wins again at about 1,000 robots)
SERIAL_MAX = 128


def _chunks(B: int) -> int:
    return max(1, min(B, 4 * numba.get_num_threads()))


class MemoryField:
    """Exact state distances on ``B`` memory maps, repaired incrementally as the robots see.

    Attributes:
        occ: ``[B, H, W] uint8`` (numpy) the map the field is computed on (memory with unknown as
            ``unknown``).
        dist: ``[B, H, W, 4] int32`` (numpy) the distances; :attr:`dist_t` is the same memory as a tensor.
        revalued: ``[B] int64`` states re-valued by the last update (a cost counter).
    """

    def __init__(self, world: World, state: State, unknown: str = "free"):
        if unknown not in ("free", "occupied"):
            raise ValueError(f"unknown must be 'free' or 'occupied', got {unknown!r}")
        self.world = world
        self.unknown = unknown
        self.occ = self._occupancy(state.memory, world.goal)
        # the padding and the true obstacles are never free; for "occupied" everything unknown is blocked
        self.dist = np.empty(self.occ.shape + (4,), dtype=np.int32)
        kernels.bfs_batch(self.occ, world.goal.cpu().numpy().astype(np.int64), self.dist)
        self.dist_t = torch.from_numpy(self.dist)
        B = self.occ.shape[0]
        self.revalued = np.zeros(B, dtype=np.int64)
        self._scratch = kernels.make_scratch(_chunks(B), *self.occ.shape[1:])

    def _occupancy(self, memory: torch.Tensor, goal: torch.Tensor) -> np.ndarray:
        """``[B', H, W] uint8`` the map the field is computed on, from ``memory [B', H, W]`` and
        ``goal [B', 2]`` (the goal cell always counts as free)."""
        mem = memory.detach().cpu().numpy()
        occ = (mem == 1) if self.unknown == "free" else (mem != -1)
        g = goal.cpu().numpy()
        occ[np.arange(occ.shape[0]), g[:, 0], g[:, 1]] = False
        return np.ascontiguousarray(occ.astype(np.uint8))

    def reset_rows(self, state: State, rows: torch.Tensor) -> None:
        """Recompute the field from scratch for the robots ``rows [k] int64`` (their episodes just
        restarted, e.g. in a vector environment's autoreset); ``state`` and ``self.world`` must already
        hold their new domains and first observations."""
        r = rows.detach().cpu().numpy().astype(np.int64)
        if len(r) == 0:
            return
        goal = self.world.goal[rows.to(self.world.device)]
        occ = self._occupancy(state.memory[rows.to(state.memory.device)], goal)
        dist = np.empty(occ.shape + (4,), dtype=np.int32)
        kernels.bfs_batch(occ, goal.cpu().numpy().astype(np.int64), dist)
        self.occ[r] = occ
        self.dist[r] = dist

    def update(self, seen: Seen) -> None:
        """Repair the field after an observation (``seen`` from :func:`torchnav.world.env.step`)."""
        if self.unknown == "free":
            mask, value = seen.new_occupied, 1
        else:
            mask, value = seen.new_free, 0
        cells = seen.cells.detach().cpu().numpy()
        m = mask.detach().cpu().numpy()
        busy = int(m.any(1).sum())  # robots with new cells: only they have work
        fn = kernels.update_batch if busy > SERIAL_MAX else kernels.update_batch_serial
        self.revalued = fn(self.occ, self.dist, cells, m, value, *self._scratch)

    def at(self, pos: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
        """``[B] int64`` distance of each robot's state ``(pos [B, 2], heading [B])``, on ``pos.device``."""
        p = pos.detach().cpu()
        h = heading.detach().cpu()
        b = torch.arange(p.shape[0])
        return self.dist_t[b, p[:, 0], p[:, 1], h].to(torch.int64).to(pos.device)

    def naive_actions(self, state: State) -> torch.Tensor:
        """``[B] int64`` first action of a shortest plan on this field (ties forward, left, right).

        Four gathers on the CPU field (cheaper than a parallel kernel launch at any batch size).
        """
        pos = state.pos.detach().cpu()
        h = state.heading.detach().cpu()
        B = pos.shape[0]
        H, W = self.occ.shape[1:]
        b = torch.arange(B)
        DR, DC = heading_steps(h.device)  # the fields live on the CPU
        dr, dc = DR[h], DC[h]
        fr, fc = pos[:, 0] + dr, pos[:, 1] + dc
        inb = (fr >= 0) & (fr < H) & (fc >= 0) & (fc < W)
        frc, fcc = fr.clamp(0, H - 1), fc.clamp(0, W - 1)
        occ_t = torch.from_numpy(self.occ)
        free = inb & (occ_t[b, frc, fcc] == 0)
        d = self.dist_t
        here = d[b, pos[:, 0], pos[:, 1]]  # [B, 4]
        fwd = torch.where(free, d[b, frc, fcc, h], here[b, h])
        left = here[b, left_of(h)]
        right = here[b, right_of(h)]
        cand = torch.stack([fwd, left, right], dim=1)
        return cand.argmin(dim=1).to(torch.int64).to(state.pos.device)  # first minimum: F, L, R


def naive_rollout(world: World, record: bool = False, engine: str = "fused"):
    """Run ``pi_0`` on every robot of ``world`` until all are done.

    Returns ``(state, trajectory)``; ``trajectory`` is ``[T + 1, B, 3] int64`` rows of
    ``(row, col, heading)`` (frozen after a robot is done) when ``record``, else None.

    ``engine="fused"`` (default) runs each robot's whole episode in one compiled loop
    (:func:`torchnav.world.kernels.naive_episodes`, lazy repair, robots in parallel); ``engine="step"`` drives
    the batched :func:`~torchnav.world.env.step` with an always-exact :class:`MemoryField`. Both take the
    same actions (tested); the fused engine is several times faster, the step engine is the one the
    policies use.
    """
    if engine == "fused":
        return _naive_fused(world, record)
    if engine != "step":
        raise ValueError(f"engine must be 'fused' or 'step', got {engine!r}")
    state, seen = reset(world)
    field = MemoryField(world, state, "free")
    traj = [torch.cat([state.pos, state.heading[:, None]], dim=1)] if record else None
    while not bool(state.done.all()):
        a = field.naive_actions(state)
        state, seen = step(world, state, a)
        field.update(seen)
        if record:
            traj.append(torch.cat([state.pos, state.heading[:, None]], dim=1))
    return state, (torch.stack(traj) if record else None)


def cautious_rollout(world: World, unknown_cost: float = 2.0, record: bool = False, stats: dict | None = None):
    """Run the *cautious* planner on every robot of ``world``: like pi_0 it takes the first action of a
    cheapest path on the memory map, but entering an unknown cell costs ``unknown_cost`` (a known
    free cell and a turn cost 1). ``unknown_cost = 1`` is pi_0 exactly (tested); larger values prefer
    routes through cells already seen free. Not in the paper: a baseline beyond it (see the README).

    It replans from scratch at every step (a Dijkstra per robot and step, robots in parallel:
    :func:`torchnav.world.kernels.cautious_actions`), about 2 ms per robot-step on a 100 x 100 map, so it is
    an evaluation tool, not a hot-loop one. Returns ``(state, trajectory [T + 1, B, 3] or None)`` like
    :func:`naive_rollout`. ``stats`` (a dict, optional) receives ``"deviations" [B] int64``: each robot's
    steps on which the cautious action differed from pi_0's on the same memory (as for a gene pool).
    """
    if (isinstance(unknown_cost, bool) or not isinstance(unknown_cost, (int, float))
            or not 0 < unknown_cost < float("inf")):
        raise ConfigError("unknown_cost", f"must be a finite number > 0, got {unknown_cost!r}")
    state, _ = reset(world)
    goals = world.goal.cpu().numpy().astype(np.int64)
    out = np.zeros(world.batch_size, dtype=np.int64)
    traj = [torch.cat([state.pos, state.heading[:, None]], dim=1)] if record else None
    lower = MemoryField(world, state, "free") if stats is not None else None
    dev = torch.zeros(world.batch_size, dtype=torch.int64, device=world.device)
    while not bool(state.done.all()):
        out[:] = 0
        kernels.cautious_actions(np.ascontiguousarray(state.memory.cpu().numpy()), state.pos.cpu().numpy(),
                                 state.heading.cpu().numpy(), goals, (~state.done).cpu().numpy(), float(unknown_cost), out)
        a = torch.from_numpy(out.copy()).to(state.pos.device)
        if lower is not None:
            dev += ((a != lower.naive_actions(state).to(a.device)) & ~state.done.to(a.device)).to(dev.device)
        state, seen = step(world, state, a)
        if lower is not None:
            lower.update(seen)
        if record:
            traj.append(torch.cat([state.pos, state.heading[:, None]], dim=1))
    if stats is not None:
        stats["deviations"] = dev
    return state, (torch.stack(traj) if record else None)


def _naive_fused(world: World, record: bool):
    occ = np.ascontiguousarray(world.occupied.cpu().numpy().astype(np.uint8))
    B, H, W = occ.shape
    cap = world.cap.cpu().numpy().astype(np.int64)
    T = int(cap.max()) + 1 if record else 0
    traj = np.zeros((B, T, 3), dtype=np.int32)
    mem = np.ascontiguousarray(world.initial_memory().cpu().numpy())  # padding known occupied
    steps, success, final = kernels.naive_episodes(
        occ, world.goal.cpu().numpy().astype(np.int64), world.start.cpu().numpy().astype(np.int64),
        world.start_heading.cpu().numpy().astype(np.int64), cap, world.offsets.cpu().numpy().astype(np.int64),
        mem, _chunks(B), traj,
    )
    dev = world.device
    out = None
    if record:
        L = int(steps.max()) + 1
        # freeze each robot's last state after its episode ends
        idx = np.minimum(np.arange(L)[None, :], steps[:, None])  # [B, L]
        traj = np.take_along_axis(traj[:, :L], idx[..., None], axis=1)
        out = torch.from_numpy(traj.transpose(1, 0, 2).astype(np.int64)).to(dev)
    final_t = torch.from_numpy(final).to(dev)
    pos, heading = final_t[:, :2].contiguous(), final_t[:, 2].contiguous()
    state = State(
        pos=pos,
        heading=heading,
        memory=torch.from_numpy(mem).to(dev),
        steps=torch.from_numpy(steps).to(dev),
        done=torch.ones(B, dtype=torch.bool, device=dev),
        success=torch.from_numpy(success).to(dev),
    )
    return state, out


def follow_field(occupied: np.ndarray, dist: np.ndarray, start, heading: int, goal, max_steps: int) -> np.ndarray:
    """Greedy walk down a fixed distance field: ``[T, 3] int64`` states ``(row, col, heading)``.

    On the true map and its exact field (``world.true_dist[b]``) this is a shortest path ``p*`` with the
    naive tie-break. ``occupied [H, W] bool``, ``dist [H, W, 4] int32``.
    """
    occ = np.ascontiguousarray(occupied, dtype=np.uint8)
    r, c, h = int(start[0]), int(start[1]), int(heading)
    out = [(r, c, h)]
    for _ in range(max_steps):
        if (r, c) == tuple(goal):
            break
        r, c, h = (int(x) for x in kernels.apply_action(occ, r, c, h, kernels.naive_action(occ, dist, r, c, h)))
        out.append((r, c, h))
    return np.array(out, dtype=np.int64)


def shortest_path(world: World, b: int) -> np.ndarray:
    """``[|p*| + 1, 3]`` a shortest path of robot ``b`` on its true map (see :func:`follow_field`)."""
    return follow_field(
        world.occupied[b].cpu().numpy(),
        world.true_dist[b].cpu().numpy(),
        world.start[b].tolist(),
        int(world.start_heading[b]),
        world.goal[b].tolist(),
        int(world.pstar[b]),
    )
