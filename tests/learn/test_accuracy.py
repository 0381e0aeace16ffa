"""The accuracy rule (torchnav.learn.rules.accuracy), its prediction array (torchnav.policy.fusion) and
its samples (torchnav.learn.forks): updates by hand, the array against a loop, the niche GA, subsumption,
deletion and covering on hand-made pools, and the config's checks."""

from dataclasses import replace

import pytest
import torch
from hypothesis import given, settings, strategies as st

from torchnav.errors import ConfigError
from torchnav.learn.config import AccuracyConfig, LearnConfig, from_dict
from torchnav.learn.forks import FAILED, Samples
from torchnav.learn.rules import RULES, make_rule
from torchnav.learn.rules.accuracy import (accuracy, cover, delete_one, insert, match_degree, more_general, niche_ga,
                                           population, update)
from torchnav.learn.state import GeneStats
from torchnav.policy.fusion import fuse, fuse_prediction, prediction_array
from torchnav.policy.genes import GenePool, check_pool, pool_from_state_dict


def hand_pool(alphas, actions, G=None):
    """One pool over ``n`` predicates with the given live genes (and ``G`` slots in all), predictions 0."""
    alphas = torch.tensor(alphas, dtype=torch.float32)
    k, n = alphas.shape
    G = G or k
    alpha = torch.zeros(1, G, n)
    alpha[0, :k] = alphas
    action = torch.zeros(1, G, dtype=torch.int64)
    action[0, :k] = torch.tensor(actions)
    alive = torch.zeros(1, G, dtype=torch.bool)
    alive[0, :k] = True
    pool = GenePool(alpha, action, torch.zeros(1, G), alive, alive.clone(), {"n": n},
                    predict=torch.zeros(1, G, 1 + n))
    stats = GeneStats.empty(1, G)
    stats = replace(stats, fitness=torch.where(alive, 0.01, 0.0))
    return pool, stats


CONST = AccuracyConfig(prediction="constant", beta=0.2, eps0=1.0, alpha=0.1, nu=5.0)


def test_rule_is_registered():
    assert RULES["accuracy"].name == "accuracy"
    rule = make_rule(LearnConfig(rule="accuracy", fusion="prediction", cover=None, keep_seeds=False))
    with pytest.raises(ConfigError, match="forked samples"):
        rule.update(None, None, None, None)


def test_two_genes_two_steps_by_hand():
    """x1 = (1, -1), x2 = (1, 1); gene 0 ``x_0 -> forward``, gene 1 ``x_1 -> left``, gene 2 ``x_0 + x_1 ->
    forward`` (it matches x2 only: c = 0 at x1 does not match). Payoffs y1 = (2, 5, 0), y2 = (4, -3, 0)."""
    pool, stats = hand_pool([[1, 0], [0, 1], [1, 1]], [0, 1, 0])
    x1, x2 = torch.tensor([[1.0, -1.0]]), torch.tensor([[1.0, 1.0]])
    y1, y2 = torch.tensor([[2.0, 5.0, 0.0]]), torch.tensor([[4.0, -3.0, 0.0]])
    pool, stats, _ = update(pool, stats, x1, y1, CONST)
    # gene 0: experience 1, rate 1: p = 2, error |2 - 2| = 0, action set {0} of size 1, kappa 1, rel 1,
    # F = 0.01 + 0.2 (1 - 0.01); genes 1 and 2 do not match
    assert pool.predict[0, :, 0].tolist() == pytest.approx([2.0, 0.0, 0.0])
    assert stats.experience[0].tolist() == [1, 0, 0]
    assert stats.fitness[0].tolist() == pytest.approx([0.208, 0.01, 0.01])
    assert stats.niche[0].tolist() == pytest.approx([1.0, 0.0, 0.0])
    pool, stats, info = update(pool, stats, x2, y2, CONST)
    # gene 0: rate max(0.2, 1/2): p = 2 + 0.5 (4 - 2) = 3, error 0.5 |4 - 3| = 0.5, its set {0, 2} has size 2
    # (niche 1 + 0.5 (2 - 1)); both accurate: rel 1/2, F = 0.208 + 0.2 (0.5 - 0.208)
    # gene 1: rate 1: p = -3, error 0, set {1}: F = 0.208; gene 2: p = 4, error 0, niche 2, F = 0.01 + 0.2 (0.5 - 0.01)
    assert pool.predict[0, :, 0].tolist() == pytest.approx([3.0, -3.0, 4.0])
    assert stats.error[0].tolist() == pytest.approx([0.5, 0.0, 0.0])
    assert stats.niche[0].tolist() == pytest.approx([1.5, 1.0, 2.0])
    assert stats.fitness[0].tolist() == pytest.approx([0.2664, 0.208, 0.108])
    assert stats.experience[0].tolist() == [2, 1, 1]
    assert pool.weight[0].tolist() == pytest.approx(stats.fitness[0].tolist())  # the vote weight is the fitness
    assert info["set_size"][0, 0].tolist() == [2.0, 1.0, 0.0]


