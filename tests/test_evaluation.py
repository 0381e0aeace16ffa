"""torchnav.evaluation: pools, planners and runs on maps, against numbers worked out by hand.

The maps (start heading south, the default; vision radius 1, so the robot sees only its neighbours)::

    corridor      wall
    S...G         ..#..
                  S.#.G
                  .....

corridor: one left turn (south -> east) and 4 steps east: |p*| = 5, and pi_0, which sees nothing in
the way, takes the same 5 actions (C = 1). wall: the shortest path goes south, east along the bottom
row and north into the goal: F L F F F F L F, |p*| = 8. pi_0 plans straight east through the unknown
wall: L F (at (1,1) it sees the wall at (1,2)), tries north: L F (at (0,1) it sees (0,2) is a wall
too), turns about: L L, goes south F F, then east L F F F and north L F: 14 actions, C = 14 / 8 = 1.75.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import assume, given, settings, strategies as st

from torchnav.errors import ConfigError
from torchnav.evaluation import (
    Evaluation, MapRecord, as_json, deviation_rate, evaluate, naive_gene_pool, office_maps, summary,
)
from torchnav.world.env import EnvConfig
from torchnav.world.maps import parse_ascii

CORRIDOR = parse_ascii("S...G\n", name="corridor")
WALL = parse_ascii("..#..\nS.#.G\n.....\n", name="wall")
NEAR = EnvConfig(radius=1)


def test_pi0_records_by_hand():
    (e,) = evaluate("naive", [CORRIDOR, WALL], env=NEAR)
    assert e.kind == "naive" and e.name == "naive" and e.env == NEAR
    assert e.records == (MapRecord("corridor", 5, 5, 1.0, True), MapRecord("wall", 8, 14, 1.75, True))
    assert e.deviation_rate is None  # pi_0 cannot deviate from itself
    mean = (1.0 + 1.75) / 2
    assert e.summary == {"mean_cost": mean, "std_cost": math.sqrt(((1 - mean) ** 2 + (1.75 - mean) ** 2) / 2),
                         "min_cost": 1.0, "max_cost": 1.75, "success_rate": 1.0}
    assert e.domains == [{"name": "corridor", "pstar": 5, "length": 5, "cost": 1.0, "success": True},
                         {"name": "wall", "pstar": 8, "length": 14, "cost": 1.75, "success": True}]


def test_a_failure_is_the_cap_and_no_success():
    """cap = ceil(1.5 * 8) = 12 < 14 actions: the robot fails on the wall map; its length is the cap and its
    C = 12 / 8 (the number the summary averages), while the corridor (5 <= ceil(7.5)) still succeeds."""
    (e,) = evaluate("naive", [CORRIDOR, WALL], env=EnvConfig(radius=1, cap_factor=1.5))
    assert e.records[1] == MapRecord("wall", 8, 12, 1.5, False)
    assert e.records[0].success and e.summary["success_rate"] == 0.5 and e.summary["mean_cost"] == 1.25


def test_the_naive_pool_and_the_cautious_planner_at_k_1_act_as_pi0():
    """The 3 naive genes are pi_0 step by step (0 deviating steps, the loop guard never acts) under both
    fusion rules; the cautious planner with unknown cells at cost 1 is pi_0 too."""
    pool, pset = naive_gene_pool([CORRIDOR, WALL], radius=1)
    pi0 = [(r.name, r.pstar, r.length, r.cost, r.success) for r in evaluate("naive", [CORRIDOR, WALL], env=NEAR)[0].records]
    for fusion in ("vote", "max"):
        ev = evaluate(pool, [CORRIDOR, WALL], env=NEAR, predicates=pset, fusion=fusion, baseline=True, name="n3")
        assert [(e.name, e.kind, e.fusion) for e in ev] == [("n3", "pool", fusion), ("naive", "naive", None)]
        assert [(r.name, r.pstar, r.length, r.cost, r.success) for r in ev[0].records] == pi0
        assert [(r.deviations, r.fallbacks) for r in ev[0].records] == [(0, 0), (0, 0)]
        assert ev[0].deviation_rate == 0.0
    (c,) = evaluate("cautious", [CORRIDOR, WALL], env=NEAR, unknown_cost=1)
    assert c.kind == "cautious" and c.price == "1" and [r.deviations for r in c.records] == [0, 0]
    assert [(r.name, r.pstar, r.length, r.cost, r.success) for r in c.records] == pi0


def test_deviation_rate_is_deviating_steps_over_all_steps():
    recs = [MapRecord("a", 4, 10, 2.5, True, deviations=3), MapRecord("b", 5, 5, 1.0, True, deviations=0)]
    assert deviation_rate(recs) == 3 / 15
    assert deviation_rate([MapRecord("a", 4, 10, 2.5, True)]) is None
    assert summary(recs)["mean_cost"] == 1.75 and summary(recs)["success_rate"] == 1.0


def test_json_shapes():
    """One policy that is no run's pool is flat (a planner's with its deviation rate); pi_0 beside a pool goes
    under 'naive'; several pools, or a run's, are a 'pools' list."""
    (pi0,) = evaluate("naive", [CORRIDOR], env=NEAR)
    assert as_json([pi0]) == {"domains": pi0.domains, "summary": pi0.summary}
    (c,) = evaluate("cautious", [CORRIDOR], env=NEAR, unknown_cost=2)
    assert as_json([c]) == {"domains": c.domains, "summary": c.summary, "deviation_rate": 0.0}
    pool, pset = naive_gene_pool([CORRIDOR], radius=1)
    ev = evaluate(pool, [CORRIDOR], env=NEAR, predicates=pset, baseline=True)
    assert as_json(ev) == {"domains": ev[0].domains, "summary": ev[0].summary,
                           "naive": {"domains": pi0.domains, "summary": pi0.summary}}
    two = [ev[0], Evaluation("other", "pool", ev[0].records, NEAR, "max")]
    out = as_json(two)
    assert [p["name"] for p in out["pools"]] == ["pool", "other"] and out["pools"][1]["fusion"] == "max"
    assert set(out["pools"][0]) == {"name", "fusion", "summary", "domains", "deviation_rate"}
    json.dumps(out)  # plain JSON


