"""Keyed genes, covering, the pi_2 tie-break, counterfactual credit, the length test and the cycle guard,
against hand-computed numbers on hand-made pools and a tiny map."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import CoverConfig, DomainsConfig, LearnConfig, PoolSpec, TrainConfig
from torchnav.learn.covering import (
    CoverLedger, Proposal, accept_covers, add_covers, cover_tag, frozen_zone, is_proposable, proposable_in,
    seed_margin_alpha,
)
from torchnav.learn.credit import action_delta_cost, camp_shares, counterfactual_credit, regret_and_best, vote_shares
from torchnav.learn.episode import learning_episode
from torchnav.learn.state import GeneStats, LearnerState
from torchnav.learn.train import Trainer
from torchnav.policy.fusion import fuse_vote
from torchnav.policy.genes import empty_keyed, empty_pool, load_pool, save_pool
from torchnav.policy.keys import mix64, origin_fingerprint, state_codes
from torchnav.world.env import make_world, reset
from torchnav.world.maps import parse_ascii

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
    c = state_codes(world, state, fp)
    assert bool((c >= 0).all()) and int(c[0]) == int(c[1])
    # another heading is another state
    turned = replace(state, heading=(state.heading + 1) % 4)
    assert int(state_codes(world, turned, fp)[0]) != int(state_codes(world, state, fp)[0])
    # at (3, 3) the floors differ within the view (same first view, same pose): the view part tells them apart
    at = replace(state, pos=torch.tensor([[3, 3], [3, 3], [3, 3]]))
    mem = torch.where(torch.from_numpy(world.occupied.numpy()), 1, -1).to(torch.int8)  # everything seen
    at = replace(at, memory=mem)
    v = state_codes(world, at, fp)
    assert int(v[0]) != int(v[2]) and int(v[0]) == int(v[1])
    # a floor with another goal has another fingerprint
    moved = parse_ascii(TRAP.replace("###G###", "##G.###"))
    w2 = make_world([d, moved])
    s2, _ = reset(w2)
    f2 = origin_fingerprint(w2, s2)
    assert int(f2[0]) != int(f2[1])


def _keyed(P=1, K=6, cols=("naive[forward]", "naive[left]", "naive[right]")):
    return empty_keyed(P, K, cols), CoverLedger.empty(P, K)


def _add(kg, ledger, cover, proposals, age=None, **kw):
    """:func:`add_covers` on a keyed block alone (a pool of one empty dense slot around it); ``age [P, K]``
    the keyed genes' ages. Returns ``(keyed, ledger, added, full)``."""
    pool = replace(empty_pool(kg.key.shape[0], 1, {"n": 1}), keyed=kg)
    stats = GeneStats.of_pool(pool)
    if age is not None:
        stats = stats.with_keyed(age=age)
    out, added, full = add_covers(LearnerState(pool, stats, ledger), cover, proposals, **kw)
    assert torch.equal(out.stats.keyed("strength")[out.pool.keyed.alive], out.pool.keyed.weight[out.pool.keyed.alive])
    return out.pool.keyed, out.ledger, added, full


def test_keyed_conditions_by_hand():
    from torchnav.policy.conditions import keyed_conditions

    kg, ledger = _keyed()
    kg, ledger, added, full = _add(kg, ledger, CoverConfig(), [Proposal(0, 0, 77, 2)])  # code 77 -> right
    assert (added, full) == (1, 0)
    assert kg.action[0, 0] == 2 and kg.key[0, 0] == 77 and float(kg.key_alpha[0, 0]) == 1.0
    # robot 0 is at code 77, robot 1 elsewhere: c = +1 and -1 (the key is the only term)
    b = torch.tensor([[[1.0, -1.0, -1.0], [1.0, -1.0, -1.0]]])
    c = keyed_conditions(kg, b, torch.tensor([[77, 5]]))
    assert c[0, :, 0].tolist() == [1.0, -1.0]
    assert torch.equal(c[0, :, 1:], torch.zeros(2, 5))  # empty slots: c = 0, never a vote
    # the same code again is skipped; a full block of genes that have just been born skips and counts
    kg2, ledger2, added, full = _add(kg, ledger, CoverConfig(), [Proposal(0, 0, 77, 1), Proposal(0, 0, 78, 1)])
    assert (added, full) == (1, 0)
    small, sl = _keyed(K=2)
    small, sl, _, _ = _add(small, sl, CoverConfig(), [Proposal(0, 0, 1, 0), Proposal(0, 0, 2, 0)])
    _, _, added, full = _add(small, sl, CoverConfig(), [Proposal(0, 0, 3, 0)], min_idle=1)
    assert (added, full) == (0, 1)  # both genes are 0 steps idle, below min_idle
    # once one has been idle long enough it gives up its slot: the idlest (age - hit_age) goes
    sl = replace(sl, hit_age=torch.tensor([[0, 8]]))  # ages 5 and 9: idle 5 and 1 steps
    out, _, added, full = _add(small, sl, CoverConfig(), [Proposal(0, 0, 3, 0)], age=torch.tensor([[5, 9]]), min_idle=2)
    assert (added, full) == (1, 0) and out.key[0].tolist() == [3, 2]