def test_accuracy_and_relative_fitness_of_an_inaccurate_gene():
    assert accuracy(torch.tensor([0.5, 2.0]), CONST).tolist() == pytest.approx([1.0, 0.1 * 2.0 ** -5])
    # two forward genes matching one state, one accurate (error 0.5) and one not (error 2): relative accuracy
    pool, stats = hand_pool([[1.0], [1.0]], [0, 0])
    stats = replace(stats, error=torch.tensor([[0.5, 2.0]]), experience=torch.tensor([[100, 100]]),
                    fitness=torch.tensor([[0.0, 0.0]]))
    pool = replace(pool, predict=torch.tensor([[[1.0, 0.0], [1.0, 0.0]]]))
    cfg = replace(CONST, beta=0.5)
    _, st2, _ = update(pool, stats, torch.tensor([[1.0]]), torch.tensor([[1.0, 0.0, 0.0]]), cfg)
    # the prediction is exact: the errors shrink by half, to 0.25 and 1.0 (kappa 1 and 1: error 1.0 is not < eps0)
    assert st2.error[0].tolist() == pytest.approx([0.25, 1.0])
    k = [1.0, 0.1]
    assert st2.fitness[0].tolist() == pytest.approx([0.5 * k[0] / sum(k), 0.5 * k[1] / sum(k)])


def test_linear_prediction_fits_one_state_exactly_on_its_own_terms():
    """NLMS at experience 1 (rate 1) over the gene's terms: bias and x_0 (x~ = (1, 1), |x~|^2 = 2): the step
    4 (1, 1) / 2 makes p(x) = 2 + 2 x_0 = 4; x_1 is not a term and keeps coefficient 0."""
    pool, stats = hand_pool([[1, 0]], [0])
    pool, stats, _ = update(pool, stats, torch.tensor([[1.0, 0.5]]), torch.tensor([[4.0, 0.0, 0.0]]),
                            replace(CONST, prediction="linear"))
    assert pool.predict[0, 0].tolist() == pytest.approx([2.0, 2.0, 0.0])
    assert float(stats.prediction[0, 0]) == pytest.approx(4.0)
    assert float(stats.error[0, 0]) == pytest.approx(0.0)


def test_frozen_predictions_do_not_move():
    pool, stats = hand_pool([[1, 0]], [0])
    p2, s2, _ = update(pool, stats, torch.tensor([[1.0, 0.5]]), torch.tensor([[4.0, 0.0, 0.0]]), replace(CONST, learn=False))
    assert torch.equal(p2.predict, pool.predict) and torch.equal(s2.fitness, stats.fitness)


