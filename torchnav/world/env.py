"""The batched, partially observable grid world (docs/model.md, sections 1-2).

Functional core: :func:`make_world` builds the static batch (true maps, goals, ``|p*|``, caps),
:func:`reset` and :func:`step` map a :class:`State` to the next one without writing into their
inputs, and each returns a :class:`Seen` record of what the robot's vision revealed (the planner's
incremental distance repair consumes it).

Every tensor lives on ``world.device``. Shapes use the package glossary (``B, H, W, V``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from torchnav.world import kernels
from torchnav.world.headings import ACTIONS, DC, DR, FORWARD, LEFT, RIGHT, heading_steps, left_of, right_of, turn
from torchnav.world.domain import Domain
from torchnav.errors import ConfigError, MapFormatError, check_fields, setting

VISIONS = ("paper", "disk")


@dataclass(frozen=True)
class EnvConfig:
    """Static world settings (the ``[env]`` table of a run file)."""

    radius: float = setting(5, gt=0, finite=True)
    """Vision radius ``r > 0`` (the paper's: 5)."""
    vision: str = setting("paper", choices=VISIONS)
    """``"paper"``: cells with ``dr^2 + dc^2 <= r`` (the paper's formula as written; 21 cells at r = 5);
    ``"disk"``: ``dr^2 + dc^2 <= r^2`` (81 cells at r = 5)."""
    cap_factor: float = setting(10.0, ge=1, finite=True, why="a cap below |p*| would fail every episode")
    """An episode fails after ``ceil(cap_factor * |p*|)`` actions (at least 1, so that the cap is never below
    ``|p*|`` and a failed episode, costed ``cap / |p*|``, never looks cheaper than the shortest path)."""

    def __post_init__(self):
        check_fields(self, "env.")


def vision_offsets(radius: float, vision: str = "paper") -> torch.Tensor:
    """``[V, 2] int64`` offsets ``(dr, dc)`` of the visible cells, in row-major order, ``(0, 0)`` included."""
    EnvConfig(radius=radius, vision=vision)  # validates
    bound = radius if vision == "paper" else radius * radius
    R = int(math.floor(math.sqrt(bound)))
    offs = [(dr, dc) for dr in range(-R, R + 1) for dc in range(-R, R + 1) if dr * dr + dc * dc <= bound]
    return torch.tensor(offs, dtype=torch.int64)


@dataclass(frozen=True)
class World:
    """The static part of a batch of ``B`` episodes (one domain per robot, padded to a common ``H x W``).

    A domain smaller than ``H x W`` is padded at the bottom/right. Every cell outside a domain's own
    grid behaves exactly like an off-grid cell: it is occupied in the true map and *known* occupied in
    the robot's memory from the start (:func:`reset`), so the planner fields, the predicates and the
    potentials see a wall where the map ends, as they do at the batch's own edge. A domain's results
    therefore never depend on the other domains of its batch (tested on every shipped map).

    Attributes:
        occupied: ``[B, H, W] bool`` true maps (padding is occupied).
        size: ``[B, 2] int64`` each domain's own ``(rows, cols)`` before padding.
        start: ``[B, 2] int64`` start ``(row, col)``; start_heading ``[B] int64``.
        goal: ``[B, 2] int64`` goal ``(row, col)``.
        true_dist: ``[B, H, W, 4] int32`` exact state distance to the goal on the true map (``kernels.INF``
            on obstacles); ``pstar = true_dist`` at the start state.
        pstar: ``[B] int64`` ``|p*|``, the fewest actions from the start state to the goal cell.
        cap: ``[B] int64`` step cap ``ceil(cap_factor * |p*|)``.
        offsets: ``[V, 2] int64`` the vision stencil.
        names: the domains' names.
        config: the :class:`EnvConfig`.
    """

    occupied: torch.Tensor
    size: torch.Tensor
    start: torch.Tensor
    start_heading: torch.Tensor
    goal: torch.Tensor
    true_dist: torch.Tensor
    pstar: torch.Tensor
    cap: torch.Tensor
    offsets: torch.Tensor
    names: tuple
    config: EnvConfig

    @property
    def device(self) -> torch.device:
        return self.occupied.device

    @property
    def batch_size(self) -> int:
        return self.occupied.shape[0]

    def outside(self) -> torch.Tensor:
        """``[B, H, W] bool``: the cells outside each domain's own grid (its padding)."""
        B, H, W = self.occupied.shape
        rows = torch.arange(H, device=self.device)[None, :, None] >= self.size[:, 0, None, None]
        cols = torch.arange(W, device=self.device)[None, None, :] >= self.size[:, 1, None, None]
        return rows | cols

    def initial_memory(self) -> torch.Tensor:
        """``[B, H, W] int8`` the memory before the first observation: 0 (unknown) on each domain's own
        grid, +1 (known occupied, like off-grid) on its padding."""
        return self.outside().to(torch.int8)


@dataclass(frozen=True)
class State:
    """The dynamic state of ``B`` robots.

    Attributes:
        pos: ``[B, 2] int64`` ``(row, col)``.
        heading: ``[B] int64`` in ``0..3`` (N, E, S, W).
        memory: ``[B, H, W] int8`` accumulated map, ``-1 free / 0 unknown / +1 occupied``.
        steps: ``[B] int64`` actions taken, ``|p|`` (turns and blocked forwards count).
        done: ``[B] bool`` the episode is over (goal reached or cap hit); done robots ignore actions.
        success: ``[B] bool`` the robot entered its goal cell.
    """

    pos: torch.Tensor
    heading: torch.Tensor
    memory: torch.Tensor
    steps: torch.Tensor
    done: torch.Tensor
    success: torch.Tensor


@dataclass(frozen=True)
class Seen:
    """What one observation revealed. ``cells [B, V, 2] int64`` are the stencil cells (clamped to the
    grid), ``new_occupied [B, V] bool`` / ``new_free [B, V] bool`` flag cells that were unknown before
    this observation and are now known occupied / free."""

    cells: torch.Tensor
    new_occupied: torch.Tensor
    new_free: torch.Tensor


def pad_domains(domains: Sequence[Domain], shape: tuple[int, int] | None = None) -> np.ndarray:
    """``[B, H, W] bool`` true maps, each padded at the bottom/right with occupied cells to ``shape``
    (default: the largest ``H`` and ``W`` in the list)."""
    if len(domains) == 0:
        raise ConfigError("domains", "need at least one domain")
    H = max(d.occupied.shape[0] for d in domains) if shape is None else shape[0]
    W = max(d.occupied.shape[1] for d in domains) if shape is None else shape[1]
    out = np.ones((len(domains), H, W), dtype=bool)
    for b, d in enumerate(domains):
        h, w = d.occupied.shape
        if h > H or w > W:
            raise MapFormatError(d.source or d.name, f"map is {h} x {w}, larger than the batch size {H} x {W}")
        out[b, :h, :w] = d.occupied
    return out


def resolve_device(device, field: str = "device") -> torch.device:
    """``torch.device(device)``, or a ConfigError naming ``field`` when it is no device name or names an
    accelerator this machine does not have (``cuda`` without CUDA, ``cuda:3`` on a 1-GPU machine)."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ConfigError(field, f"{device!r} is not a torch device (expected cpu, cuda or cuda:N)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(field, f"{device!r}: CUDA is not available on this machine (this torch "
                              f"{torch.__version__} {'has no CUDA support' if torch.version.cuda is None else 'finds no GPU'}); "
                              "use cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ConfigError(field, f"{device!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif dev.type != "cpu":
        try:
            torch.empty(1, device=dev)
        except Exception:
            raise ConfigError(field, f"{device!r} is not usable on this machine (expected cpu or cuda)") from None
    return dev


def make_world(domains: Sequence[Domain], config: EnvConfig = EnvConfig(), device="cpu", shape=None) -> World:
    """Batch ``domains`` (padded to a common ``H x W``) and compute ``|p*|`` and the true distance fields."""
    device = resolve_device(device)
    occ = pad_domains(domains, shape)
    for d in domains:
        if d.start == d.goal:
            raise MapFormatError(d.source or d.name, f"start equals goal {d.start} (expected distinct cells)")
    B, H, W = occ.shape
    goals = np.array([d.goal for d in domains], dtype=np.int64)
    dist = np.empty((B, H, W, 4), dtype=np.int32)
    kernels.bfs_batch(occ.view(np.uint8), goals, dist)
    start = np.array([d.start for d in domains], dtype=np.int64)
    heading = np.array([d.start_heading for d in domains], dtype=np.int64)
    pstar = dist[np.arange(B), start[:, 0], start[:, 1], heading].astype(np.int64)
    for b, d in enumerate(domains):
        if pstar[b] >= kernels.INF:
            raise MapFormatError(d.source or d.name, "goal is unreachable from the start")
    cap = np.ceil(config.cap_factor * pstar).astype(np.int64)
    size = np.array([d.occupied.shape for d in domains], dtype=np.int64)
    t = lambda a: torch.from_numpy(a).to(device)  # noqa: E731
    return World(
        occupied=t(occ),
        size=t(size),
        start=t(start),
        start_heading=t(heading),
        goal=t(goals),
        true_dist=t(dist),
        pstar=t(pstar),
        cap=t(cap),
        offsets=vision_offsets(config.radius, config.vision).to(device),
        names=tuple(d.name for d in domains),
        config=config,
    )


def successors_at(r: int, c: int, h: int, passable) -> list[tuple[int, int, int]]:
    """The states ``(row, col, heading)`` that forward, left and right lead to from the state ``(r, c, h)``
    (plain ints: one robot, in Python), where ``passable(row, col)`` says whether the robot may enter a
    cell (False off the grid). A forward into a cell it may not enter stays put."""
    fr, fc = r + DR[h], c + DC[h]
    return [(fr, fc, h) if passable(fr, fc) else (r, c, h), (r, c, left_of(h)), (r, c, right_of(h))]


def observe(world: World, memory: torch.Tensor, pos: torch.Tensor) -> tuple[torch.Tensor, Seen]:
    """Impose the vision from ``pos [B, 2]`` on ``memory [B, H, W] int8``; returns ``(new memory, Seen)``."""
    B, H, W = memory.shape
    cells = pos[:, None, :] + world.offsets[None, :, :]  # [B, V, 2]
    r, c = cells[..., 0], cells[..., 1]
    valid = (r >= 0) & (r < H) & (c >= 0) & (c < W)
    rc, cc = r.clamp(0, H - 1), c.clamp(0, W - 1)
    flat = (torch.arange(B, device=memory.device)[:, None] * H + rc) * W + cc  # [B, V]
    # cells off the grid write the robot's own (free, always visible) cell instead of a clamped one
    own = ((torch.arange(B, device=memory.device) * H + pos[:, 0]) * W + pos[:, 1])[:, None]
    flat = torch.where(valid, flat, own)
    truth = world.occupied.reshape(-1)[flat]  # [B, V] bool
    old = memory.reshape(-1)[flat]
    unknown = old == 0
    new_mem = memory.clone()
    new_mem.view(-1)[flat] = torch.where(truth, 1, -1).to(torch.int8)
    seen = Seen(
        cells=torch.stack([rc, cc], dim=-1),
        new_occupied=unknown & truth & valid,
        new_free=unknown & ~truth & valid,
    )
    return new_mem, seen


def reset(world: World) -> tuple[State, Seen]:
    """Robots at their start states with a memory holding only the first observation (and, as known
    occupied, the cells outside each domain's own grid: :meth:`World.initial_memory`)."""
    B = world.batch_size
    dev = world.device
    memory, seen = observe(world, world.initial_memory(), world.start)
    z = torch.zeros(B, dtype=torch.int64, device=dev)
    f = torch.zeros(B, dtype=torch.bool, device=dev)
    state = State(pos=world.start.clone(), heading=world.start_heading.clone(), memory=memory, steps=z, done=f, success=f)
    return state, seen


def forward_cell(world: World, pos: torch.Tensor, heading: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The cell ahead of each robot and whether a forward can enter it (on the grid and free on the
    true map): ``(cell [B, 2] int64, free [B] bool)`` for ``pos [B, 2]``, ``heading [B]``."""
    B, H, W = world.occupied.shape
    dr, dc = heading_steps(pos.device)
    tr = pos[:, 0] + dr[heading]
    tc = pos[:, 1] + dc[heading]
    inb = (tr >= 0) & (tr < H) & (tc >= 0) & (tc < W)
    free = inb & ~world.occupied[torch.arange(B, device=pos.device), tr.clamp(0, H - 1), tc.clamp(0, W - 1)]
    return torch.stack([tr, tc], dim=1), free


def next_states(world: World, pos: torch.Tensor, heading: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The state after each action from ``(pos [B, 2], heading [B])`` on the true map:
    ``(pos [B, 3, 2], heading [B, 3])`` for forward, left, right (a blocked forward stays)."""
    ahead, free = forward_cell(world, pos, heading)
    fwd = torch.where(free[:, None], ahead, pos)
    p3 = torch.stack([fwd, pos, pos], 1)
    h3 = torch.stack([heading, left_of(heading), right_of(heading)], 1)
    return p3, h3


def step(world: World, state: State, actions: torch.Tensor) -> tuple[State, Seen]:
    """Apply ``actions [B] int64`` (0 forward, 1 left, 2 right) to every robot that is not done.

    A forward into an occupied or off-grid cell leaves the state unchanged and still counts. A robot
    entering its goal cell succeeds; one whose step count reaches its cap fails. Both are then done.
    """
    a = actions.to(device=state.pos.device, dtype=torch.int64)
    if a.shape != state.heading.shape:
        raise ConfigError("actions", f"expected shape {tuple(state.heading.shape)}, got {tuple(a.shape)}")
    if bool(((a < 0) | (a > 2)).any()):
        raise ConfigError("actions", "action indices must be 0 (forward), 1 (left) or 2 (right)")
    active = ~state.done
    h = state.heading
    ahead, free = forward_cell(world, state.pos, h)
    move = active & (a == FORWARD) & free
    pos = torch.where(move[:, None], ahead, state.pos)
    heading = torch.where(active, turn(h, a), h)
    steps = state.steps + active.to(torch.int64)
    memory, seen = observe(world, state.memory, pos)
    at_goal = (pos == world.goal).all(dim=1)
    success = state.success | (active & at_goal)
    done = state.done | success | (steps >= world.cap)
    return State(pos=pos, heading=heading, memory=memory, steps=steps, done=done, success=success), seen


def episode_cost(world: World, state: State) -> torch.Tensor:
    """``[B] float64`` cost ``C = |p| / |p*|``; a failed (or unfinished) episode costs ``cap / |p*|``."""
    length = torch.where(state.success, state.steps, world.cap)
    return length.double() / world.pstar.double()


__all__ = [
    "ACTIONS", "EnvConfig", "FORWARD", "LEFT", "RIGHT", "Seen", "State", "World",
    "episode_cost", "make_world", "next_states", "observe", "pad_domains", "reset", "resolve_device", "step",
    "successors_at", "vision_offsets",
]