def test_proposable_is_what_add_covers_takes():
    # pool 0: a live gene keyed 77 and a dead one keyed 80; (78, right) is tabu. Pool 1 is empty.
    kg, ledger = _keyed(P=2)
    kg, ledger, _, _ = _add(kg, ledger, CoverConfig(), [Proposal(0, 0, 77, 2), Proposal(0, 0, 80, 0)])
    kg = replace(kg, alive=kg.alive & (kg.key != 80))
    tabu = ledger.tabu.clone()
    tabu[0, 0] = cover_tag(78, 2)
    ledger = replace(ledger, tabu=tabu)
    asks = [(77, 0), (77, 2), (78, 2), (78, 1), (80, 0), (81, 1)]
    want = {0: [False, False, False, True, True, True], 1: [True] * 6}
    for p in (0, 1):
        ask = proposable_in(kg, ledger, p)
        assert [ask(c, a) for c, a in asks] == want[p]
        assert [is_proposable(kg, ledger, p, c, a) for c, a in asks] == want[p]
        for (c, a), ok in zip(asks, want[p]):  # and add_covers agrees, one proposal at a time
            _, _, added, _ = _add(kg, ledger, CoverConfig(), [Proposal(p, 0, c, a)])
            assert added == int(ok), (p, c, a)


def test_seed_margin_breaks_pi2s_tie_with_the_naive_seed():
    # the naive seed votes forward with c = 1 (weight 5); a covering gene votes right with c = 1
    c = torch.tensor([[[1.0, 1.0]]])
    w = torch.tensor([[5.0, 1.0]])
    act = torch.tensor([[0, 2]])
    on = torch.ones(1, 2, dtype=torch.bool)
    a, score = fuse_vote(c, w, act, on)
    assert int(a) == 0  # a tie of 1.0 and 1.0 goes to forward: the correction never acts
    # seed margin m: the seed carries 1 + m on its own naive column and m on the two others, so where
    # its naive predicate is +1 (the others -1) it votes ((1 + m) - 2 m) / (1 + 3 m) = (1 - m) / (1 + 3 m)
    m = 0.05
    names = ["naive[forward]", "naive[left]", "naive[right]", "distance"]
    alpha = torch.zeros(1, 3, 4)
    alpha[0, [0, 1, 2], [0, 1, 2]] = 1.0
    out = seed_margin_alpha(alpha, names, m)
    assert torch.allclose(out[0], torch.tensor([[1 + m, m, m, 0.0], [m, 1 + m, m, 0.0], [m, m, 1 + m, 0.0]]))
    b = torch.tensor([1.0, -1.0, -1.0, 0.5])
    cond = (out[0] @ b) / out[0].abs().sum(-1)
    assert torch.allclose(cond, torch.tensor([(1 - m) / (1 + 3 * m), -(1 + m) / (1 + 3 * m), -(1 + m) / (1 + 3 * m)]))
    a, _ = fuse_vote(torch.tensor([[[float(cond[0]), 1.0]]]), w, act, on)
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


