"""Predicates (SPEC 4) against hand-computed values on tiny maps and plain-Python references."""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import random_domain
from torchnav.world.domain import make_domain
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.errors import ConfigError
from torchnav.world.maps import parse_ascii
from torchnav.world.planning import MemoryField
from torchnav.policy.observation import make_observation
from torchnav.policy.predicates import (
    PRESETS,
    DeadEnd,
    Distance,
    Egocentric,
    Family,
    Goal,
    Heading,
    Naive,
    Obstacles,
    Position,
    PredicateSet,
    Predictive,
    Vision,
    predicate_set,
)

N, E, S, W = range(4)
DR = (-1, 0, 1, 0)
DC = (0, 1, 0, -1)


# --- scene builders ------------------------------------------------------------------------------
def scene(text: str, heading: int):
    """A robot in a hand-made *memory*: ``#`` known occupied, ``.`` known free, ``?`` unknown (truly
    free), ``x`` unknown (truly occupied), ``S`` the robot (known free), ``G`` the goal (known free),
    ``g`` the goal (unknown). Returns ``(world, state, observation with L and U)``."""
    rows = [r for r in text.strip("\n").split("\n")]
    H, Wd = len(rows), len(rows[0])
    occ = np.zeros((H, Wd), dtype=bool)
    mem = np.zeros((H, Wd), dtype=np.int8)
    start = goal = None
    for r, row in enumerate(rows):
        assert len(row) == Wd, row
        for c, ch in enumerate(row):
            occ[r, c] = ch in "#x"
            mem[r, c] = {"#": 1, ".": -1, "S": -1, "G": -1, "?": 0, "x": 0, "g": 0}[ch]
            if ch == "S":
                start = (r, c)
            if ch in "Gg":
                goal = (r, c)
    world = make_world([make_domain(occ, start, goal, start_heading=heading)])
    state, _ = reset(world)
    state = dataclasses.replace(state, memory=torch.from_numpy(mem)[None])
    return world, state, observe_all(world, state)


def observe_all(world, state):
    return make_observation(world, state, MemoryField(world, state, "free"), MemoryField(world, state, "occupied"))


def value(family, obs, name=None):
    out = family(obs)
    assert out.dtype == torch.float32 and out.shape == (obs.batch_size, len(family.names))
    i = 0 if name is None else family.names.index(name)
    return float(out[0, i])


# --- B0 ------------------------------------------------------------------------------------------
MAP = """\
..S....
.#...#.
.#.#...
...#..G
"""


def _reset_obs(text=MAP, config=EnvConfig()):
    world = make_world([parse_ascii(text)], config)
    state, _ = reset(world)
    return world, state, observe_all(world, state)


def test_vision_is_memory_row_major():
    world, state, obs = _reset_obs()
    v = Vision(4, 7)
    b = v(obs)
    assert b.shape == (1, 28)
    assert v.names[0] == "vision[0,0]" and v.names[7 * 1 + 3] == "vision[1,3]" and v.names[-1] == "vision[3,6]"
    mem = state.memory[0]
    for r in range(4):
        for c in range(7):
            assert b[0, v.names.index(f"vision[{r},{c}]")] == float(mem[r, c])
    # the robot at (0, 2) sees (1, 1) occupied and (2, 2) free; (3, 6) is far and unknown
    assert b[0, 1 * 7 + 1] == 1 and b[0, 2 * 7 + 2] == -1 and b[0, 0 * 7 + 2] == -1 and b[0, 3 * 7 + 6] == 0


def test_position_and_goal_values_by_hand():
    world, state, obs = _reset_obs()  # robot (row 0, col 2), goal (row 3, col 6); H = 4, W = 7
    p, g = Position(4, 7), Goal(4, 7)
    assert p.names == [f"position.x[{x}]" for x in range(7)] + [f"position.y[{y}]" for y in range(4)]
    assert g.names == [f"goal.x[{x}]" for x in range(7)] + [f"goal.y[{y}]" for y in range(4)]
    bp, bg = p(obs)[0], g(obs)[0]
    assert bp[0] == pytest.approx(2 / 7) and bp[2] == 0 and bp[6] == pytest.approx(-4 / 7)
    assert bp[7 + 0] == 0 and bp[7 + 3] == pytest.approx(-3 / 4)
    assert bg[0] == pytest.approx(6 / 7) and bg[6] == 0 and bg[7 + 0] == pytest.approx(3 / 4) and bg[7 + 3] == 0


