"""The headings table (:mod:`torchnav.world.headings`): each heading's step, the turns as a person
facing that way turns, and every form of the turn rule (int, numpy, tensor, compiled for numba) the same."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings, strategies as st
from numba import njit

from torchnav.world.headings import (DC, DC_NP, DR, DR_NP, EAST, FORWARD, LEFT, NORTH, RIGHT, SOUTH, WEST, heading_steps,
                                     action_between, left_of, left_of_jit, right_of, right_of_jit, turn)


def test_each_heading_steps_one_cell_its_way_and_turns_as_a_walker_does():
    # north is row - 1 (up the printed map), east col + 1, south row + 1, west col - 1
    assert [(DR[h], DC[h]) for h in (NORTH, EAST, SOUTH, WEST)] == [(-1, 0), (0, 1), (1, 0), (0, -1)]
    # facing north, your left is west and your right east; facing south, your left is east
    assert (left_of(NORTH), right_of(NORTH), left_of(SOUTH), right_of(SOUTH)) == (WEST, EAST, EAST, WEST)
    assert [left_of(right_of(h)) for h in range(4)] == [0, 1, 2, 3]
    assert [left_of(left_of(left_of(left_of(h)))) for h in range(4)] == [0, 1, 2, 3]
    assert DR_NP.tolist() == list(DR) and DC_NP.tolist() == list(DC) and DR_NP.dtype == np.int64
    dr, dc = heading_steps("cpu")
    assert dr.tolist() == list(DR) and dc.tolist() == list(DC) and heading_steps("cpu")[0] is dr  # built once


@njit(cache=True)
def _compiled(h):
    return left_of_jit(h), right_of_jit(h)


def test_the_compiled_turns_are_the_python_ones():
    assert [_compiled(h) for h in range(4)] == [(left_of(h), right_of(h)) for h in range(4)]


@settings(deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 2)), min_size=1, max_size=20))
def test_every_form_of_the_turn_rule_agrees(pairs):
    h = torch.tensor([p[0] for p in pairs])
    a = torch.tensor([p[1] for p in pairs])
    want = [x if u == FORWARD else left_of(x) if u == LEFT else right_of(x) for x, u in pairs]
    assert turn(h, a).tolist() == want
    assert left_of(h.numpy()).tolist() == [left_of(x) for x, _ in pairs]
    assert right_of(h).tolist() == [right_of(x) for x, _ in pairs]
    assert RIGHT != LEFT != FORWARD


def test_action_between_inverts_turn():
    h = torch.arange(4).repeat_interleave(3)
    a = torch.arange(3).repeat(4)
    assert torch.equal(action_between(h, turn(h, a)), a)