def _trap_cfg(tmp_domain_dir, pools=(PoolSpec("supervised", "supervised"),), learn=None, **cover):
    base = dict(capacity=8, active_size=8, min_life=10, n_new=0, n_mutate=0, n_action_mutate=0, n_crossover=0,
                beta=10.0, keep_seeds=True, cover=CoverConfig(**{"capacity": 64, **cover}))
    base.update(learn or {})
    return TrainConfig(
        name="trap", generations=2, train_domains=DomainsConfig(paths=(str(tmp_domain_dir),)),
        heldout_domains=DomainsConfig(n=0), eval_every=1, frozen_every=1, paths_every=0, learn=LearnConfig(**base),
        pools=pools,
    )


@pytest.fixture
def trap_dir(tmp_path):
    (tmp_path / "trap.txt").write_text(TRAP)
    return tmp_path


def test_supervised_step_covering_follows_the_shortest_path_at_once(trap_dir):
    from torchnav.policy.rollout import rollout_pool

    tr = Trainer(_trap_cfg(trap_dir), None, log=False)
    h = tr.train()
    # the naive planner costs 20 / 14 here; the first learning episode is already optimal, and so is
    # the frozen pool after it
    assert h[0]["pools"]["supervised"]["mean_cost"] == 1.0
    assert h[0]["pools"]["supervised"]["frozen"]["mean_cost"] == 1.0
    n = h[0]["pools"]["supervised"]["covering_genes"]
    assert n >= 1 and h[1]["pools"]["supervised"]["covering_genes"] == n  # nothing left to cover
    assert h[0]["pools"]["supervised"]["cover_accepted"] == n  # tested by the episode that made them
    kg, ledger = tr.pool.keyed, tr.ledger
    assert bool((ledger.hits[0][kg.alive[0]] > 0).all()) and torch.equal(kg.active, kg.alive & ledger.accepted)
    state, _ = rollout_pool(tr.world, tr.pset, tr.pool)
    assert int(state.steps[0]) == 14 and bool(state.success[0])


def test_covering_genes_do_not_fire_on_another_floor(trap_dir):
    from torchnav.policy.rollout import rollout_pool
    from torchnav.world.planning import naive_rollout

    tr = Trainer(_trap_cfg(trap_dir), None, log=False)
    tr.train()
    other = parse_ascii(TRAP.replace("###G###", "##G.###"))  # another goal: another fingerprint
    world = make_world([other])
    state, _ = rollout_pool(world, tr.pset, tr.pool)
    ns, _ = naive_rollout(world)
    assert int(state.steps[0]) == int(ns.steps[0])


def _start_code(world):
    state, _ = reset(world)
    return int(state_codes(world, state, origin_fingerprint(world, state))[0])


@pytest.mark.parametrize("credit", ["voters", "counterfactual"])
def test_an_episode_that_cycles_fails_and_pays_by_hand(trap_dir, credit):
    """A hand-made covering gene 'turn left' (east) at the start, in a supervised pool that does not cover.

    Step 1, at S facing south: the gene (c = 1) beats the forward seed (c = (1 - m) / (1 + 3 m) = 0.826,
    the tie-break) and the robot turns east. Step 2: pi_0 turns back south (right). Step 3: the robot is
    at the start again with its memory unchanged (turning reveals nothing), so the cycle guard ends the
    episode after this step, a failure. Rewards (beta = 1, |p*| = 14; true distances from the start:
    forward 17, left 13, right 13; from (0, 3) facing east: 13, and 14 after turning right):
    dC(S, forward) = -3/14, dC(S, left) = +1/14, dC((0, 3) east, right) = -1/14. The paper's credit pays
    the genes that voted for the action taken: the keyed gene 2 x 1/14, the right seed -1/14, the forward
    seed nothing. Counterfactual credit also pays the forward seed its own action at S: 2 x -3/14."""
    cfg = _trap_cfg(trap_dir, potentials=(), learn={"beta": 1.0, "credit": credit})
    tr = Trainer(cfg, None, log=False)
    learner, _, _ = add_covers(tr.learner, cfg.learn.cover, [Proposal(0, 0, _start_code(tr.world), 1)])
    pool, keyed = learner.pool, learner.pool.keyed
    ep = learning_episode(tr.world, tr.pset, learner, cfg, 0)
    assert int(ep.state.steps[0]) == 3 and not bool(ep.state.success[0]) and int(ep.stats.cover_looped[0]) == 1
    dw = (ep.pool.weight[0, :3] - pool.weight[0, :3]).double()
    forward = -6 / 14 if credit == "counterfactual" else 0.0
    assert torch.allclose(dw, torch.tensor([forward, 0.0, -1 / 14], dtype=torch.float64), atol=1e-6)
    assert abs(float(ep.pool.keyed.weight[0, 0] - keyed.weight[0, 0]) - 2 / 14) < 1e-6
    assert int(ep.ledger.hits[0, 0]) == 2  # the keyed gene voted for the action taken at steps 1 and 3
    # the trainer's length test then rejects the gene (its domain's episode failed at the cap length
    # 3 <= inf passes: the first episode of a domain always passes; a later, longer one does not)
    lengths = {(0, 0): float(tr.world.cap[0])}
    _, out, best, acc, rej, passed = accept_covers(ep.pool.keyed, replace(ep.ledger, test_gen=torch.zeros_like(ep.ledger.test_gen)),
                                                   0, lengths, torch.tensor([[20.0]], dtype=torch.float64))
    assert rej.tolist() == [1] and passed == {(0, 0): False} and int(out.tabu_n[0]) == 1


