"""A domain: a true occupancy grid with a start cell, a goal cell and a start heading.

Domains are plain numpy records (the file and generator layer); :mod:`torchnav.world.env` turns a list of
them into batched tensors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from torchnav.errors import MapFormatError
from torchnav.world.headings import HEADINGS, SOUTH
from torchnav.world import kernels



@dataclass(frozen=True)
class Domain:
    """One navigation problem.

    Attributes:
        occupied: ``[H, W] bool``, True = obstacle. Row 0 is the top row.
        start: ``(row, col)`` of the start cell.
        goal: ``(row, col)`` of the goal cell.
        name: a label for tables and logs.
        start_heading: ``0 = N, 1 = E, 2 = S, 3 = W``; default south (towards the goal side).
        source: the file it came from, if any (used in error messages).
    """

    occupied: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    name: str = "domain"
    start_heading: int = SOUTH
    source: str | None = field(default=None, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.occupied.shape)

    def __eq__(self, other):  # arrays make the dataclass default unusable
        if not isinstance(other, Domain):
            return NotImplemented
        return (
            self.start == other.start
            and self.goal == other.goal
            and self.start_heading == other.start_heading
            and self.occupied.shape == other.occupied.shape
            and bool(np.array_equal(self.occupied, other.occupied))
        )

    __hash__ = None


def make_domain(occupied, start, goal, name="domain", start_heading=SOUTH, source=None) -> Domain:
    """Build and validate a :class:`Domain` (see :func:`validate`)."""
    occ = np.ascontiguousarray(np.asarray(occupied, dtype=bool))
    d = Domain(
        occupied=occ,
        start=(int(start[0]), int(start[1])),
        goal=(int(goal[0]), int(goal[1])),
        name=name,
        start_heading=int(start_heading),
        source=source,
    )
    validate(d)
    return d


def reachable_from(occupied: np.ndarray, cell: tuple[int, int]) -> np.ndarray:
    """``[H, W] bool`` mask of the free cells 4-connected to ``cell`` (state-space reachability is the same)."""
    occ = np.ascontiguousarray(occupied, dtype=np.uint8)
    H, W = occ.shape
    dist = np.empty((H, W, 4), dtype=np.int32)
    kernels.bfs_into(occ, int(cell[0]), int(cell[1]), dist, np.empty(H * W * 4, dtype=np.int32))
    return dist[:, :, 0] < kernels.INF


def validate(d: Domain) -> None:
    """Raise :class:`MapFormatError` naming the source unless the domain is usable.

    Checks: a non-empty 2-D grid; start and goal on the grid, on free cells, connected; heading in 0..3.
    """
    src = d.source or d.name
    occ = d.occupied
    if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
        raise MapFormatError(src, f"empty or non-2-D map of shape {occ.shape} (expected [H, W] with H, W >= 1)")
    H, W = occ.shape
    for what, (r, c) in (("start", d.start), ("goal", d.goal)):
        if not (0 <= r < H and 0 <= c < W):
            raise MapFormatError(src, f"{what} (row {r}, col {c}) is off the {H} x {W} grid")
        if occ[r, c]:
            raise MapFormatError(src, f"{what} (row {r}, col {c}) is on an obstacle (expected a free cell)")
    if d.start_heading not in (0, 1, 2, 3):
        raise MapFormatError(src, f"start_heading {d.start_heading} (expected 0..3 = N, E, S, W)")
    if not reachable_from(occ, d.goal)[d.start]:
        raise MapFormatError(
            src, f"goal (row {d.goal[0]}, col {d.goal[1]}) is unreachable from start (row {d.start[0]}, col {d.start[1]})"
        )


def default_placement(occupied: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
    """docs/model.md, section 7: start/goal for a map with no scenario.

    Start = the free cell of the largest 4-connected free region in the topmost row that has one,
    nearest the middle column (the lower column on a tie); goal = the same in the bottommost such row.
    Returns ``((start_row, start_col), (goal_row, goal_col))``.
    """
    occ = np.asarray(occupied, dtype=bool)
    H, W = occ.shape
    labels = label_regions(occ)
    if labels.max() < 0:
        raise ValueError("map has no free cell")
    sizes = np.bincount(labels[labels >= 0])
    big = labels == int(np.argmax(sizes))
    rows = np.flatnonzero(big.any(axis=1))
    mid = (W - 1) / 2.0

    def pick(r):
        cols = np.flatnonzero(big[r])
        return int(r), int(cols[np.argmin(np.abs(cols - mid))])  # argmin keeps the lower column on a tie

    return pick(rows[0]), pick(rows[-1])


def label_regions(occupied: np.ndarray) -> np.ndarray:
    """``[H, W] int64`` labels of 4-connected free regions (``-1`` on obstacles), numbered by first cell."""
    return kernels.label_regions(np.ascontiguousarray(occupied, dtype=np.uint8))
