"""The seeded office-like domain generator (torchnav.world.office)."""

from __future__ import annotations

import collections
import dataclasses
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torchnav.world.domain import SOUTH, Domain
from torchnav.errors import ConfigError
from torchnav.world.office import OfficeParams, generate_office, office


def py_reachable(occ, start):
    """Plain-Python 4-connected flood fill: the set of free cells reachable from ``start``."""
    occ = np.asarray(occ, dtype=bool)
    H, W = occ.shape
    seen = {start}
    q = collections.deque([start])
    while q:
        r, c = q.popleft()
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < H and 0 <= nc < W and not occ[nr, nc] and (nr, nc) not in seen:
                seen.add((nr, nc))
                q.append((nr, nc))
    return seen


def check_valid(d: Domain, H: int, W: int):
    occ = d.occupied
    assert occ.shape == (H, W) and occ.dtype == bool
    assert d.start[0] == 0 and d.goal[0] == H - 1
    assert 0 <= d.start[1] < W and 0 <= d.goal[1] < W
    assert d.start_heading == SOUTH
    assert not occ[d.start] and not occ[d.goal]
    reach = py_reachable(occ, d.start)
    assert d.goal in reach
    # every free cell is reachable: no sealed pockets
    assert len(reach) == int((~occ).sum())


# --- determinism ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def default_maps():
    return office(20, seed=0)


def test_same_seed_same_maps(default_maps):
    again = office(20, seed=0)
    assert [d.name for d in again] == [d.name for d in default_maps]
    assert all(a == b for a, b in zip(again, default_maps))


def test_prefix_property(default_maps):
    five = office(5, seed=0)
    assert len(five) == 5
    assert all(a == b for a, b in zip(five, default_maps[:5]))


def test_map_depends_only_on_seed_and_index(default_maps):
    d = generate_office(np.random.default_rng(np.random.SeedSequence([0, 7])), name="x")
    assert d == default_maps[7]


def test_different_seeds_differ(default_maps):
    other = office(20, seed=1)
    assert all(a != b for a, b in zip(other, default_maps))
    # and the maps of one seed differ from each other
    assert len({d.occupied.tobytes() for d in default_maps}) == 20


def test_no_global_rng():
    state = np.random.get_state()
    office(3, seed=4)
    after = np.random.get_state()
    assert state[0] == after[0] and np.array_equal(state[1], after[1]) and state[2:] == after[2:]


def test_names(default_maps):
    assert [d.name for d in default_maps[:3]] == ["office-s0-00", "office-s0-01", "office-s0-02"]
    assert office(1, seed=12)[0].name == "office-s12-00"


# --- shape and validity --------------------------------------------------------------------------------
def test_default_maps_valid(default_maps):
    for d in default_maps:
        check_valid(d, 100, 100)


def test_start_goal_columns_vary(default_maps):
    starts = {d.start[1] for d in default_maps}
    goals = {d.goal[1] for d in default_maps}
    assert len(starts) >= 10 and len(goals) >= 10
    assert any(abs(c - 49.5) > 10 for c in starts | goals)  # not always the middle


def test_start_goal_span():
    for d in office(10, seed=2, params=OfficeParams(start_goal_span=0.5)):
        for c in (d.start[1], d.goal[1]):
            assert 24.75 <= c <= 74.25


def test_other_sizes():
    for H, W in ((60, 140), (140, 60), (100, 100)):
        for d in office(3, seed=3, height=H, width=W):
            check_valid(d, H, W)


def test_office_structure(default_maps):
    """Corridors (full free rows), a plausible wall share, and rooms: closing the corridors leaves
    many separate free regions (rooms and suites)."""
    from torchnav.world.domain import label_regions

    for d in default_maps:
        occ = d.occupied
        full_rows = np.flatnonzero((~occ).all(axis=1))
        assert len(full_rows) >= 2  # at least one horizontal corridor
        assert 0.1 < occ.mean() < 0.5
        closed = occ.copy()
        closed[full_rows] = True
        assert label_regions(closed).max() + 1 >= 10


def test_generation_is_fast():
    office(2, seed=99)  # warm the compiled connectivity check
    t0 = time.perf_counter()
    office(20, seed=5)
    assert time.perf_counter() - t0 < 3.0


