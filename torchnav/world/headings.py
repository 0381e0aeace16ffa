"""Headings and actions: the one table of how the robot turns and moves (docs/model.md, section 1).

A state is ``(row, col, heading)`` with headings ``0 = north (row - 1), 1 = east (col + 1),
2 = south (row + 1), 3 = west (col - 1)``. The actions ``A = 3`` are ``0 = forward`` (one cell along the
heading: ``(row + DR[h], col + DC[h])``, where the world allows it), ``1 = left`` (heading
``(h + 3) % 4``) and ``2 = right`` (heading ``(h + 1) % 4``); turns never move the robot.

Every other module takes these facts from here, in the form it needs: the Python tuples
(:data:`DR`, :data:`DC`, :data:`TURN`), the numpy arrays the numba kernels index (:data:`DR_NP`,
:data:`DC_NP`), torch tensors on a device (:func:`heading_steps`), and the turn rule as functions of
an int, a numpy array or a tensor (:func:`left_of`, :func:`right_of`, :func:`turn`), with their
compiled twins for kernels (:func:`left_of_jit`, :func:`right_of_jit`).
"""

from __future__ import annotations

import functools

import numpy as np
import torch
from numba import njit

HEADINGS = ("north", "east", "south", "west")
NORTH, EAST, SOUTH, WEST = 0, 1, 2, 3
#: row and column step of each heading (indexed by heading)
DR = (-1, 0, 1, 0)
DC = (0, 1, 0, -1)

ACTIONS = ("forward", "left", "right")
FORWARD, LEFT, RIGHT = 0, 1, 2
#: heading change (mod 4) of each action (indexed by action): forward keeps it, left -1, right +1
TURN = (0, 3, 1)

#: ``[4] int64`` the same steps as numpy arrays, for the numba kernels
DR_NP = np.array(DR, dtype=np.int64)
DC_NP = np.array(DC, dtype=np.int64)


def left_of(h):
    """The heading after a left turn from ``h`` (an int, or an int array / tensor of any shape)."""
    return (h + TURN[LEFT]) % 4


def right_of(h):
    """The heading after a right turn from ``h`` (an int, or an int array / tensor of any shape)."""
    return (h + TURN[RIGHT]) % 4


#: :func:`left_of` and :func:`right_of` compiled for the numba kernels (inlined where called)
left_of_jit = njit(inline="always", cache=True)(left_of)
right_of_jit = njit(inline="always", cache=True)(right_of)


@functools.lru_cache(maxsize=None)
def heading_steps(device) -> tuple[torch.Tensor, torch.Tensor]:
    """``([4], [4]) int64`` the row and column step of each heading on ``device`` (built once per device;
    do not write into them)."""
    return torch.tensor(DR, device=device), torch.tensor(DC, device=device)


@functools.lru_cache(maxsize=None)
def _turns(device) -> torch.Tensor:
    return torch.tensor(TURN, device=device)


def turn(heading: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``[B] int64`` the heading after ``action [B] int64`` from ``heading [B] int64`` (a forward keeps it)."""
    return (heading + _turns(heading.device)[action]) % 4


def action_between(before: torch.Tensor, after: torch.Tensor) -> torch.Tensor:
    """The action that took ``before`` to ``after`` (headings, int64 tensors of one shape): left or right
    where the heading turned, forward where it did not (a forward, blocked or not, keeps it); the inverse
    of :func:`turn`."""
    return torch.where(after == left_of(before), LEFT, torch.where(after == right_of(before), RIGHT, FORWARD))


__all__ = [
    "ACTIONS", "DC", "DC_NP", "DR", "DR_NP", "EAST", "FORWARD", "HEADINGS", "LEFT", "NORTH", "RIGHT", "SOUTH", "TURN",
    "WEST", "action_between", "heading_steps", "left_of", "left_of_jit", "right_of", "right_of_jit", "turn",
]
