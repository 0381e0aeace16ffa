"""Domains (:mod:`torchnav.world.domain`): every refusal of :func:`make_domain` in one line naming the
source, equality, reachability and the free regions by hand (and against a plain flood fill), and the
default placement of start and goal (docs/model.md, section 7) on maps drawn for it."""

from __future__ import annotations

import collections

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from torchnav.errors import MapFormatError
from torchnav.world.domain import default_placement, label_regions, make_domain, reachable_from

#: 0 free, 1 obstacle: a wall down column 2 with a gap in row 3; (0, 4) is walled off
GRID = np.array([[0, 0, 1, 0, 0],
                 [0, 0, 1, 1, 1],
                 [0, 0, 1, 0, 0],
                 [0, 0, 0, 0, 0]], dtype=bool)


@pytest.mark.parametrize("start, goal, heading, says", [
    ((0, 5), (3, 4), 2, "start (row 0, col 5) is off the 4 x 5 grid"),
    ((0, 0), (-1, 0), 2, "goal (row -1, col 0) is off the 4 x 5 grid"),
    ((0, 2), (3, 4), 2, "start (row 0, col 2) is on an obstacle (expected a free cell)"),
    ((0, 0), (3, 4), 4, "start_heading 4 (expected 0..3 = N, E, S, W)"),
    ((0, 0), (0, 4), 2, "goal (row 0, col 4) is unreachable from start (row 0, col 0)"),
])
def test_an_unusable_domain_is_refused_in_one_line_naming_its_source(start, goal, heading, says):
    with pytest.raises(MapFormatError) as e:
        make_domain(GRID, start, goal, name="g", start_heading=heading, source="maps/g.map")
    assert "\n" not in str(e.value) and "maps/g.map" in str(e.value) and says in str(e.value)
    with pytest.raises(MapFormatError, match="empty or non-2-D map"):
        make_domain(np.zeros((0, 3), dtype=bool), (0, 0), (0, 1))


def test_equality_is_of_the_map_start_goal_and_heading_not_the_name():
    a = make_domain(GRID, (0, 0), (3, 4), name="a", source="x")
    assert a == make_domain(GRID.tolist(), (0, 0), (3, 4), name="b") and a.shape == (4, 5)
    assert a != make_domain(GRID, (0, 0), (3, 4), start_heading=0)
    assert a != make_domain(GRID, (0, 1), (3, 4))
    assert a.occupied.flags.c_contiguous and a.occupied.dtype == bool


def test_reachability_and_regions_by_hand():
    reach = reachable_from(GRID, (0, 0))
    assert reach.sum() == 13 and reach[3, 4]  # 15 free cells, 2 of them walled off
    assert not reach[0, 3] and not reach[0, 4] and not reach[0, 2]  # behind the wall, and the wall
    labels = label_regions(GRID)
    assert labels[0, 0] == 0 and labels[0, 3] == 1 and labels[0, 4] == 1 and labels[0, 2] == -1
    assert sorted(np.bincount(labels[labels >= 0]).tolist()) == [2, 13]


def _flood(occ, cell):
    """Plain BFS over 4-neighbours: the free cells connected to ``cell``."""
    H, W = occ.shape
    seen, q = {cell}, collections.deque([cell])
    while q:
        r, c = q.popleft()
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < H and 0 <= nc < W and not occ[nr, nc] and (nr, nc) not in seen:
                seen.add((nr, nc))
                q.append((nr, nc))
    return seen


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 9), st.integers(2, 9))
def test_regions_and_reachability_match_a_flood_fill(seed, H, W):
    occ = np.random.default_rng(seed).random((H, W)) < 0.35
    labels = label_regions(occ)
    for r, c in zip(*np.nonzero(~occ)):
        region = _flood(occ, (int(r), int(c)))
        assert {(int(a), int(b)) for a, b in zip(*np.nonzero(labels == labels[r, c]))} == region
        assert {(int(a), int(b)) for a, b in zip(*np.nonzero(reachable_from(occ, (r, c))))} == region
    assert (labels[occ] == -1).all()


def test_the_default_placement_takes_the_largest_region_nearest_the_middle():
    # the largest region (13 cells) reaches row 0 at columns 0, 1 and row 3 at columns 0-4; the middle
    # column is 2: start (0, 1), goal (3, 2)
    assert default_placement(GRID) == ((0, 1), (3, 2))
    # a tie between columns 1 and 3 around the middle (2) of an even row keeps the lower column
    occ = np.array([[1, 0, 1, 0, 1], [0, 0, 0, 0, 0]], dtype=bool)
    assert default_placement(occ) == ((0, 1), (1, 2))
    with pytest.raises(ValueError, match="no free cell"):
        default_placement(np.ones((2, 2), dtype=bool))