def test_heading_dot_products():
    h = Heading()
    assert h.names == ["heading[north]", "heading[east]", "heading[south]", "heading[west]"]
    world, state, obs = _reset_obs()
    expect = {N: [1, 0, -1, 0], E: [0, 1, 0, -1], S: [-1, 0, 1, 0], W: [0, -1, 0, 1]}
    for hd, row in expect.items():
        o = dataclasses.replace(obs, heading=torch.tensor([hd]))
        assert h(o)[0].tolist() == row


def test_distance_by_hand():
    world, state, obs = _reset_obs()  # p = (0, 2), g = (3, 6): ||p - g|| = 5, sqrt(4^2 + 7^2) = sqrt(65)
    assert value(Distance(4, 7), obs) == pytest.approx(1 - 10 / math.sqrt(65))
    on_goal = dataclasses.replace(obs, pos=obs.goal.clone())
    assert value(Distance(4, 7), on_goal) == 1.0


def test_naive_one_hot_matches_pi0():
    world, state, obs = _reset_obs()
    nv = Naive()
    assert nv.names == ["naive[forward]", "naive[left]", "naive[right]"]
    # facing south at (0, 2) with (1, 2) free: forward is on a shortest freespace path
    assert int(obs.naive[0]) == 0 and nv(obs)[0].tolist() == [1, -1, -1]
    for a in range(3):
        o = dataclasses.replace(obs, naive=torch.tensor([a]))
        row = nv(o)[0].tolist()
        assert row[a] == 1 and sum(row) == -1


# --- obstacles -----------------------------------------------------------------------------------
OBST = """\
#########
S....#..G
.........
.........
.........
.........
.........
"""


def test_obstacles_k1_kr_and_none():
    world, state, obs = scene(OBST, E)  # robot (1, 0) facing east
    ob = Obstacles(5)
    assert ob.names == ["obstacle[ahead]", "obstacle[left]", "obstacle[right]"]
    ahead, left, right = ob(obs)[0].tolist()
    assert ahead == pytest.approx(1 - 2 * 4 / 5)  # wall at (1, 5): k = 5 = r
    assert left == 1.0  # north: wall at (0, 0), k = 1
    assert right == -1.0  # south: (2..6, 0) free, off-grid only at k = 6 > r
    # facing south from the same cell: ahead none, left (east) k = 5, right (west) off-grid k = 1
    o = dataclasses.replace(obs, heading=torch.tensor([S]))
    assert ob(o)[0].tolist() == pytest.approx([-1.0, 1 - 8 / 5, 1.0])


def test_obstacles_unknown_does_not_stop_the_ray_and_offgrid_counts():
    world, state, obs = scene("S??#...G\n........", E)
    ob = Obstacles(5)
    assert ob(obs)[0, 0] == pytest.approx(1 - 2 * 2 / 5)  # unknown at k = 1, 2; wall at k = 3
    world, state, obs = scene("..S\n...\n..G", E)
    assert ob(obs)[0].tolist() == [1.0, 1.0, pytest.approx(1 - 2 * 2 / 5)]  # E off-grid k=1, N k=1, S k=3
    assert Obstacles(1)(obs)[0].tolist() == [1.0, 1.0, -1.0]


