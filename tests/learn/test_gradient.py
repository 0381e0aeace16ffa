"""Gradient-tuned alpha: the relaxation against pi_2, the regret by hand, collection, tuning, the loop."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchnav.learn.config import DomainsConfig, PoolSpec, TrainConfig, load_config
from torchnav.policy.conditions import dense_conditions
from torchnav.world.env import EnvConfig, make_world
from torchnav.errors import ConfigError
from torchnav.policy.fusion import fuse_vote, vote_scores
from torchnav.policy.genes import empty_pool, load_pool, naive_pool
from torchnav.learn.gradient import (
    Samples,
    TuneConfig,
    Tuner,
    action_regret,
    check_columns,
    collect,
    expected_regret,
    family_columns,
    pool_conditions,
    soft_vote,
    tune_alpha,
    tuning_pool,
)
from torchnav.world.maps import parse_ascii
from torchnav.world.office import office
from torchnav.policy.rollout import Rollout
from torchnav.policy.predicates import predicate_set

FAMS = ("naive", "deadend", "obstacle", "distance", "heading")


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 3), st.integers(1, 6), st.booleans())
def test_soft_vote_tends_to_pi2(seed, R, G, quantize):
    g = torch.Generator().manual_seed(seed)
    P = 2
    c = torch.rand(P, R, G, generator=g) * 2 - 1
    if quantize:  # exact zeros, exact ties and rows with no positive vote at all
        c = torch.round(c * 2) / 2
    else:  # keep |c| out of the gate's transition band (width ~ tau) around 0; exact zeros are above
        c = torch.where(c.abs() < 0.02, torch.full_like(c, 0.5), c)
    weight = torch.rand(P, G, generator=g) + 0.1
    action = torch.randint(0, 3, (P, G), generator=g)
    active = torch.rand(P, G, generator=g) > 0.2
    hard, _ = fuse_vote(c, weight, action, active)
    score, has = vote_scores(c, weight, action, active)
    logp = soft_vote(c, weight, action, active, tau=1e-3)
    assert torch.allclose(logp.exp().sum(-1), torch.ones(P, R), atol=1e-5)
    # pi_2's choice as a score: real votes (> 0) as they are, forward 0 and turns -1 without votes
    fallback = torch.tensor([0.0, -1.0, -1.0]).expand_as(score)
    eff = torch.where(has, score, fallback)
    top = eff.sort(-1, descending=True).values
    clear = (top[..., 0] - top[..., 1]) > 0.05  # no near-tie: the soft policy's mode is pi_2's action
    assert torch.equal(logp.argmax(-1)[clear], hard[clear])
    assert bool((logp.exp().max(-1).values[clear] > 0.99).all())


def test_soft_vote_ignores_genes_at_zero_and_falls_back_to_forward():
    w = torch.ones(1, 3)
    a = torch.tensor([[0, 0, 1]])
    act = torch.ones(1, 3, dtype=torch.bool)
    # forward genes c = 1 and c = 0, left c = 0.8: pi_2 averages only positive votes, forward scores 1
    logp = soft_vote(torch.tensor([[[1.0, 0.0, 0.8]]]), w, a, act, tau=1e-3)
    assert int(logp.argmax(-1)) == int(fuse_vote(torch.tensor([[[1.0, 0.0, 0.8]]]), w, a, act)[0]) == 0
    # nobody votes: pi_2 goes forward
    logp = soft_vote(torch.tensor([[[-0.5, -0.2, -0.1]]]), w, a, act, tau=1e-3)
    assert int(logp.argmax(-1)) == 0 and float(logp[0, 0, 0].exp()) > 0.99


def test_soft_vote_by_hand():
    # one robot; forward genes c = 0.8 (w 1) and 0.2 (w 3); left gene c = 0.5; right gene c = -0.5
    c = torch.tensor([[[0.8, 0.2, 0.5, -0.5]]])
    w = torch.tensor([[1.0, 3.0, 1.0, 1.0]])
    a = torch.tensor([[0, 0, 1, 2]])
    act = torch.ones(1, 4, dtype=torch.bool)
    tau = 1e-2
    logp = soft_vote(c, w, a, act, tau)
    # scores: forward (0.8 + 0.6) / 4 = 0.35, left 0.5, right NO_VOTE = -1 (sigmoid(-50) ~ 0)
    s = torch.tensor([0.35, 0.5, -1.0])
    assert torch.allclose(logp[0, 0], torch.log_softmax(s / tau, -1), atol=1e-3)


def test_pool_conditions_equal_dense_conditions():
    doms = office(n=2, seed=3, height=40, width=40)
    world = make_world(doms, EnvConfig())
    pset = predicate_set("paper", 40, 40)
    pool = tuning_pool(pset, 1, TuneConfig(extra_per_action=2), 1.0, torch.Generator().manual_seed(0))
    ro = Rollout(world, pset, pool)
    for _ in range(5):
        ro.advance(ro.decide()[2])
    obs = ro.observation()
    cols = family_columns(pset, FAMS)
    want = dense_conditions(pset, pool, obs)  # [1, B, G]
    b = pset(obs)[:, cols][None]
    got = pool_conditions(pool.alpha[..., cols], b)
    assert torch.allclose(got, want, atol=1e-6)


def test_action_regret_by_hand():
    # a 5 x 3 map: a corridor down the middle column, start (0,1) facing south, goal (4,1)
    d = parse_ascii("#S#\n#.#\n#.#\n#.#\n#G#\n")
    pos = torch.tensor([[0, 1], [0, 1], [2, 1]])
    head = torch.tensor([2, 3, 0])  # south, west (wall ahead), north (the goal is behind)
    r = action_regret(make_world([d] * 3, EnvConfig()), pos, head)
    # facing south at the start: forward -> rho 3; left -> east, rho 5; right -> west, rho 5
    # facing west: forward is blocked (stays, rho 5); left -> south (rho 4); right -> north (rho 6)
    # at (2,1) facing north: forward -> (1,1) north, rho 5; left -> west, rho 3; right -> east, rho 3
    assert r.tolist() == [[0, 2, 2], [1, 0, 2], [2, 0, 0]]


def test_collect_records_every_live_state_and_naive_never_deviates():
    doms = office(n=2, seed=4, height=40, width=40)
    world = make_world(doms, EnvConfig())
    pset = predicate_set("paper", 40, 40)
    pool = naive_pool(pset)
    s, state, dev = collect(world, pset, pool, FAMS)
    assert len(s) == int(state.steps.sum()) and int(dev[0]) == 0
    assert s.b[0].shape[1] == len(family_columns(pset, FAMS)) and s.regret[0].shape == (len(s), 3)
    assert bool((s.regret[0].min(-1).values == 0).all())  # some action is always best
    # along a successful episode the regrets of the actions taken telescope to |p| - |p*|
    naive_col = [pset.names[i] for i in s.columns].index("naive[forward]")
    naive_act = torch.stack([s.b[0][:, naive_col + a] for a in range(3)], 1).argmax(-1)
    wasted = s.regret[0].gather(1, naive_act[:, None]).sum()
    assert int(wasted) == int(state.steps.sum() - world.pstar.sum())


def test_tuning_pool_starts_as_pi0():
    doms = office(n=2, seed=5, height=40, width=40)
    pset = predicate_set("paper", 40, 40)
    pool = tuning_pool(pset, 2, TuneConfig(extra_per_action=3), 1.0, torch.Generator().manual_seed(1))
    assert pool.shape[:2] == (2, 12) and bool(pool.alive.all())
    check_columns(pool, family_columns(pset, FAMS))
    from torchnav.policy.rollout import pool_major

    _, _, dev = collect(make_world(pool_major(doms, 2), EnvConfig()), pset, pool, FAMS)
    assert dev.tolist() == [0, 0]


def test_tune_alpha_learns_an_exception_by_gradient():
    # columns: naive[forward], naive[left], naive[right], x. Naive always says forward; where x = 1,
    # left is better (forward wastes 2), elsewhere forward is right. A left gene can only win where x = 1
    # if the forward seed learns to use x: gradient descent must find that.
    S = 400
    x = (torch.arange(S) % 4 == 0).float()
    b = torch.stack([torch.ones(S), -torch.ones(S), -torch.ones(S), 2 * x - 1], 1)
    regret = torch.stack([2 * x, 1 - x, torch.full((S,), 3.0)], 1)
    pool = empty_pool(1, 4, {"n": 4}, "cpu")
    alpha = torch.zeros(1, 4, 4)
    alpha[0, 0, 0] = alpha[0, 1, 1] = alpha[0, 2, 2] = 1.0
    alpha[0, 3, 1], alpha[0, 3, 3] = 1.0, 0.1  # a left gene: naive[left] + 0.1 x
    ones = torch.ones(1, 4, dtype=torch.bool)
    pool = replace(pool, alpha=alpha, action=torch.tensor([[0, 1, 2, 1]]), weight=torch.ones(1, 4), alive=ones, active=ones)
    samples = Samples([b], [regret], torch.arange(4))
    new, losses = tune_alpha(pool, samples, steps=300, lr=0.05, tau=0.2)
    assert losses.shape == (301, 1)
    assert float(losses[-1, 0]) < 0.25 * float(losses[0, 0])
    hard, _ = fuse_vote(pool_conditions(new.alpha, b[None]), new.weight, new.action, new.active)
    chosen = hard[0]
    assert float((regret.gather(1, chosen[:, None])).mean()) < 0.1  # left where x = 1, forward elsewhere
    assert torch.equal(new.action, pool.action) and torch.equal(new.weight, pool.weight)
    # frozen genes do not move
    frozen = torch.tensor([[False, True, True, True]])
    new2, _ = tune_alpha(pool, samples, steps=20, lr=0.05, tau=0.2, tunable=frozen)
    assert torch.equal(new2.alpha[0, 0], pool.alpha[0, 0])


def test_samples_extend_keeps_the_newest_rows_per_pool():
    cols = torch.arange(2)
    mk = lambda n, v: Samples([torch.full((n, 2), v)], [torch.zeros(n, 3)], cols, [torch.zeros(n, dtype=torch.int64)])  # noqa: E731
    both = mk(3, 1.0).extend(mk(2, 2.0), max_samples=4)
    assert both.b[0][:, 0].tolist() == [1.0, 1.0, 2.0, 2.0] and both.taken[0].shape == (4,)
    with pytest.raises(ValueError, match="pools"):
        mk(1, 0.0).extend(Samples([], [], cols, []), 4)


def test_genes_outside_the_families_are_refused():
    pset = predicate_set("paper", 40, 40)
    pool = naive_pool(pset)
    alpha = pool.alpha.clone()
    alpha[0, 1, pset.index("vision[3,4]")] = 0.5
    with pytest.raises(ConfigError, match="outside the tuned families"):
        check_columns(replace(pool, alpha=alpha), family_columns(pset, FAMS))
    with pytest.raises(ConfigError, match="tune.families"):
        family_columns(pset, ("obstacles",))


def _tiny_cfg(**tune):
    return TrainConfig(
        name="t", seed=0, train_domains=DomainsConfig(n=2, seed=0, height=40, width=40),
        heldout_domains=DomainsConfig(n=1, seed=1, height=40, width=40),
        pools=(PoolSpec("a", "supervised"), PoolSpec("b", "supervised")),
        tune=TuneConfig(**{"rounds": 2, "steps": 10, "extra_per_action": 2, **tune}),
    )


def test_tuner_runs_logs_and_is_seeded(tmp_path):
    cfg = _tiny_cfg()
    h1 = Tuner(cfg, tmp_path / "r1").run()
    h2 = Tuner(cfg, None).run()
    strip = lambda h: [{k: v for k, v in m.items() if k != "seconds"} for m in h]  # noqa: E731
    assert strip(h1) == strip(h2)
    assert [m["round"] for m in h1] == [0, 1, 2] and set(h1[0]["pools"]) == {"a", "b"}
    assert h1[0]["pools"]["a"]["mean_cost"] == pytest.approx(h1[0]["pools"]["b"]["mean_cost"])  # both start at pi_0
    run = tmp_path / "r1"
    pool = load_pool(run / "pool.pt")
    assert pool.shape[:2] == (2, 9)
    assert json.loads((run / "history.json").read_text())[0]["round"] == 0
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ev = EventAccumulator(str(run))
    ev.Reload()
    tags = set(ev.Tags()["scalars"])
    for t in ("tune/cost/a", "tune/loss/b", "tune/heldout/a", "tune/deviation_rate/b", "tune/samples/a"):
        assert t in tags
    assert [e.step for e in ev.Scalars("tune/cost/a")] == [0, 1, 2]
    assert "tune/hard_regret/a" in tags
    # pool.pt holds, per pool, the round with the lowest training cost
    from torchnav.policy.rollout import rollout_pool
    from torchnav.world.metrics import domain_results, summarize

    tuner = Tuner(cfg, None)
    state, _ = rollout_pool(tuner.world, tuner.pset, pool)
    res = domain_results(tuner.world, state)
    D = len(tuner.train_domains)
    for p, name in enumerate(("a", "b")):
        got = summarize(res[p * D : (p + 1) * D])["mean_cost"]
        assert got == pytest.approx(min(m["pools"][name]["mean_cost"] for m in h1))
        assert all(m["pools"][name]["hard_regret"] >= 0 for m in h1)


def test_tune_config_errors_name_the_key_and_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[tune]\ntau = -1.0\n")
    with pytest.raises(ConfigError, match=r"tune\.tau.*bad\.toml|bad\.toml.*tune\.tau"):
        load_config(f)
    f.write_text("[tune]\nlearning_rate = 0.1\n")
    with pytest.raises(ConfigError, match="tune.learning_rate"):
        load_config(f)
    with pytest.raises(ConfigError, match="tune.init_scale"):
        TuneConfig(init_scale=1.5)
    with pytest.raises(ConfigError, match="tune.max_samples"):
        TuneConfig(max_samples=0)
    with pytest.raises(ConfigError, match="tune.rounds"):
        TuneConfig(rounds=True)
    from torchnav.learn.config import LearnConfig

    with pytest.raises(ConfigError, match="learn.fusion"):
        Tuner(replace(_tiny_cfg(), learn=LearnConfig(fusion="max", cover=None)))
    assert load_config("configs/tune.toml").tune.families == FAMS


def test_tuner_resumes_to_the_result_of_an_uninterrupted_run(tmp_path):
    """Interrupted after round 0 (its checkpoint is written before the callback) and resumed, a run
    equals an uninterrupted one: history (but timings), tuned pool, best pool. A changed config is refused."""
    from torchnav.learn.runs import load_tune_checkpoint

    cfg = _tiny_cfg(steps=3, rounds=1)
    straight = Tuner(cfg, tmp_path / "a").run()

    def interrupt(m):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Tuner(cfg, tmp_path / "b").run(callback=interrupt)
    tuner = Tuner.resume(tmp_path / "b", cfg)
    assert tuner.round == 1 and len(tuner.history) == 1
    resumed = tuner.run()
    strip = lambda h: [{k: v for k, v in m.items() if k != "seconds"} for m in h]  # noqa: E731
    assert strip(resumed) == strip(straight)
    a, b = load_tune_checkpoint(tmp_path / "a"), load_tune_checkpoint(tmp_path / "b")
    for key in ("pool", "best_pool"):
        assert torch.equal(a[key]["alpha"], b[key]["alpha"])
    with pytest.raises(ConfigError, match="tune: differs from the checkpoint"):
        Tuner.resume(tmp_path / "b", replace(cfg, tune=replace(cfg.tune, rounds=2)))
