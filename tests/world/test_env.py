"""The batched world: scripted moves on hand-drawn maps, vision, memory, caps and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import random_domain
from torchnav.world.domain import make_domain
from torchnav.world.env import EnvConfig, episode_cost, make_world, next_states, reset, step, vision_offsets
from torchnav.errors import ConfigError, MapFormatError

F, L, R = 0, 1, 2


def _dom(rows, start, goal, heading=2):
    occ = np.array([[ch == "#" for ch in row] for row in rows], dtype=bool)
    return make_domain(occ, start, goal, start_heading=heading)


def test_vision_stencil_sizes():
    # paper rule at r = 5: dr^2 + dc^2 <= 5 -> 1 + 4 + 4 + 4 + 8 = 21 cells; disk: 81 cells
    assert len(vision_offsets(5, "paper")) == 21
    assert len(vision_offsets(5, "disk")) == 81
    assert len(vision_offsets(1, "paper")) == 5
    offs = {tuple(x) for x in vision_offsets(5, "paper").tolist()}
    assert (2, 1) in offs and (2, 2) not in offs and (0, 3) not in offs


def test_next_states_by_hand():
    #   . # .
    #   . . .     goal (1, 2); four robots on one map, each state worked out by hand
    d = _dom([".#.", "..."], (1, 0), (1, 2))
    world = make_world([d] * 4)
    pos = torch.tensor([[0, 0], [0, 0], [1, 1], [1, 0]])
    heading = torch.tensor([1, 0, 0, 3])  # east into the wall, north off the grid, north into the wall, west off
    p3, h3 = next_states(world, pos, heading)
    assert p3.shape == (4, 3, 2) and h3.shape == (4, 3)
    # forward is blocked for all four: every successor stays on its cell
    assert (p3 == pos[:, None, :]).all()
    # forward keeps the heading, left is (h + 3) % 4, right (h + 1) % 4
    assert h3.tolist() == [[1, 0, 2], [0, 3, 1], [0, 3, 1], [3, 2, 0]]
    # free forwards: (1, 0) east -> (1, 1); (0, 0) south -> (1, 0); (1, 1) east -> (1, 2), the goal
    p3, h3 = next_states(make_world([d] * 3), torch.tensor([[1, 0], [0, 0], [1, 1]]),
                         torch.tensor([1, 2, 1]))
    assert p3[:, 0].tolist() == [[1, 1], [1, 0], [1, 2]]
    assert p3[:, 1].tolist() == p3[:, 2].tolist() == [[1, 0], [0, 0], [1, 1]]  # turns do not move
    assert h3.tolist() == [[1, 0, 2], [2, 1, 3], [1, 0, 2]]


def test_scripted_moves_on_a_hand_drawn_map():
    #   . . . .
    #   . # . .
    #   . . . .     start (0, 0) facing east, goal (2, 3)
    d = _dom(["....", ".#..", "...."], (0, 0), (2, 3), heading=1)
    world = make_world([d], EnvConfig(radius=1))
    s, _ = reset(world)
    script = [
        (R, (0, 0), 2),  # turn right: face south
        (L, (0, 0), 1),  # back to east
        (F, (0, 1), 1),
        (R, (0, 1), 2),  # face south; (1, 1) is an obstacle
        (F, (0, 1), 2),  # blocked forward: no move, still a step
        (L, (0, 1), 1),
        (F, (0, 2), 1),
        (R, (0, 2), 2),
        (F, (1, 2), 2),
        (F, (2, 2), 2),
        (L, (2, 2), 1),
        (F, (2, 3), 1),  # goal
    ]
    for i, (a, pos, h) in enumerate(script):
        assert not bool(s.done[0])
        s, _ = step(world, s, torch.tensor([a]))
        assert tuple(s.pos[0].tolist()) == pos and int(s.heading[0]) == h, i
        assert int(s.steps[0]) == i + 1
    assert bool(s.success[0]) and bool(s.done[0])
    # pstar by hand: F, F, F along row 0 to (0, 3), R (face south), F, F to (2, 3) = 6 actions
    assert int(world.pstar[0]) == 6
    assert abs(float(episode_cost(world, s)[0]) - 12 / 6) < 1e-12
    # a done robot ignores actions and its step count stops
    s2, _ = step(world, s, torch.tensor([F]))
    assert int(s2.steps[0]) == 12 and torch.equal(s2.pos, s.pos)


def test_forward_off_grid_is_blocked():
    d = _dom(["...", "..."], (0, 1), (1, 1), heading=0)  # facing north at the top row
    world = make_world([d])
    s, _ = reset(world)
    s, _ = step(world, s, torch.tensor([F]))
    assert tuple(s.pos[0].tolist()) == (0, 1) and int(s.steps[0]) == 1


def test_cap_ends_an_episode_as_failure():
    d = _dom(["...", "..."], (0, 1), (1, 1))
    world = make_world([d], EnvConfig(cap_factor=3))  # pstar = 1, cap = 3
    s, _ = reset(world)
    for _ in range(3):
        s, _ = step(world, s, torch.tensor([L]))
    assert bool(s.done[0]) and not bool(s.success[0])
    assert float(episode_cost(world, s)[0]) == 3.0


def test_memory_is_the_accumulated_vision():
    d = _dom(["#....", ".....", "....#", "....."], (0, 2), (3, 2))
    world = make_world([d], EnvConfig(radius=1))  # plus-shaped stencil
    s, seen = reset(world)
    mem = s.memory[0]
    assert mem[0, 2] == -1 and mem[0, 1] == -1 and mem[0, 3] == -1 and mem[1, 2] == -1
    assert int((mem != 0).sum()) == 4  # (-1, 2) is off the grid
    s, seen = step(world, s, torch.tensor([F]))  # to (1, 2): reveals (2, 2) and (1, 1), (1, 3)
    assert int((s.memory[0] != 0).sum()) == 7
    s, seen = step(world, s, torch.tensor([L]))  # face east: nothing new
    assert not bool(seen.new_free.any() | seen.new_occupied.any())
    s, seen = step(world, s, torch.tensor([F]))  # to (1, 3): reveals (2, 3) free, (1, 4), (0, 3) known
    s, seen = step(world, s, torch.tensor([R]))
    s, seen = step(world, s, torch.tensor([F]))  # to (2, 3): reveals (2, 4) obstacle
    assert bool(seen.new_occupied.any())
    assert s.memory[0, 2, 4] == 1


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["paper", "disk"]))
def test_random_walk_invariants(seed, vision):
    rng = np.random.default_rng(seed)
    doms = [random_domain(rng, 12, 10, 0.3, name=f"r{i}") for i in range(3)]
    world = make_world(doms, EnvConfig(radius=3, vision=vision))
    s, _ = reset(world)
    gen = torch.Generator().manual_seed(seed)
    b = torch.arange(3)
    for _ in range(40):
        s, _ = step(world, s, torch.randint(0, 3, (3,), generator=gen))
        assert not bool(world.occupied[b, s.pos[:, 0], s.pos[:, 1]].any())
        known = s.memory != 0
        assert torch.equal((s.memory == 1)[known], world.occupied[known])
        assert bool((s.memory[b, s.pos[:, 0], s.pos[:, 1]] == -1).all())


def test_padding_mixed_sizes():
    a = _dom(["...", "..."], (0, 0), (1, 2))
    bdom = _dom(["....", "....", "...."], (0, 0), (2, 3))
    world = make_world([a, bdom])
    assert tuple(world.occupied.shape) == (2, 3, 4)
    assert bool(world.occupied[0, 2].all()) and bool(world.occupied[0, :, 3].all())
    with pytest.raises(MapFormatError, match="larger than the batch size"):
        make_world([a, bdom], shape=(2, 3))


@pytest.mark.parametrize(
    "kwargs, field",
    [({"radius": 0}, "radius"), ({"radius": -2}, "radius"), ({"vision": "eagle"}, "vision"),
     ({"cap_factor": 0}, "cap_factor"), ({"cap_factor": -1.0}, "cap_factor"),
     ({"cap_factor": 0.99}, "cap_factor")],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        EnvConfig(**kwargs)


def test_bad_actions():
    d = _dom(["...", "..."], (0, 1), (1, 1))
    world = make_world([d])
    s, _ = reset(world)
    with pytest.raises(ConfigError, match="actions"):
        step(world, s, torch.tensor([3]))
    with pytest.raises(ConfigError, match="actions"):
        step(world, s, torch.tensor([0, 1]))


def test_bad_domains():
    occ = np.zeros((3, 3), dtype=bool)
    occ[1, 1] = True
    with pytest.raises(MapFormatError, match="off the"):
        make_domain(occ, (0, 5), (2, 2))
    with pytest.raises(MapFormatError, match="obstacle"):
        make_domain(occ, (1, 1), (2, 2))
    with pytest.raises(MapFormatError, match="empty"):
        make_domain(np.zeros((0, 3), dtype=bool), (0, 0), (0, 1))
    with pytest.raises(MapFormatError, match="start equals goal"):
        make_world([make_domain(occ, (0, 0), (0, 0))])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu(rng):
    from torchnav.world.planning import naive_rollout

    doms = [random_domain(rng, 20, 20, 0.3, name=f"r{i}") for i in range(4)]
    s_cpu, t_cpu = naive_rollout(make_world(doms, device="cpu"), record=True)
    s_gpu, t_gpu = naive_rollout(make_world(doms, device="cuda"), record=True)
    assert torch.equal(t_cpu, t_gpu.cpu())