# --- predictive ----------------------------------------------------------------------------------
def test_predictive_plus_and_minus_after_walking():
    # a corridor, robot at col 6 facing west towards the goal at col 0; the vision (r = 5: |dc| <= 2
    # along the row) reveals the corridor as it walks
    world = make_world([dataclasses.replace(parse_ascii("G.....S"), start_heading=W)])
    state, seen = reset(world)
    L, U = MemoryField(world, state, "free"), MemoryField(world, state, "occupied")
    pr = Predictive()
    obs = make_observation(world, state, L, U)
    assert value(pr, obs) == 0.0  # U(s) = INF: cols 0..3 unknown, no known path yet
    for _ in range(4):
        state, seen = step(world, state, torch.tensor([0]))
        L.update(seen)
        U.update(seen)
    obs = make_observation(world, state, L, U)
    assert state.pos[0].tolist() == [0, 2] and bool((state.memory == -1).all())
    assert value(pr, obs) == -1.0  # U(s') = 1 < L(s) = 2
    for _ in range(2):
        state, seen = step(world, state, torch.tensor([1]))
        L.update(seen)
        U.update(seen)
    obs = make_observation(world, state, L, U)  # facing east: L(s') = 2 + 3 = 5 > U(s) = 2 + 2 = 4
    assert int(state.heading[0]) == E and value(pr, obs) == 1.0


def test_predictive_zero_when_bounds_overlap_or_blocked():
    # the way west along row 0 is unknown; a known detour exists through row 1
    text = "G??.S\n....."
    world, state, obs = scene(text, W)
    pr = Predictive()
    L, U = obs.lower[0], obs.upper[0]
    # L(s) = 4, L(s') = 3 straight west; U takes the known detour through row 1:
    # U(s) = L, F, R, F x 4, R, F = 9 and U(s') = 8: neither L(s') > U(s) nor U(s') < L(s)
    Ls, Us = int(L[0, 4, W]), int(U[0, 4, W])
    Lp, Up = int(L[0, 3, W]), int(U[0, 3, W])
    assert (Ls, Lp, Us, Up) == (4, 3, 9, 8)
    assert value(pr, obs) == 0.0
    # ahead known occupied: s' = s, never sure
    world, state, obs = scene("G.#S\n....", W)
    assert value(pr, obs) == 0.0
    # ahead off the grid
    world, state, obs = scene("G..S\n....", E)
    assert value(pr, obs) == 0.0
    # ahead unknown: forward may be blocked, so nothing is sure even where L(s') > U(s) would hold
    world, state, obs = scene("G..S?", E)
    assert int(obs.lower[0, 0, 4, E]) > int(obs.upper[0, 0, 3, E])
    assert value(pr, obs) == 0.0


def test_predictive_needs_upper():
    world, state, _ = scene("G..S", W)
    obs = make_observation(world, state, MemoryField(world, state, "free"))
    with pytest.raises(ConfigError):
        Predictive()(obs)
    ps = predicate_set("paper+predictive", 1, 4)
    assert ps.needs_upper and not predicate_set("paper", 1, 4).needs_upper
    with pytest.raises(ConfigError):
        make_observation(world, state, MemoryField(world, state, "occupied"))


# --- dead end ------------------------------------------------------------------------------------
POCKET = """\
#####
#..##
#..##
##.##
..S..
..?..
....G
"""


def test_deadend_closed_pocket_is_plus_one():
    # ahead (3, 2) leads into a fully known pocket; the unknown (5, 2) behind the robot does not count
    world, state, obs = scene(POCKET, N)
    de = DeadEnd(5)
    assert de.names == ["deadend[ahead]"]
    assert value(de, obs) == 1.0


def test_deadend_unknown_within_radius_is_minus_one():
    world, state, obs = scene(POCKET.replace("#..##\n#..##", "#?.##\n#..##"), N)  # (1, 1): distance 4
    assert value(DeadEnd(5), obs) == -1.0
    assert value(DeadEnd(3), obs) == 0.0  # beyond a radius of 3


CORRIDOR = """\
#########
S......?#
.########
.......G.
"""


def test_deadend_far_unknown_is_zero_near_is_minus_one_none_is_plus_one():
    de = DeadEnd(5)
    assert value(de, scene(CORRIDOR, E)[2]) == 0.0  # unknown (1, 7) at walking distance 7 > 5
    assert value(de, scene(CORRIDOR.replace("S......?#", "S....?.x#"), E)[2]) == -1.0  # (1, 5): distance 5
    assert value(de, scene(CORRIDOR.replace("?", "."), E)[2]) == 1.0  # fully known dead-end corridor