# --- bad parameters ------------------------------------------------------------------------------------
BAD = [
    ("corridor_width", 0),
    ("corridor_width", 2.5),
    ("wall_thickness", 0),
    ("door_width", -1),
    ("room_width", (5, 3)),
    ("room_width", (0, 4)),
    ("room_depth", 7),
    ("room_depth", (3, 4, 5)),
    ("connectors", (0, 2)),
    ("dead_ends", (-1, 2)),
    ("through_rooms", (2, 1)),
    ("open_area_width", (0, 3)),
    ("back_door_share", 1.5),
    ("multi_door_share", -0.1),
    ("open_area_share", "often"),
    ("open_through", 2),
    ("dead_end_south_share", -1),
    ("start_goal_span", 1.2),
    ("furniture", -1.0),
    ("room_furniture", float("inf")),
]


@pytest.mark.parametrize("field,value", BAD)
def test_bad_params_name_the_field(field, value):
    with pytest.raises(ConfigError) as e:
        OfficeParams(**{field: value})
    assert e.value.field == field
    assert field in str(e.value)


def test_params_are_documented():
    doc = OfficeParams.__doc__
    for f in dataclasses.fields(OfficeParams):
        assert f"{f.name}:" in doc, f.name


@pytest.mark.parametrize(
    "kw,field",
    [
        (dict(n=-1), "n"),
        (dict(seed=-3), "seed"),
        (dict(height=5), "height"),
        (dict(width=3), "width"),
        (dict(height=50.0), "height"),
        (dict(params="default"), "params"),
    ],
)
def test_bad_arguments(kw, field):
    with pytest.raises(ConfigError) as e:
        office(**{"n": 1, **kw})
    assert e.value.field == field


# --- property test -------------------------------------------------------------------------------------
params_st = st.builds(
    OfficeParams,
    corridor_width=st.integers(1, 4),
    wall_thickness=st.integers(1, 2),
    door_width=st.integers(1, 3),
    room_width=st.tuples(st.integers(1, 8), st.integers(0, 8)).map(lambda t: (t[0], t[0] + t[1])),
    room_depth=st.tuples(st.integers(1, 8), st.integers(0, 6)).map(lambda t: (t[0], t[0] + t[1])),
    connectors=st.tuples(st.integers(1, 3), st.integers(0, 2)).map(lambda t: (t[0], t[0] + t[1])),
    dead_ends=st.tuples(st.integers(0, 3), st.integers(0, 2)).map(lambda t: (t[0], t[0] + t[1])),
    through_rooms=st.tuples(st.integers(0, 2), st.integers(0, 2)).map(lambda t: (t[0], t[0] + t[1])),
    back_door_share=st.floats(0, 1),
    multi_door_share=st.floats(0, 1),
    open_area_share=st.floats(0, 1),
    open_through=st.floats(0, 1),
    start_goal_span=st.floats(0, 1),
    furniture=st.floats(0, 2),
    room_furniture=st.floats(0, 2),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), H=st.integers(30, 60), W=st.integers(30, 60))
def test_always_valid_default_params(seed, H, W):
    d = generate_office(np.random.default_rng(seed), H, W)
    check_valid(d, H, W)
    assert d == generate_office(np.random.default_rng(seed), H, W)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), H=st.integers(30, 60), W=st.integers(30, 60), params=params_st)
def test_always_valid_any_params(seed, H, W, params):
    d = generate_office(np.random.default_rng(seed), H, W, params)
    check_valid(d, H, W)


# --- calibration ---------------------------------------------------------------------------------------
def test_naive_cost_calibrated(default_maps):
    """The paper: C(pi_0) ~ 1.8 on its 20 office domains (vision r = 5, the written rule)."""
    from torchnav.world.env import EnvConfig, episode_cost, make_world
    from torchnav.world.planning import naive_rollout

    costs = {}
    for vision in ("paper", "disk"):
        w = make_world(default_maps, EnvConfig(radius=5, vision=vision))
        state, _ = naive_rollout(w)
        assert bool(state.success.all())
        costs[vision] = episode_cost(w, state).numpy()
    assert 1.7 <= costs["paper"].mean() <= 1.9
    assert 1.3 <= costs["disk"].mean() < costs["paper"].mean()  # the disk sees 81 cells, not 21
