"""Compiled (numba) kernels behind the predicates that need a search: the dead-end flood fill.

Arrays follow :mod:`torchnav.world.kernels`: ``mem [H, W] int8`` is a memory map (``-1 free / 0 unknown /
+1 occupied``), cells are ``(row, col)``, headings ``0 = N, 1 = E, 2 = S, 3 = W``.

The dead-end value of one robot (see :class:`torchnav.policy.predicates.DeadEnd` for the definition) is a
breadth-first flood fill from the cell ahead over *known-free* cells (the goal cell counts as known
free), never entering the robot's own cell. It stops early as soon as the answer is decided, and
after at most ``max_cells`` filled cells. Scratch: a visit-stamp array of ``H * W`` int32 (a cell is
visited in the current fill when its stamp equals the fill's stamp, so nothing is cleared between
fills) and a queue of ``max_cells + 1`` int32 cells with their int32 fill distances. The batched
kernel splits robots into ``C`` chunks, one row of scratch each, allocated once by the caller.

Tested in tests/policy/test_predicates.py (the families against plain references).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from torchnav.world.headings import DC_NP, DR_NP

_OPTS = dict(cache=True, nogil=True)


@njit(**_OPTS)
def deadend_one(mem, r, c, h, goal_r, goal_c, radius, max_cells, stamp, mark, queue, qdist):
    """Dead-end value ``+1 / 0 / -1`` (float32) of a robot at ``(r, c)`` facing ``h``.

    ``radius`` (float) bounds the fill distance at which a reached unknown cell makes the answer -1;
    the robot's cell has fill distance 0 and the cell ahead 1. ``stamp`` is a value not yet used in
    ``mark [H * W] int32``; ``queue``/``qdist`` hold at least ``max_cells + 1`` int32.

    * cell ahead off the grid or known occupied: +1 (forward cannot enter anything);
    * the goal cell is reached (the cell ahead included): -1;
    * an unknown cell is reached at fill distance ``<= radius`` (the cell ahead itself included): -1;
    * the fill ends without reaching the goal or any unknown cell (a closed, fully known pocket of at
      most ``max_cells`` cells): +1;
    * otherwise (only unknown cells farther than ``radius`` were reached, or the fill hit
      ``max_cells``): 0.
    """
    H, W = mem.shape
    ar = r + DR_NP[h]
    ac = c + DC_NP[h]
    if ar < 0 or ar >= H or ac < 0 or ac >= W:
        return np.float32(1.0)
    if ar == goal_r and ac == goal_c:
        return np.float32(-1.0)
    va = mem[ar, ac]
    if va > 0:
        return np.float32(1.0)
    if va == 0:
        return np.float32(-1.0) if 1.0 <= radius else np.float32(0.0)
    robot = r * W + c
    mark[robot] = stamp  # never entered
    a = ar * W + ac
    mark[a] = stamp
    queue[0] = a
    qdist[0] = 1
    head = 0
    tail = 1
    far_unknown = False
    while head < tail:
        v = queue[head]
        d = qdist[head] + 1
        head += 1
        vr = v // W
        vc = v % W
        for k in range(4):
            ur = vr + DR_NP[k]
            uc = vc + DC_NP[k]
            if ur < 0 or ur >= H or uc < 0 or uc >= W:
                continue
            u = ur * W + uc
            if mark[u] == stamp:
                continue
            m = mem[ur, uc]
            if m > 0:
                continue
            mark[u] = stamp
            if ur == goal_r and uc == goal_c:
                return np.float32(-1.0)
            if m == 0:
                if d <= radius:
                    return np.float32(-1.0)
                far_unknown = True
                continue
            if tail >= max_cells:
                return np.float32(0.0)  # too large to call: not decided within the cap
            queue[tail] = u
            qdist[tail] = d
            tail += 1
    return np.float32(0.0) if far_unknown else np.float32(1.0)


@njit(**_OPTS)
def deadend_row(mem, pos, heading, goal, radius, max_cells, mark, queue, qdist, stamps, ch, b):
    """``deadend_one`` for robot ``b`` with scratch row ``ch`` (a fresh stamp; the row's marks are
    cleared when its stamps would overflow int32)."""
    s = stamps[ch] + 1
    if s >= 2147483647:
        mark[ch, :] = 0
        s = 1
    stamps[ch] = s
    return deadend_one(
        mem[b], pos[b, 0], pos[b, 1], heading[b], goal[b, 0], goal[b, 1],
        radius, max_cells, np.int32(s), mark[ch], queue[ch], qdist[ch],
    )


@njit(parallel=True, **_OPTS)
def deadend_batch(mem, pos, heading, goal, radius, max_cells, mark, queue, qdist, stamps, out):
    """``out[b] = deadend_one(...)`` for every robot ``b``.

    ``mem [B, H, W] int8``, ``pos [B, 2] int64``, ``heading [B] int64``, ``goal [B, 2] int64``,
    ``out [B] float32``. Scratch, one row per chunk ``C``: ``mark [C, H * W] int32``,
    ``queue, qdist [C, >= max_cells + 1] int32``, ``stamps [C] int64`` (the last stamp used in each
    row; a row is cleared when its stamps would overflow int32).
    """
    B = mem.shape[0]
    n_chunks = mark.shape[0]
    for ch in prange(n_chunks):
        for b in range(ch, B, n_chunks):  # interleaved, as in world.kernels.update_batch
            out[b] = deadend_row(mem, pos, heading, goal, radius, max_cells, mark, queue, qdist, stamps, ch, b)


@njit(**_OPTS)
def deadend_batch_serial(mem, pos, heading, goal, radius, max_cells, mark, queue, qdist, stamps, out):
    """:func:`deadend_batch` on one thread (the first scratch row): each robot's search is small (at
    most ``max_cells`` cells), so a thread launch (about 0.35 ms on 2 cores) costs more than it saves."""
    for b in range(mem.shape[0]):
        out[b] = deadend_row(mem, pos, heading, goal, radius, max_cells, mark, queue, qdist, stamps, 0, b)


def make_deadend_scratch(n_chunks: int, H: int, W: int, max_cells: int) -> tuple:
    """Scratch for :func:`deadend_batch`: ``(mark [C, H*W] int32 zeros, queue, qdist [C, max_cells + 1]
    int32, stamps [C] int64 zeros)``. Allocate once and reuse across steps."""
    return (
        np.zeros((n_chunks, H * W), dtype=np.int32),
        np.empty((n_chunks, max_cells + 1), dtype=np.int32),
        np.empty((n_chunks, max_cells + 1), dtype=np.int32),
        np.zeros(n_chunks, dtype=np.int64),
    )


__all__ = ["deadend_batch", "deadend_one", "make_deadend_scratch"]