def test_deadend_walking_distance_not_euclidean():
    # the unknown (3, 2) is sqrt(8) from the robot (1, 0) but 8 steps along the U-shaped corridor
    text = """\
#######
S....##
.###.##
.#?..##
.######
......G
"""
    assert value(DeadEnd(5), scene(text, E)[2]) == 0.0
    assert value(DeadEnd(7), scene(text, E)[2]) == 0.0
    assert value(DeadEnd(8), scene(text, E)[2]) == -1.0


def test_deadend_goal_reached_is_minus_one_even_far():
    text = "S........G\n##########"
    assert value(DeadEnd(5), scene(text, E)[2]) == -1.0  # goal 9 steps ahead, all known
    assert value(DeadEnd(5), scene("SG\n..", E)[2]) == -1.0  # goal is the cell ahead
    assert value(DeadEnd(5), scene("S.?g\n####", E)[2]) == -1.0  # unknown goal: the unknown at distance 2


def test_deadend_blocked_or_offgrid_ahead_is_plus_one_unknown_ahead_is_minus_one():
    de = DeadEnd(5)
    assert value(de, scene("S#\n.G", E)[2]) == 1.0
    assert value(de, scene("S.\n.G", N)[2]) == 1.0  # off the grid
    assert value(de, scene("S?\n.G", E)[2]) == -1.0


def test_deadend_cap():
    # a known closed room of 5 x 5 = 25 cells ahead: +1 with room in the cap, 0 above it
    text = "#######\n#.....#\n#.....#\n#.....#\n#.....#\n#.....#\n###S###\n...G..."
    assert value(DeadEnd(2), scene(text, N)[2]) == 1.0
    assert value(DeadEnd(2, max_cells=24), scene(text, N)[2]) == 0.0
    assert value(DeadEnd(2, max_cells=25), scene(text, N)[2]) == 1.0
    with pytest.raises(ConfigError):
        DeadEnd(2, max_cells=12)  # fewer than the 2 r (r + 1) + 1 = 13 cells within walking distance 2
    with pytest.raises(ConfigError):
        DeadEnd(0)


# --- egocentric ----------------------------------------------------------------------------------
def test_egocentric_rotates_with_heading():
    text = """\
.#...
.....
..S.#
.....
?...G
"""
    ego = Egocentric(2)
    assert ego.names[0] == "ego[-2,-2]" and ego.names[12] == "ego[0,0]" and len(ego.names) == 25
    world, state, obs = scene(text, N)
    b = {n: v for n, v in zip(ego.names, ego(obs)[0].tolist())}
    assert b["ego[0,0]"] == -1 and b["ego[-2,-1]"] == 1 and b["ego[0,2]"] == 1 and b["ego[2,-2]"] == 0
    o = dataclasses.replace(obs, heading=torch.tensor([E]))  # ahead is east: the wall (2, 4) is up
    b = {n: v for n, v in zip(ego.names, ego(o)[0].tolist())}
    assert b["ego[-2,0]"] == 1 and b["ego[1,-2]"] == 1 and b["ego[2,2]"] == 0  # (0, 1) left-behind; (4, 0)
    o = dataclasses.replace(obs, heading=torch.tensor([S]), pos=torch.tensor([[3, 2]]))
    b = {n: v for n, v in zip(ego.names, ego(o)[0].tolist())}
    assert b["ego[-2,0]"] == 1 and b["ego[-1,2]"] == 0  # off the grid below; (4, 0) ahead-right
    assert b["ego[-2,-1]"] == 1 and b["ego[1,0]"] == -1  # off-grid; (2, 2) behind


