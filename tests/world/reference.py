"""Reference implementations for the world tests (not part of torchnav).

:func:`state_distance` runs the compiled queue BFS of :mod:`torchnav.world.kernels` on a batch;
:func:`wavefront_distance` computes the same field independently, as a batched torch min-plus
wavefront, so the tests can check one against the other and both against the plain-Python BFS of
``conftest.py``.
"""

from __future__ import annotations

import numpy as np
import torch

from torchnav.world import kernels

INF = int(kernels.INF)


def state_distance(occupied: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """``[B, H, W, 4] int32`` exact state distance to the goal cell on ``occupied [B, H, W] bool``.

    ``goal [B, 2] int64``. Unreachable states and obstacles hold :data:`INF`. Computed on the CPU by
    the compiled queue BFS, returned on ``occupied.device``.
    """
    occ = np.ascontiguousarray(occupied.detach().cpu().numpy().astype(np.uint8))
    B, H, W = occ.shape
    dist = np.empty((B, H, W, 4), dtype=np.int32)
    kernels.bfs_batch(occ, goal.detach().cpu().numpy().astype(np.int64), dist)
    return torch.from_numpy(dist).to(occupied.device)


def wavefront_distance(occupied: torch.Tensor, goal: torch.Tensor, max_iters: int | None = None) -> torch.Tensor:
    """The same field as :func:`state_distance`, as a batched torch min-plus wavefront (any device).

    ``occupied [B, H, W] bool``, ``goal [B, 2] int64`` -> ``[B, H, W, 4] int32``. Each iteration relaxes
    every state through its three actions; it stops when nothing changes. An independent
    implementation for the tests.
    """
    B, H, W = occupied.shape
    dev = occupied.device
    big = INF
    d = torch.full((B, 4, H, W), big, dtype=torch.int64, device=dev)
    b = torch.arange(B, device=dev)
    d[b, :, goal[:, 0], goal[:, 1]] = 0
    free = ~occupied[:, None, :, :]  # [B, 1, H, W]
    pad = torch.full((B, H + 2, W + 2), big, dtype=torch.int64, device=dev)
    for _ in range(max_iters or 4 * H * W + 4):
        # successor values: forward neighbour (self when blocked), left (h + 3), right (h + 1)
        fwd = []
        for h, (dr, dc) in enumerate(((-1, 0), (0, 1), (1, 0), (0, -1))):
            pad[:, 1:-1, 1:-1] = d[:, h]
            pad[:, 1:-1, 1:-1] = torch.where(occupied, big, pad[:, 1:-1, 1:-1])
            nb = pad[:, 1 + dr : 1 + dr + H, 1 + dc : 1 + dc + W]
            fwd.append(nb.clone())
        fwd = torch.stack(fwd, dim=1)
        left = d.roll(-3, dims=1)  # left[:, h] = d[:, (h + 3) % 4]
        right = d.roll(-1, dims=1)  # right[:, h] = d[:, (h + 1) % 4]
        best = torch.minimum(torch.minimum(fwd, left), right) + 1
        new = torch.where(free, torch.minimum(d, best.clamp(max=big)), big)
        if torch.equal(new, d):
            break
        d = new
    return d.permute(0, 2, 3, 1).contiguous().to(torch.int32)


def py_cheapest_action(mem, goal, r, c, h, enter, turn=1.0) -> int:
    """Plain-Python reference of a memory-map planner (pi_0's rule with priced cells): a dict Dijkstra
    from the goal states backwards in which a turn costs ``turn`` and moving forward into cell
    ``(rr, cc)`` costs ``enter(rr, cc)`` (known obstacles cannot be entered), then the first action of
    a cheapest path from ``(r, c, h)``, ties forward, left, right. ``mem`` is a list of rows
    (``-1 free / 0 unknown / +1 occupied``)."""
    import heapq

    dr, dc = (-1, 0, 1, 0), (0, 1, 0, -1)
    H, W = len(mem), len(mem[0])
    dist = {(goal[0], goal[1], g): 0 for g in range(4)}
    heap = [(0, goal[0], goal[1], g) for g in range(4)]
    while heap:
        d, rr, cc, hh = heapq.heappop(heap)
        if d > dist[(rr, cc, hh)]:
            continue
        preds = [((rr, cc, (hh + 1) % 4), turn), ((rr, cc, (hh + 3) % 4), turn)]
        pr, pc = rr - dr[hh], cc - dc[hh]
        if 0 <= pr < H and 0 <= pc < W and mem[pr][pc] != 1:
            preds.append(((pr, pc, hh), enter(rr, cc)))
        for s, w in preds:
            if d + w < dist.get(s, float("inf")):
                dist[s] = d + w
                heapq.heappush(heap, (d + w, *s))
    inf = float("inf")
    tr, tc = r + dr[h], c + dc[h]
    fwd = enter(tr, tc) + dist.get((tr, tc, h), inf) if 0 <= tr < H and 0 <= tc < W and mem[tr][tc] != 1 else inf
    opts = [fwd, turn + dist.get((r, c, (h + 3) % 4), inf), turn + dist.get((r, c, (h + 1) % 4), inf)]
    return min(range(3), key=lambda a: (opts[a], a))
