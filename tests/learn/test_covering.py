"""Keyed genes, covering, the pi_2 tie-break, counterfactual credit, probation and cycle kill, against
hand-computed numbers on hand-made pools and a tiny map."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from torchnav.learn.config import DomainsConfig, PoolSpec, TrainConfig
from torchnav.world.env import make_world, reset
from torchnav.errors import ConfigError
from torchnav.policy.fusion import fuse_vote
from torchnav.policy.genes import ROLE_COVER, ROLE_DILUTER, empty_keyed, load_pool, save_pool
from torchnav.world.maps import parse_ascii
from torchnav.policy.keys import mix64, origin_fingerprint, state_codes
from torchnav.learn.config import LearnConfig
from torchnav.learn.covering import add_covers, keyed_death, keyed_zone
from torchnav.learn.credit import action_delta_cost, camp_shares, counterfactual_credit, regret_and_best, vote_shares

# A corridor south from S that is blocked at row 4 (the naive planner walks in, sees the wall from
# (2, 3) and walks back); the shortest path turns east at once and goes round: |p*| = 14.
TRAP = """\
#..S..#
#.#.#.#
#.#.#.#
#.#.#.#
#.###.#
#.....#
###G###
"""


def _ref_mix(x):
    m = (1 << 64) - 1
    x = (x + 0x9E3779B97F4A7C15) & m
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & m
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & m
    return x ^ (x >> 31)


def test_mix64_is_splitmix64():
    xs = [0, 1, 12345, (1 << 62) + 7, (1 << 64) - 5]
    t = torch.tensor([x if x < (1 << 63) else x - (1 << 64) for x in xs])
    assert [int(v) % (1 << 64) for v in mix64(t)] == [_ref_mix(x) for x in xs]


def test_state_codes_name_the_state_on_this_floor():
    d = parse_ascii(TRAP)
    other = parse_ascii(TRAP.replace("#.###.#", "#.#.#.#"))  # same start view and goal, another floor
    world = make_world([d, d, other])
    state, _ = reset(world)
    fp = origin_fingerprint(world, state)
    assert int(fp[0]) == int(fp[1]) and int(fp[0]) == int(fp[2])  # the first view cannot tell them apart
    for scheme in ("origin", "origin+view"):
        c = state_codes(world, state, fp, scheme)
        assert bool((c >= 0).all()) and int(c[0]) == int(c[1])
    # another heading is another state
    turned = replace(state, heading=(state.heading + 1) % 4)
    assert int(state_codes(world, turned, fp)[0]) != int(state_codes(world, state, fp)[0])
    # at (3, 3) the floors differ within the view: only "origin+view" tells them apart
    at = replace(state, pos=torch.tensor([[3, 3], [3, 3], [3, 3]]))
    mem = torch.where(torch.from_numpy(world.occupied.numpy()), 1, -1).to(torch.int8)  # everything seen
    at = replace(at, memory=mem)
    v = state_codes(world, at, fp, "origin+view")
    o = state_codes(world, at, fp, "origin")
    assert int(o[0]) == int(o[2]) and int(v[0]) != int(v[2]) and int(v[0]) == int(v[1])
    # a floor with another goal has another fingerprint
    moved = parse_ascii(TRAP.replace("###G###", "##G.###"))
    w2 = make_world([d, moved])
    s2, _ = reset(w2)
    f2 = origin_fingerprint(w2, s2)
    assert int(f2[0]) != int(f2[1])


def _keyed(P=1, K=6, cols=("naive[forward]", "naive[left]", "naive[right]")):
    return empty_keyed(P, K, cols)


def test_keyed_conditions_by_hand():
    from torchnav.policy.conditions import keyed_conditions

    cfg = LearnConfig(covering="step", tie_break="diluter")
    kg, added, full = add_covers(_keyed(), cfg, [0], [77], [2])  # cover code 77 -> right, + 2 diluters
    assert (added, full) == (1, 0)
    assert kg.role[0, :3].tolist() == [ROLE_COVER, ROLE_DILUTER, ROLE_DILUTER]
    assert kg.action[0, :3].tolist() == [2, 0, 1]
    # robot 0 is at code 77, robot 1 elsewhere; naive says forward (+1, -1, -1) for both
    b = torch.tensor([[[1.0, -1.0, -1.0], [1.0, -1.0, -1.0]]])
    c = keyed_conditions(kg, b, torch.tensor([[77, 5]]))
    assert torch.allclose(c[0, 0, :3], torch.tensor([1.0, 1 / 3, 1 / 3]))
    assert torch.allclose(c[0, 1, :3], torch.tensor([-1.0, -2 / 3, -2 / 3]))
    assert torch.equal(c[0, :, 3:], torch.zeros(2, 3))  # empty slots: c = 0, never a vote
    # the same code again is skipped; a full block skips and counts
    kg2, added, full = add_covers(kg, cfg, [0, 0], [77, 78], [1, 1])
    assert (added, full) == (1, 0)
    _, added, full = add_covers(kg2, cfg, [0], [79], [0])
    assert (added, full) == (0, 1)


def test_diluter_breaks_pi2s_tie_with_the_naive_seed():
    # the naive seed votes forward with c = 1 (weight 5); a covering gene votes right with c = 1
    c = torch.tensor([[[1.0, 1.0]]])
    w = torch.tensor([[5.0, 1.0]])
    act = torch.tensor([[0, 2]])
    on = torch.ones(1, 2, dtype=torch.bool)
    a, score = fuse_vote(c, w, act, on)
    assert int(a) == 0  # a tie of 1.0 and 1.0 goes to forward: the correction never acts
    # with the diluter of forward (c = 1/3, weight 1): forward's mean is (5 + 1/3) / 6 < 1
    c = torch.tensor([[[1.0, 1.0, 1 / 3]]])
    a, score = fuse_vote(c, torch.tensor([[5.0, 1.0, 1.0]]), torch.tensor([[0, 2, 0]]), torch.ones(1, 3, dtype=torch.bool))
    assert int(a) == 2 and torch.isclose(score[0, 0, 0], torch.tensor((5 + 1 / 3) / 6))
    # seed margin: the seed itself votes (1 - m) / (1 + 3 m) < 1
    m = 0.05
    c = torch.tensor([[[(1 - m) / (1 + 3 * m), 1.0]]])
    a, _ = fuse_vote(c, w, act, on)
    assert int(a) == 2


def test_counterfactual_credit_by_hand():
    # genes: g0 forward c = 0.5, g1 forward c = 0.25, g2 left c = 1, g3 right c = -0.5, g4 left c = 1 not credited
    c = torch.tensor([[[0.5, 0.25, 1.0, -0.5, 1.0]]])
    action = torch.tensor([[0, 0, 1, 2, 1]])
    credited = torch.tensor([[True, True, True, True, False]])
    sh = camp_shares(c, action, credited)
    assert torch.allclose(sh, torch.tensor([[[2 / 3, 1 / 3, 1.0, 0.0, 0.0]]]))
    # the taken action's camp equals the paper's shares
    assert torch.allclose(vote_shares(c, action, credited, torch.tensor([[0]]))[0, 0, :2], sh[0, 0, :2])
    # rewards: forward -3/14, left +1/14, right +1/14 -> g0 -2/14, g1 -1/14, g2 +1/14
    r = torch.tensor([[[-3 / 14, 1 / 14, 1 / 14]]], dtype=torch.float64)
    dw = counterfactual_credit(sh.double(), action, r)
    assert torch.allclose(dw, torch.tensor([[-2 / 14, -1 / 14, 1 / 14, 0.0, 0.0]], dtype=torch.float64))


def test_regret_and_the_counterfactual_pay_on_the_trap_map():
    from torchnav.world.env import next_states
    from torchnav.learn.credit import field_at

    world = make_world([parse_ascii(TRAP)])
    assert int(world.pstar[0]) == 14
    state, _ = reset(world)
    p3, h3 = next_states(world, state.pos, state.heading)
    rho_s = field_at(world.true_dist, state.pos, state.heading)
    rho3 = torch.stack([field_at(world.true_dist, p3[:, a], h3[:, a]) for a in range(3)], 1)
    # forward into the corridor: 17 (turn round, back, turn east, 13 more); left (east) and right 13
    assert rho3.tolist() == [[17, 13, 13]]
    reg, best = regret_and_best(rho3)
    assert reg.tolist() == [[4, 0, 0]] and best.tolist() == [1]  # tie of left and right: left
    dc = action_delta_cost(rho_s, rho3, world.pstar, torch.tensor([False]))
    assert torch.allclose(dc, torch.tensor([[-3 / 14, 1 / 14, 1 / 14]], dtype=torch.float64))


def _trap_cfg(tmp_domain_dir, **learn):
    base = dict(capacity=8, active_size=8, min_life=10, n_new=0, n_mutate=0, n_action_mutate=0, n_crossover=0,
                beta=10.0, covering="step", tie_break="diluter", cover_capacity=64)
    base.update(learn)
    return TrainConfig(
        name="trap", generations=2, train_domains=DomainsConfig(paths=(str(tmp_domain_dir),)),
        heldout_domains=DomainsConfig(n=0), eval_every=1, frozen_every=1, paths_every=0, learn=LearnConfig(**base),
        pools=(PoolSpec("supervised", "supervised"),),
    )


@pytest.fixture
def trap_dir(tmp_path):
    (tmp_path / "trap.txt").write_text(TRAP)
    return tmp_path


def test_supervised_step_covering_follows_the_shortest_path_at_once(trap_dir):
    from torchnav.learn.train import Trainer

    tr = Trainer(_trap_cfg(trap_dir), None, log=False)
    h = tr.train()
    # the naive planner costs 20 / 14 here; the first learning episode is already optimal, and so is
    # the frozen pool after it
    assert h[0]["pools"]["supervised"]["mean_cost"] == 1.0
    assert h[0]["pools"]["supervised"]["frozen"]["mean_cost"] == 1.0
    n = h[0]["pools"]["supervised"]["covering_genes"]
    assert n >= 1 and h[1]["pools"]["supervised"]["covering_genes"] == n  # nothing left to cover
    kg = tr.pool.keyed
    cover = kg.alive[0] & (kg.role[0] == ROLE_COVER)
    assert int((kg.alive[0] & (kg.role[0] == ROLE_DILUTER)).sum()) == 2 * int(cover.sum())
    assert bool((kg.hits[0][cover] > 0).all()) and bool(kg.active[0][kg.alive[0]].all())
    # without a tie-break the covering gene for "left" still wins its tie with forward here, but a
    # correction to "right" could not; the supervised gain is real on the frozen pool either way
    from torchnav.policy.rollout import rollout_pool

    state, _ = rollout_pool(tr.world, tr.pset, tr.pool)
    assert int(state.steps[0]) == 14 and bool(state.success[0])


def test_covering_genes_do_not_fire_on_another_floor(trap_dir):
    from torchnav.policy.rollout import rollout_pool
    from torchnav.learn.train import Trainer

    tr = Trainer(_trap_cfg(trap_dir), None, log=False)
    tr.train()
    other = parse_ascii(TRAP.replace("###G###", "##G.###"))  # another goal: another fingerprint
    world = make_world([other])
    state, _ = rollout_pool(world, tr.pset, tr.pool)
    from torchnav.world.planning import naive_rollout

    ns, _ = naive_rollout(world)
    assert int(state.steps[0]) == int(ns.steps[0])


def test_keyed_death_takes_the_diluters_and_probation_zone():
    cfg = LearnConfig(covering="end", tie_break="diluter")
    kg, _, _ = add_covers(_keyed(K=9), cfg, [0, 0, 0], [10, 11, 12], [0, 1, 2])
    kg = replace(kg, weight=torch.where(kg.key == 11, 0.001, kg.weight), hits=torch.tensor([[1, 0, 0, 0, 0, 0, 1, 0, 0]]))
    # probation: only the covering genes that have acted (codes 10 and 12) and their diluters
    z = keyed_zone(kg, True)
    assert z[0].tolist() == [True, True, True, False, False, False, True, True, True]
    assert bool(keyed_zone(kg, False)[0].all())
    out, n = keyed_death(kg, 0.01)
    assert n.tolist() == [1]
    assert out.alive[0].tolist() == [True, True, True, False, False, False, True, True, True]
    assert out.key[0, 3:6].tolist() == [-1, -1, -1]
    # an explicit kill (cycle) of code 12's covering gene
    kill = torch.zeros(1, 9, dtype=torch.bool)
    kill[0, 6] = True
    out, n = keyed_death(out, 0.01, kill)
    assert out.alive[0].tolist() == [True, True, True] + [False] * 6


def test_cycle_kill_removes_a_correction_the_naive_genes_undo(trap_dir):
    """A hand-made covering gene 'turn left' at the start: the naive genes turn back right, the robot is
    at the start again with the same memory, and a stateless policy would cycle to the step cap."""
    from torchnav.learn.train import Trainer, learning_episode

    cfg = _trap_cfg(trap_dir, covering="end", cover_potentials=("retrospective",))
    tr = Trainer(cfg, None, log=False)
    state, _ = reset(tr.world)
    code0 = int(state_codes(tr.world, state, origin_fingerprint(tr.world, state))[0])
    kg, _, _ = add_covers(tr.pool.keyed, cfg.learn, [0], [code0], [1])  # left (east) at the start
    pool = replace(tr.pool, keyed=kg)
    out, st, stats = learning_episode(tr.world, tr.pset, pool, cfg, 0)
    assert bool(st.success[0]) and int(stats["cover_looped"][0]) == 1
    assert not bool((out.keyed.alive[0] & (out.keyed.key[0] == code0)).any())
    no = replace(cfg, learn=replace(cfg.learn, on_cycle="off"))
    _, st2, _ = learning_episode(tr.world, tr.pset, pool, no, 0)
    assert not bool(st2.success[0]) and int(st2.steps[0]) == int(tr.world.cap[0])


def test_pool_files_and_checkpoints_keep_the_keyed_block(trap_dir, tmp_path):
    from torchnav.learn.train import Trainer

    cfg = _trap_cfg(trap_dir)
    tr = Trainer(cfg, tmp_path / "run", log=False)
    tr.train()
    f = save_pool(tr.pool, tmp_path / "pool.pt")
    back = load_pool(f)
    assert back.keyed is not None and torch.equal(back.keyed.key, tr.pool.keyed.key)
    re = Trainer.resume(tmp_path / "run", log=False)
    assert torch.equal(re.pool.keyed.weight, tr.pool.keyed.weight) and re.best == tr.best
    res = re.evaluate(re.train_domains, best=True)
    assert res["supervised"]["summary"]["mean_cost"] == 1.0


def test_resume_with_covering_equals_uninterrupted(trap_dir, tmp_path):
    from torchnav.learn.train import Trainer

    cfg = _trap_cfg(trap_dir, covering="end", cover_per_episode=1)
    full = Trainer(replace(cfg, generations=3), tmp_path / "full", log=False)
    full.train()
    part = Trainer(replace(cfg, generations=2), tmp_path / "part", log=False)
    part.train()
    re = Trainer.resume(tmp_path / "part", replace(cfg, generations=3), log=False)
    re.train()
    for k in ("key", "weight", "alive", "active", "hits"):
        assert torch.equal(getattr(full.pool.keyed, k), getattr(re.pool.keyed, k)), k
    assert [m["pools"] for m in full.history] == [m["pools"] for m in re.history]


@pytest.mark.parametrize("kwargs, field", [
    ({"covering": "always"}, "covering"), ({"tie_break": "coin"}, "tie_break"), ({"credit": "all"}, "credit"),
    ({"credit": "counterfactual", "fusion": "max"}, "credit"), ({"cover_potentials": ("oracle",)}, "cover_potentials"),
    ({"seed_margin": 1.5}, "seed_margin"), ({"cover_capacity": -1}, "cover_capacity"), ({"key_scheme": "x"}, "key_scheme"),
])
def test_bad_covering_config(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        LearnConfig(**kwargs)


def test_view_hash_map_gives_the_same_codes():
    from torchnav.world.env import step
    from torchnav.policy.keys import view_hash_map
    from torchnav.world.office import office

    world = make_world(office(2, 0, height=40, width=40))
    state, _ = reset(world)
    fp = origin_fingerprint(world, state)
    views = view_hash_map(world)
    g = torch.Generator().manual_seed(0)
    for _ in range(60):
        state, _ = step(world, state, torch.randint(0, 3, (2,), generator=g))
        assert torch.equal(state_codes(world, state, fp), state_codes(world, state, fp, views=views))


def test_hindsight_chain_names_the_states_the_robot_will_reach():
    """On a fully known memory the chain from the start (turn left = east) is the shortest path, and
    each of its codes is the code the robot has when it walks there."""
    from torchnav.world.env import step
    from torchnav.learn.covering import hindsight_chain

    world = make_world([parse_ascii(TRAP)])
    state, _ = reset(world)
    fp = origin_fingerprint(world, state)
    mem = torch.where(world.occupied, 1, -1).to(torch.int8)
    chain = hindsight_chain(world.offsets, world.goal[0].tolist(), mem[0], world.true_dist[0], int(fp[0]),
                            state.pos[0].tolist(), int(state.heading[0]), 1, 30, "origin+view")
    assert len(chain) == 13  # |p*| = 14 actions: the proposal's own, then one at each of 13 states
    s = replace(state, memory=mem)
    for i, a in enumerate([1] + [x for _, x in chain[:-1]]):
        s, _ = step(world, s, torch.tensor([a]))
        s = replace(s, memory=mem)
        assert int(state_codes(world, s, fp)[0]) == chain[i][0]
    # the robot's own memory at the start: the chain stops where the view is not fully known
    short = hindsight_chain(world.offsets, world.goal[0].tolist(), state.memory[0], world.true_dist[0], int(fp[0]),
                            state.pos[0].tolist(), int(state.heading[0]), 1, 30, "origin+view")
    assert len(short) < len(chain)


def test_accept_covers_by_hand():
    from torchnav.learn.covering import accept_covers, add_covers

    cfg = LearnConfig(covering="step", cover_accept="length")
    kg = empty_keyed(1, 8, ("naive[forward]", "naive[left]", "naive[right]"))
    kg, _, _ = add_covers(kg, cfg, [0, 0, 0], [10, 11, 12], [1, 2, 0], domains=[0, 0, 1], test_gen=3)
    kg, _, _ = add_covers(kg, cfg, [0], [13], [2], domains=[1], test_gen=4)  # tested later
    best = torch.tensor([[100.0, 80.0]], dtype=torch.float64)
    # generation 3: domain 0 ran 95 steps (better: accept 10, 11), domain 1 ran 90 (worse: reject 12)
    out, best2, acc, rej, passed = accept_covers(kg, 3, {(0, 0): 95, (0, 1): 90}, best)
    assert acc.tolist() == [2] and rej.tolist() == [1] and passed == {(0, 0): True, (0, 1): False}
    assert best2.tolist() == [[95.0, 80.0]]
    assert out.accepted[0, :2].tolist() == [True, True] and not bool(out.alive[0, 2])
    assert bool(out.alive[0, 3]) and not bool(out.accepted[0, 3])  # code 13 waits for generation 4
    # the rejected (code, action) is tabu: proposing it again is skipped, another action is not
    again, added, _ = add_covers(out, cfg, [0], [12], [0], domains=[1], test_gen=5)
    assert added == 0
    _, added, _ = add_covers(out, cfg, [0], [12], [1], domains=[1], test_gen=5)
    assert added == 1
    assert keyed_zone(out, True, "length")[0, :4].tolist() == [True, True, False, False]


def test_dense_and_fast_conditions_agree_with_keyed_genes(trap_dir):
    from torchnav.policy.rollout import rollout_pool
    from torchnav.learn.train import Trainer

    tr = Trainer(_trap_cfg(trap_dir, tie_break="diluter"), None, log=False)
    tr.train()
    a, ta = rollout_pool(tr.world, tr.pset, tr.pool, record=True)
    b, tb = rollout_pool(tr.world, tr.pset, tr.pool, record=True, dense=True)
    assert torch.equal(ta, tb) and int(a.steps[0]) == 14


def test_transfer_pool_keeps_the_keyed_genes(trap_dir):
    from torchnav.policy.genes import transfer_pool
    from torchnav.policy.predicates import predicate_set
    from torchnav.learn.train import Trainer

    tr = Trainer(_trap_cfg(trap_dir, tie_break="diluter"), None, log=False)
    tr.train()
    big = predicate_set(tr.cfg.predicates, 12, 12, radius=tr.cfg.env.radius)
    out = transfer_pool(tr.pool, tr.pset.names, big)
    assert torch.equal(out.keyed.key, tr.pool.keyed.key) and torch.equal(out.keyed.alpha, tr.pool.keyed.alpha)
    # evaluated on a larger copy of its map (walls added right and below: the same first view), the
    # run re-expresses the pool over the larger predicate set and it still takes the shortest path
    bigger = "".join(line + "#####\n" for line in TRAP.splitlines()) + "############\n" * 5
    res = tr.evaluate([parse_ascii(bigger)])
    assert res["supervised"]["summary"]["mean_cost"] == 1.0


def test_cli_eval_best(trap_dir, tmp_path, capsys):
    import json

    from torchnav.cli import main
    from torchnav.learn.train import Trainer

    tr = Trainer(_trap_cfg(trap_dir), tmp_path / "run", log=False)
    tr.train()
    assert main(["eval", str(tmp_path / "run"), "--best", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pools"][0]["summary"]["mean_cost"] == 1.0 and out["pools"][0]["generation"] == 1
