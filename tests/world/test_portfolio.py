"""The portfolio of planners beside pi_L (torchnav/world/portfolio.py) and the prior family's portfolio
predicates: each plan is the planner alone, the cautious plan is a plain Dijkstra's choice, the network
runs once a refresh, and the robot's last action and where it left each planner, by hand."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import edited_on_path
from reference import py_cheapest_action
from torchnav.errors import ConfigError
from torchnav.policy.observation import make_observation
from torchnav.policy.occupancy import OccupancyPrior
from torchnav.policy.predicates import Prior
from torchnav.world import kernels
from torchnav.world.dial import PriorPlanner
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.world.office import office
from torchnav.world.planning import MemoryField
from torchnav.world.portfolio import ConstantOccupancy, Portfolio, SharedOccupancy, parse_plan

BASE = {"lam": 10.0, "refresh": 3, "price": "absolute", "trust": "skill", "skill_range": (0.1, 0.25), "skill_cells": 0.0}
PLANS = ("cautious=3", "lam=3,price=excess", "lam=30,trust=always")


def _model(seed=0):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return OccupancyPrior(8).eval()


class _Counting:
    def __init__(self, model):
        self.model, self.calls = model, 0

    def occupancy(self, *a):
        self.calls += 1
        return self.model.occupancy(*a)


def _drive(world, steps, chooser, actions=None):
    """States of ``steps`` steps, each action ``chooser(t, state, lower)`` (appended to ``actions``)."""
    state, _ = reset(world)
    lower = MemoryField(world, state, "free")
    out = [state]
    for t in range(steps):
        a = chooser(t, state, lower)
        if actions is not None:
            actions.append(a.clone())
        state, seen = step(world, state, a)
        lower.update(seen)
        out.append(state)
    return out


def _zigzag(t, state, lower):
    """pi_0's actions with a left turn every fifth step: the robot leaves every planner now and then."""
    a = lower.naive_actions(state)
    return torch.full_like(a, 1) if t % 5 == 4 else a


def test_each_plan_is_its_planner_alone_and_the_network_runs_once_a_refresh():
    world = make_world(office(3, seed=21, height=40, width=40), EnvConfig())
    states = _drive(world, 24, _zigzag)
    model = _Counting(_model(3))
    pf = Portfolio(model, world, BASE, PLANS)
    alone = [PriorPlanner(_model(3), world, **BASE)]
    for text in PLANS:
        kw = parse_plan(text, BASE)
        k = kw.pop("cautious")
        alone.append(PriorPlanner(ConstantOccupancy() if k else _model(3), world, **kw))
    for s in states:
        v = pf.view(s)
        want = [p.view(s).action for p in alone]
        assert torch.equal(v.action, want[0])
        for i in range(len(PLANS)):
            assert torch.equal(v.plans[:, i], want[i + 1]), (i, PLANS[i])
    # refreshes at views 0, 3, 6, ..., 24: one network run each, however many plans price from it
    assert model.calls == len(range(0, len(states), BASE["refresh"])) == pf.shared.calls


def test_the_cautious_plan_is_a_plain_dijkstras_first_action():
    """An unknown cell costs K, a known free cell and a turn 1 (kernels.UNIT each): the reference's
    cheapest first action, ties forward, left, right; on these floors it differs from pi_0's on some
    steps (so the check sees K)."""
    world = make_world(office(3, seed=22, height=40, width=40), EnvConfig())
    U, K = kernels.UNIT, 5.0
    pf = Portfolio(_model(), world, BASE, (f"cautious={K:g}",))
    differ = 0
    for s in _drive(world, 40, _zigzag):
        v = pf.view(s)
        naive = MemoryField(world, s, "free").naive_actions(s)
        for b in range(3):
            if bool(s.done[b]):
                continue
            mem = s.memory[b].tolist()
            goal = tuple(world.goal[b].tolist())
            r, c = s.pos[b].tolist()
            enter = lambda rr, cc, mem=mem, goal=goal: (U if mem[rr][cc] == -1 or (rr, cc) == goal  # noqa: E731
                                                        else round(K * U))
            assert int(v.plans[b, 0]) == py_cheapest_action(mem, goal, r, c, int(s.heading[b]), enter, turn=U)
            differ += int(v.plans[b, 0]) != int(naive[b])
    assert differ >= 5