def test_retrospective_covering_proposes_a_hindsight_chain_and_tests_it(trap_dir):
    """A retrospective pool whose delay outlasts the episode settles every step on the final memory map.

    Generation 0: pi_0 walks south into the corridor, sees the wall, walks back and round by the west:
    20 steps. On the final memory map forward at the start costs 17 (the dead end is known) and both
    turns 13 (the west route is known, the unknown east counts as free), so forward wasted 4 >=
    min_regret steps and the proposal is 'left' (east; ties go to left) at the start. Its chain follows
    the settle-time field one state on, forward at (0, 3) facing east, and stops at (0, 4), whose view the
    robot never saw. Generation 1 tests the chain: left, forward; at (0, 4) pi_0, which knows the west
    route, turns back west and south to the start, where the chain fires again: the robot is back at
    (0, 4) facing east with its memory unchanged, the cycle guard ends the episode (a failure, C = 10),
    and both genes fail their test: they die and their pairs go into the tabu ring. The frozen pool
    stays pi_0."""
    pools = (PoolSpec("retro", "retrospective", M0=10_000, dM=0),)
    tr = Trainer(_trap_cfg(trap_dir, pools=pools, chain=8, min_regret=4, per_episode=1), None, log=False)
    g0 = tr.train_generation()["pools"]["retro"]
    assert g0["costs"] == [20 / 14] and g0["covered"] == 2 and g0["cover_accepted"] == 0
    kg, ledger = tr.pool.keyed, tr.ledger
    live = torch.nonzero(kg.alive[0]).flatten().tolist()
    assert int(kg.key[0, live[0]]) == _start_code(tr.world) and [int(kg.action[0, g]) for g in live] == [1, 0]
    assert [int(ledger.test_gen[0, g]) for g in live] == [1, 1] and not bool(kg.active[0].any())  # untested: not frozen
    g1 = tr.train_generation()["pools"]["retro"]
    assert g1["costs"] == [10.0] and g1["cover_looped"] == 1
    assert (g1["cover_rejected"], g1["cover_accepted"], g1["covering_genes"]) == (2, 0, 0)
    assert int(tr.ledger.tabu_n[0]) == 2
    assert g1["frozen"]["mean_cost"] == 20 / 14


def test_classical_covering_finds_nothing_pi0_does_not_know(trap_dir):
    """The classical potential settles at once on the memory map just observed: what the robot knows then
    is what pi_0 already planned with, so no action it took shows 4 steps of regret; the pool stays pi_0."""
    pools = (PoolSpec("classical", "classical"),)
    tr = Trainer(_trap_cfg(trap_dir, pools=pools, min_regret=4), None, log=False)
    h = tr.train()
    assert [m["pools"]["classical"]["covered"] for m in h] == [0, 0]
    assert [m["pools"]["classical"]["mean_cost"] for m in h] == [20 / 14, 20 / 14]