# --- plain-Python references ---------------------------------------------------------------------
def ref_obstacles(mem, r, c, h, radius):
    H, Wd = mem.shape
    out = []
    for d in (h, (h + 3) % 4, (h + 1) % 4):
        v = -1.0
        for k in range(1, int(math.floor(radius)) + 1):
            rr, cc = r + k * DR[d], c + k * DC[d]
            if not (0 <= rr < H and 0 <= cc < Wd) or mem[rr, cc] == 1:
                v = 1 - 2 * (k - 1) / radius
                break
        out.append(v)
    return out


def ref_deadend(mem, r, c, h, goal, radius):
    """Full (uncapped) flood fill over known-free cells from the cell ahead, robot excluded."""
    H, Wd = mem.shape
    a = (r + DR[h], c + DC[h])
    if not (0 <= a[0] < H and 0 <= a[1] < Wd) or mem[a] == 1:
        return 1.0
    dist = {a: 1}
    q = collections.deque([a])
    unknown = []  # fill distances of reached unknown cells
    goal_hit = False
    while q:
        v = q.popleft()
        if v == goal:
            goal_hit = True
            continue
        if mem[v] == 0:
            unknown.append(dist[v])
            continue
        for k in range(4):
            u = (v[0] + DR[k], v[1] + DC[k])
            if 0 <= u[0] < H and 0 <= u[1] < Wd and u != (r, c) and u not in dist and mem[u] != 1:
                dist[u] = dist[v] + 1
                q.append(u)
    if goal_hit or any(d <= radius for d in unknown):
        return -1.0
    return 0.0 if unknown else 1.0


def _random_walk(domains, seed, T, radius=5.0):
    world = make_world(domains, EnvConfig(radius=radius))
    state, seen = reset(world)
    L, U = MemoryField(world, state, "free"), MemoryField(world, state, "occupied")
    g = torch.Generator().manual_seed(seed)
    obs_list = [make_observation(world, state, L, U)]
    for _ in range(T):
        # the fields are live views: snapshot the observation before they are repaired
        o = obs_list[-1]
        obs_list[-1] = dataclasses.replace(o, lower=o.lower.clone(), upper=o.upper.clone())
        a = torch.randint(0, 3, (world.batch_size,), generator=g)
        a = torch.where(torch.rand(world.batch_size, generator=g) < 0.5, 0, a)
        state, seen = step(world, state, a)
        L.update(seen)
        U.update(seen)
        obs_list.append(make_observation(world, state, L, U))
    return world, obs_list


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 10), st.integers(2, 10), st.floats(0.0, 0.4), st.integers(0, 2**31 - 1),
       st.sampled_from([1.0, 2.0, 5.0]))
def test_random_walks_values_in_range_and_match_references(H, W, p, seed, vr):
    rng = np.random.default_rng(seed)
    doms = [random_domain(rng, H, W, p) for _ in range(3)]
    world, obs_list = _random_walk(doms, seed, 12, radius=vr)
    sets = [predicate_set("paper+predictive", H, W, radius=5), predicate_set("ego", H, W, radius=3),
            predicate_set("heuristic", H, W, radius=2)]
    for obs in obs_list:
        for ps in sets:
            b = ps(obs)
            assert b.shape == (3, ps.n) and b.dtype == torch.float32
            assert bool(torch.isfinite(b).all()) and float(b.abs().max()) <= 1.0
        ps = sets[0]
        b = sets[0](obs)
        mem = obs.memory.numpy()
        for i in range(3):
            r, c, h = int(obs.pos[i, 0]), int(obs.pos[i, 1]), int(obs.heading[i])
            goal = tuple(obs.goal[i].tolist())
            assert b[i, ps.slices["obstacle"]].tolist() == pytest.approx(ref_obstacles(mem[i], r, c, h, 5.0))
            m = mem[i].copy()
            m[goal] = -1  # the goal counts as known free
            assert float(b[i, ps.index("deadend[ahead]")]) == ref_deadend(m, r, c, h, goal, 5.0)
            # predictive: sure claims are true on the true distance field
            pv = float(b[i, ps.index("predictive[forward]")])
            if pv != 0:
                td = world.true_dist[i]
                ar, ac = r + DR[h], c + DC[h]
                assert 0 <= ar < H and 0 <= ac < W and not bool(world.occupied[i, ar, ac])
                assert (int(td[ar, ac, h]) > int(td[r, c, h])) == (pv > 0)
                assert (int(td[ar, ac, h]) < int(td[r, c, h])) == (pv < 0)
        # batched forward == per-robot forward
        for i in range(3):
            assert torch.equal(sets[0](obs.take(i)), b[i : i + 1])
            assert torch.equal(sets[1](obs.take(i)), sets[1](obs)[i : i + 1])


