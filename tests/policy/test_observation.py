"""The observation (:mod:`torchnav.policy.observation`): what :func:`make_observation` puts in it on a
corridor worked out by hand (the start's memory, pi_0's first action, the lower and upper fields at
the start state), the sizes of a padded batch, robot selection with ``take`` (inputs included), the
inputs' views called once per observation, and the fields given the wrong way round refused."""

from __future__ import annotations

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.policy.observation import Observation, make_observation
from torchnav.world.env import EnvConfig, make_world, reset
from torchnav.world.maps import parse_ascii
from torchnav.world.planning import MemoryField


def _world():
    """``S...G`` (1 x 5) and ``S.G`` (1 x 3, padded to 1 x 5), both started heading south, vision r = 1."""
    return make_world([parse_ascii("S...G"), parse_ascii("S.G")], EnvConfig(radius=1, vision="disk"))


class _Source:
    """A source as a family declares one: its ``view(state)`` is read once per observation."""

    def __init__(self):
        self.calls = 0

    def view(self, state):
        self.calls += 1
        return state.pos[:, 1] * 10


def test_the_observation_of_the_start_by_hand():
    world = _world()
    state, _ = reset(world)
    lower, upper = MemoryField(world, state, "free"), MemoryField(world, state, "occupied")
    src = _Source()
    obs = make_observation(world, state, lower, upper, {"mine": src})
    assert obs.batch_size == 2 and obs.shape == (1, 5)
    # at (0, 0), r = 1: the robot has seen itself and (0, 1); the rest of its row is unknown (0), and
    # the padding of the short corridor is known occupied
    assert obs.memory[0].tolist() == [[-1, -1, 0, 0, 0]]
    assert obs.memory[1].tolist()[0][:2] == [-1, -1] and obs.memory[1].tolist()[0][3:] == [1, 1]
    assert obs.goal.tolist() == [[0, 4], [0, 2]] and obs.heading.tolist() == [2, 2]
    assert obs.naive.tolist() == [1, 1]  # pi_0: turn left, towards the east
    # L (unknown as free) at the start state, heading south: a turn and 4 (2) forwards
    assert obs.lower[0, 0, 0, 2].item() == 5 and obs.lower[1, 0, 0, 2].item() == 3
    # U (unknown as occupied, the goal cell always free): robot 0's way runs through unknown cells (2, 3);
    # robot 1's only unknown cell is its goal
    assert obs.upper[0, 0, 0, 2].item() >= 10**6 and obs.upper[1, 0, 0, 2].item() == 3
    assert obs.size.tolist() == [[1, 5], [1, 3]] and obs.sizes().dtype == torch.float32
    assert obs.inputs["mine"].tolist() == [0, 0] and src.calls == 1


def test_take_selects_robots_in_every_field_and_input():
    world = _world()
    state, _ = reset(world)
    obs = make_observation(world, state, MemoryField(world, state, "free"), None, {"mine": _Source()})
    one = obs.take(1)
    assert isinstance(one, Observation) and one.batch_size == 1 and one.upper is None
    assert one.goal.tolist() == [[0, 2]] and one.size.tolist() == [[1, 3]] and one.lower.shape == (1, 1, 5, 4)
    both = obs.take(torch.tensor([True, True]))
    assert torch.equal(both.memory, obs.memory) and both.inputs["mine"].tolist() == [0, 0]
    unpadded = Observation(memory=obs.memory, pos=obs.pos, heading=obs.heading, goal=obs.goal, naive=obs.naive,
                           lower=obs.lower)
    assert unpadded.sizes().tolist() == [[1.0, 5.0], [1.0, 5.0]]


def test_the_fields_the_wrong_way_round_are_refused():
    world = _world()
    state, _ = reset(world)
    free, occupied = MemoryField(world, state, "free"), MemoryField(world, state, "occupied")
    with pytest.raises(ConfigError, match="lower_field: must be a MemoryField with unknown='free'"):
        make_observation(world, state, occupied)
    with pytest.raises(ConfigError, match="upper_field: must be a MemoryField with unknown='occupied'"):
        make_observation(world, state, free, free)
