"""State keys (:mod:`torchnav.policy.keys`): the hash against splitmix64's published first output and a
plain-Python twin, the stencil's memory by hand, and the three ways to code a state (hash, lookup map,
tables) alike; codes ``>= 0``, distinct for distinct states, the same on a padded copy of the floor."""

from __future__ import annotations

import torch
from hypothesis import given, settings, strategies as st

from torchnav.policy.keys import (code_tables, codes_at, codes_from_tables, mix64, origin_fingerprint, state_codes,
                                  stencil_occupied, view_hash, view_hash_map)
from torchnav.world.env import EnvConfig, make_world, reset
from torchnav.world.maps import parse_ascii

U64 = (1 << 64) - 1


def _mix64_reference(x: int) -> int:
    """splitmix64's finaliser over Python ints mod 2^64 (Steele, Lea and Flood 2014), as a signed int64."""
    z = (x + 0x9E3779B97F4A7C15) & U64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & U64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & U64
    z ^= z >> 31
    return z - (1 << 64) if z >> 63 else z


def test_mix64_of_zero_is_splitmix64s_first_output():
    # splitmix64 seeded with 0 first returns 0xE220A8397B1DCDAF: the finaliser of the golden gamma
    assert mix64(torch.tensor([0]))[0].item() & U64 == 0xE220A8397B1DCDAF


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(-(1 << 63), (1 << 63) - 1), min_size=1, max_size=16))
def test_mix64_is_the_reference_on_any_int64(xs):
    assert mix64(torch.tensor(xs, dtype=torch.int64)).tolist() == [_mix64_reference(x) for x in xs]


FLOOR = "S..#\n.#..\n...G"


def _world(text=FLOOR, shape=None):
    return make_world([parse_ascii(text)], EnvConfig(radius=1, vision="disk"), shape=shape)


def test_the_stencil_reads_the_memory_and_counts_off_grid_as_occupied():
    world = _world()
    assert sorted(map(tuple, world.offsets.tolist())) == [(-1, 0), (0, -1), (0, 0), (0, 1), (1, 0)]  # r = 1, disk
    memory = torch.tensor([[[-1, -1, -1, 1], [-1, 1, 0, 0], [0, 0, 0, 0]]], dtype=torch.int8)
    order = [tuple(o) for o in world.offsets.tolist()]
    got = dict(zip(order, stencil_occupied(world, memory, torch.tensor([[0, 0]]))[0].tolist()))
    # at (0, 0): north and west are off the grid, east (0, 1) free, south (1, 0) free, itself free
    assert got == {(-1, 0): True, (0, -1): True, (0, 0): False, (0, 1): False, (1, 0): False}
    got = dict(zip(order, stencil_occupied(world, memory, torch.tensor([[1, 2]]))[0].tolist()))
    # at (1, 2): west (1, 1) a wall, unknown cells count as free
    assert got == {(-1, 0): False, (0, -1): True, (0, 0): False, (0, 1): False, (1, 0): False}


def _true_memory(world):
    """The memory of a robot that has seen the whole floor: -1 free, +1 occupied."""
    return (world.occupied.to(torch.int8) * 2 - 1)


def test_the_view_map_is_the_view_hash_at_every_cell_of_the_true_map():
    world = _world()
    views = view_hash_map(world)
    memory = _true_memory(world)
    H, W = memory.shape[1:]
    cells = torch.tensor([[r, c] for r in range(H) for c in range(W)])
    hashes = view_hash(world, memory.expand(len(cells), H, W), cells)
    assert hashes.tolist() == [views[0, r, c].item() for r, c in cells.tolist()]


def test_the_three_ways_to_code_a_state_agree_and_tell_states_apart():
    world = _world()
    state, _ = reset(world)
    fp = origin_fingerprint(world, state)
    memory = _true_memory(world)
    free = [(r, c) for r in range(3) for c in range(4) if not world.occupied[0, r, c]]
    states = [(r, c, h) for r, c in free for h in range(4)]
    n = len(states)
    pos = torch.tensor([[r, c] for r, c, _ in states])
    heading = torch.tensor([h for _, _, h in states])
    fps = fp.expand(n)
    hashed = codes_at(world.offsets, memory.expand(n, 3, 4), pos, heading, fps)
    views = view_hash_map(world).expand(n, 3, 4)
    looked_up = codes_at(world.offsets, memory.expand(n, 3, 4), pos, heading, fps, views)
    tabled = codes_from_tables(code_tables(views), fps, pos, heading)
    assert hashed.tolist() == looked_up.tolist() == tabled.tolist()
    assert (hashed >= 0).all() and len(set(hashed.tolist())) == n  # 9 free cells x 4 headings, all distinct
    assert state_codes(world, state, fp)[0].item() == hashed[states.index((0, 0, 2))].item()  # the start, heading south


def _start_codes(world):
    state, _ = reset(world)
    fp = origin_fingerprint(world, state)
    return fp.item(), state_codes(world, state, fp).item()


def test_the_codes_do_not_depend_on_padding_and_the_fingerprint_on_the_first_view_only():
    assert _start_codes(_world()) == _start_codes(_world(shape=(6, 7)))
    # (0, 3) lies outside the first view (radius 1 around the start): the same fingerprint
    assert _start_codes(_world("S...\n.#..\n...G"))[0] == _start_codes(_world())[0]
    # (1, 0) lies inside it: another fingerprint
    assert _start_codes(_world("S..#\n##..\n...G"))[0] != _start_codes(_world())[0]