def test_last_action_and_leaving_a_planner_by_hand():
    """``last`` is the action the robot took (as driven); ``off[:, k]`` is whether it differs from
    planner k's choice at the state before; nothing at the start or once the robot has arrived."""
    world = make_world(office(3, seed=23, height=30, width=30), EnvConfig())
    taken = []
    states = _drive(world, 90, _zigzag, taken)
    assert bool(states[-1].done.any())  # a robot arrives, so the check after arriving runs
    pf = Portfolio(_model(), world, BASE, PLANS)
    views = [pf.view(s) for s in states]
    assert views[0].last.tolist() == [-1, -1, -1] and not views[0].off.any()
    for before, a, v0, v1 in zip(states, taken, views, views[1:]):
        chose = torch.cat([v0.action[:, None], v0.plans], 1)
        for b in range(3):
            if bool(before.done[b]):
                assert int(v1.last[b]) == -1 and not v1.off[b].any()
                continue
            assert int(v1.last[b]) == int(a[b])
            assert v1.off[b].tolist() == [int(x) != int(a[b]) for x in chose[b]]
    assert any(bool(v.off[:, 0].any()) for v in views)  # the zigzag does leave pi_L


def test_the_prior_family_with_a_portfolio():
    """The six predicates are unchanged; then 3 per plan, the last action, and off per planner, each
    +-1 as its view says."""
    world = make_world(office(2, seed=24, height=30, width=30), EnvConfig())
    plain = Prior(channels=8, refresh=3, trust="skill", skill_range=(0.1, 0.25))
    fam = Prior(channels=8, refresh=3, trust="skill", skill_range=(0.1, 0.25), portfolio=PLANS)
    fam.model.load_state_dict(plain.model.state_dict())
    assert fam.n == 6 + 3 * len(PLANS) + 3 + 1 + len(PLANS)
    assert fam.names[6:9] == ["prior.plan[cautious=3][forward]", "prior.plan[cautious=3][left]",
                              "prior.plan[cautious=3][right]"]
    assert fam.names[-4:] == ["prior.off[pi_L]"] + [f"prior.off[{p}]" for p in PLANS]
    assert fam.spec()["portfolio"] == list(PLANS) and "portfolio" not in plain.spec()
    a_in, b_in = plain.inputs(world), fam.inputs(world)
    state, _ = reset(world)
    lower = MemoryField(world, state, "free")
    for t in range(12):
        oa = make_observation(world, state, lower, inputs=a_in)
        ob = make_observation(world, state, lower, inputs=b_in)
        xa, xb = plain(oa), fam(ob)
        assert torch.equal(xb[:, :6], xa)
        v = ob.inputs["prior"]
        P = len(PLANS)
        for i in range(P):
            assert torch.equal(xb[:, 6 + 3 * i: 9 + 3 * i].argmax(1), v.plans[:, i])
        last = xb[:, 6 + 3 * P: 9 + 3 * P]
        assert torch.equal(torch.where((last > 0).any(1), last.argmax(1), -1), v.last)
        assert torch.equal(xb[:, 9 + 3 * P:] > 0, v.off)
        assert set(xb[:, 6:].unique().tolist()) <= {-1.0, 1.0}
        a = _zigzag(t, state, lower)
        state, seen = step(world, state, a)
        lower.update(seen)


def test_the_shared_occupancy_runs_the_model_for_new_inputs_only():
    model = _Counting(_model())
    shared = SharedOccupancy(model)
    mem = torch.zeros(2, 20, 20, dtype=torch.int8)
    goal = torch.tensor([[19, 5], [19, 6]])
    size = torch.tensor([[20, 20], [20, 20]])
    q1 = shared.occupancy(mem, goal, size)
    assert shared.occupancy(mem.clone(), goal.clone(), size.clone()) is q1 and model.calls == 1
    mem[0, 3, 3] = 1
    q2 = shared.occupancy(mem, goal, size)
    assert model.calls == 2 and torch.equal(q2, model.model.occupancy(mem, goal, size))
    shared.occupancy(mem, goal[[1, 0]], size)
    assert model.calls == 3


