"""Compiled (numba) graph kernels on the ``(row, col, heading)`` state space.

These are the sequential parts of the world model that tensors express badly: queue BFS and the
incremental repair of a distance field when cells change. Every kernel works on numpy arrays (a CPU
torch tensor's ``.numpy()`` shares its memory) and has a batched ``prange`` twin.

State space: ``(r, c, h)`` with headings ``0 = N, 1 = E, 2 = S, 3 = W``. From ``(r, c, h)`` the
actions lead to (:mod:`torchnav.world.headings`): forward ``(r + DR[h], c + DC[h], h)`` if that cell is
free (else the state itself), left ``(r, c, (h + 3) % 4)``, right ``(r, c, (h + 1) % 4)``. Distances count
actions to reach *any* state on the goal cell; states on occupied cells have distance ``INF``.

Arrays: ``occ [H, W] uint8`` (nonzero = occupied), ``dist [H, W, 4] int32``.

Tested in tests/world/test_planning.py (against tests/world/reference.py).
"""

from __future__ import annotations

import heapq

import numpy as np
from numba import njit, prange

from torchnav.world.headings import DC_NP, DR_NP, left_of_jit, right_of_jit

INF = np.int32(1 << 30)

_OPTS = dict(cache=True, nogil=True)


@njit(**_OPTS)
def bfs_into(occ, goal_r, goal_c, dist, queue):
    """Exact state distance to the goal cell, written into ``dist [H, W, 4]``.

    ``queue`` is scratch of at least ``H * W * 4`` int32. An occupied goal leaves everything INF.
    """
    H, W = occ.shape
    dist[:] = INF
    if occ[goal_r, goal_c]:
        return
    tail = 0
    for h in range(4):
        dist[goal_r, goal_c, h] = 0
        queue[tail] = (goal_r * W + goal_c) * 4 + h
        tail += 1
    head = 0
    while head < tail:
        s = queue[head]
        head += 1
        h = s & 3
        cell = s >> 2
        r = cell // W
        c = cell - r * W
        d = dist[r, c, h] + 1
        # predecessors by a turn: (h+1) turned left gives h, (h+3) turned right gives h
        for hp in (right_of_jit(h), left_of_jit(h)):
            if dist[r, c, hp] > d:
                dist[r, c, hp] = d
                queue[tail] = (r * W + c) * 4 + hp
                tail += 1
        pr = r - DR_NP[h]
        pc = c - DC_NP[h]
        if 0 <= pr < H and 0 <= pc < W and occ[pr, pc] == 0 and dist[pr, pc, h] > d:
            dist[pr, pc, h] = d
            queue[tail] = (pr * W + pc) * 4 + h
            tail += 1


@njit(parallel=True, **_OPTS)
def bfs_batch(occ, goals, dist):
    """Batched :func:`bfs_into`: ``occ [B, H, W] uint8``, ``goals [B, 2] int64``, ``dist [B, H, W, 4]``."""
    B, H, W = occ.shape
    for b in prange(B):
        queue = np.empty(H * W * 4, dtype=np.int32)
        bfs_into(occ[b], goals[b, 0], goals[b, 1], dist[b], queue)


@njit(**_OPTS)
def naive_action(occ, dist, r, c, h):
    """First action of a shortest plan from ``(r, c, h)``; ties go forward, then left, then right."""
    H, W = occ.shape
    fr = r + DR_NP[h]
    fc = c + DC_NP[h]
    if 0 <= fr < H and 0 <= fc < W and occ[fr, fc] == 0:
        best = dist[fr, fc, h]
    else:
        best = dist[r, c, h]  # a blocked forward leaves the state unchanged
    a = 0
    dl = dist[r, c, left_of_jit(h)]
    if dl < best:
        best = dl
        a = 1
    if dist[r, c, right_of_jit(h)] < best:
        a = 2
    return a


@njit(**_OPTS)
def _has_support(occ, dist, mark, r, c, h, W, H):
    """True when some unmarked successor of (r, c, h) has distance exactly one less."""
    want = dist[r, c, h] - 1
    fr = r + DR_NP[h]
    fc = c + DC_NP[h]
    if 0 <= fr < H and 0 <= fc < W and occ[fr, fc] == 0:
        if mark[(fr * W + fc) * 4 + h] == 0 and dist[fr, fc, h] == want:
            return True
    for hs in (left_of_jit(h), right_of_jit(h)):
        if mark[(r * W + c) * 4 + hs] == 0 and dist[r, c, hs] == want:
            return True
    return False