# --- sets ------------------------------------------------------------------------------------------
def test_names_unique_stable_and_n_matches():
    ps = predicate_set("paper+predictive", 50, 60)
    assert ps.n == len(ps.names) == len(set(ps.names))
    assert ps.names[ps.index("vision[12,40]")] == "vision[12,40]" and ps.index("vision[12,40]") == 12 * 60 + 40
    for nm in ("naive[forward]", "obstacle[left]", "deadend[ahead]", "distance", "predictive[forward]",
               "heading[west]", "position.x[59]", "goal.y[49]"):
        assert nm in ps.names
    with pytest.raises(KeyError):
        ps.index("nope")
    assert predicate_set("paper+predictive", 50, 60).names == ps.names


def test_presets_compose_as_documented():
    H, Wd = 6, 8
    fams = lambda name: list(predicate_set(name, H, Wd).families)  # noqa: E731
    assert fams("B0") == ["vision", "position", "heading", "goal"]
    assert fams("heuristic") == ["distance", "naive", "predictive", "deadend", "obstacle"]
    assert fams("paper") == ["vision", "position", "heading", "goal", "naive", "deadend", "distance", "obstacle"]
    assert fams("paper+predictive") == fams("paper") + ["predictive"]
    assert fams("ego") == ["ego", "heading", "naive", "deadend", "distance", "obstacle"]
    assert fams("transfer") == ["heading", "naive", "prior", "deadend", "distance", "obstacle"]
    assert set(PRESETS) == {"B0", "heuristic", "paper", "paper+predictive", "ego", "transfer"}
    ps = predicate_set("paper", H, Wd)
    assert ps.n == H * Wd + (Wd + H) + 4 + (Wd + H) + 3 + 1 + 1 + 3
    assert ps.slices["vision"] == slice(0, H * Wd)
    assert ps.slices["position"] == slice(H * Wd, H * Wd + Wd + H)
    assert ps.slices["goal"].start == H * Wd + Wd + H + 4
    assert ps.names[ps.slices["naive"]] == ["naive[forward]", "naive[left]", "naive[right]"]
    assert isinstance(ps.family("vision"), Vision) and isinstance(ps.family("goal"), Goal)
    assert isinstance(ps.family("position"), Position) and ps.family("predictive") is None
    assert predicate_set("paper+predictive", H, Wd).names[: ps.n] == ps.names
    assert predicate_set("ego", H, Wd).family("ego").window == 5


def test_set_forward_concatenates_families_and_out_buffer():
    world, state, obs = scene(POCKET, N)
    ps = predicate_set("paper+predictive", 7, 5)
    b = ps(obs)
    for key, fam in ps.families.items():
        assert torch.equal(b[:, ps.slices[key]], fam(obs))
    buf = torch.full((1, ps.n), 7.0)
    assert ps(obs, out=buf) is buf and torch.equal(buf, b)
    with pytest.raises(ConfigError):
        ps(obs, out=torch.empty(1, ps.n + 1))
    with pytest.raises(ConfigError):
        predicate_set("paper", 7, 6)(obs)  # built for another map size


def test_bad_preset_and_settings_raise_config_error():
    with pytest.raises(ConfigError, match="expected one of"):
        predicate_set("paperr", 5, 5)
    with pytest.raises(ConfigError):
        predicate_set("paper", 0, 5)
    with pytest.raises(ConfigError):
        predicate_set("paper", 5, 5, radius=-1)
    with pytest.raises(ConfigError):
        PredicateSet([Naive(), Naive()], 5, 5)