@pytest.mark.parametrize("bad, says", [
    ("cautious=0.5", "K must be a number >= 1"), ("cautious=3,lam=2", "takes no other settings"),
    ("lam", "KEY=VALUE"), ("lam=3,colour=red", "unknown setting 'colour'"), ("lam=x", "must be a number"),
    ("lam=3,price=cheap", "price must be one of"), ("lam=3,lam=4", "given twice"), ("", "string"),
    ("skill_range=0.3", "skill_range must be two skills"), ("lam=10", "the family's own planner"),
])
def test_a_bad_plan_is_refused_naming_the_field_and_the_plan(bad, says):
    with pytest.raises(ConfigError, match="prior.portfolio") as e:
        Prior(channels=4, portfolio=(bad,))
    assert says in str(e.value)


def test_a_plan_given_twice_is_refused():
    for plans in (("lam=3", "lam = 3"), ("lam=3", "lam=3.0,price=absolute"), ("cautious=2", "cautious=2.0")):
        with pytest.raises(ConfigError, match="the same planner as"):
            Prior(channels=4, portfolio=plans)


def _last_actions(actions):
    world = make_world(office(1, seed=25, height=30, width=30), EnvConfig())
    pf = Portfolio(ConstantOccupancy(), world, {**BASE, "trust": "always"}, ("cautious=2",))
    state, _ = reset(world)
    pf.view(state)
    out = []
    for a in actions:
        before = state
        state, _ = step(world, state, torch.tensor([a]))
        out.append((int(pf.view(state).last[0]), before, state))
    return out


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(0, 2), min_size=1, max_size=12))
def test_last_is_the_action_taken_for_any_actions(actions):
    """Whatever the robot does, ``last`` is the action it took."""
    for a, (last, before, _) in zip(actions, _last_actions(actions)):
        assert last == (a if not bool(before.done[0]) else -1)


def test_a_blocked_forward_is_a_forward():
    """Two left turns from the start (row 0, heading south) face the grid's edge: the forward that
    follows leaves the robot where it was, and ``last`` says forward."""
    (l1, *_), (l2, *_), (f, before, after) = _last_actions([1, 1, 0])
    assert (l1, l2, f) == (1, 1, 0)
    assert torch.equal(before.pos, after.pos) and torch.equal(before.heading, after.heading)
    assert int(after.steps[0]) == int(before.steps[0]) + 1


def test_a_pool_over_the_portfolio_arrives_under_the_loop_guard():
    """Genes that answer every turn with the other and turn left whenever the robot just left a plan (a
    pool made to go round in circles: without the guard it reaches no goal) arrive on every floor, an
    edited one included: the loop guard keeps a pool over these predicates complete."""
    from torchnav.policy.genes import empty_pool
    from torchnav.policy.predicates import predicate_set
    from torchnav.policy.rollout import evaluate_pools
    from torchnav.world.planning import naive_rollout

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(7)
        pset = predicate_set("transfer", 40, 40, settings={"prior": {
            "channels": 4, "refresh": 3, "reach": 3, "portfolio": ("cautious=5", "lam=3,price=excess")}})
    names = pset.names
    doms = office(3, seed=26, height=40, width=40)
    _, traj = naive_rollout(make_world(doms[:1], EnvConfig()), record=True)
    edited = edited_on_path(doms[0], traj[:, 0])  # a cell of pi_0's path blocked, the goal still reachable
    pool = empty_pool(1, 12, pset.spec())  # no naive seeds: they would win every tie
    genes = [("prior.last[left]", 2), ("prior.last[right]", 1), ("prior.off[lam=3,price=excess]", 1)]
    for slot, (name, action) in enumerate(genes, start=3):
        pool.alpha[0, slot, names.index(name)] = 1.0
        pool.action[0, slot] = action
        pool.weight[0, slot] = 1.0
        pool.alive[0, slot] = pool.active[0, slot] = True
    res = evaluate_pools(pset, pool, doms + [edited], EnvConfig())[0]
    assert all(r["success"] for r in res["domains"])
    assert sum(r["deviations"] for r in res["domains"]) > 0
    assert sum(r["fallbacks"] for r in res["domains"]) > 0
    loose = evaluate_pools(pset, pool, doms + [edited], EnvConfig(), guard=False)[0]
    assert not any(r["success"] for r in loose["domains"])  # without the guard it goes round
