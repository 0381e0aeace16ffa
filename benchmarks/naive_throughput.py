"""Naive-rollout throughput (robot-steps/s) on 100 x 100 office maps, against a per-robot reference and
against the floor.

The reference is the straightforward design: numpy + scipy.csgraph BFS, one robot at a time,
replanning only when a newly seen obstacle lies on the current plan. Both produce the same paths
(checked here on the reference's domains).

The floor is the work no pi_0 rollout can skip, in one compiled loop per robot (:func:`floor_replay`):
replay the robot's recorded path and, at every step, look (the vision stencil into the memory) and
repair the freespace field for the obstacles just seen (the same repair kernel, applied every step:
the exact field, with no plan test). ``floor_ratio_B*`` is the floor's rate over the rollout's: how
many times the floor's cost one robot-step of the real planner costs. Prints one JSON object.

    python benchmarks/naive_throughput.py [--sizes 20 1024] [--ref-domains 20]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import torch
from numba import njit, prange
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

torch.set_num_threads(1)

from torchnav.world.env import EnvConfig, make_world  # noqa: E402
from torchnav.world.kernels import bfs_into, repair_blocked  # noqa: E402
from torchnav.world.office import office  # noqa: E402
from torchnav.world.planning import naive_rollout  # noqa: E402

DR = np.array([-1, 0, 1, 0])
DC = np.array([0, 1, 0, -1])


_GEOMETRY: dict = {}


def _geometry(H: int, W: int):
    """Per-shape index arrays of the state graph (computed once): every (state, successor) pair."""
    if (H, W) not in _GEOMETRY:
        r, c, h = np.meshgrid(np.arange(H), np.arange(W), np.arange(4), indexing="ij")
        s = ((r * W + c) * 4 + h).ravel()
        cell = (r * W + c).ravel()
        turns = [((r * W + c) * 4 + hs).ravel() for hs in ((h + 3) % 4, (h + 1) % 4)]
        fr, fc = (r + DR[h]).ravel(), (c + DC[h]).ravel()
        inb = (fr >= 0) & (fr < H) & (fc >= 0) & (fc < W)
        fcell = np.where(inb, fr.clip(0, H - 1) * W + fc.clip(0, W - 1), 0)
        fwd = fcell * 4 + h.ravel()
        _GEOMETRY[(H, W)] = (s, cell, turns, fwd, fcell, inb)
    return _GEOMETRY[(H, W)]


def scipy_field(occ: np.ndarray, goal) -> np.ndarray:
    """``[H, W, 4]`` state distances via a reverse-graph BFS in scipy.csgraph (one super source)."""
    H, W = occ.shape
    n = H * W * 4
    s, cell, turns, fwd, fcell, inb = _geometry(H, W)
    flat = occ.ravel()
    free = ~flat[cell]
    ok = free & inb & ~flat[fcell]
    g = (goal[0] * W + goal[1]) * 4
    # reverse edges: successor -> state (distances to the goal are distances from it in reverse)
    src = np.concatenate([turns[0][free], turns[1][free], fwd[ok], np.full(4, n)])
    dst = np.concatenate([s[free], s[free], s[ok], np.arange(g, g + 4)])
    m = csr_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(n + 1, n + 1))
    d = shortest_path(m, method="D", unweighted=True, indices=n)[:n] - 1
    return d.reshape(H, W, 4)


def reference_rollout(domain, offsets: np.ndarray, cap: int):
    """pi_0 for one robot, lazily replanned. Returns (steps, path list)."""
    occ_true = domain.occupied
    H, W = occ_true.shape
    mem = np.zeros((H, W), np.int8)
    r, c = domain.start
    h = domain.start_heading

    def look(r, c):
        new = []
        for dr, dc in offsets:
            rr, cc = r + dr, c + dc
            if 0 <= rr < H and 0 <= cc < W and mem[rr, cc] == 0:
                mem[rr, cc] = 1 if occ_true[rr, cc] else -1
                if occ_true[rr, cc]:
                    new.append((rr, cc))
        return new

    look(r, c)
    plan, steps, path = None, 0, [(r, c, h)]
    while (r, c) != domain.goal and steps < cap:
        if plan is None:
            occ = mem == 1
            d = scipy_field(occ, domain.goal)
            plan, s = [], (r, c, h)
            while (s[0], s[1]) != domain.goal:
                fr, fc = s[0] + DR[s[2]], s[1] + DC[s[2]]
                ok = 0 <= fr < H and 0 <= fc < W and not occ[fr, fc]
                cand = [(fr, fc, s[2]) if ok else s, (s[0], s[1], (s[2] + 3) % 4), (s[0], s[1], (s[2] + 1) % 4)]
                a = int(np.argmin([d[x] for x in cand]))
                plan.append((cand[a], a))
                s = cand[a]
        (nxt, a) = plan.pop(0)
        if a == 0:
            fr, fc = r + DR[h], c + DC[h]
            if 0 <= fr < H and 0 <= fc < W and not occ_true[fr, fc]:
                r, c = fr, fc
        else:
            h = (h + (3 if a == 1 else 1)) % 4
        steps += 1
        path.append((r, c, h))
        new = set(look(r, c))
        if new and any((s[0], s[1]) in new for s, _ in plan):
            plan = None
    return steps, path


@njit(parallel=True, cache=True, nogil=True)
def floor_replay(occ_true, goals, traj, steps, offs, mem0, n_chunks):
    """The floor of a pi_0 rollout: each robot's recorded states ``traj [B, T, 3]`` (its first
    ``steps [B] + 1`` rows) replayed with the vision, the memory and an exact field repair per step, and
    nothing else (no action choice, no plan test). ``occ_true [B, H, W] uint8``, ``goals [B, 2]``,
    ``offs [V, 2]``, ``mem0 [B, H, W] int8`` the initial memory (copied). Returns ``[B] int64`` the
    field states re-valued per robot (so that the work cannot be optimised away)."""
    B, H, W = occ_true.shape
    n = H * W * 4
    V = offs.shape[0]
    out = np.zeros(B, dtype=np.int64)
    for ch in prange(n_chunks):
        mem = np.empty((H, W), dtype=np.int8)
        occ = np.empty((H, W), dtype=np.uint8)
        dist = np.empty((H, W, 4), dtype=np.int32)
        queue = np.empty(n, dtype=np.int32)
        todo = np.empty((V, 2), dtype=np.int64)
        mark = np.zeros(n, dtype=np.uint8)
        inv = np.empty(n, dtype=np.int32)
        tent = np.empty(n, dtype=np.int32)
        fifo_s = np.empty(3 * n + 1, dtype=np.int32)
        fifo_d = np.empty(3 * n + 1, dtype=np.int32)
        for b in range(ch * B // n_chunks, (ch + 1) * B // n_chunks):
            for rr in range(H):
                for cc in range(W):
                    mem[rr, cc] = mem0[b, rr, cc]
                    occ[rr, cc] = 1 if mem0[b, rr, cc] == 1 else 0
            total = 0
            for t in range(steps[b] + 1):
                r = traj[b, t, 0]
                c = traj[b, t, 1]
                k = 0
                for j in range(V):
                    rr = r + offs[j, 0]
                    cc = c + offs[j, 1]
                    if 0 <= rr < H and 0 <= cc < W and mem[rr, cc] == 0:
                        if occ_true[b, rr, cc]:
                            mem[rr, cc] = 1
                            occ[rr, cc] = 1
                            todo[k, 0] = rr
                            todo[k, 1] = cc
                            k += 1
                        else:
                            mem[rr, cc] = -1
                if t == 0:
                    bfs_into(occ, goals[b, 0], goals[b, 1], dist, queue)
                elif k:
                    total += repair_blocked(occ, dist, todo, k, mark, inv, tent, fifo_s, fifo_d)
            out[b] = total
    return out


def floor_rate(world, repeats: int) -> float:
    """The floor's robot-steps/s on ``world``'s recorded pi_0 paths (best of ``repeats``)."""
    state, traj = naive_rollout(world, record=True)
    steps = state.steps.numpy().astype(np.int64)
    args = (np.ascontiguousarray(world.occupied.numpy().astype(np.uint8)), world.goal.numpy().astype(np.int64),
            np.ascontiguousarray(traj.numpy().transpose(1, 0, 2).astype(np.int32)), steps,
            world.offsets.numpy().astype(np.int64), np.ascontiguousarray(world.initial_memory().numpy()))
    import numba

    chunks = 4 * numba.get_num_threads()
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        floor_replay(*args, chunks)
        best = max(best, int(steps.sum()) / (time.perf_counter() - t))
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 1024])
    ap.add_argument("--ref-domains", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    config = EnvConfig()
    import numba

    out = {"benchmark": "naive_throughput", "machine": platform.processor() or platform.machine(),
           "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(), "map": "office 100x100, vision paper r=5"}
    domains = office(n=max(args.sizes), seed=0)
    warm = make_world(domains[:2], config)
    naive_rollout(warm)  # compile / warm the kernels
    floor_rate(warm, 1)
    for B in args.sizes:
        best = None
        world = make_world(domains[:B], config)  # |p*| and the true fields: not part of the rollout
        for _ in range(args.repeats):
            t = time.perf_counter()
            state, _ = naive_rollout(world)
            dt = time.perf_counter() - t
            rate = int(state.steps.sum()) / dt
            best = rate if best is None else max(best, rate)
        out[f"torchnav_B{B}_robot_steps_per_s"] = round(best)
        floor = floor_rate(world, args.repeats)
        out[f"floor_B{B}_robot_steps_per_s"] = round(floor)
        out[f"floor_ratio_B{B}"] = round(floor / best, 2)
    # reference, and a path-equality check on its domains
    ref_doms = domains[: args.ref_domains]
    world = make_world(ref_doms, config)
    _, traj = naive_rollout(world, record=True)
    offs = world.offsets.numpy()
    t = time.perf_counter()
    total, same = 0, True
    for b, d in enumerate(ref_doms):
        steps, path = reference_rollout(d, offs, int(world.cap[b]))
        total += steps
        same &= [tuple(x) for x in traj[: len(path), b].tolist()] == path
    dt = time.perf_counter() - t
    out["reference_robot_steps_per_s"] = round(total / dt)
    out["reference_paths_identical"] = bool(same)
    for B in args.sizes:
        out[f"ratio_B{B}"] = round(out[f"torchnav_B{B}_robot_steps_per_s"] / out["reference_robot_steps_per_s"], 1)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
