"""Exact distances and the naive planner against independent plain-Python references."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import BIG, py_dist_array, random_domain
from reference import py_cheapest_action, state_distance, wavefront_distance
from torchnav.world import kernels
from torchnav.world.domain import make_domain
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.world.planning import MemoryField, naive_rollout, shortest_path


def _grid(rows):
    """'#' occupied, anything else free; returns [H, W] bool."""
    return np.array([[ch == "#" for ch in row] for row in rows], dtype=bool)


def _np(dist):
    d = dist.numpy().astype(np.int64)
    d[d >= kernels.INF] = BIG
    return d


# --- hand-computed distances -------------------------------------------------------------------
def test_corridor_distances_by_hand():
    # a 1 x 5 corridor, goal at col 4. Facing east at col 0: 4 forwards. Facing north: one right turn
    # then 4 forwards = 5. Facing west: two turns then 4 = 6.
    occ = _grid(["....."])
    d = state_distance(torch.from_numpy(occ)[None], torch.tensor([[0, 4]]))[0]
    N, E, S, W = range(4)
    assert d[0, 0, E] == 4 and d[0, 0, N] == 5 and d[0, 0, S] == 5 and d[0, 0, W] == 6
    assert d[0, 3, E] == 1 and d[0, 4, W] == 0  # every heading on the goal cell is at distance 0


def test_dead_end_and_turn_costs_by_hand():
    # rows:          goal at (2, 0). From (0, 0) facing south: forward, forward = 2.
    #   . # .        From (0, 2) facing south: the column 2 is a dead end at (2, 2)? no: (1, 2) free,
    #   . # .        (2, 2) free, then west along row 2: (2, 1), (2, 0). Path: F, F (to (2,2)), R (face
    #   . . .        west), F, F = 5 actions.
    occ = _grid([".#.", ".#.", "..."])
    d = state_distance(torch.from_numpy(occ)[None], torch.tensor([[2, 0]]))[0]
    assert d[0, 0, 2] == 2
    assert d[0, 2, 2] == 5
    # facing north at (0, 2): turn twice (2) + 5 = 7
    assert d[0, 2, 0] == 7
    assert d[0, 1, 0] >= kernels.INF  # obstacle


def test_dead_end_pocket_by_hand():
    # A pocket: the robot at (1, 1) facing north in a dead end must turn around (2) and walk out.
    #   # # #
    #   # . #
    #   # . #
    #   . . .   goal (3, 0)
    occ = _grid(["###", "#.#", "#.#", "..."])
    d = state_distance(torch.from_numpy(occ)[None], torch.tensor([[3, 0]]))[0]
    # (1,1) N: R, R (face S) = 2, F, F to (3,1) = 4, R (face W) = 5, F to (3,0) = 6
    assert d[1, 1, 0] == 6
    assert d[1, 1, 2] == 4  # facing south already: F, F, R, F


# --- against the plain-queue BFS -----------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(st.integers(2, 14), st.integers(2, 14), st.floats(0.0, 0.45), st.integers(0, 2**31 - 1))
def test_bfs_matches_plain_queue_bfs(H, W, p, seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((H, W)) < p
    g = (int(rng.integers(H)), int(rng.integers(W)))
    occ[g] = False
    ref = py_dist_array(occ, g)
    got = _np(state_distance(torch.from_numpy(occ)[None], torch.tensor([g]))[0])
    assert np.array_equal(got, ref)
    wave = _np(wavefront_distance(torch.from_numpy(occ)[None], torch.tensor([g]))[0])
    assert np.array_equal(wave, ref)


def test_pstar_matches_plain_bfs_on_random_maps(rng):
    doms = [random_domain(rng, 30, 25, 0.3, name=f"r{i}") for i in range(12)]
    world = make_world(doms)
    for b, d in enumerate(doms):
        ref = py_dist_array(d.occupied, d.goal)
        assert int(world.pstar[b]) == ref[d.start[0], d.start[1], 2]
        assert np.array_equal(_np(world.true_dist[b]), ref)


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 12), st.integers(3, 12), st.integers(0, 2**31 - 1))
def test_incremental_repair_equals_recompute(H, W, seed):
    """Blocking (and freeing) cells one batch at a time keeps the field exact."""
    rng = np.random.default_rng(seed)
    occ = (rng.random((H, W)) < 0.2).astype(np.uint8)
    g = (int(rng.integers(H)), int(rng.integers(W)))
    occ[g] = 0
    dist = np.empty((H, W, 4), dtype=np.int32)
    kernels.bfs_into(occ, g[0], g[1], dist, np.empty(H * W * 4, dtype=np.int32))
    mark, *bufs = kernels.repair_scratch(H, W)
    for _ in range(4):
        free = [tuple(x) for x in np.argwhere(occ == 0) if tuple(x) != g]
        if not free:
            break
        pick = np.array([free[i] for i in rng.choice(len(free), min(3, len(free)), replace=False)], dtype=np.int64)
        occ[pick[:, 0], pick[:, 1]] = 1
        kernels.repair_blocked(occ, dist, pick, len(pick), mark, *bufs)
        ref = py_dist_array(occ.astype(bool), g)
        assert np.array_equal(_np(torch.from_numpy(dist)), ref) and mark.sum() == 0
        blocked = np.argwhere(occ == 1)
        pick = blocked[rng.choice(len(blocked), min(2, len(blocked)), replace=False)].astype(np.int64)
        occ[pick[:, 0], pick[:, 1]] = 0
        kernels.repair_freed(occ, dist, pick, len(pick), mark, bufs[2])
        ref = py_dist_array(occ.astype(bool), g)
        assert np.array_equal(_np(torch.from_numpy(dist)), ref) and mark.sum() == 0


# --- the naive planner ---------------------------------------------------------------------------
def _reference_naive_path(domain, config, lazy: bool):
    """pi_0 by plain-Python replanning: every step (lazy=False) or only when a newly seen obstacle lies
    on the current plan (lazy=True). Tie-break forward, left, right. Returns [(r, c, h), ...]."""
    world = make_world([domain], config)
    state, seen = reset(world)
    plan = None
    path = [(*state.pos[0].tolist(), int(state.heading[0]))]
    while not bool(state.done[0]):
        mem = state.memory[0].numpy()
        occ = mem == 1
        r, c = state.pos[0].tolist()
        h = int(state.heading[0])
        if lazy and plan is not None:
            new_obst = {tuple(x) for x in seen.cells[0][seen.new_occupied[0]].tolist()}
            if any((pr, pc) in new_obst for pr, pc, _ in plan):
                plan = None
        if plan is None or not lazy:
            dist = py_dist_array(occ, domain.goal)
            plan, s = [], (r, c, h)
            while (s[0], s[1]) != domain.goal:
                cand = []
                fr, fc = s[0] + (-1, 0, 1, 0)[s[2]], s[1] + (0, 1, 0, -1)[s[2]]
                ok = 0 <= fr < occ.shape[0] and 0 <= fc < occ.shape[1] and not occ[fr, fc]
                cand.append((fr, fc, s[2]) if ok else s)
                cand.append((s[0], s[1], (s[2] + 3) % 4))
                cand.append((s[0], s[1], (s[2] + 1) % 4))
                vals = [dist[x] for x in cand]
                a = int(np.argmin(vals))  # first minimum: forward, then left, then right
                plan.append((cand[a][0], cand[a][1], a))  # (next row, next col, action)
                s = cand[a]
        a = plan.pop(0)[2]
        state, seen = step(world, state, torch.tensor([a]))
        path.append((*state.pos[0].tolist(), int(state.heading[0])))
    return path


@pytest.mark.parametrize("vision", ["paper", "disk"])
def test_naive_path_equals_replanning_every_step_and_lazily(rng, vision):
    config = EnvConfig(radius=5 if vision == "paper" else 3, vision=vision)
    doms = [random_domain(rng, 18, 16, 0.3, name=f"r{i}") for i in range(6)]
    world = make_world(doms, config)
    _, traj = naive_rollout(world, record=True)
    for b, d in enumerate(doms):
        every = _reference_naive_path(d, config, lazy=False)
        lazy = _reference_naive_path(d, config, lazy=True)
        assert every == lazy
        ours = [tuple(x) for x in traj[: len(every), b].tolist()]
        assert ours == every


def test_batched_equals_per_robot(rng):
    doms = [random_domain(rng, 20, 20, 0.3, name=f"r{i}") for i in range(5)]
    state, traj = naive_rollout(make_world(doms), record=True)
    for b, d in enumerate(doms):
        s1, t1 = naive_rollout(make_world([d]), record=True)
        T = len(t1)
        assert torch.equal(traj[:T, b], t1[:, 0])
        assert torch.equal(traj[T:, b], t1[-1:, 0].expand(len(traj) - T, 3))
        assert int(state.steps[b]) == int(s1.steps[0])


def test_naive_always_reaches_goal_and_never_enters_obstacles(rng):
    doms = [random_domain(rng, 25, 25, 0.35, name=f"r{i}") for i in range(8)]
    world = make_world(doms)
    state, traj = naive_rollout(world, record=True)
    assert bool(state.success.all())
    b = torch.arange(len(doms))
    for t in range(traj.shape[0]):
        assert not bool(world.occupied[b, traj[t, :, 0], traj[t, :, 1]].any())
    # memory agrees with the truth wherever it is known
    known = state.memory != 0
    assert torch.equal((state.memory == 1)[known], world.occupied[known])
    assert bool((state.steps >= world.pstar).all())


def test_field_stays_exact_along_a_rollout(rng):
    d = random_domain(rng, 22, 22, 0.3)
    world = make_world([d])
    state, seen = reset(world)
    lo = MemoryField(world, state, "free")
    hi = MemoryField(world, state, "occupied")
    while not bool(state.done.all()):
        state, seen = step(world, state, lo.naive_actions(state))
        lo.update(seen)
        hi.update(seen)
        mem = state.memory[0].numpy()
        assert np.array_equal(_np(lo.dist_t[0]), py_dist_array(mem == 1, d.goal))
        occ_hi = mem != -1
        occ_hi[d.goal] = False
        assert np.array_equal(_np(hi.dist_t[0]), py_dist_array(occ_hi, d.goal))


@pytest.mark.parametrize("unknown", ["free", "occupied"])
def test_parallel_and_serial_repair_kernels_agree(rng, unknown, monkeypatch):
    """MemoryField repairs on one thread for small batches (planning.SERIAL_MAX): both kernels must
    give the same fields and re-valued counts at every step, for a batch of mixed sizes."""
    import torchnav.world.planning as planning

    doms = [random_domain(rng, 14 + i, 18 - i, 0.3, name=f"r{i}") for i in range(7)]
    world = make_world(doms)
    state, seen = reset(world)
    fields = {}
    for mode in ("serial", "parallel"):
        fields[mode] = MemoryField(world, state, unknown)
    while not bool(state.done.all()):
        state, seen = step(world, state, fields["serial"].naive_actions(state))
        for mode, f in fields.items():
            monkeypatch.setattr(planning, "SERIAL_MAX", 10**9 if mode == "serial" else -1)
            f.update(seen)
        assert np.array_equal(fields["serial"].dist, fields["parallel"].dist)
        assert np.array_equal(fields["serial"].revalued, fields["parallel"].revalued)


def test_shortest_path_has_length_pstar(rng):
    doms = [random_domain(rng, 20, 20, 0.3, name=f"r{i}") for i in range(4)]
    world = make_world(doms)
    for b, d in enumerate(doms):
        p = shortest_path(world, b)
        assert len(p) - 1 == int(world.pstar[b])
        assert tuple(p[-1, :2]) == d.goal and tuple(p[0]) == (*d.start, 2)


def test_same_domains_same_paths(rng):
    doms = [random_domain(rng, 20, 20, 0.3, name=f"r{i}") for i in range(4)]
    _, t1 = naive_rollout(make_world(doms), record=True)
    _, t2 = naive_rollout(make_world(doms), record=True)
    assert torch.equal(t1, t2)


def test_make_domain_rejects_unreachable_goal():
    from torchnav.errors import MapFormatError

    occ = _grid(["...", "###", "..."])
    with pytest.raises(MapFormatError, match="unreachable"):
        make_domain(occ, (0, 0), (2, 0), name="walled")


@pytest.mark.parametrize("vision, radius", [("paper", 5), ("disk", 3), ("paper", 2)])
def test_fused_lazy_engine_equals_exact_step_engine(rng, vision, radius):
    """The fused episode loop (lazy repair) takes exactly the actions of the always-exact step engine."""
    from torchnav.world.office import office

    doms = [random_domain(rng, 30, 24, 0.3, name=f"r{i}") for i in range(6)] + office(n=3, seed=7, height=50, width=50)
    world = make_world(doms, EnvConfig(radius=radius, vision=vision))
    s1, t1 = naive_rollout(world, record=True, engine="fused")
    s2, t2 = naive_rollout(world, record=True, engine="step")
    assert torch.equal(t1, t2)
    for k in ("pos", "heading", "memory", "steps", "done", "success"):
        assert torch.equal(getattr(s1, k), getattr(s2, k)), k
    s3, none = naive_rollout(world)  # unrecorded: same final state
    assert none is None and torch.equal(s3.steps, s1.steps) and torch.equal(s3.pos, s1.pos)


def test_fused_engine_respects_the_cap(rng):
    for _ in range(100):  # a map where pi_0 is not optimal, so that a cap of exactly |p*| stops it
        d = random_domain(rng, 20, 20, 0.3)
        world = make_world([d], EnvConfig(cap_factor=1.0))
        if not bool(naive_rollout(world)[0].success[0]):
            break
    s1, t1 = naive_rollout(world, record=True, engine="fused")
    s2, t2 = naive_rollout(world, record=True, engine="step")
    assert not bool(s1.success[0]) and int(s1.steps[0]) == int(world.cap[0])
    assert torch.equal(t1, t2) and torch.equal(s1.memory, s2.memory)


def _py_cautious_action(mem, goal, r, c, h, k):
    """Plain-Python reference of the cautious planner: known free cells and the goal cost 1, unknown
    cells ``k`` (:func:`reference.py_cheapest_action`)."""
    return py_cheapest_action(mem, goal, r, c, h, lambda rr, cc: 1.0 if (mem[rr][cc] == -1 or (rr, cc) == tuple(goal)) else k)


def test_cautious_planner_with_unit_cost_is_pi0():
    from torchnav.world.office import office
    from torchnav.world.planning import cautious_rollout

    world = make_world(office(n=4, seed=2, height=40, width=40), EnvConfig())
    s1, t1 = naive_rollout(world, record=True)
    stats: dict = {}
    s2, t2 = cautious_rollout(world, 1.0, record=True, stats=stats)
    assert torch.equal(t1, t2) and torch.equal(s1.steps, s2.steps) and bool(s2.success.all())
    assert stats["deviations"].tolist() == [0] * 4


@pytest.mark.parametrize("k, radius", [(2.0, 2), (3.5, 2), (3.5, 0.5)])
def test_cautious_planner_matches_a_plain_dijkstra(rng, k, radius):
    # radius 0.5 sees only the robot's own cell, so the goal is entered while still unknown
    from torchnav.world.planning import cautious_rollout

    doms = [random_domain(rng, 9, 11, 0.25, name=f"r{i}") for i in range(3)]
    world = make_world(doms, EnvConfig(radius=radius))
    stats: dict = {}
    state, traj = cautious_rollout(world, k, record=True, stats=stats)
    # at radius 0.5 a blocked forward reveals nothing (the wall ahead stays unknown), so any planner can
    # loop until the cap; with the cells around the robot in view every robot arrives
    assert bool(state.success.all()) or radius < 1
    # replay: at every step the action taken is the reference planner's on the memory of that step
    # and the deviations are the steps where it differs from pi_0's (the same reference at unit cost)
    st, _ = reset(world)
    off = [0] * world.batch_size
    for t in range(traj.shape[0] - 1):
        want = torch.zeros(world.batch_size, dtype=torch.int64)
        for b in range(world.batch_size):
            if not st.done[b]:
                r, c = st.pos[b].tolist()
                mem, goal, h = st.memory[b].tolist(), world.goal[b].tolist(), int(st.heading[b])
                want[b] = _py_cautious_action(mem, goal, r, c, h, k)
                off[b] += int(want[b]) != _py_cautious_action(mem, goal, r, c, h, 1.0)
        st, _ = step(world, st, want)
        assert torch.equal(torch.cat([st.pos, st.heading[:, None]], 1), traj[t + 1])
    assert stats["deviations"].tolist() == off


def test_cautious_planner_counts_its_steps_off_pi_0():
    """On office floors the cautious planner leaves pi_0's action; ``stats["deviations"]`` counts those
    steps, as the plain reference at cost ``k`` against the same at unit cost (pi_0) does."""
    from torchnav.world.office import office
    from torchnav.world.planning import cautious_rollout

    world = make_world(office(n=2, seed=3, height=30, width=30), EnvConfig())
    stats: dict = {}
    _, traj = cautious_rollout(world, 3.0, record=True, stats=stats)
    st, _ = reset(world)
    off = [0, 0]
    for t in range(traj.shape[0] - 1):
        want = torch.zeros(2, dtype=torch.int64)
        for b in range(2):
            if not st.done[b]:
                r, c = st.pos[b].tolist()
                mem, goal, h = st.memory[b].tolist(), world.goal[b].tolist(), int(st.heading[b])
                want[b] = _py_cautious_action(mem, goal, r, c, h, 3.0)
                off[b] += int(want[b]) != _py_cautious_action(mem, goal, r, c, h, 1.0)
        st, _ = step(world, st, want)
    assert stats["deviations"].tolist() == off and sum(off) > 0


def test_cautious_planner_enters_an_unknown_goal_at_unit_cost():
    from torchnav.world.planning import cautious_rollout

    d = make_domain(np.zeros((5, 1), dtype=bool), (0, 0), (4, 0))
    world = make_world([d], EnvConfig(radius=0.5))  # sees only its own cell
    state, _ = cautious_rollout(world, 3.5)
    assert bool(state.success.all()) and int(state.steps[0]) == 4


def test_cautious_planner_rejects_a_bad_cost():
    from torchnav.errors import ConfigError
    from torchnav.world.planning import cautious_rollout

    world = make_world([random_domain(np.random.default_rng(0), 6, 6, 0.1)], EnvConfig())
    for bad in (0, -1.0, True, float("inf"), float("nan")):
        with pytest.raises(ConfigError, match="unknown_cost"):
            cautious_rollout(world, bad)