def test_accept_covers_by_hand():
    cfg = CoverConfig()
    kg, ledger = _keyed(K=8)
    kg, ledger, _, _ = _add(kg, ledger, cfg, [Proposal(0, 0, 10, 1), Proposal(0, 0, 11, 2), Proposal(0, 1, 12, 0)],
                                  test_gen=3)
    kg, ledger, _, _ = _add(kg, ledger, cfg, [Proposal(0, 1, 13, 2)], test_gen=4)  # tested later
    best = torch.tensor([[100.0, 80.0]], dtype=torch.float64)
    # generation 3: domain 0 ran 95 steps (better: accept 10, 11), domain 1 ran 90 (worse: reject 12)
    out, led, best2, acc, rej, passed = accept_covers(kg, ledger, 3, {(0, 0): 95, (0, 1): 90}, best)
    assert acc.tolist() == [2] and rej.tolist() == [1] and passed == {(0, 0): True, (0, 1): False}
    assert best2.tolist() == [[95.0, 80.0]]
    assert led.accepted[0, :2].tolist() == [True, True] and not bool(out.alive[0, 2]) and int(out.key[0, 2]) == -1
    assert bool(out.alive[0, 3]) and not bool(led.accepted[0, 3])  # code 13 waits for generation 4
    # the rejected (code, action) is tabu: proposing it again is skipped, another action is not
    _, _, added, _ = _add(out, led, cfg, [Proposal(0, 1, 12, 0)], test_gen=5)
    assert added == 0
    _, _, added, _ = _add(out, led, cfg, [Proposal(0, 1, 12, 1)], test_gen=5)
    assert added == 1
    assert frozen_zone(out, led)[0, :4].tolist() == [True, True, False, False]


def test_pool_files_and_checkpoints_keep_the_keyed_block(trap_dir, tmp_path):
    cfg = _trap_cfg(trap_dir)
    tr = Trainer(cfg, tmp_path / "run", log=False)
    tr.train()
    f = save_pool(tr.pool, tmp_path / "pool.pt")
    back = load_pool(f)
    assert back.keyed is not None and torch.equal(back.keyed.key, tr.pool.keyed.key)
    re = Trainer.resume(tmp_path / "run", log=False)
    assert torch.equal(re.pool.keyed.weight, tr.pool.keyed.weight) and re.best == tr.best
    assert torch.equal(re.ledger.accepted, tr.ledger.accepted) and torch.equal(re.ledger.tabu, tr.ledger.tabu)
    res = re.evaluate(re.train_domains, best=True)
    assert res["supervised"]["summary"]["mean_cost"] == 1.0


def test_a_checkpoint_of_an_older_version_is_refused_by_name(trap_dir, tmp_path):
    tr = Trainer(_trap_cfg(trap_dir), tmp_path / "run", log=False)
    tr.train_generation()
    sd = tr.state_dict()
    sd["version"] = 1
    from torchnav.policy.genes import atomic_save

    atomic_save(sd, tmp_path / "run" / "checkpoint.pt")
    with pytest.raises(ConfigError, match="checkpoint.version.*older torchnav"):
        Trainer.resume(tmp_path / "run", log=False)


def test_resume_with_covering_equals_uninterrupted(trap_dir, tmp_path):
    pools = (PoolSpec("supervised", "supervised"), PoolSpec("retro", "retrospective", M0=10_000, dM=0))
    cfg = _trap_cfg(trap_dir, pools=pools)
    full = Trainer(replace(cfg, generations=3), tmp_path / "full", log=False)
    full.train()
    part = Trainer(replace(cfg, generations=2), tmp_path / "part", log=False)
    part.train()
    re = Trainer.resume(tmp_path / "part", replace(cfg, generations=3), log=False)
    re.train()
    for k in ("key", "weight", "alive", "active"):
        assert torch.equal(getattr(full.pool.keyed, k), getattr(re.pool.keyed, k)), k
    assert torch.equal(full.ledger.hits, re.ledger.hits)
    assert [m["pools"] for m in full.history] == [m["pools"] for m in re.history]


@pytest.mark.parametrize("kwargs, field", [
    ({"potentials": ("oracle",)}, "potentials"), ({"seed_margin": 1.5}, "seed_margin"), ({"capacity": 0}, "capacity"),
    ({"chain": 0}, "chain"), ({"min_regret": 0}, "min_regret"), ({"per_episode": -1}, "per_episode"),
])
def test_bad_covering_config(kwargs, field):
    with pytest.raises(ConfigError, match=f"learn.cover.{field}"):
        CoverConfig(**kwargs)
    with pytest.raises(ConfigError, match="learn.credit"):
        LearnConfig(credit="all")
    with pytest.raises(ConfigError, match="learn.credit"):
        LearnConfig(credit="counterfactual", fusion="max")


