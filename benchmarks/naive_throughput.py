"""Naive-rollout throughput (robot-steps/s) on 100 x 100 office maps, against a per-robot reference.

The reference is the straightforward design: numpy + scipy.csgraph BFS, one robot at a time,
replanning only when a newly seen obstacle lies on the current plan. Both produce the same paths
(checked here on the reference's domains). Prints one JSON object.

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
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

torch.set_num_threads(1)

from torchnav.world.env import EnvConfig, make_world  # noqa: E402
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
    naive_rollout(make_world(domains[:2], config))  # compile / warm the kernels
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