@njit(**_OPTS)
def _settle(occ, dist, mark, inv, n_inv, tent, fifo_s, fifo_d):
    """Dijkstra over the marked states ``inv[:n_inv]`` whose tentative values are already in ``dist``.

    Unit edge costs, so seeds sorted by value merged with a FIFO of relaxed states is an exact
    priority queue. The seeds are counting-sorted (``fifo_d`` holds the counts, then is reused as the
    FIFO's values; ``tent`` receives the sorted seeds). Marks: 1 = pending, 2 = settled; cleared on return.
    """
    H, W = occ.shape
    # counting sort of the finite seeds by tentative value
    lo = INF
    hi = -1
    for j in range(n_inv):
        s = inv[j]
        v = dist[(s >> 2) // W, (s >> 2) % W, s & 3]
        if v < INF:
            lo = min(lo, v)
            hi = max(hi, v)
    n_seed = 0
    if hi >= 0:
        span = hi - lo + 1
        for i in range(span + 1):
            fifo_d[i] = 0
        for j in range(n_inv):
            s = inv[j]
            v = dist[(s >> 2) // W, (s >> 2) % W, s & 3]
            if v < INF:
                fifo_d[v - lo + 1] += 1
                n_seed += 1
        for i in range(span):
            fifo_d[i + 1] += fifo_d[i]
        for j in range(n_inv):
            s = inv[j]
            v = dist[(s >> 2) // W, (s >> 2) % W, s & 3]
            if v < INF:
                tent[fifo_d[v - lo]] = s
                fifo_d[v - lo] += 1
    i_seed = 0
    f_head = 0
    f_tail = 0
    while True:
        # pop the smaller of the next seed and the FIFO head (seed values are re-read: a seed whose
        # value dropped through the FIFO is stale and skipped below)
        if i_seed < n_seed:
            ss = tent[i_seed]
            sv = dist[(ss >> 2) // W, (ss >> 2) % W, ss & 3]
        if i_seed < n_seed and (f_head == f_tail or sv <= fifo_d[f_head]):
            s = ss
            val = sv
            i_seed += 1
        elif f_head < f_tail:
            s = fifo_s[f_head]
            val = fifo_d[f_head]
            f_head += 1
        else:
            break
        h = s & 3
        cell = s >> 2
        r = cell // W
        c = cell - r * W
        if mark[s] != 1 or dist[r, c, h] != val:
            continue
        mark[s] = 2
        d = val + 1
        for hp in (right_of_jit(h), left_of_jit(h)):
            sp = (r * W + c) * 4 + hp
            if mark[sp] == 1 and dist[r, c, hp] > d:
                dist[r, c, hp] = d
                fifo_s[f_tail] = sp
                fifo_d[f_tail] = d
                f_tail += 1
        pr = r - DR_NP[h]
        pc = c - DC_NP[h]
        if 0 <= pr < H and 0 <= pc < W and occ[pr, pc] == 0:
            sp = (pr * W + pc) * 4 + h
            if mark[sp] == 1 and dist[pr, pc, h] > d:
                dist[pr, pc, h] = d
                fifo_s[f_tail] = sp
                fifo_d[f_tail] = d
                f_tail += 1
    for j in range(n_inv):
        mark[inv[j]] = 0


@njit(**_OPTS)
def repair_blocked(occ, dist, cells, n_cells, mark, inv, tent, fifo_s, fifo_d):
    """Repair ``dist`` after the cells ``cells[:n_cells] [k, 2]`` became occupied (already set in ``occ``).

    Distances can only grow. States whose every shortest continuation used a new obstacle are
    invalidated (in order of propagation), then re-valued by a small Dijkstra from their still valid
    successors. Returns the number of states re-valued. ``mark, inv, tent, fifo_s, fifo_d`` are
    scratch from :func:`repair_scratch`.
    """
    H, W = occ.shape
    n_inv = 0
    for k in range(n_cells):
        r = cells[k, 0]
        c = cells[k, 1]
        for h in range(4):
            s = (r * W + c) * 4 + h
            if mark[s] == 0 and dist[r, c, h] < INF:
                mark[s] = 1
                inv[n_inv] = s
                n_inv += 1
    i = 0
    while i < n_inv:
        v = inv[i]
        i += 1
        h = v & 3
        cell = v >> 2
        r = cell // W
        c = cell - r * W
        dv1 = dist[r, c, h] + 1
        # predecessors of v by a turn live in the same cell: if the cell is blocked they are marked
        if occ[r, c] == 0:
            for hp in (right_of_jit(h), left_of_jit(h)):
                sp = (r * W + c) * 4 + hp
                if mark[sp] == 0 and dist[r, c, hp] == dv1 and not _has_support(occ, dist, mark, r, c, hp, W, H):
                    mark[sp] = 1
                    inv[n_inv] = sp
                    n_inv += 1
        pr = r - DR_NP[h]
        pc = c - DC_NP[h]
        if 0 <= pr < H and 0 <= pc < W and occ[pr, pc] == 0:
            sp = (pr * W + pc) * 4 + h
            if mark[sp] == 0 and dist[pr, pc, h] == dv1 and not _has_support(occ, dist, mark, pr, pc, h, W, H):
                mark[sp] = 1
                inv[n_inv] = sp
                n_inv += 1
    if n_inv == 0:
        return 0
    for j in range(n_inv):
        s = inv[j]
        dist[(s >> 2) // W, (s >> 2) % W, s & 3] = INF
    # tentative value from still valid successors
    for j in range(n_inv):
        s = inv[j]
        h = s & 3
        cell = s >> 2
        r = cell // W
        c = cell - r * W
        if occ[r, c]:
            continue
        best = INF
        fr = r + DR_NP[h]
        fc = c + DC_NP[h]
        if 0 <= fr < H and 0 <= fc < W and occ[fr, fc] == 0 and mark[(fr * W + fc) * 4 + h] == 0:
            best = min(best, dist[fr, fc, h] + 1)
        for hs in (left_of_jit(h), right_of_jit(h)):
            if mark[(r * W + c) * 4 + hs] == 0:
                best = min(best, dist[r, c, hs] + 1)
        dist[r, c, h] = min(best, INF)
    _settle(occ, dist, mark, inv, n_inv, tent, fifo_s, fifo_d)
    return n_inv


@njit(**_OPTS)
def repair_freed(occ, dist, cells, n_cells, mark, ring):
    """Repair ``dist`` after the cells ``cells[:n_cells] [k, 2]`` became free (already cleared in ``occ``).

    Distances can only shrink. Every state of a freed cell is re-valued from its successors, then
    decreases are pushed to predecessors with a FIFO label-correcting pass (``ring``: an int32 ring
    buffer of at least ``H*W*4``; ``mark``, all zero, flags queued states so none is queued twice).
    Returns the number of distance decreases.
    """
    H, W = occ.shape
    n = ring.shape[0]
    head = 0
    size = 0
    n_changed = 0
    for k in range(n_cells):
        r = cells[k, 0]
        c = cells[k, 1]
        for h in range(4):
            s = (r * W + c) * 4 + h
            if mark[s] == 0:
                mark[s] = 1
                ring[(head + size) % n] = s
                size += 1
    while size > 0:
        s = ring[head]
        head = (head + 1) % n
        size -= 1
        mark[s] = 0
        h = s & 3
        cell = s >> 2
        r = cell // W
        c = cell - r * W
        # pull: best value from the successors (needed for freed states, harmless for others)
        best = dist[r, c, h]
        fr = r + DR_NP[h]
        fc = c + DC_NP[h]
        if 0 <= fr < H and 0 <= fc < W and occ[fr, fc] == 0:
            best = min(best, dist[fr, fc, h] + 1)
        for hs in (left_of_jit(h), right_of_jit(h)):
            best = min(best, dist[r, c, hs] + 1)
        if best < dist[r, c, h]:
            dist[r, c, h] = best
            n_changed += 1
        d = dist[r, c, h]
        if d >= INF:
            continue
        d = d + 1
        # push: predecessors that improve through this state
        for hp in (right_of_jit(h), left_of_jit(h)):
            if dist[r, c, hp] > d:
                dist[r, c, hp] = d
                n_changed += 1
                sp = (r * W + c) * 4 + hp
                if mark[sp] == 0:
                    mark[sp] = 1
                    ring[(head + size) % n] = sp
                    size += 1
        pr = r - DR_NP[h]
        pc = c - DC_NP[h]
        if 0 <= pr < H and 0 <= pc < W and occ[pr, pc] == 0 and dist[pr, pc, h] > d:
            dist[pr, pc, h] = d
            n_changed += 1
            sp = (pr * W + pc) * 4 + h
            if mark[sp] == 0:
                mark[sp] = 1
                ring[(head + size) % n] = sp
                size += 1
    return n_changed


def repair_scratch(H: int, W: int) -> tuple:
    """Scratch for one :func:`repair_blocked` / :func:`repair_freed` caller: ``(mark, inv, tent, fifo_s, fifo_d)``.

    ``mark`` is zero and must stay so between calls (the kernels clear what they set); the FIFO
    buffers hold up to three relaxations per state.
    """
    n = H * W * 4
    return (np.zeros(n, dtype=np.uint8), np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int32),
            np.empty(3 * n + 1, dtype=np.int32), np.empty(3 * n + 1, dtype=np.int32))


def make_scratch(n_chunks: int, H: int, W: int) -> tuple:
    """Per-chunk scratch for :func:`update_batch`: :func:`repair_scratch` with a leading ``[C]`` axis.

    Allocated once per field: fresh large buffers on every step cost page faults that dominate.
    """
    one = repair_scratch(H, W)
    return tuple(np.zeros((n_chunks,) + a.shape, dtype=a.dtype) for a in one)


@njit(**_OPTS)
def update_robot(occ, dist, cells, newmask, value, todo, mark, inv, tent, fifo_s, fifo_d):
    """One robot of :func:`update_batch`: ``occ [H, W]``, ``dist [H, W, 4]``, ``cells [V, 2]``,
    ``newmask [V]``, ``todo [V, 2] int64`` scratch. Returns the states re-valued."""
    k = 0
    for j in range(cells.shape[0]):
        if newmask[j]:
            r = cells[j, 0]
            c = cells[j, 1]
            if occ[r, c] != value:
                occ[r, c] = value
                todo[k, 0] = r
                todo[k, 1] = c
                k += 1
    if k == 0:
        return 0
    if value:
        return repair_blocked(occ, dist, todo, k, mark, inv, tent, fifo_s, fifo_d)
    return repair_freed(occ, dist, todo, k, mark, fifo_s)


@njit(parallel=True, **_OPTS)
def update_batch(occ, dist, cells, newmask, value, mark, inv, tent, fifo_s, fifo_d):
    """Apply newly seen cells to every robot's field and repair it.

    ``occ [B, H, W] uint8`` and ``dist [B, H, W, 4] int32`` are updated in place; ``cells [B, V, 2]``
    and ``newmask [B, V] bool`` say which stencil cells changed; ``value`` is the new ``occ`` value
    (1: cells became occupied, distances grow; 0: cells became free, distances shrink). Robots are
    split into ``C`` chunks, one per row of the scratch arrays from :func:`make_scratch`.
    Returns ``[B] int64`` states re-valued per robot. Launching the threads costs about 0.35 ms on a
    2-core machine, so few robots with new cells go to :func:`update_batch_serial` (same result).
    """
    B = occ.shape[0]
    V = cells.shape[1]
    n_chunks = mark.shape[0]
    out = np.zeros(B, dtype=np.int64)
    for ch in prange(n_chunks):
        todo = np.empty((V, 2), dtype=np.int64)
        # robots interleaved over the chunks: a batch is pool- or domain-major, and neighbours tend to
        # finish together, so contiguous chunks would leave one thread with all the work
        for b in range(ch, B, n_chunks):
            out[b] = update_robot(occ[b], dist[b], cells[b], newmask[b], value, todo,
                                  mark[ch], inv[ch], tent[ch], fifo_s[ch], fifo_d[ch])
    return out


@njit(**_OPTS)
def update_batch_serial(occ, dist, cells, newmask, value, mark, inv, tent, fifo_s, fifo_d):
    """:func:`update_batch` on one thread (the first row of the scratch arrays)."""
    B = occ.shape[0]
    out = np.zeros(B, dtype=np.int64)
    todo = np.empty((cells.shape[1], 2), dtype=np.int64)
    for b in range(B):
        out[b] = update_robot(occ[b], dist[b], cells[b], newmask[b], value, todo,
                              mark[0], inv[0], tent[0], fifo_s[0], fifo_d[0])
    return out


@njit(**_OPTS)
def label_regions(occ):
    """``[H, W] int64`` labels of 4-connected free regions of ``occ [H, W] uint8`` (``-1`` on obstacles),
    numbered 0, 1, ... in row-major order of each region's first cell."""
    H, W = occ.shape
    labels = np.full((H, W), -1, dtype=np.int64)
    stack = np.empty(H * W, dtype=np.int64)
    n = 0
    for r0 in range(H):
        for c0 in range(W):
            if occ[r0, c0] or labels[r0, c0] >= 0:
                continue
            labels[r0, c0] = n
            top = 0
            stack[top] = r0 * W + c0
            top += 1
            while top > 0:
                top -= 1
                cell = stack[top]
                r = cell // W
                c = cell % W
                for h in range(4):
                    rr = r + DR_NP[h]
                    cc = c + DC_NP[h]
                    if 0 <= rr < H and 0 <= cc < W and occ[rr, cc] == 0 and labels[rr, cc] < 0:
                        labels[rr, cc] = n
                        stack[top] = rr * W + cc
                        top += 1
            n += 1
    return labels


@njit(**_OPTS)
def apply_action(occ, r, c, h, a):
    """The transition: ``(r, c, h)`` after action ``a`` on ``occ [H, W]`` (a blocked forward stays put)."""
    H, W = occ.shape
    if a == 0:
        fr = r + DR_NP[h]
        fc = c + DC_NP[h]
        if 0 <= fr < H and 0 <= fc < W and occ[fr, fc] == 0:
            return fr, fc, h
        return r, c, h
    if a == 1:
        return r, c, left_of_jit(h)
    return r, c, right_of_jit(h)


@njit(**_OPTS)
def _plan_hits(occ, dist, pend, r, c, h, goal_r, goal_c):
    """Walk the greedy plan from ``(r, c, h)`` on ``dist``; True if it enters a cell flagged in ``pend``."""
    n = dist[r, c, h]
    for _ in range(n + 1):
        if r == goal_r and c == goal_c:
            return False
        r, c, h = apply_action(occ, r, c, h, naive_action(occ, dist, r, c, h))
        if pend[r, c]:
            return True
    return False


@njit(**_OPTS)
def naive_episode(occ_true, goal_r, goal_c, r, c, h, cap, offs, mem, occ, dist, queue, pend, pcells,
                  mark, inv, tent, fifo_s, fifo_d, traj):
    """One whole pi_0 episode, fused: vision, memory, lazy field repair and the move, in one loop.

    ``occ_true [H, W] uint8`` is the true map; ``mem [H, W] int8`` is the memory before the first
    observation (zeros, and +1 on cells outside the domain's own grid, which the field then treats as
    occupied) and receives the memory; ``occ``/``dist`` are scratch for the freespace field. The field is repaired only when a newly
    seen obstacle lies on the current greedy plan (``pend [H, W]`` flags obstacles seen but not yet
    applied, listed in ``pcells``): that takes exactly the same actions as repairing every step (see
    the README). ``traj [T, 3] int32`` receives the states when it has rows. Returns
    ``(steps, success)``.
    """
    H, W = occ_true.shape
    V = offs.shape[0]
    for rr in range(H):
        for cc in range(W):
            occ[rr, cc] = 1 if mem[rr, cc] == 1 else 0
    pend[:] = 0
    rec = traj.shape[0] > 0
    for k in range(V):
        rr = r + offs[k, 0]
        cc = c + offs[k, 1]
        if 0 <= rr < H and 0 <= cc < W:
            mem[rr, cc] = 1 if occ_true[rr, cc] else -1
            occ[rr, cc] = occ_true[rr, cc]
    bfs_into(occ, goal_r, goal_c, dist, queue)
    steps = 0
    if rec:
        traj[0, 0] = r
        traj[0, 1] = c
        traj[0, 2] = h
    npend = 0
    while not (r == goal_r and c == goal_c) and steps < cap:
        r, c, h = apply_action(occ_true, r, c, h, naive_action(occ, dist, r, c, h))
        steps += 1
        if rec:
            traj[steps, 0] = r
            traj[steps, 1] = c
            traj[steps, 2] = h
        new = False
        for k in range(V):
            rr = r + offs[k, 0]
            cc = c + offs[k, 1]
            if 0 <= rr < H and 0 <= cc < W and mem[rr, cc] == 0:
                if occ_true[rr, cc]:
                    mem[rr, cc] = 1
                    pend[rr, cc] = 1
                    pcells[npend, 0] = rr
                    pcells[npend, 1] = cc
                    npend += 1
                    new = True
                else:
                    mem[rr, cc] = -1
        if new and _plan_hits(occ, dist, pend, r, c, h, goal_r, goal_c):
            for j in range(npend):
                occ[pcells[j, 0], pcells[j, 1]] = 1
                pend[pcells[j, 0], pcells[j, 1]] = 0
            repair_blocked(occ, dist, pcells, npend, mark, inv, tent, fifo_s, fifo_d)
            npend = 0
    return steps, (r == goal_r and c == goal_c), r, c, h


@njit(parallel=True, **_OPTS)
def naive_episodes(occ_true, goals, starts, headings, caps, offs, mem, n_chunks, traj):
    """Batched :func:`naive_episode` over ``B`` robots (``prange`` over chunks with their own scratch).

    ``occ_true [B, H, W] uint8``, ``goals, starts [B, 2]``, ``headings, caps [B]``, ``offs [V, 2]``,
    ``mem [B, H, W] int8`` (the initial memory, filled), ``traj [B, T, 3] int32`` (``T = 0``: not recorded).
    Returns ``(steps [B] int64, success [B] bool, final [B, 3] int64)`` (final ``(row, col, heading)``).
    """
    B, H, W = occ_true.shape
    n = H * W * 4
    steps = np.zeros(B, dtype=np.int64)
    success = np.zeros(B, dtype=np.bool_)
    final = np.zeros((B, 3), dtype=np.int64)
    for ch in prange(n_chunks):
        lo = ch * B // n_chunks
        hi = (ch + 1) * B // n_chunks
        occ = np.empty((H, W), dtype=np.uint8)
        dist = np.empty((H, W, 4), dtype=np.int32)
        queue = np.empty(n, dtype=np.int32)
        pend = np.empty((H, W), dtype=np.uint8)
        pcells = np.empty((H * W, 2), dtype=np.int64)
        mark = np.zeros(n, dtype=np.uint8)
        inv = np.empty(n, dtype=np.int32)
        tent = np.empty(n, dtype=np.int32)
        fifo_s = np.empty(3 * n + 1, dtype=np.int32)
        fifo_d = np.empty(3 * n + 1, dtype=np.int32)
        for b in range(lo, hi):
            s, ok, fr, fc, fh = naive_episode(occ_true[b], goals[b, 0], goals[b, 1], starts[b, 0], starts[b, 1], headings[b],
                                  caps[b], offs, mem[b], occ, dist, queue, pend, pcells, mark, inv, tent, fifo_s,
                                  fifo_d, traj[b])
            steps[b] = s
            success[b] = ok
            final[b, 0] = fr
            final[b, 1] = fc
            final[b, 2] = fh
    return steps, success, final


# --------------------------------------------------------------------------------------------------
# the cautious planner: unknown cells cost more than known free ones
# --------------------------------------------------------------------------------------------------
@njit(**_OPTS)
def cautious_field(mem, goal_r, goal_c, unknown_cost, dist):
    """Weighted state distance to the goal cell on a memory map, written into ``dist [H, W, 4] float64``.

    ``mem [H, W] int8`` is ``-1 free / 0 unknown / +1 occupied``. A turn costs 1, a forward into a known
    free cell (or the goal cell) 1, into an unknown cell ``unknown_cost``; known occupied cells cannot
    be entered. Dijkstra from the goal states backwards. With ``unknown_cost = 1`` this is the
    freespace field of pi_0 (as float).
    """
    H, W = mem.shape
    dist[:] = np.inf
    heap = [(0.0, goal_r, goal_c, 0)]
    for h in range(4):
        dist[goal_r, goal_c, h] = 0.0
        heap.append((0.0, goal_r, goal_c, h))
    heapq.heapify(heap)
    while heap:
        d, r, c, h = heapq.heappop(heap)
        if d > dist[r, c, h]:
            continue
        nd = d + 1.0
        for h2 in (right_of_jit(h), left_of_jit(h)):  # (r, c, h2) turns into (r, c, h)
            if nd < dist[r, c, h2]:
                dist[r, c, h2] = nd
                heapq.heappush(heap, (nd, r, c, h2))
        pr, pc = r - DR_NP[h], c - DC_NP[h]  # (pr, pc, h) moves forward into (r, c)
        if 0 <= pr < H and 0 <= pc < W and mem[pr, pc] != 1:
            w = unknown_cost if (mem[r, c] == 0 and not (r == goal_r and c == goal_c)) else 1.0
            nd = d + w
            if nd < dist[pr, pc, h]:
                dist[pr, pc, h] = nd
                heapq.heappush(heap, (nd, pr, pc, h))


@njit(**_OPTS)
def cautious_action(mem, dist, r, c, h, goal_r, goal_c, unknown_cost):
    """First action of a cheapest path on ``dist`` (from :func:`cautious_field`, with the same costs:
    the goal cell costs 1 even while unknown); ties forward, left, right. A forward into a known
    obstacle or off the grid is never chosen."""
    H, W = mem.shape
    best = np.inf
    a = 0
    tr, tc = r + DR_NP[h], c + DC_NP[h]
    if 0 <= tr < H and 0 <= tc < W and mem[tr, tc] != 1:
        unknown = mem[tr, tc] == 0 and not (tr == goal_r and tc == goal_c)
        best = (unknown_cost if unknown else 1.0) + dist[tr, tc, h]
    left = 1.0 + dist[r, c, left_of_jit(h)]
    if left < best:
        best, a = left, 1
    right = 1.0 + dist[r, c, right_of_jit(h)]
    if right < best:
        a = 2
    return a


@njit(parallel=True, **_OPTS)
def cautious_actions(mem, pos, heading, goals, live, unknown_cost, out):
    """Batched: ``out [B] int64`` the cautious planner's action for every ``live`` robot, replanning
    from scratch on ``mem [B, H, W] int8`` (robots in parallel)."""
    B, H, W = mem.shape
    for b in prange(B):
        if not live[b]:
            continue
        dist = np.empty((H, W, 4), dtype=np.float64)
        cautious_field(mem[b], goals[b, 0], goals[b, 1], unknown_cost, dist)
        out[b] = cautious_action(mem[b], dist, pos[b, 0], pos[b, 1], heading[b], goals[b, 0], goals[b, 1], unknown_cost)


# --------------------------------------------------------------------------------------------------
# the weighted planner: unknown cells cost what a prior says (the learned planner's field)
# --------------------------------------------------------------------------------------------------
#: integer cost of one action in the weighted field (a turn, a forward into a known free cell); the
#: cost of entering an unknown cell is ``UNIT + round(UNIT * lam * q)``, so costs are exact integers
#: and Dial's bucket queue replaces a binary heap (about 10x faster than :func:`cautious_field`)
UNIT = 16


@njit(inline="always", **_OPTS)
def _push(node, nxt, head, ne, s, bucket):
    """Put state ``s`` on the front of ``bucket``'s list (entry ``ne``); returns the next free entry."""
    node[ne] = s
    nxt[ne] = head[bucket]
    head[bucket] = ne
    return ne + 1


@njit(**_OPTS)
def weighted_field(mem, cost, maxc, goal_r, goal_c, dist, head, nxt, node, stop=-1):
    """Cheapest state cost to the goal cell on a memory map, written into ``dist [H, W, 4] int32``.

    ``mem [H, W] int8`` is ``-1 free / 0 unknown / +1 occupied``; ``cost [H, W] int32`` is what
    entering each cell costs while it is unknown (at least :data:`UNIT`), ``maxc`` at least its
    largest value (the bucket count is ``maxc + 1``: any count above the largest step cost gives the
    same field). A turn and a forward into a known free cell (or the goal cell) cost :data:`UNIT`;
    known occupied cells cannot be entered. Dial's algorithm (buckets of equal cost, reused
    round-robin) from the goal states backwards. Scratch: ``head [>= maxc + 1] int32``, ``nxt``,
    ``node [>= 3 H W * 4 + 4] int32``. With ``cost == UNIT`` everywhere this is ``UNIT`` times the
    freespace field of pi_0.

    ``stop`` (a state index ``(r * W + c) * 4 + h``, or -1): return as soon as that state is settled.
    Every state cheaper than it is then exact, which is all :func:`weighted_action` needs from it
    (a successor on a cheapest path is cheaper; one that is not settled yet costs more, so it can
    neither win nor tie). Entries of other states may be INF or upper bounds.
    """
    H, W = mem.shape
    dist[:] = INF
    K = max(maxc, UNIT) + 1
    head[:K] = -1
    ne = 0
    pending = 0
    for h in range(4):
        dist[goal_r, goal_c, h] = 0
        ne = _push(node, nxt, head, ne, (goal_r * W + goal_c) * 4 + h, 0)
        pending += 1
    d = 0
    while pending > 0:
        b = d % K
        while head[b] != -1:
            e = head[b]
            head[b] = nxt[e]
            pending -= 1
            s = node[e]
            h = s & 3
            cell = s >> 2
            r = cell // W
            c = cell - r * W
            if dist[r, c, h] != d:
                continue  # a stale entry: the state was settled cheaper
            if s == stop:
                return
            nd = d + UNIT
            for hp in (right_of_jit(h), left_of_jit(h)):  # (r, c, hp) turns into (r, c, h)
                if nd < dist[r, c, hp]:
                    dist[r, c, hp] = nd
                    ne = _push(node, nxt, head, ne, (r * W + c) * 4 + hp, nd % K)
                    pending += 1
            pr = r - DR_NP[h]
            pc = c - DC_NP[h]  # (pr, pc, h) moves forward into (r, c)
            if 0 <= pr < H and 0 <= pc < W and mem[pr, pc] != 1:
                w = cost[r, c] if (mem[r, c] == 0 and not (r == goal_r and c == goal_c)) else UNIT
                nd = d + w
                if nd < dist[pr, pc, h]:
                    dist[pr, pc, h] = nd
                    ne = _push(node, nxt, head, ne, (pr * W + pc) * 4 + h, nd % K)
                    pending += 1
        d += 1


@njit(**_OPTS)
def weighted_action(mem, cost, dist, r, c, h, goal_r, goal_c):
    """First action of a cheapest path on ``dist`` (from :func:`weighted_field` with the same
    ``cost``); ties forward, left, right. A forward into a known obstacle or off the grid is never
    chosen."""
    H, W = mem.shape
    best = np.int64(1) << 40
    a = 0
    tr, tc = r + DR_NP[h], c + DC_NP[h]
    if 0 <= tr < H and 0 <= tc < W and mem[tr, tc] != 1 and dist[tr, tc, h] < INF:
        unknown = mem[tr, tc] == 0 and not (tr == goal_r and tc == goal_c)
        best = (cost[tr, tc] if unknown else UNIT) + dist[tr, tc, h]
    left = UNIT + dist[r, c, left_of_jit(h)]
    if left < best:
        best, a = left, 1
    right = UNIT + dist[r, c, right_of_jit(h)]
    if right < best:
        a = 2
    return a


@njit(parallel=True, **_OPTS)
def weighted_actions(mem, cost, maxc, pos, heading, goals, live, n_chunks, out):
    """Batched: ``out [B] int64`` the weighted planner's action for every ``live [B] bool`` robot,
    replanning from scratch on ``mem [B, H, W] int8`` with ``cost [B, H, W] int32`` and ``maxc [B]``
    its per-robot maximum (computed once when the costs change, not per step; see
    :func:`weighted_field`; each search stops when the robot's own state is settled). Robots in
    ``n_chunks`` parallel chunks, each with its own scratch."""
    B, H, W = mem.shape
    n = H * W * 4
    per = (B + n_chunks - 1) // n_chunks
    for ch in prange(n_chunks):
        dist = np.empty((H, W, 4), dtype=np.int32)
        nxt = np.empty(3 * n + 8, dtype=np.int32)
        node = np.empty(3 * n + 8, dtype=np.int32)
        head = np.empty(UNIT + 1, dtype=np.int32)
        for b in range(ch * per, min(B, (ch + 1) * per)):
            if not live[b]:
                continue
            if maxc[b] + 1 > head.shape[0]:
                head = np.empty(maxc[b] + 1, dtype=np.int32)
            r0, c0, h0 = pos[b, 0], pos[b, 1], heading[b]
            weighted_field(mem[b], cost[b], maxc[b], goals[b, 0], goals[b, 1], dist, head, nxt, node,
                           (r0 * W + c0) * 4 + h0)
            out[b] = weighted_action(mem[b], cost[b], dist, r0, c0, h0, goals[b, 0], goals[b, 1])


@njit(parallel=True, **_OPTS)
def chessboard_distance(src, out):
    """``out [N, H, W] int32``: each cell's Chebyshev (chessboard) distance to the nearest nonzero cell
    of ``src [N, H, W] uint8`` of its map (0 on those; ``INF`` on a map without one). The two raster
    passes of the 8-neighbour chamfer transform, exact for this metric."""
    N, H, W = src.shape
    for n in prange(N):
        d = out[n]
        for r in range(H):
            for c in range(W):
                d[r, c] = 0 if src[n, r, c] else INF
        for r in range(H):
            for c in range(W):
                v = d[r, c]
                if v == 0:
                    continue
                for dr, dc in ((-1, -1), (-1, 0), (-1, 1), (0, -1)):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < H and 0 <= cc < W and d[rr, cc] + 1 < v:
                        v = d[rr, cc] + 1
                d[r, c] = v
        for r in range(H - 1, -1, -1):
            for c in range(W - 1, -1, -1):
                v = d[r, c]
                if v == 0:
                    continue
                for dr, dc in ((1, 1), (1, 0), (1, -1), (0, 1)):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < H and 0 <= cc < W and d[rr, cc] + 1 < v:
                        v = d[rr, cc] + 1
                d[r, c] = v