def test_view_hash_map_and_code_tables_give_the_same_codes():
    """The rollout's table lookup (keys.code_tables) and the view-hash map give the codes of the memory's
    own hash, at every state of random walks, and a code is a pure function of the state."""
    from torchnav.world.env import step
    from torchnav.policy.keys import code_tables, codes_from_tables, view_hash_map
    from torchnav.world.office import office

    world = make_world(office(2, 0, height=40, width=40))
    state, _ = reset(world)
    fp = origin_fingerprint(world, state)
    views = view_hash_map(world)
    tables = code_tables(views)
    g = torch.Generator().manual_seed(0)
    for _ in range(60):
        state, _ = step(world, state, torch.randint(0, 3, (2,), generator=g))
        want = state_codes(world, state, fp)
        assert torch.equal(want, state_codes(world, state, fp, views=views))
        assert torch.equal(want, codes_from_tables(tables, fp, state.pos, state.heading))
        assert bool((want >= 0).all())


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
                            state.pos[0].tolist(), int(state.heading[0]), 1, 30)
    assert len(chain) == 13  # |p*| = 14 actions: the proposal's own, then one at each of 13 states
    s = replace(state, memory=mem)
    for i, a in enumerate([1] + [x for _, x in chain[:-1]]):
        s, _ = step(world, s, torch.tensor([a]))
        s = replace(s, memory=mem)
        assert int(state_codes(world, s, fp)[0]) == chain[i][0]
    # the robot's own memory at the start: the chain stops where the view is not fully known
    short = hindsight_chain(world.offsets, world.goal[0].tolist(), state.memory[0], world.true_dist[0], int(fp[0]),
                            state.pos[0].tolist(), int(state.heading[0]), 1, 30)
    assert len(short) < len(chain)


def test_dense_and_fast_conditions_agree_with_keyed_genes(trap_dir):
    from torchnav.policy.rollout import rollout_pool

    tr = Trainer(_trap_cfg(trap_dir), None, log=False)
    tr.train()
    a, ta = rollout_pool(tr.world, tr.pset, tr.pool, record=True)
    b, tb = rollout_pool(tr.world, tr.pset, tr.pool, record=True, dense=True)
    assert torch.equal(ta, tb) and int(a.steps[0]) == 14


def test_transfer_pool_keeps_the_keyed_genes(trap_dir):
    from torchnav.policy.genes import transfer_pool
    from torchnav.policy.predicates import predicate_set

    tr = Trainer(_trap_cfg(trap_dir), None, log=False)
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

    tr = Trainer(_trap_cfg(trap_dir), tmp_path / "run", log=False)
    tr.train()
    assert main(["eval", str(tmp_path / "run"), "--best", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pools"][0]["summary"]["mean_cost"] == 1.0 and out["pools"][0]["generation"] == 1


def test_files_of_torchnav_01_keys_are_refused_by_name(trap_dir, tmp_path):
    """A pool saved with the removed 'origin' key scheme, or with diluters, would load and silently act
    as pi_0: refused, naming the field. A ledger of the wrong shape in a checkpoint is refused too."""
    from torchnav.errors import ConfigError
    from torchnav.policy.genes import keyed_from_state_dict

    tr = Trainer(_trap_cfg(trap_dir), None, log=False)
    tr.train_generation()
    sd = tr.pool.keyed.state_dict()
    keyed_from_state_dict(sd)  # today's file loads
    with pytest.raises(ConfigError, match="keyed.scheme"):
        keyed_from_state_dict(dict(sd, scheme="origin"))
    role = torch.zeros_like(sd["key"])
    role[sd["alive"]] = 1
    with pytest.raises(ConfigError, match="keyed.role"):
        keyed_from_state_dict(dict(sd, role=role))
    ledger = tr.ledger.state_dict()
    with pytest.raises(ConfigError, match=r"cover_ledger.hits: expected shape \(1, 64\)"):
        CoverLedger.from_state_dict(dict(ledger, hits=ledger["hits"][:, :3]), tr.pool.keyed)
