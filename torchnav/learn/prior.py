"""Training the occupancy prior by gradient (docs/model.md, section 4b).

The labels come from the true maps of the *training* floors only: every snapshot is a robot's memory
at some step of an episode, and the target is the true occupancy of each cell that memory still holds
unknown (cells the robot has seen and each domain's padding carry no loss). The snapshots come from
robots driven by ``pi_0`` (round 1) and then by the learned planner itself (later rounds, so that the
network also sees the memories its own planner makes: the DAgger idea for a prior).

:func:`train_prior` is the whole recipe; :func:`collect_snapshots` and :func:`fit_prior` are its two
steps, each callable on its own from a notebook.

Tested in tests/learn/test_prior_train.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from torchnav.errors import ConfigError, check_fields, setting
from torchnav.policy.occupancy import OccupancyPrior
from torchnav.world import kernels
from torchnav.world.dial import PRICES, SKILL_RANGE, TRUSTS, PriorPlanner, check_planner, planner_settings
from torchnav.world.portfolio import check_portfolio
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.world.planning import MemoryField
from torchnav.world.sets import DomainsConfig

__all__ = ["AUGMENTS", "DISTANCES", "FRONTIER_CELLS", "PriorConfig", "Snapshots", "collect_snapshots", "distance_bins",
           "fit_prior", "frontier_weights", "reflect", "train_prior"]


#: the distance bins' upper edges (Chebyshev cells to the nearest known cell; :func:`distance_bins`)
DISTANCES = (1, 2, 4, 8, 16)

#: how near a known cell an unknown one is a frontier cell (``[prior] frontier``)
FRONTIER_CELLS = 8

#: the reflections :func:`fit_prior` may apply to a training snapshot (``[prior] augment``)
AUGMENTS = ("none", "mirror", "flips")


@dataclass(frozen=True)
class PriorConfig:
    """The ``[prior]`` table of a run file: the learned occupancy prior and its planner."""

    domains: DomainsConfig = setting(factory=lambda: DomainsConfig(n=400, seed=0))
    """The floors the prior trains on (``[prior.domains]``, a domain set like ``[train_domains]``; default 400
    office floors of seed 0). Their true maps give the labels."""
    channels: int = setting(24, ge=1)
    """Network width (:class:`~torchnav.policy.occupancy.OccupancyPrior`)."""
    dilations: tuple[int, ...] = (1, 2, 4, 8)
    """The network's residual convolutions at a quarter of the resolution, one per entry, each with that
    dilation: their number is the depth, their dilations the receptive field."""
    lines: bool = False
    """Give the network 4 more input channels: for each cell, how much of its row and of its column the robot
    knows and how much of that is wall (:data:`~torchnav.policy.occupancy.LINE_FEATURES`), so that a wall or
    a corridor seen anywhere along a row or a column reaches every cell of it."""
    every: int = setting(6, ge=1)
    """A memory snapshot every ``every`` steps of each training episode."""
    rounds: int = setting(2, ge=1)
    """Data rounds: round 1 drives the robots by ``pi_0``, each later round by the planner with the network
    trained so far (its own memories)."""
    epochs: int = setting(2, ge=1)
    """Passes over all snapshots after each round."""
    batch: int = setting(32, ge=1)
    """Snapshots per gradient step."""
    augment: str = setting("none", choices=AUGMENTS)
    """Training snapshots reflected at random (:data:`AUGMENTS`): ``"none"``; ``"mirror"``, each one mirrored
    left-right with probability 1/2 (a mirrored floor is a floor); ``"flips"``, also upside down with
    probability 1/2 (start and goal change sides; the goal's channels say so)."""
    frontier: float = setting(0.0, ge=0, lt=1e6)
    """Extra loss weight of the unknown cells near what the robot knows (Chebyshev distance at most
    :data:`FRONTIER_CELLS` to a known cell, the ones the planner's next paths cross): each counts ``1 + frontier``
    times a far cell; 0 weighs every unknown cell alike."""
    lr: float = setting(2e-3, gt=0, lt=1)
    """Adam's learning rate."""
    seed: int = setting(0, ge=0)
    """Initialisation and shuffling (a ``torch.Generator``; the global RNG is left alone)."""
    lam: float = setting(10.0, ge=0, lt=1e6)
    """The planner's price of predicted occupancy: an unknown cell costs ``1 + lam * q``."""
    refresh: int = setting(8, ge=1)
    """The planner re-runs the network every ``refresh`` steps."""
    reach: int = setting(5, ge=1)
    """Cells along each direction that the ``prior.occupied[...]`` predicates average."""
    price: str = setting("absolute", choices=PRICES)
    """How the planner prices an unknown cell from ``q`` (:data:`torchnav.world.dial.PRICES`): ``"absolute"``
    ``1 + lam * q``, ``"excess"`` ``1 + lam * max(0, q - qbar)``."""
    trust: str = setting("always", choices=TRUSTS)
    """How far the planner trusts the prior (:data:`torchnav.world.dial.TRUSTS`): ``"always"``, or
    ``"skill"``: ``lam`` times a factor in [0, 1] from the prior's Brier skill on the cells the robot has
    revealed so far (0 where it predicts them no better than the robot's own obstacle rate: the planner is
    then ``pi_0``)."""
    skill_range: tuple[float, ...] = SKILL_RANGE
    """With ``trust = "skill"``: the skill at or below which the trust is 0 and the skill at or above which it
    is 1 (linear between; default ``[0, 0.05]``)."""
    skill_cells: float = setting(0.0, ge=0)
    """With ``trust = "skill"``: how many cells of evidence the prior must earn its trust against on each
    floor: after ``n`` scored cells the trust reads the skill times ``n / (n + skill_cells)``, so it starts
    at the ramp's value at skill 0 (:class:`torchnav.world.dial.PriorPlanner`); 0 (the default) trusts in
    full until the first cells are scored."""
    portfolio: tuple[str, ...] = ()
    """More complete planners for the ``prior`` family's predicates, priced from the same prior (one
    network pass a refresh): plan strings ``"cautious=K"`` or ``"lam=L[,price=P][,trust=T][,skill_range=LO/HI]
    [,skill_cells=N]"`` (:mod:`torchnav.world.portfolio`). Each adds ``prior.plan[PLAN][a]`` and
    ``prior.off[PLAN]``; any adds ``prior.last[a]`` and ``prior.off[pi_L]`` (docs/model.md, section 4b).
    Empty (the default): the six predicates alone."""
    monitor: int = setting(50, ge=0)
    """How many of the run's held-out domains score the prior after each epoch (Brier skill, AUC, calibration:
    TensorBoard ``prior/quality/*``, the last printed by ``torchnav train``; :mod:`torchnav.learn.prior_quality`).
    They are only watched, never trained on or chosen by; 0 scores nothing."""
    load: str = ""
    """A run folder or checkpoint whose trained prior to reuse instead of training one (its ``[prior]``
    network settings must match); "" trains."""

    def __post_init__(self):
        check_fields(self, "prior.")
        check_planner(**planner_settings(self))
        check_portfolio(self.portfolio, planner_settings(self))
        if not self.dilations or any(d < 1 for d in self.dilations):
            raise ConfigError("prior.dilations", f"must be a non-empty list of integers >= 1, got {list(self.dilations)}")


@dataclass
class Snapshots:
    """Training data: ``memory [N, H, W] int8`` snapshots, ``robot [N] int64`` the robot (domain) of
    each, and the world whose true maps label them (``world.occupied [D, H, W]``)."""

    memory: torch.Tensor
    robot: torch.Tensor
    world: object

    def __len__(self) -> int:
        return self.memory.shape[0]

    def batch(self, idx: torch.Tensor):
        """``(memory [b, H, W] int8, goal [b, 2], size [b, 2], target [b, H, W] float32, mask [b, H, W]
        bool)`` of snapshots ``idx [b]``, on the world's device: the target is the true map; the mask keeps
        the cells the memory holds unknown inside each domain."""
        w = self.world
        r = self.robot[idx].to(w.device)
        mem = self.memory[idx.cpu()].to(w.device)  # kept on the CPU, each batch moved to the world's device
        mask = (mem == 0) & ~w.outside()[r]
        return mem, w.goal[r], w.size[r], w.occupied[r].float(), mask


def collect_snapshots(world, every: int = 6, model: OccupancyPrior | None = None, lam: float = 10.0,
                      refresh: int = 8) -> Snapshots:
    """Run one episode on every robot of ``world`` and keep each live robot's memory every ``every``
    steps (the first observation included). The robots follow ``pi_0``, or the learned planner of
    ``model`` when given."""
    state, seen = reset(world)
    if model is None:
        field_ = MemoryField(world, state, "free")
    else:
        planner = PriorPlanner(model, world, lam, refresh)
    mems, robots = [], []
    t = 0
    while not bool(state.done.all()):
        if t % every == 0:
            live = (~state.done).nonzero()[:, 0]
            mems.append(state.memory[live].cpu())
            robots.append(live.cpu())
        a = field_.naive_actions(state) if model is None else planner.view(state).action
        state, seen = step(world, state, a)
        if model is None:
            field_.update(seen)
        t += 1
    return Snapshots(memory=torch.cat(mems), robot=torch.cat(robots), world=world)


def distance_bins(known: torch.Tensor, inside: torch.Tensor, edges=DISTANCES) -> torch.Tensor:
    """``[N, H, W] int64`` each cell's distance bin: ``k`` where the Chebyshev distance to the nearest
    ``known`` cell (only cells ``inside`` count) is in ``(edges[k - 1], edges[k]]`` (bin 0 holds distance
    1 and the known cells themselves), ``len(edges)`` beyond the last edge
    (:func:`torchnav.world.kernels.chessboard_distance`)."""
    src = (known & inside).to(torch.uint8).cpu().numpy()
    d = np.empty(src.shape, dtype=np.int32)
    kernels.chessboard_distance(src, d)
    return torch.bucketize(torch.from_numpy(d).to(known.device), torch.tensor(edges, device=known.device))


def frontier_weights(mem: torch.Tensor, size: torch.Tensor, frontier: float) -> torch.Tensor:
    """``[b, H, W] float32`` each cell's loss weight (:attr:`PriorConfig.frontier`): ``1 + frontier`` within
    :data:`FRONTIER_CELLS` (Chebyshev) of a cell the memory ``mem [b, H, W]`` knows inside its domain
    (``size [b, 2]``; the padding counts as nothing), 1 beyond."""
    dev = mem.device
    rows = torch.arange(mem.shape[1], device=dev)[None, :, None] < size[:, 0, None, None].to(dev)
    cols = torch.arange(mem.shape[2], device=dev)[None, None, :] < size[:, 1, None, None].to(dev)
    near = distance_bins(mem != 0, rows & cols, (FRONTIER_CELLS,)) == 0
    return 1.0 + frontier * near.to(torch.float32)


def reflect(mem, goal, size, target, mask, flip: torch.Tensor, axis: int):
    """The snapshots ``flip [b] bool`` reflected within their own domain along ``axis`` (1 rows, 2
    columns; the padding beyond a domain stays where it is): ``(mem, goal, size, target, mask)`` as
    :meth:`Snapshots.batch` gives them."""
    b, n = mem.shape[0], mem.shape[axis]
    i = torch.arange(n, device=mem.device)[None].expand(b, n)
    ext = size[:, axis - 1, None].to(mem.device)
    src = torch.where(flip[:, None] & (i < ext), ext - 1 - i, i)
    ix = src[:, :, None] if axis == 1 else src[:, None, :]
    ix = ix.expand_as(mem)
    mem, target, mask = (t.gather(axis, ix) for t in (mem, target, mask))
    goal = goal.clone()
    goal[:, axis - 1] = torch.where(flip.to(goal.device), size[:, axis - 1].to(goal.device) - 1 - goal[:, axis - 1],
                                    goal[:, axis - 1])
    return mem, goal, size, target, mask


def fit_prior(model: OccupancyPrior, data: list[Snapshots], epochs: int, batch: int, lr: float,
              generator: torch.Generator, log=None, step0: int = 0, on_epoch=None, augment: str = "none",
              frontier: float = 0.0) -> int:
    """Adam on the binary cross-entropy of the unknown cells, ``epochs`` passes over ``data`` (a list
    of :class:`Snapshots`). ``log(tag, value, step)`` (optional) gets ``prior/loss`` per epoch (the
    mean per-cell loss); ``on_epoch(model, step)`` (optional) is called after each epoch, the model in
    eval mode (it must not draw from ``generator``). ``augment`` (:data:`AUGMENTS`): random reflections
    of each batch, drawn from ``generator``; ``frontier``: the extra weight of the cells near known ones
    (:attr:`PriorConfig.frontier`; the loss is then the weighted mean). Returns the next epoch counter
    (``step0 + epochs``)."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    index = torch.cat([torch.stack([torch.full((len(d),), i), torch.arange(len(d))], 1) for i, d in enumerate(data)])
    model.train()
    for ep in range(epochs):
        order = index[torch.randperm(len(index), generator=generator)]
        total, cells = 0.0, 0
        for i in range(0, len(order), batch):
            chunk = order[i:i + batch]
            parts = [data[int(k)].batch(chunk[chunk[:, 0] == k, 1]) for k in chunk[:, 0].unique()]
            mem, goal, size, target, mask = (torch.cat(x) for x in zip(*parts))
            for axis in {"none": (), "mirror": (2,), "flips": (2, 1)}[augment]:
                flip = torch.rand(len(mem), generator=generator) < 0.5
                mem, goal, size, target, mask = reflect(mem, goal, size, target, mask, flip.to(mem.device), axis)
            logit = model(mem, goal, size)
            if frontier:
                wt = frontier_weights(mem, size, frontier)[mask].to(logit.dtype)
                loss = (F.binary_cross_entropy_with_logits(logit[mask], target[mask], reduction="none") * wt).sum() / wt.sum()
            else:
                loss = F.binary_cross_entropy_with_logits(logit[mask], target[mask])
            opt.zero_grad()
            loss.backward()
            opt.step()
            n = int(mask.sum())
            total += float(loss.detach()) * n
            cells += n
        if log is not None:
            log("prior/loss", total / max(1, cells), step0 + ep)
        if on_epoch is not None:
            model.eval()
            on_epoch(model, step0 + ep)
            model.train()
    model.eval()
    return step0 + epochs


def train_prior(cfg: PriorConfig, env: EnvConfig = EnvConfig(), device="cpu", log=None, progress=None,
                on_epoch=None) -> OccupancyPrior:
    """The whole recipe: ``cfg.rounds`` rounds of :func:`collect_snapshots` on ``cfg.domains`` (round
    1 by ``pi_0``, later rounds by the planner trained so far) each followed by ``cfg.epochs`` of
    :func:`fit_prior` on everything collected. Deterministic for a given ``cfg.seed``.
    ``progress(round)`` (optional) is called as each round starts; ``on_epoch(model, epoch)`` after
    each epoch (:func:`fit_prior`)."""
    gen = torch.Generator().manual_seed(cfg.seed)
    with torch.random.fork_rng(devices=[]):  # the layers' default initialisation leaves the global RNG as it was
        model = OccupancyPrior(cfg.channels, cfg.dilations, cfg.lines)
    model.reset_parameters(torch.Generator().manual_seed(cfg.seed))
    model.to(device)
    world = make_world(cfg.domains.load(), env, device)
    data: list[Snapshots] = []
    step0 = 0
    for rnd in range(cfg.rounds):
        if progress is not None:
            progress(rnd)
        data.append(collect_snapshots(world, cfg.every, None if rnd == 0 else model, cfg.lam, cfg.refresh))
        if log is not None:
            log("prior/snapshots", float(sum(len(d) for d in data)), rnd)
        step0 = fit_prior(model, data, cfg.epochs, cfg.batch, cfg.lr, gen, log, step0, on_epoch, cfg.augment,
                          cfg.frontier)
    return model