def loop_array(c, weight, action, active, prediction):
    P, R, G = c.shape
    out = torch.full((P, R, 3), float("inf"))
    for p in range(P):
        for r in range(R):
            for a in range(3):
                num = den = 0.0
                for g in range(G):
                    if active[p, g] and action[p, g] == a and c[p, r, g] > 0:
                        w = float(c[p, r, g]) * float(weight[p, g])
                        num += w * float(prediction[p, r, g])
                        den += w
                if den > 0:
                    out[p, r, a] = num / den
    return out


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_prediction_array_equals_a_loop(seed):
    g = torch.Generator().manual_seed(seed)
    P, R, G = 2, 3, 5
    c = torch.rand(P, R, G, generator=g) * 2 - 1
    weight = torch.rand(P, G, generator=g)
    action = torch.randint(0, 3, (P, G), generator=g)
    active = torch.rand(P, G, generator=g) < 0.8
    pred = torch.randn(P, R, G, generator=g) * 5
    pa = prediction_array(c, weight, action, active, pred)
    ref = loop_array(c, weight, action, active, pred)
    assert torch.equal(torch.isinf(pa), torch.isinf(ref))
    fin = ~torch.isinf(ref)
    assert torch.allclose(pa[fin], ref[fin], atol=1e-5)
    default = torch.randint(0, 3, (P, R), generator=g)
    acts, _ = fuse_prediction(c, weight, action, active, pred, default)
    for p in range(P):
        for r in range(R):
            row = ref[p, r]
            if torch.isinf(row).all():
                assert int(acts[p, r]) == int(default[p, r])
            else:
                assert float(row[int(acts[p, r])]) == pytest.approx(float(row.min()), abs=1e-5)


def test_prediction_ties_go_to_the_default_action():
    c = torch.ones(1, 1, 3)
    weight, active = torch.ones(1, 3), torch.ones(1, 3, dtype=torch.bool)
    action = torch.tensor([[0, 1, 2]])
    pred = torch.tensor([[[0.0, 0.0, 1.0]]])
    assert int(fuse_prediction(c, weight, action, active, pred, torch.tensor([[1]]))[0]) == 1
    assert int(fuse_prediction(c, weight, action, active, pred, torch.tensor([[2]]))[0]) == 0  # 2 is not tied: lowest
    with pytest.raises(ConfigError, match="needs prediction"):
        fuse("prediction", c, weight, action, active)


def test_doubts_keep_the_default_action_unless_the_saving_exceeds_them():
    """Forward is the default (pi_L's); left predicts a saving of 3 steps. With doubts 1 (left) and 1
    (forward) the saving must exceed 2: left is taken; with doubts 2 and 2 (4 > 3) forward stays."""
    c = torch.ones(1, 1, 2)
    weight, active, action = torch.ones(1, 2), torch.ones(1, 2, dtype=torch.bool), torch.tensor([[0, 1]])
    pred = torch.tensor([[[0.0, -3.0]]])
    default = torch.tensor([[0]])
    assert int(fuse_prediction(c, weight, action, active, pred, default)[0]) == 1
    acts, pa = fuse_prediction(c, weight, action, active, pred, default, torch.tensor([[1.0, 1.0]]))
    assert int(acts) == 1 and pa[0, 0].tolist()[:2] == [-1.0, -2.0]
    assert int(fuse_prediction(c, weight, action, active, pred, default, torch.tensor([[2.0, 2.0]]))[0]) == 0
    pool, _ = hand_pool([[1.0, 0.0]], [0])
    with pytest.raises(ConfigError, match="doubt"):
        check_pool(replace(pool, doubt=-torch.ones(1, 1)))