def test_maps_as_files_a_generator_and_a_generated_set(tmp_path):
    from torchnav.world.maps import write_movingai
    from torchnav.world.office import office
    from torchnav.world.sets import DomainsConfig

    doms = office(n=3, seed=2, height=40, width=40)
    for d in doms:
        write_movingai(d, tmp_path / f"{d.name}.map")
    direct = evaluate("naive", doms)[0].records
    assert evaluate("naive", tmp_path)[0].records == direct  # a folder
    assert evaluate("naive", [str(tmp_path / f"{d.name}.map") for d in doms])[0].records == direct  # files
    assert evaluate("naive", (d for d in doms))[0].records == direct  # a generator, read lazily
    assert evaluate("naive", DomainsConfig(n=3, seed=2, height=40, width=40))[0].records == direct
    done = []
    evaluate("naive", doms, progress=done.append)
    assert sum(done) == 3


def test_office_maps_are_the_office_set_made_lazily(monkeypatch):
    import torchnav.evaluation as ev
    from torchnav.world.office import office

    monkeypatch.setattr(ev, "MAPS_PER_BATCH", 2)
    lazy = office_maps(5, seed=1)
    assert not isinstance(lazy, list)
    assert [d.name for d in lazy] == [d.name for d in office(n=5, seed=1)]


@pytest.mark.parametrize("kw, needle", [
    ({"target": "naive"}, "give the maps"),
    ({"target": "naive", "maps": [CORRIDOR], "heldout": True}, "--heldout: needs a run folder"),
    ({"target": "naive", "maps": [CORRIDOR], "best": True}, "--best: needs a training run"),
    ({"target": "naive", "maps": [CORRIDOR], "planner": True}, "--prior: needs a run"),
    ({"target": "cautious", "maps": [CORRIDOR]}, "needs unknown_cost"),
    ({"target": "naive", "maps": [CORRIDOR], "unknown_cost": 2}, "--unknown-cost: is for the cautious planner"),
    ({"target": "naive", "maps": []}, "no maps to evaluate"),
    ({"target": "no-such.pt", "maps": [CORRIDOR], "predicates": "x"}, "--predicates"),
])
def test_bad_requests_are_one_line(kw, needle):
    with pytest.raises(ConfigError, match=needle) as e:
        evaluate(**kw)
    assert len(str(e.value).splitlines()) == 1


