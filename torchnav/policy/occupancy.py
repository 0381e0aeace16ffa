"""The learned occupancy prior: a small CNN over what a robot knows (docs/model.md, section 4b).

:class:`OccupancyPrior` is a fully convolutional network over a robot's memory map, where the goal
lies and how far the domain extends (:func:`prior_features`). It predicts, for every cell, the
probability ``q`` that the cell is occupied. It is trained by gradient on training floors only
(:mod:`torchnav.learn.prior`, labels from the true map); at evaluation it sees nothing but the memory.
The learned planner ``pi_L`` prices unknown cells by ``q`` (:class:`torchnav.world.dial.PriorPlanner`),
and the ``prior`` predicate family (:class:`torchnav.policy.predicates.Prior`) owns the network.

Shapes: ``memory [B, H, W] int8`` (``-1 free / 0 unknown / +1 occupied``), ``goal [B, 2] int64``,
``size [B, 2] int64`` (each domain's own rows and columns; the padding beyond is known occupied).
Tested in ``tests/policy/test_prior.py``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from torchnav.errors import ConfigError

__all__ = ["FEATURES", "LINE_FEATURES", "NETWORK_BATCH", "OccupancyPrior", "prior_features"]

#: the most maps :meth:`OccupancyPrior.occupancy` runs the network on in one call (see there)
NETWORK_BATCH = 8

#: input channels of :func:`prior_features`
FEATURES = ("free", "occupied", "unknown", "row", "goal_drow", "goal_dcol")

#: the further input channels of :func:`prior_features` with ``lines``
LINE_FEATURES = ("row_known", "row_occupied", "col_known", "col_occupied")


def prior_features(memory: torch.Tensor, goal: torch.Tensor, size: torch.Tensor | None = None,
                   lines: bool = False) -> torch.Tensor:
    """``[B, 6, H, W] float32`` the network's input (:data:`FEATURES`): the three memory states as
    indicator maps, each cell's row as a share of its domain's height, and the goal's row and column
    offset from the cell as shares of the domain's height and width; 0 outside each domain (its
    padding). Only what the robot knows. With ``lines``, ``[B, 10, H, W]``: also :data:`LINE_FEATURES`,
    for each cell its row's and its column's known share (of the domain's cells in that row or column)
    and the occupied share of those known cells (0 where none is known)."""
    B, H, W = memory.shape
    dev = memory.device
    if size is None:
        size = torch.tensor([[H, W]], device=dev).expand(B, 2)
    hs = size[:, 0].to(dev, torch.float32)[:, None, None]
    ws = size[:, 1].to(dev, torch.float32)[:, None, None]
    r = torch.arange(H, device=dev, dtype=torch.float32)[None, :, None]
    c = torch.arange(W, device=dev, dtype=torch.float32)[None, None, :]
    g = goal.to(dev, torch.float32)
    row = (r / hs).expand(B, H, W)
    dr = ((g[:, 0, None, None] - r) / hs).expand(B, H, W)
    dc = ((g[:, 1, None, None] - c) / ws).expand(B, H, W)
    chans = [(memory == -1).float(), (memory == 1).float(), (memory == 0).float(), row, dr, dc]
    if lines:
        inside_ = ((r < hs) & (c < ws)).float()
        known = (memory != 0).float() * inside_
        occ = (memory == 1).float() * inside_
        for dim, extent in ((2, ws), (1, hs)):  # each row (a sum over its columns), then each column
            k = known.sum(dim, keepdim=True)
            chans += [(k / extent).expand(B, H, W), (occ.sum(dim, keepdim=True) / k.clamp(min=1)).expand(B, H, W)]
    x = torch.stack(chans, 1)
    # outside each domain's own grid (its padding in a batch) every channel is 0, as the convolutions'
    # own zero padding is at the edge of an unpadded map: a domain's q does not depend on its batch
    inside = (r < hs) & (c < ws)
    return x * inside[:, None].to(x.dtype)


class OccupancyPrior(nn.Module):
    """``logit [B, H, W]`` of each cell being occupied, from :func:`prior_features`.

    An encoder of two stride-2 convolutions (to ``H / 4``), four residual dilated convolutions there
    (dilations 1, 2, 4, 8: the receptive field spans about 130 cells, the whole of a 100 x 100 floor),
    a decoder back to ``H / 2`` with a skip connection, and a head at full resolution that mixes the
    decoder's features with the cell's own input (two 1 x 1 convolutions). ``dilations`` sets the residual
    convolutions (their number is the depth, their dilations the receptive field). With ``lines`` the
    input has 4 more channels, :data:`LINE_FEATURES`: what the robot has seen anywhere along a cell's row
    and its column (how much of it is known, how much of that is wall), at full resolution, so that a wall
    or a corridor that spans the floor reaches every cell of it in one layer. About 4 ms per 100 x 100
    map at inference on 2 cores. A cheaper variant (a 1 x 1 decoder, the output at ``H / 2``
    upsampled, a linear full-resolution term) ran in 1.4 ms but its planner was no better than
    ``pi_0`` on 100 unseen floors (1.013 x naive against 0.90 x): the one-cell detail of the memory
    (walls are one cell thick, doors one or two wide) matters. ``channels`` sets the width; about
    30 k parameters at the default 24.
    """

    def __init__(self, channels: int = 24, dilations: tuple[int, ...] = (1, 2, 4, 8), lines: bool = False):
        super().__init__()
        if isinstance(channels, bool) or not isinstance(channels, int) or channels < 1:
            raise ConfigError("prior.channels", f"must be an integer >= 1, got {channels!r}")
        dilations = tuple(dilations)
        if not dilations or any(isinstance(d, bool) or not isinstance(d, int) or d < 1 for d in dilations):
            raise ConfigError("prior.dilations", f"must be a non-empty list of integers >= 1, got {list(dilations)!r}")
        if not isinstance(lines, bool):
            raise ConfigError("prior.lines", f"must be true or false, got {lines!r}")
        c = channels
        n_in = len(FEATURES) + (len(LINE_FEATURES) if lines else 0)
        self.channels, self.dilations, self.lines = c, dilations, lines
        self.enc1 = nn.Conv2d(n_in, 16, 3, stride=2, padding=1)
        self.enc2 = nn.Conv2d(16, c, 3, stride=2, padding=1)
        self.mid = nn.ModuleList([nn.Conv2d(c, c, 3, padding=d, dilation=d) for d in dilations])
        self.dec = nn.Conv2d(c + 16, 16, 3, padding=1)
        self.head = nn.Conv2d(16 + n_in, 8, 1)
        self.out = nn.Conv2d(8, 1, 1)

    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator) -> None:
        """Draw every weight from ``generator``: each convolution, in the order they were built, as
        ``nn.Conv2d`` initialises itself (Kaiming-uniform weights with ``a = sqrt(5)``, biases uniform in
        ``+-1 / sqrt(fan_in)``), so a seed fixes the network without the global RNG."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_uniform_(m.weight, a=math.sqrt(5), generator=generator)
                fan_in = m.weight[0].numel()
                bound = 1.0 / math.sqrt(fan_in)
                m.bias.uniform_(-bound, bound, generator=generator)

    def forward(self, memory: torch.Tensor, goal: torch.Tensor, size: torch.Tensor | None = None) -> torch.Tensor:
        """``[B, H, W] float32`` logits for ``memory [B, H, W] int8``, ``goal [B, 2]``, ``size [B, 2]``.

        Every layer's output is zeroed outside each domain's own grid (at that layer's resolution), as
        the convolutions' zero padding is at the edge of an unpadded map, so a domain padded into a
        bigger batch gets the same logits on its own cells as alone (tested)."""
        x = prior_features(memory, goal, size, self.lines)
        B, _, H, W = x.shape
        if size is None:
            size = torch.tensor([[H, W]], device=x.device).expand(B, 2)
        size = size.to(x.device)
        half, quarter = (size + 1) // 2, (size + 3) // 4  # the stride-2 outputs' own extent

        def inside(t, extent):
            r = torch.arange(t.shape[-2], device=t.device)[None, :, None] < extent[:, 0, None, None]
            c = torch.arange(t.shape[-1], device=t.device)[None, None, :] < extent[:, 1, None, None]
            return t * (r & c)[:, None].to(t.dtype)

        a = inside(F.relu(self.enc1(x)), half)
        z = inside(F.relu(self.enc2(a)), quarter)
        for conv in self.mid:
            z = inside(F.relu(conv(z)) + z, quarter)
        # upsampling by exactly 2, then cropped: every cell reads the same coarse cell at any map size
        z = inside(F.interpolate(z, scale_factor=2, mode="nearest")[..., : a.shape[-2], : a.shape[-1]], half)
        z = inside(F.relu(self.dec(torch.cat([z, a], 1))), half)
        z = F.interpolate(z, scale_factor=2, mode="nearest")[..., :H, :W]
        z = F.relu(self.head(torch.cat([z, x], 1)))
        return self.out(z)[:, 0]

    @torch.no_grad()
    def occupancy(self, memory: torch.Tensor, goal: torch.Tensor, size: torch.Tensor | None = None) -> torch.Tensor:
        """``q [B, H, W] float32`` in ``[0, 1]``: the predicted occupancy of the unknown cells; known
        cells are exact (0 free, 1 occupied).

        A map's ``q`` is the same in any batch of maps of its size (tested): the network runs on chunks of
        2 to :data:`NETWORK_BATCH` maps (a batch of one as two). The CPU convolutions choose their
        algorithm by batch size (measured: every batch of 2 to 15 maps gives each map the same ``q``, a single map
        and batches of 16 or more differ from it by 1 ulp), and a robot's plan must not depend on which
        other robots share its batch: the learned planner computes each group of robots in the same
        situation once (:class:`torchnav.world.dial.Twins`). Chunks of 8 were also the fastest (4.8 ms a 100 x 100 map,
        against 5.7-6.3 in batches of 2, 32 or 64)."""
        B = memory.shape[0]
        if B > NETWORK_BATCH:
            cut = lambda t, i: None if t is None else t[i : i + NETWORK_BATCH]  # noqa: E731
            return torch.cat([self.occupancy(memory[i : i + NETWORK_BATCH], goal[i : i + NETWORK_BATCH],
                                             cut(size, i)) for i in range(0, B, NETWORK_BATCH)])
        if B == 1:
            two = lambda t: None if t is None else t.expand(2, *t.shape[1:])  # noqa: E731
            return self.occupancy(two(memory), two(goal), two(size))[:1]
        was = self.training
        self.eval()  # inference mode; the caller's mode comes back below
        q = torch.sigmoid(self(memory, goal, size))
        self.train(was)
        return torch.where(memory == 0, q, (memory == 1).to(q.dtype))

    def spec(self) -> dict:
        """The settings that rebuild this network (untrained): ``OccupancyPrior(**spec)``."""
        return {"channels": self.channels, "dilations": list(self.dilations), "lines": self.lines}