def test_more_general_is_measured_on_states():
    x = torch.tensor([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]])
    alpha = torch.tensor([[1.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    # gene 0 (x_0 > 0) matches states 0, 1; gene 1 (2 x_0 + x_1 > 0) matches 0, 1 too: not wider
    # gene 2 (x_1 > 0) matches 0, 2: neither covers the other
    got = more_general(alpha, torch.tensor([0, 1, 0, 0]), torch.tensor([1, 0, 2, 0]), x)
    assert got.tolist() == [False, False, False, True]  # the last: the same alpha
    wide = torch.tensor([[1.0, 0.0], [1.0, 1.0]])  # x_0 + x_1 > 0 matches state 0 only
    assert more_general(wide, torch.tensor([0]), torch.tensor([1]), x).tolist() == [True]


def test_niche_ga_subsumes_exact_children_into_an_accurate_parent():
    """No crossover, no mutation: the children are copies of the parent, which is accurate and
    experienced, so both fold into it (numerosity 3), and the set's GA time becomes t."""
    cfg = AccuracyConfig(chi=0.0, sigma=0.0, p_add_term=0.0, p_drop_term=0.0, mu_action=0.0, theta_ga=5, theta_sub=10)
    pool, stats = hand_pool([[1.0, 0.0], [0.0, 1.0]], [0, 1], G=6)
    stats = replace(stats, experience=torch.tensor([[50, 50, 0, 0, 0, 0]]), error=torch.tensor([[0.1, 0.1, 0, 0, 0, 0]]),
                    fitness=torch.tensor([[0.5, 0.5, 0, 0, 0, 0]]))
    x = torch.tensor([[1.0, -1.0]])
    matched = match_degree(pool.alpha, pool.alive, x) > 0
    p2, s2, counts = niche_ga(pool, stats, x, matched, 10, cfg, torch.Generator().manual_seed(0))
    assert counts == {"ga": 1, "subsumed": 2, "born": 0}
    assert s2.numerosity[0, :2].tolist() == [3, 1] and s2.last_ga[0, :2].tolist() == [10, 0]
    # not due again until theta_ga samples later
    _, _, again = niche_ga(p2, s2, x, matched, 15, cfg, torch.Generator().manual_seed(0))
    assert again["ga"] == 0
    # an inexperienced parent subsumes nothing: an identical child joins it as a copy (merged, not born)
    _, s3, c3 = niche_ga(pool, replace(stats, experience=torch.zeros_like(stats.experience)), x, matched, 10, cfg,
                         torch.Generator().manual_seed(0))
    assert c3 == {"ga": 1, "subsumed": 0, "born": 0} and int(s3.numerosity[0, 0]) == 3


def test_niche_ga_children_with_new_terms_are_born_and_off():
    cfg = AccuracyConfig(chi=0.0, sigma=0.0, p_add_term=1.0, p_drop_term=0.0, mu_action=0.0, theta_ga=0)
    pool, stats = hand_pool([[1.0, 0.0, 0.0]], [0], G=4)
    x = torch.tensor([[1.0, 1.0, -1.0]])
    matched = match_degree(pool.alpha, pool.alive, x) > 0
    p2, s2, counts = niche_ga(pool, stats, x, matched, 1, cfg, torch.Generator().manual_seed(3))
    assert counts["ga"] == 1 and counts["subsumed"] == 0 and counts["born"] >= 1
    assert int(p2.alive.sum()) == 1 + counts["born"]
    assert population(s2, p2, 0) == 3  # two children: born, or a copy of an identical sibling
    assert ((p2.alpha[0, 1:] != 0).sum(-1)[p2.alive[0, 1:]] == 2).all()  # one new term each
    _, _, off = niche_ga(pool, stats, x, matched, 1, replace(cfg, ga=False), torch.Generator().manual_seed(3))
    assert off["ga"] == 0


def test_deletion_keeps_the_population_within_its_size():
    cfg = AccuracyConfig(max_numerosity=3)
    pool, stats = hand_pool([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], [0, 1, 2], G=5)
    g = torch.Generator().manual_seed(0)
    p2, s2, how = insert(pool, stats, 0, torch.tensor([1.0, -1.0]), 0, torch.zeros(3), 0.0, 0.01, 1.0, 0, cfg, g)
    assert how == "inserted" and population(s2, p2, 0) == 3  # one of the three voted off for it
    assert int(p2.alive.sum()) == 3 and (p2.alpha[0][p2.alive[0]] == torch.tensor([1.0, -1.0])).all(-1).any()
    # a gene of numerosity 2 loses a copy, not its slot
    stats2 = replace(stats, numerosity=torch.tensor([[2, 1, 1, 1, 1]]), niche=torch.tensor([[100.0, 1, 1, 0, 0]]))
    p3, s3, slot = delete_one(pool, stats2, 0, cfg, torch.Generator().manual_seed(0))
    if slot == 0:
        assert int(s3.numerosity[0, 0]) == 1 and bool(p3.alive[0, 0])
    else:
        assert not bool(p3.alive[0, slot])


def test_covering_builds_a_general_condition():
    """A covering gene has cover_terms terms of the state's signs, matches its state, and matches every
    state that agrees with it on those terms, whatever the other predicates say."""
    n = 8
    pool, stats = hand_pool([[1.0] + [0.0] * (n - 1)], [0], G=8)
    x = torch.tensor([[1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 0.2]])
    p2, s2, added = cover(pool, stats, x, 0, AccuracyConfig(cover_terms=2), torch.Generator().manual_seed(1))
    assert added == 2  # left and right had no matching gene; forward had one
    new = p2.alive[0] & ~pool.alive[0]
    assert sorted(p2.action[0][new].tolist()) == [1, 2]
    for g in new.nonzero().flatten().tolist():
        a = p2.alpha[0, g]
        terms = a.nonzero().flatten()
        assert len(terms) == 2 and (torch.sign(a[terms]) == torch.sign(x[0, terms])).all()
        assert int(terms.max()) < 7  # |x_7| = 0.2 is below cover_min
        other = -x.clone()
        other[0, terms] = x[0, terms]  # every other predicate flipped
        assert float(match_degree(p2.alpha[:, g : g + 1], p2.alive[:, g : g + 1], other)[0, 0, 0]) > 0
    assert float(s2.fitness[0][new][0]) == pytest.approx(0.01)
    # every action now matches the state: covering again adds nothing
    assert cover(p2, s2, x, 0, AccuracyConfig(), torch.Generator().manual_seed(1))[2] == 0


def test_samples_payoffs_by_hand():
    s = Samples(x=torch.zeros(2, 1), cost=torch.tensor([[100.0, 90.0, FAILED], [50.0, 50.0, 52.0]], dtype=torch.float64),
                lead=torch.tensor([0, 1]), naive=torch.tensor([0, 0]),
                rho3=torch.tensor([[10.0, 12.0, 12.0], [5.0, 4.0, 6.0]], dtype=torch.float64),
                floor=torch.tensor([0, 0]), step=torch.tensor([0, 5]))
    assert s.payoff("forked", 300).tolist() == [[0.0, -10.0, 300.0], [0.0, 0.0, 2.0]]
    assert s.payoff("supervised", 300).tolist() == [[0.0, 2.0, 2.0], [1.0, 0.0, 2.0]]
    assert s.payoff("forked", 5).tolist()[0] == [0.0, -5.0, 5.0]
    back = Samples.from_state_dict(s.state_dict())
    assert torch.equal(back.cost, s.cost)
    with pytest.raises(ConfigError, match="samples.x"):
        Samples.from_state_dict({k: v for k, v in s.state_dict().items() if k != "x"})


def test_pool_with_predictions_round_trips_and_is_checked():
    pool, _ = hand_pool([[1.0, 0.0]], [0])
    pool = replace(pool, predict=torch.tensor([[[1.5, -2.0, 0.0]]]))
    back = pool_from_state_dict(pool.state_dict())
    assert torch.equal(back.predict, pool.predict)
    with pytest.raises(ConfigError, match="predict"):
        check_pool(replace(pool, predict=torch.zeros(1, 1, 2)))


def test_config_pairs_the_rule_with_its_fusion_and_payoffs():
    with pytest.raises(ConfigError, match="learn.fusion"):
        LearnConfig(rule="accuracy", fusion="vote", cover=None)
    with pytest.raises(ConfigError, match="learn.cover"):
        LearnConfig(rule="accuracy", fusion="prediction", keep_seeds=False)
    with pytest.raises(ConfigError, match="learn.fusion"):
        LearnConfig(fusion="prediction", cover=None)
    with pytest.raises(ConfigError, match="pools.potential"):
        from_dict({"pools": [{"name": "a", "potential": "forked"}]})
    acc = {"predicates": "transfer", "prior": {}, "learn": {"rule": "accuracy", "fusion": "prediction", "cover": False},
           "pools": [{"name": "a", "potential": "forked"}]}
    assert from_dict(acc).learn.rule == "accuracy"
    with pytest.raises(ConfigError, match="elitist"):
        from_dict({**acc, "elitist": True})
    with pytest.raises(ConfigError, match="pools.potential"):
        from_dict({**acc, "pools": [{"name": "a", "potential": "retrospective"}]})
    with pytest.raises(ConfigError, match="learn.rule"):
        from_dict({**acc, "mode": "sequential"})
    with pytest.raises(ConfigError, match="learn.accuracy.beta"):
        AccuracyConfig(beta=0)


# ------------------------------------------------------------------------------------- end to end
def tiny_accuracy(tmp_path, **learn):
    from test_prior_train import SMALL

    return from_dict({
        "name": "acc", "generations": 2, "predicates": "transfer", "eval_every": 0, "frozen_every": 1, "paths_every": 0,
        "train_domains": {"n": 3, "seed": 0, "start": 50, **SMALL}, "heldout_domains": {"n": 2, "seed": 1, **SMALL},
        "prior": {"channels": 4, "every": 5, "epochs": 1, "batch": 8, "domains": {"n": 3, "seed": 0, **SMALL},
                  "portfolio": ["cautious=3"]},
        "learn": {"rule": "accuracy", "fusion": "prediction", "cover": False, "capacity": 40, "keep_seeds": False,
                  "gene_families": ["prior", "naive", "obstacle"],
                  "accuracy": {"every": 7, "batch": 4, "rounds": 1, "confidence": 1.0, **learn}},
        "pools": [{"name": "forked", "potential": "forked", "seed_prior": True},
                  {"name": "one-step", "potential": "supervised", "seed_prior": True}],
    })


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from torchnav.learn.train import Trainer

    tmp = tmp_path_factory.mktemp("acc")
    tr = Trainer(tiny_accuracy(tmp), tmp / "run", log=True)
    tr.train()
    return tr, tmp / "run"


def test_forked_samples_price_every_action_and_the_own_branch_is_the_episode(trained):
    """The samples' costs: pi_L's own action costs the episode's length, and each branch, run again on its
    own (its recorded prefix, then the action, then pi_L on the true floor), costs what the sample says."""
    from torchnav.policy.planner import prior_rollout
    from torchnav.world.env import make_world

    tr, _ = trained
    fam = tr.pset.family("prior")
    first = tr.history[0]["pools"]["forked"]["samples"]
    S = replace(tr.samples[0], **{k: getattr(tr.samples[0], k)[:first] for k in tr.samples[0].__dataclass_fields__})
    assert len(S) > 3 and S.x.shape[1] == len(tr.pset.names)
    assert bool((S.cost < FAILED).all())
    lengths, _ = prior_rollout(make_world(tr.train_domains, tr.cfg.env), fam.model, **fam.planner_settings)
    own = S.cost.gather(1, S.lead[:, None])[:, 0]
    assert own.tolist() == [float(lengths.steps[f]) for f in S.floor.tolist()]
    # one branch by hand: replay the floor's episode to the sampled step, then another action
    _, traj = prior_rollout(make_world(tr.train_domains, tr.cfg.env), fam.model, record=True, **fam.planner_settings)
    from torchnav.policy.planner import recorded_actions

    acts = recorded_actions(traj, lengths.steps)
    i = int(S.step.argmax())
    f, t, a = int(S.floor[i]), int(S.step[i]), (int(S.lead[i]) + 1) % 3
    forced = torch.cat([acts[f, :t], torch.tensor([a])])[None]
    st_, _ = prior_rollout(make_world([tr.train_domains[f]], tr.cfg.env), fam.model, forced=forced, **fam.planner_settings)
    assert float(S.cost[i, a]) == float(st_.steps[0])


def test_a_trained_accuracy_run_checkpoints_logs_and_reads_back(trained):
    from torchnav.learn.runs import load_run
    from torchnav.learn.train import Trainer

    tr, run_dir = trained
    assert len(tr.history) == 2 and tr.pool.predict is not None
    m = tr.history[-1]["pools"]["forked"]
    assert {"left_pi_L", "accuracy", "frozen", "best"} <= set(m) and 0 <= m["left_pi_L"] <= 1
    assert m["accuracy"]["covered"] >= 0 and m["success_rate"] == 1.0  # the loop guard keeps the policy complete
    # the pools differ by their payoffs only: their genes' predictions differ
    assert not torch.equal(tr.pool.predict[0], tr.pool.predict[1])
    # generation 1 was a DAgger round: each pool added samples of its own episodes (its own states)
    h0, h1 = (tr.history[k]["pools"] for k in (0, 1))
    assert h0["forked"]["samples"] == h0["one-step"]["samples"]  # pi_L's, shared
    assert all(h1[name]["samples"] > h0[name]["samples"] for name in ("forked", "one-step"))
    assert tr.pool.doubt is not None and torch.equal(tr.pool.doubt[tr.pool.alive], tr.gene_stats.error[tr.pool.alive])
    back = Trainer.resume(run_dir, log=False)
    assert all(torch.equal(a.cost, b.cost) for a, b in zip(back.samples, tr.samples))
    assert torch.equal(back.pool.predict, tr.pool.predict) and torch.equal(back.pool.doubt, tr.pool.doubt)
    assert torch.equal(back.gene_stats.niche, tr.gene_stats.niche)
    run = load_run(run_dir)
    assert run.pool.predict is not None
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ev = EventAccumulator(str(run_dir), size_guidance={"histograms": 0, "scalars": 0}).Reload()
    tags = ev.Tags()
    for key in ("error", "set_size", "ga", "subsumed", "covered", "left_pi_L"):
        assert f"accuracy/{key}/forked" in tags["scalars"], key
    assert "accuracy/fitness/forked" in tags["histograms"]
    assert "accuracy/left_for/forked/cautious=3" in tags["scalars"]
    assert set(m["left_for"]) == {"cautious=3"} and 0 <= m["left_for"]["cautious=3"] <= m["left_pi_L"]


def test_the_evaluation_reads_no_unseen_cell_of_a_held_out_floor(trained):
    """A trained accuracy pool on a held-out floor, and on that floor with a cell its robot never saw
    changed: the same path (the policy reads the predicates, which read the robot's memory)."""
    from torchnav.policy.rollout import Rollout, evaluate_pools
    from torchnav.world.domain import make_domain
    from torchnav.world.env import make_world

    tr, _ = trained
    pool = replace(tr.pool, **{k: getattr(tr.pool, k)[:1] for k in tr.pool.tensors()})
    dom = tr.heldout_domains[0]
    ro = Rollout(make_world([dom], tr.cfg.env), tr.pset, pool, "prediction", guard=True)
    while not bool(ro.state.done.all()):
        ro.advance(ro.decide()[2])
    unseen = (ro.state.memory[0] == 0).nonzero()
    H, W = dom.occupied.shape
    cells = [(int(r), int(c)) for r, c in unseen.tolist() if r < H and c < W]
    assert cells
    occ = dom.occupied.copy()
    r, c = cells[len(cells) // 2]
    occ[r, c] = not occ[r, c]
    other = make_domain(occ, dom.start, dom.goal, name=dom.name + "-edited", start_heading=dom.start_heading)
    a, b = (evaluate_pools(tr.pset, pool, [d], tr.cfg.env, "prediction", record=True) for d in (dom, other))
    assert a[0]["domains"][0]["length"] == b[0]["domains"][0]["length"]
    assert torch.equal(a[0]["trajectory"], b[0]["trajectory"])


def test_genes_prints_an_accurate_rule_with_its_statistics(trained):
    from torchnav.policy.genes import describe

    tr, _ = trained
    text = describe(tr.pool, tr.pset.names, k=3, p=0, stats=tr.gene_stats)
    assert "predicts" in text and "fitness" in text and "numerosity" in text and "experience" in text
    order = (tr.gene_stats.fitness[0] * tr.gene_stats.numerosity[0])[tr.pool.alive[0]]
    assert len(text.splitlines()) == min(3, len(order))


def test_an_accuracy_pool_arrives_on_every_floor_an_edited_one_included(trained):
    """Completeness: the trained pools (prediction array, loop guard) reach the goal on the held-out floors
    and on a floor whose pi_0 path was blocked at its middle (the guard's fallback is pi_0)."""
    from conftest import edited_on_path
    from torchnav.policy.rollout import evaluate_pools
    from torchnav.world.env import make_world
    from torchnav.world.planning import naive_rollout

    tr, _ = trained
    dom = tr.heldout_domains[0]
    _, traj = naive_rollout(make_world([dom], tr.cfg.env), record=True)
    edited = edited_on_path(dom, traj[:, 0])
    # every action: a pool that always leaves pi_L where it can (its predictions shifted against pi_L's action)
    eager = replace(tr.pool, predict=tr.pool.predict - 100.0 * (tr.pool.action != 0)[..., None].float())
    for pool in (tr.pool, eager):
        res = evaluate_pools(tr.pset, pool, tr.heldout_domains + [edited], tr.cfg.env, "prediction")
        assert all(r["summary"]["success_rate"] == 1.0 for r in res)