def test_spec_round_trip_and_mismatch():
    ps = predicate_set("paper", 10, 12, radius=5)
    spec = ps.spec()
    assert spec["preset"] == "paper" and (spec["H"], spec["W"], spec["radius"], spec["n"]) == (10, 12, 5.0, ps.n)
    predicate_set("paper", 10, 12).check_spec(spec)
    for other in (predicate_set("paper", 10, 13), predicate_set("paper", 10, 12, radius=4),
                  predicate_set("paper+predictive", 10, 12)):
        with pytest.raises(ConfigError):
            other.check_spec(spec)


def test_observation_take_and_devices():
    rng = np.random.default_rng(3)
    doms = [random_domain(rng, 6, 6, 0.2) for _ in range(4)]
    world, obs_list = _random_walk(doms, 1, 3)
    obs = obs_list[-1]
    sub = obs.take(torch.tensor([2, 0]))
    assert sub.batch_size == 2 and torch.equal(sub.pos, obs.pos[[2, 0]]) and torch.equal(sub.lower, obs.lower[[2, 0]])
    ps = predicate_set("paper+predictive", 6, 6)
    assert torch.equal(ps(sub), ps(obs)[[2, 0]])
    assert obs.memory.device == world.device and obs.naive.dtype == torch.int64


def test_deadend_parallel_and_serial_kernels_agree(monkeypatch):
    """Small batches search dead ends on one thread (predicates.DEADEND_SERIAL_MAX): both kernels give
    the same values on a random walk in mixed-size maps."""
    import torchnav.policy.predicates as predicates

    rng = np.random.default_rng(7)
    doms = [random_domain(rng, 9 + i, 13 - i, 0.3) for i in range(5)]
    _, obs_list = _random_walk(doms, 7, 15, radius=5.0)
    de = predicates.DeadEnd(radius=5)
    for obs in obs_list:
        monkeypatch.setattr(predicates, "DEADEND_SERIAL_MAX", 10**9)
        serial = de(obs)
        monkeypatch.setattr(predicates, "DEADEND_SERIAL_MAX", -1)
        assert torch.equal(serial, de(obs))


# --- a family with an input of its own ------------------------------------------------------------
class _Clock:
    """A source: ``view(state)`` is ``[B] int64``, how many states it has been asked about (the step)."""

    built = 0

    def __init__(self, B):
        type(self).built += 1
        self.t, self.B, self._last = 0, B, None

    def view(self, state):
        if self._last is not state:  # asked once per state, as the observation does
            self._last, self.t = state, self.t + 1
        return torch.full((self.B,), self.t - 1, dtype=torch.int64)


class _Elapsed(Family):
    """``elapsed = 2 min(t, horizon) / horizon - 1``, ``t`` the step (from its own input ``clock``)."""

    family_name = "elapsed"
    SETTINGS = ("horizon",)

    def __init__(self, horizon: int = 4):
        super().__init__()
        self.horizon = horizon
        self.names = ["elapsed"]

    def inputs(self, world):
        return {"clock": _Clock(world.batch_size)}

    def forward(self, obs):
        t = obs.inputs["clock"].to(obs.memory.device, torch.float32)
        return (2.0 * t.clamp(max=self.horizon) / self.horizon - 1.0)[:, None]