def test_a_pool_file_with_several_pools_names_each(tmp_path):
    from torchnav.policy.genes import cat_pools, save_pool

    pool, _ = naive_gene_pool(radius=5)
    save_pool(cat_pools([pool, pool]), tmp_path / "two.pt")
    ev = evaluate(tmp_path / "two.pt", [CORRIDOR], name="two.pt", baseline=True)
    assert [e.name for e in ev] == ["two.pt[0]", "two.pt[1]", "naive"]
    assert ev[0].records[0].cost == ev[1].records[0].cost == ev[2].records[0].cost == 1.0


@st.composite
def small_maps(draw):
    """2-4 random connected maps of up to 7 x 7 cells (start and goal distinct free cells), any heading."""
    import numpy as np

    from torchnav.errors import MapFormatError
    from torchnav.world.domain import make_domain

    maps = []
    for i in range(draw(st.integers(2, 4))):
        H, W = draw(st.integers(1, 7)), draw(st.integers(2, 7))
        occ = np.array(draw(st.lists(st.booleans(), min_size=H * W, max_size=H * W)), dtype=bool).reshape(H, W)
        cells = draw(st.lists(st.tuples(st.integers(0, H - 1), st.integers(0, W - 1)), min_size=2, max_size=2,
                              unique=True))
        (r0, c0), (r1, c1) = cells
        occ[r0, min(c0, c1) : max(c0, c1) + 1] = False  # an L-shaped corridor joins start and goal, so that
        occ[min(r0, r1) : max(r0, r1) + 1, c1] = False  # hypothesis need not filter out unconnected maps
        try:
            maps.append(make_domain(occ, cells[0], cells[1], name=f"m{i}", start_heading=draw(st.integers(0, 3))))
        except MapFormatError:  # start and goal not connected
            assume(False)
    return maps


@settings(max_examples=25, deadline=None)
@given(small_maps(), st.sampled_from([1, 2, 5]), st.sampled_from([1.0, 1.5, 10.0]))
def test_records_agree_with_their_definitions_on_random_maps(maps, radius, cap_factor):
    """On any maps: C = |p| / |p*|; an arrival never beats |p*| nor passes the cap, a failure's length is the
    cap; the naive pool is pi_0 record by record; maps one at a time give the batch's records."""
    import torchnav.evaluation as ev

    env = EnvConfig(radius=radius, cap_factor=cap_factor)
    (pi0,) = evaluate("naive", maps, env=env)
    for r in pi0.records:
        cap = math.ceil(cap_factor * r.pstar)
        assert r.pstar >= 1 and r.cost == r.length / r.pstar
        assert (r.pstar <= r.length <= cap) if r.success else r.length == cap
    assert pi0.summary["success_rate"] == sum(r.success for r in pi0.records) / len(maps)
    pool, pset = naive_gene_pool(maps, radius=radius)
    (pooled,) = evaluate(pool, maps, env=env, predicates=pset)
    assert [(r.name, r.length, r.success, r.deviations) for r in pooled.records] == \
        [(r.name, r.length, r.success, 0) for r in pi0.records]
    one_by_one = [evaluate("naive", [m], env=env)[0].records[0] for m in maps]
    assert tuple(one_by_one) == pi0.records
    old, ev.MAPS_PER_BATCH = ev.MAPS_PER_BATCH, 1
    try:
        assert evaluate("naive", iter(maps), env=env)[0].records == pi0.records
    finally:
        ev.MAPS_PER_BATCH = old


def test_a_pool_of_a_learned_preset_is_rebuilt_with_its_families_settings():
    """A pool made over the ``transfer`` preset with its own prior settings (``lam``, ``refresh``) is
    evaluated on the predicate set those settings make, not on the preset's defaults (whose spec would
    not match)."""
    from torchnav.evaluation import pool_predicates
    from torchnav.policy.genes import naive_pool
    from torchnav.policy.predicates import predicate_set

    pset = predicate_set("transfer", 24, 24, radius=5, settings={"prior": {"lam": 3.0, "refresh": 4}})
    pool = naive_pool(pset)
    again = pool_predicates(pool, "p.pt")
    assert again.spec() == pset.spec()
    prior = [f for f in again.spec()["families"] if f["family"] == "prior"][0]
    assert prior["lam"] == 3.0 and prior["refresh"] == 4