def test_a_family_with_its_own_input_runs_through_the_rollout_unchanged():
    """The rollout builds the family's declared source at each episode's start and the observation
    carries its view: the gene conditioned on ``elapsed`` alone reads ``2 min(t, 4) / 4 - 1`` at step
    ``t`` (by hand), with the incremental and the dense conditions, and again from 0 after a reset."""
    from torchnav.policy.genes import naive_pool
    from torchnav.policy.rollout import Rollout

    rng = np.random.default_rng(5)
    doms = [random_domain(rng, 9, 10, 0.2, name=f"r{i}") for i in range(3)]
    world = make_world(doms, EnvConfig())
    pset = PredicateSet([Naive(), _Elapsed(4)], 9, 10)
    pool = naive_pool(pset, G=4)
    alpha = pool.alpha.clone()
    alpha[0, 3, pset.index("elapsed")] = 1.0
    pool = dataclasses.replace(pool, alpha=alpha)
    for dense in (False, True):
        built = _Clock.built
        ro = Rollout(world, pset, pool, dense=dense)
        for episode in range(2):
            t = 0
            while not bool(ro.state.done.all()) and t < 12:
                obs, c, actions, _ = ro.decide()
                want = 2 * min(t, 4) / 4 - 1
                assert torch.allclose(c[0, :, 3], torch.full((3,), want)), (dense, episode, t)
                assert torch.equal(obs.take(torch.tensor([2, 0])).inputs["clock"], torch.full((2,), t))
                assert torch.equal(actions, obs.naive)  # the naive genes decide; the new one only conditions
                ro.advance(actions)
                t += 1
            assert t > 4
            ro.reset()
        assert _Clock.built == built + 3  # one source per episode (two run, one begun by the last reset)


def test_a_family_is_built_rebuilt_and_resized_from_its_settings(monkeypatch):
    """A preset with the new family: its settings reach it by name, the set reports them, and a
    resized set (as evaluation on bigger maps builds) keeps them; bad settings are named."""
    monkeypatch.setitem(PRESETS, "naive+elapsed", (Naive, _Elapsed))
    ps = predicate_set("naive+elapsed", 6, 7, settings={"elapsed": {"horizon": 9}})
    assert ps.family("elapsed").horizon == 9 and ps.settings() == {"elapsed": {"horizon": 9}}
    big = ps.resized(12, 11)
    assert (big.H, big.W) == (12, 11) and big.family("elapsed").horizon == 9 and big.names == ps.names
    assert predicate_set("naive+elapsed", 6, 7).family("elapsed").horizon == 4  # the default
    with pytest.raises(ConfigError, match="does not have") as e:
        predicate_set("naive+elapsed", 6, 7, settings={"prior": {"lam": 1.0}})
    assert e.value.field == "predicates"
    with pytest.raises(ConfigError, match="horizn") as e:
        predicate_set("naive+elapsed", 6, 7, settings={"elapsed": {"horizn": 9}})
    assert e.value.field == "predicates.elapsed"


def test_two_families_may_not_declare_the_same_input():
    class _Again(_Elapsed):
        family_name = "elapsed_again"

        def __init__(self):
            super().__init__()
            self.names = ["elapsed_again"]

    world = make_world([random_domain(np.random.default_rng(0), 5, 5, 0.1)], EnvConfig())
    with pytest.raises(ConfigError, match="both declare the input 'clock'"):
        PredicateSet([_Elapsed(), _Again()], 5, 5).inputs(world)
    assert list(PredicateSet([Naive(), _Elapsed()], 5, 5).inputs(world)) == ["clock"]
    assert predicate_set("paper", 5, 5).inputs(world) == {}


def test_every_preset_rebuilds_from_its_spec_and_resizes_to_the_same_layout():
    """``family_settings(spec)`` gives back each family's settings (what a saved spec rebuilds from),
    and ``resized`` keeps every family's settings: a custom radius or window survives it."""
    from torchnav.policy.predicates import family_settings

    for name in PRESETS:
        ps = predicate_set(name, 7, 8, radius=3)
        again = predicate_set(name, 7, 8, radius=3, settings=family_settings(ps.spec()))
        assert again.spec() == ps.spec(), name
        big = ps.resized(9, 10)
        assert big.settings() == ps.settings() and big.spec()["radius"] == 3.0, name
    odd = PredicateSet([Egocentric(2), Obstacles(3), DeadEnd(2, max_cells=64)], 7, 8, radius=5)
    big = odd.resized(9, 10)
    assert big.family("ego").window == 2 and big.family("obstacle").radius == 3.0
    assert (big.family("deadend").radius, big.family("deadend").max_cells) == (2.0, 64)
    assert big.spec()["families"] == odd.spec()["families"]
